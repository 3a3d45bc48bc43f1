"""Coverage critics side by side on the same held-out demo episodes, c along the episodes included.

    .venv/bin/python benchmarks/critic_compare.py --dataset-root <demos> --holdout 5 \
        --critic <checkpoint A> --critic <checkpoint B> ...

Each critic is scored with `train-critic`'s report on the last `--holdout` episodes, against the
base-policy samples of its own sample cache: mean c of demo actions, base-policy samples, noisy
and uniform actions, the AUROC demo vs noisy, the same-state win rate, and the mean c of the demo
actions in five bins of progress through the episode (does c mean support along the whole demo,
or only near success?).
"""

import argparse
import json
import os
from pathlib import Path

os.environ.setdefault("HF_HUB_OFFLINE", "1")

from lerobot.datasets import LeRobotDatasetMetadata  # noqa: E402

from lerobot_resample.policies.coverage_critic import CoverageCriticPolicy  # noqa: E402
from lerobot_resample.policies.coverage_critic.report import critic_report  # noqa: E402
from lerobot_resample.policies.coverage_critic.sample_cache import load_policy_samples  # noqa: E402


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--dataset-root", type=Path, required=True)
    parser.add_argument("--repo-id", default="local/demos")
    parser.add_argument("--holdout", type=int, default=5)
    parser.add_argument("--critic", type=Path, action="append", required=True)
    args = parser.parse_args()
    meta = LeRobotDatasetMetadata(args.repo_id, root=args.dataset_root)
    episodes = list(range(meta.total_episodes - args.holdout, meta.total_episodes))
    for path in args.critic:
        critic = CoverageCriticPolicy.from_pretrained(path)
        critic.eval()
        settings = {k: getattr(critic.config, k) for k in ("gamma", "alpha", "bootstrap", "uniform_samples")}
        samples = load_policy_samples(critic.config.sample_cache)
        report, _ = critic_report(critic, args.repo_id, args.dataset_root, episodes, samples)
        print(f"{path}: {json.dumps(settings)}")
        print(report.summary())


if __name__ == "__main__":
    main()
