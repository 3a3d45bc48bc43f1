"""The normaliser confound on a trained base: its own stats vs a mix's, paired, before any gradient step.

    .venv/bin/python benchmarks/normaliser_confound.py --policy <base checkpoint> --mix <dataset> \
        [--task pick-place-wall-v3] [--episodes 200] [--batch-size 16] [--seed 5100000] [--out <json>]

`lerobot-train --policy.path=<base>` on a dataset replaces the normaliser's and unnormaliser's stats
with the dataset's `meta/stats.json` (LeRobot 0.6.1). This writes the base with exactly those stats
swapped in (a copy of the checkpoint whose normaliser state files hold the mix's stats for each of
their entries; weights untouched), evaluates it and the base on the same episodes (the seeds from
`--seed`, in lockstep batches: `evaluation.rollouts`, the code behind `lerobot-resample eval`), and
prints both success counts with Wilson intervals, the discordant pairs and McNemar's exact p. With
`--mix` a dataset made by `mix --stats=dataset` (what every mix was before `--stats=policy`), the
difference is the handicap a fine-tune on it starts from.
"""

import argparse
import json
import os
import shutil
import tempfile
from pathlib import Path

os.environ.setdefault("HF_HUB_OFFLINE", "1")

import numpy as np  # noqa: E402
from lerobot.configs.policies import PreTrainedConfig  # noqa: E402
from safetensors.numpy import load_file, save_file  # noqa: E402

from lerobot_resample.envs import MetaworldStateEnvConfig  # noqa: E402
from lerobot_resample.evaluation.rollouts import evaluate_policy  # noqa: E402
from lerobot_resample.evaluation.stats import mcnemar_exact, paired_outcomes, wilson_interval  # noqa: E402
from lerobot_resample.policies.normalizer_stats import (  # noqa: E402
    NORMALIZER_STEP,
    POSTPROCESSOR,
    PREPROCESSOR,
    UNNORMALIZER_STEP,
)


def swapped_checkpoint(policy: Path, mix: Path, out: Path) -> dict[str, float]:
    """A copy of `policy` with the mix's stats in its normaliser state files; per stat entry, the
    largest change relative to the entry's range in the base (for the report)."""
    shutil.copytree(policy, out)
    stats = json.loads((mix / "meta" / "stats.json").read_text())
    changes = {}
    for processor, step in ((PREPROCESSOR, NORMALIZER_STEP), (POSTPROCESSOR, UNNORMALIZER_STEP)):
        steps = json.loads((out / processor).read_text())["steps"]
        state = out / next(s["state_file"] for s in steps if s.get("registry_name") == step)
        flat = load_file(str(state))
        for key, value in flat.items():
            feature, stat = key.rsplit(".", 1)
            new = np.asarray(stats[feature][stat], dtype=value.dtype).reshape(value.shape)
            if stat in ("min", "max"):
                span = np.maximum(flat[f"{feature}.max"] - flat[f"{feature}.min"], 1e-8)
                changes[f"{feature}.{stat}"] = float(np.max(np.abs(new - value) / span))
            flat[key] = new
        save_file(flat, str(state))
    return changes


def evaluate(policy: Path, task: str, episodes: int, seed: int, batch_size: int, out: Path) -> dict:
    cfg = PreTrainedConfig.from_pretrained(policy)
    cfg.pretrained_path, cfg.device = policy, "cpu"
    return evaluate_policy(cfg, MetaworldStateEnvConfig(task=task), episodes, seed, out, batch_size)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--policy", type=Path, required=True)
    parser.add_argument("--mix", type=Path, required=True)
    parser.add_argument("--task", default="pick-place-wall-v3")
    parser.add_argument("--episodes", type=int, default=200)
    parser.add_argument("--batch-size", type=int, default=16)
    parser.add_argument("--seed", type=int, default=5_100_000)
    parser.add_argument("--out", type=Path, help="write the numbers here as JSON")
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        swapped = Path(tmp, "swapped")
        changes = swapped_checkpoint(args.policy, args.mix, swapped)
        own = evaluate(args.policy, args.task, args.episodes, args.seed, args.batch_size, Path(tmp, "own"))
        other = evaluate(
            swapped, args.task, args.episodes, args.seed, args.batch_size, Path(tmp, "swapped_eval")
        )
    moved = {k: round(v, 4) for k, v in changes.items() if v > 1e-6}
    own_only, swapped_only, pairs = paired_outcomes(
        *({e["seed"]: e["success"] for e in info["per_episode"]} for info in (own, other))
    )
    result = {
        "policy": str(args.policy),
        "mix": str(args.mix),
        "task": args.task,
        "seeds": [args.seed, args.seed + args.episodes - 1],
        "stats_moved": moved,
        "own": own["overall"]["successes"],
        "swapped": other["overall"]["successes"],
        "episodes": args.episodes,
        "own_only": own_only,
        "swapped_only": swapped_only,
        "pairs": pairs,
        "p_mcnemar": mcnemar_exact(swapped_only, own_only),
    }
    print(f"stats that moved (largest change / the base's range): {moved}")
    for name in ("own", "swapped"):
        lo, hi = wilson_interval(result[name], args.episodes)
        print(f"{name:<8} {result[name]}/{args.episodes}  95 % Wilson [{lo:.3f}, {hi:.3f}]")
    print(
        f"paired on {pairs} episodes: own only {own_only}, swapped only {swapped_only}, "
        f"McNemar exact p = {result['p_mcnemar']:.4f}"
    )
    if args.out:
        args.out.write_text(json.dumps(result, indent=2))


if __name__ == "__main__":
    main()
