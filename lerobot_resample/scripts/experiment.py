"""`lerobot-resample experiment --config_path=<file>.yaml`: the paper's ablation, end to end.

See `experiment/runner.py` for the stages and docs/experiments.md for the configs under
`examples/metaworld/experiments/`.
"""

import sys

from lerobot.configs import parser

from ..experiment.config import ExperimentConfig
from ..experiment.plan import Plan
from ..experiment.plots import make_plots
from ..experiment.runner import Experiment, where_things_are
from ..utils.locks import OutputLock
from .common import refuse_or_exit, validate_or_exit


@parser.wrap()
def experiment_main(cfg: ExperimentConfig) -> dict:
    validate_or_exit(cfg)
    # Two experiments on one output_dir would run the same stages into the same folders at once.
    with refuse_or_exit(OutputLock, cfg.root, "--output_dir"):
        results = Experiment(cfg).run()
    plots = make_plots(cfg, Plan(cfg))
    root = cfg.report_root
    print((root / f"{cfg.name}.md").read_text())
    print(f"results: {root / (cfg.name + '.json')}, {root / (cfg.name + '.md')}")
    print(f"plots:   {', '.join(str(p) for p in plots) or 'none'}")
    print(where_things_are(cfg, Plan(cfg)))
    if results["failures"]:
        print(f"{len(results['failures'])} stage(s) failed; see {root / 'logs'}", file=sys.stderr)
        sys.exit(1)
    return results
