"""`lerobot-resample experiment --config_path=<file>.yaml`: the paper's ablation, end to end.

See `experiment/runner.py` for the stages and docs/experiments.md for the configs the package ships
(`configs/experiments/`, `--config_path=<name>` runs one).
"""

import sys
from contextlib import ExitStack

from lerobot.configs import parser

from ..configs.experiment import ExperimentConfig
from ..experiment.plan import Plan
from ..experiment.plots import make_plots
from ..experiment.runner import Experiment, where_things_are
from ..utils.locks import OutputLock
from .common import refuse_or_exit, validate_or_exit


@parser.wrap()
def experiment_main(cfg: ExperimentConfig) -> dict:
    validate_or_exit(cfg)
    # Two experiments on one (task, seed) would run its stages into the same folders at once; other
    # seeds (`--seeds=[1]` beside `--seeds=[0]`) may run beside it, the shared stages run once.
    plan = Plan(cfg)
    with ExitStack() as held:
        for task in cfg.tasks:
            for seed in cfg.seeds:
                held.enter_context(refuse_or_exit(OutputLock, plan.run_dir(task, seed), "--output_dir"))
        results = Experiment(cfg).run()
    plots = make_plots(cfg, plan)
    root = cfg.report_root
    print((root / f"{cfg.name}.md").read_text())
    print(f"results: {root / (cfg.name + '.json')}, {root / (cfg.name + '.md')}")
    print(f"plots:   {', '.join(str(p) for p in plots) or 'none'}")
    print(where_things_are(cfg, plan))
    if results["failures"]:
        print(f"{len(results['failures'])} stage(s) failed; see {root / 'logs'}", file=sys.stderr)
        sys.exit(1)
    return results
