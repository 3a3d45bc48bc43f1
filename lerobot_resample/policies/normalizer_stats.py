"""The normaliser statistics a policy checkpoint was trained with, read from its processor files.

`lerobot-train --policy.path=<checkpoint>` on a new dataset (without `--resume`) replaces the
pretrained normaliser's and unnormaliser's stats with that dataset's `meta/stats.json` (LeRobot
0.6.1, `lerobot_train.py`). With MIN_MAX normalisation of state and action (diffusion's default), a
few recovery episodes with a wider range rescale every input and output of the policy before the
first gradient step: the fine-tune starts from another policy than the base. `mix --stats=policy`
writes the base policy's own stats for the features it normalises into the mix's `meta/stats.json`,
so that LeRobot's fine-tune loads exactly the stats the base was trained with.

Read straight from `policy_preprocessor.json` and the normaliser step's safetensors state: nothing of
the checkpoint is imported or called.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
from lerobot.configs.policies import PreTrainedConfig
from safetensors.numpy import load_file

from ..errors import Refusal

PREPROCESSOR = "policy_preprocessor.json"
NORMALIZER_STEP = "normalizer_processor"
# The output side: the postprocessor's unnormaliser, which lerobot-train gives the same stats.
POSTPROCESSOR = "policy_postprocessor.json"
UNNORMALIZER_STEP = "unnormalizer_processor"


def normalizer_stats(
    checkpoint: str | Path, flag: str, processor: str = PREPROCESSOR, step: str = NORMALIZER_STEP
) -> dict[str, dict[str, np.ndarray]]:
    """The stats of the checkpoint's input normaliser (or, with `processor=POSTPROCESSOR,
    step=UNNORMALIZER_STEP`, its output unnormaliser), per feature and statistic (`min`, `max`, ...).

    Raises:
        Refusal: the checkpoint has no readable preprocessor with a stateful normaliser step.
    """
    root = Path(checkpoint)
    fix = "use a checkpoint saved by lerobot-train (its policy_preprocessor.json and state files)"
    try:
        steps = json.loads((root / processor).read_text())["steps"]
        state = next(s["state_file"] for s in steps if s.get("registry_name") == step)
        flat = load_file(str(root / state))
    except (OSError, ValueError, KeyError, TypeError, StopIteration) as err:
        raise Refusal(
            f"{flag}={checkpoint}: no {step} stats readable in {processor} ({type(err).__name__}); {fix}."
        ) from None
    stats: dict[str, dict[str, np.ndarray]] = {}
    for key, values in flat.items():
        feature, stat = key.rsplit(".", 1)
        stats.setdefault(feature, {})[stat] = values
    return stats


def normalized_features(policy_cfg: PreTrainedConfig) -> list[str]:
    """The features a policy's processors normalise or unnormalise: its inputs and outputs."""
    return sorted({*policy_cfg.input_features, *policy_cfg.output_features})


def policy_stats_for(
    checkpoint: str | Path, policy_cfg: PreTrainedConfig, flag: str
) -> dict[str, dict[str, np.ndarray]]:
    """The checkpoint's normaliser stats of every feature its policy reads or writes.

    Raises:
        Refusal: a feature the policy normalises has no stats in the checkpoint.
    """
    stats = normalizer_stats(checkpoint, flag)
    wanted = normalized_features(policy_cfg)
    missing = [k for k in wanted if k not in stats]
    if missing:
        raise Refusal(
            f"{flag}={checkpoint}: its normaliser holds no stats for {missing}; it cannot give the mix its "
            "stats (use --stats=dataset, or the checkpoint lerobot-train saved)."
        )
    return {k: stats[k] for k in wanted}
