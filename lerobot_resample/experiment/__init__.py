"""The paper's ablation as cached stages: plan, stage runner, report, pooled statistics and plots
(the settings are `configs.experiment`, evaluation and its statistics `evaluation/`)."""
