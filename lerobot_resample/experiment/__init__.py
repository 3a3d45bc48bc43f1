"""The paper's ablation as cached stages: config, plan, stage runner, evaluation, report and plots."""
