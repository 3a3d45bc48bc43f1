"""`lerobot-resample collect`: scripted demonstrations as a LeRobotDataset v3.

Episode attempt `i` runs the env's scripted expert from `reset(seed=seed + i)` with Gaussian
action noise drawn from `default_rng(seed + i)`, stops at the first success or the time limit,
and is kept only if it succeeded. Seeds of kept and rejected attempts are recorded in
`meta/resample_collect.json`.
"""

from dataclasses import asdict

from lerobot.configs import parser

from ..configs.collect import CollectConfig
from ..pipeline.collect import CollectSummary, collect
from .common import refuse_or_exit, validate_or_exit


@parser.wrap()
def collect_main(cfg: CollectConfig) -> CollectSummary:
    validate_or_exit(cfg)
    summary = refuse_or_exit(collect, cfg)
    print(summary)
    print(f"settings: {asdict(cfg.dataset)}, noise_std={cfg.noise_std}, seed={cfg.seed}")
    return summary
