"""Critic training throughput and sample-cache build cost, measured side by side in one run.

    .venv/bin/python benchmarks/critic_throughput.py --dataset-root outputs/acc/demos \
        --policy outputs/acc/diffusion/checkpoints/last/pretrained_model

1. Cache build vs a plain inference pass. The build (`build_or_load_cache` from scratch: dataset
   read with the policy's observation history, processors, M samples per frame, determinism
   check, fingerprints, safetensors write) is timed against the bare inference it contains:
   the same frames x M observations, already in memory, through the policy's pre/post
   processors and `predict_action_chunk` at the same batch size. Goal: ratio <= 1.2.
2. Critic training in transitions/s through LeRobot's own `train()` (what `train-critic` and
   `lerobot-train --policy.type=coverage_critic` run), as the difference between a long and a
   short run so that start-up is excluded; and the bare in-memory update loop for reference.
   Goal: >= 5k transitions/s state-only on 2 cores.
"""

import argparse
import logging
import os
import tempfile
import time
from pathlib import Path

os.environ.setdefault("HF_HUB_OFFLINE", "1")

import torch  # noqa: E402
from lerobot.datasets import LeRobotDataset, LeRobotDatasetMetadata  # noqa: E402
from lerobot.datasets.factory import resolve_delta_timestamps  # noqa: E402

from lerobot_resample.configs.train_critic import TrainCriticConfig  # noqa: E402
from lerobot_resample.datasets.outputs import DatasetRef  # noqa: E402
from lerobot_resample.pipeline.train_critic import train_pipeline  # noqa: E402
from lerobot_resample.policies.coverage_critic.sample_cache import (  # noqa: E402
    SampleSpec,
    build_or_load_cache,
)
from lerobot_resample.policies.loading import load_base_policy  # noqa: E402


def plain_inference_seconds(
    repo_id: str, root: Path, policy_path: Path, n_samples: int, batch_size: int
) -> float:
    meta = LeRobotDatasetMetadata(repo_id, root=root)
    cfg, policy, pre, post = load_base_policy(policy_path, meta, "cpu")
    delta = {
        k: v for k, v in (resolve_delta_timestamps(cfg, meta) or {}).items() if k.startswith("observation.")
    }
    dataset = LeRobotDataset(repo_id, root=root, delta_timestamps=delta or None)
    batches = [
        {
            k: v.repeat_interleave(n_samples, 0)
            for k, v in b.items()
            if k.startswith("observation.") and not k.endswith("_is_pad")
        }
        | {"task": [t for t in b["task"] for _ in range(n_samples)]}
        for b in torch.utils.data.DataLoader(dataset, batch_size=batch_size, shuffle=False)
    ]
    start = time.perf_counter()
    for batch in batches:
        policy.reset()
        with torch.inference_mode():
            post(policy.predict_action_chunk(pre(batch)))
    return time.perf_counter() - start


def lerobot_train_seconds(
    repo_id: str,
    root: Path,
    policy_path: Path,
    cache: Path,
    n_samples: int,
    steps: int,
    batch: int,
    out: Path,
) -> float:
    cfg = TrainCriticConfig(
        dataset=DatasetRef(repo_id, str(root)),
        output_dir=str(out),
        steps=steps,
        batch_size=batch,
        log_freq=10 * steps,
        base_policy_path=str(policy_path),
    )
    cfg.critic.n_policy_samples = n_samples
    start = time.perf_counter()
    train_pipeline(cfg, cache, list(range(LeRobotDatasetMetadata(repo_id, root=root).total_episodes)))
    return time.perf_counter() - start


def in_memory_transitions_per_second(
    cache: Path, repo_id: str, root: Path, n_samples: int, steps: int, batch: int
) -> float:
    from lerobot.utils.feature_utils import dataset_to_policy_features

    from lerobot_resample.policies.coverage_critic import CoverageCriticConfig, CoverageCriticPolicy

    meta = LeRobotDatasetMetadata(repo_id, root=root)
    features = dataset_to_policy_features(meta.features)
    cfg = CoverageCriticConfig(
        input_features={k: v for k, v in features.items() if k.startswith("observation.")},
        output_features={"action": features["action"]},
        device="cpu",
        sample_cache=str(cache),
        n_policy_samples=n_samples,
    )
    critic = CoverageCriticPolicy(cfg, dataset_stats=meta.stats)
    optimizer = torch.optim.AdamW(critic.get_optim_params(), lr=cfg.optimizer_lr)
    frames = meta.total_frames
    critic.forward({"index": torch.arange(batch) % frames})  # loads the cache
    start = time.perf_counter()
    for _ in range(steps):
        loss, _ = critic.forward({"index": torch.randint(frames, (batch,))})
        optimizer.zero_grad()
        loss.backward()
        optimizer.step()
        critic.update()
    return steps * batch / (time.perf_counter() - start)


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--dataset-root", type=Path, required=True)
    parser.add_argument("--repo-id", default="local/pick_place")
    parser.add_argument("--policy", type=Path, required=True)
    parser.add_argument("--samples", type=int, default=8, help="M")
    parser.add_argument("--sample-batch-size", type=int, default=256)
    parser.add_argument("--batch-size", type=int, default=256)
    parser.add_argument("--steps", type=int, default=600)
    args = parser.parse_args()
    logging.basicConfig(level=logging.WARNING)
    torch.manual_seed(0)

    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        spec = SampleSpec(n_samples=args.samples, chunk_length=1)
        start = time.perf_counter()
        cache = build_or_load_cache(
            args.repo_id, args.dataset_root, args.policy, spec, tmp / "cache", args.sample_batch_size
        )
        build = time.perf_counter() - start
        plain = plain_inference_seconds(
            args.repo_id, args.dataset_root, args.policy, args.samples, args.sample_batch_size
        )
        short = lerobot_train_seconds(
            args.repo_id,
            args.dataset_root,
            args.policy,
            cache,
            args.samples,
            50,
            args.batch_size,
            tmp / "short",
        )
        long = lerobot_train_seconds(
            args.repo_id,
            args.dataset_root,
            args.policy,
            cache,
            args.samples,
            50 + args.steps,
            args.batch_size,
            tmp / "long",
        )
        in_memory = in_memory_transitions_per_second(
            cache, args.repo_id, args.dataset_root, args.samples, args.steps, args.batch_size
        )

    frames = LeRobotDatasetMetadata(args.repo_id, root=args.dataset_root).total_frames
    print(
        f"dataset {args.dataset_root}: {frames} frames, M={args.samples}, torch threads {torch.get_num_threads()}"
    )
    print(f"cache build            {build:8.1f} s  ({frames * args.samples / build:.0f} samples/s)")
    print(f"plain inference pass   {plain:8.1f} s  ({frames * args.samples / plain:.0f} samples/s)")
    print(f"  ratio build / plain  {build / plain:8.2f}   (goal <= 1.2)")
    through_train = args.steps * args.batch_size / (long - short)
    print(
        f"critic via lerobot-train  {through_train:8.0f} transitions/s  (batch {args.batch_size}, goal >= 5000)"
    )
    print(f"critic in-memory loop     {in_memory:8.0f} transitions/s  (forward/backward/step/Polyak only)")


if __name__ == "__main__":
    main()
