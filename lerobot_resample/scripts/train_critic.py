"""`lerobot-resample train-critic`: base-policy sample cache, then LeRobot's own training loop.

    lerobot-resample train-critic --dataset.repo_id=local/pick_place --dataset.root=DIR \
        --policy.path=<base policy checkpoint> --output_dir=outputs/critic --steps=3000

`--policy.path` is the base policy whose samples the critic is trained against; the critic's
own hyperparameters are `--critic.*` (alpha, gamma, tau, n_policy_samples, chunk_length, ...).
The last `--holdout_episodes` episodes are left out of training and used for the report.
"""

from pathlib import Path

from lerobot.configs import parser

from ..configs.train_critic import TrainCriticConfig
from ..pipeline.train_critic import train_critic
from .common import refuse_or_exit, validate_or_exit


@parser.wrap()
def train_critic_main(cfg: TrainCriticConfig):
    meta = validate_or_exit(cfg)
    checkpoint, report = refuse_or_exit(train_critic, cfg, meta)
    print(report.summary())
    print(
        f"critic: {checkpoint}\nreport: {Path(cfg.output_dir) / 'critic_report.json'}, "
        f"{Path(cfg.output_dir) / 'coverage_separation.png'}"
    )
