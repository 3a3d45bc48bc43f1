"""Which LeRobot policy types `augment`, `train-critic` and `eval` roll out, and why the others are refused.

A policy is branched through the runner's generic path (`predict_action_chunk` on a history the runner
keeps, the task string in the batch, the policy's own processors), but a type can still break it in
ways no config check shows: a policy that returns single actions, one whose backbone only exists on
the Hub. So every type LeRobot 0.6.1 registers has a row here (a test checks that none is missing):
it *runs* when it has been run here end to end (`augment` with K candidates, `mix`, a `lerobot-train`
fine-tune on the mix), or it is *refused* before any model loads, with the reason and what to use
instead. A policy type from another plugin has no row; it takes the generic path with a warning.
"""

from __future__ import annotations

import json
import logging
from dataclasses import dataclass
from pathlib import Path

from ..errors import Refusal
from ..utils.inputs import CRITIC_TYPE

INSTEAD = "use a diffusion, act, vqbet, tdmpc or smolvla policy"
NOT_RUN = "it cannot be built offline, so it has never been run with lerobot-resample and is refused rather than run blind"


@dataclass(frozen=True)
class Support:
    runs: bool
    how: str  # how it runs, or why it is refused


def _hub(what: str, also: str = "") -> Support:
    return Support(False, f"it loads {what} from the Hugging Face Hub when it is built{also}; {NOT_RUN}")


PALIGEMMA = "the tokenizer of the gated model google/paligemma-3b-pt-224 (fixed in LeRobot's {}.py)"
PI_SIZE = (
    ", and even its smallest build (gemma_300m for both experts) has 1.83 B parameters (about 9 GB of "
    "memory to build): run it where that memory and the gated tokenizer (a Hub login with access to "
    "google/paligemma-3b-pt-224) are available, with a LeRobot release this plugin supports for it"
)

POLICY_SUPPORT: dict[str, Support] = {
    "diffusion": Support(True, "stochastic: K chunks from one batched call"),
    "act": Support(True, "deterministic at eval: the K chunks are spread by `--deterministic_noise_std`"),
    "tdmpc": Support(
        True,
        "its `predict_action_chunk` reads its own queues, which the runner fills from its history; "
        "`n_action_repeats` honoured; `--exploratory_steps=1` (its chunk is one action)",
    ),
    "vqbet": Support(
        True,
        "its queues filled from the runner's history, its one camera stacked as it reads it; it reads "
        "exactly one camera and `observation.state` (train it with `--policy.input_features` naming them "
        "when the dataset has more, e.g. Meta-World's environment_state)",
    ),
    "smolvla": Support(
        True,
        "language-conditioned: the demos' task string in every batch, as LeRobot's env processor gives "
        "it; needs the [smolvla] extra and its VLM's config and processor files (the Hub id cached, or a "
        "local folder as `--policy.vlm_model_name`)",
    ),
    "gaussian_actor": Support(
        False,
        "its `predict_action_chunk` raises NotImplementedError in LeRobot 0.6.1 (the SAC actor returns "
        "single actions), so no chunk can be sampled K times from a restored state",
    ),
    "pi0": _hub(PALIGEMMA.format("processor_pi0"), PI_SIZE),
    "pi05": _hub(PALIGEMMA.format("processor_pi05"), PI_SIZE),
    "pi0_fast": _hub("its FAST action tokenizer and the PaliGemma tokenizer (modeling_pi0_fast.py)"),
    "groot": _hub("its Qwen3-VL backbone (snapshot_download in groot_n1_7.py)"),
    "xvla": _hub("its tokenizer (facebook/bart-large by default)"),
    "eo1": _hub("its Qwen2.5-VL config (Qwen/Qwen2.5-VL-3B-Instruct, read as its config is parsed)"),
    "evo1": _hub("its InternVL3 tokenizer and model (internvl3_embedder.py)"),
    "fastwam": _hub("its Wan2.2 video model and T5 tokenizer"),
    "lingbot_va": _hub("its Wan VAE and UMT5 text encoder"),
    "molmoact2": _hub("its MolmoAct2 model (snapshot_download in modeling_molmoact2.py)"),
    "vla_jepa": _hub("its V-JEPA 2 video encoder (facebook/vjepa2-vitl-fpc64-256)"),
    "wall_x": _hub("its model (x-square-robot/wall-oss-flow)"),
    "multi_task_dit": _hub("its CLIP vision and text encoders (openai/clip-vit-base-patch16)"),
}


def check_rollout_support(path: str | Path | None, flag: str) -> None:
    """Refuse a checkpoint of a LeRobot policy type that cannot be branched here, from its config.json's
    `type` alone: before any model loads, and before LeRobot parses a config that would reach the Hub
    (eo1's does). A missing or unreadable config.json is left to `check_checkpoint`."""
    try:
        policy_type = json.loads(Path(path, "config.json").read_text()).get("type")
    except (OSError, TypeError, ValueError, AttributeError):
        return
    support = POLICY_SUPPORT.get(policy_type)
    if support is None:
        if policy_type != CRITIC_TYPE:
            logging.warning(
                "%s: policy type %r is not one LeRobot ships; it is rolled out through the generic path "
                "(predict_action_chunk on the runner's history), untested here.",
                flag,
                policy_type,
            )
    elif not support.runs:
        raise Refusal(f"{flag}={path} is a {policy_type} policy: {support.how}; {INSTEAD}.")
