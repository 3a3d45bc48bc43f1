"""The `eval` command's work: a policy's episodes on fixed seeds, written under `--output_dir`."""

from pathlib import Path

from lerobot.configs.policies import PreTrainedConfig

from ..configs.evaluate import EvalConfig
from ..datasets import outputs
from ..evaluation.rollouts import evaluate_policy
from ..utils.locks import OutputLock


def evaluate(cfg: EvalConfig, policy_cfg: PreTrainedConfig | None = None) -> dict:
    """Runs the episodes, writes `eval_info.json` and `rollouts.npz`, returns the info dict.

    Args:
        cfg: the settings.
        policy_cfg: the checkpoint's config as `cfg.validate()` returned it (validated here when None).

    Raises:
        Refusal: bad settings (naming the flag), or another run is writing `--output_dir`.
    """
    policy_cfg = policy_cfg or cfg.validate()
    out = Path(cfg.output_dir)
    with OutputLock(out, "--output_dir"), outputs.removed_if_disk_fills(out, "--output_dir"):
        return evaluate_policy(
            policy_cfg,
            cfg.env,
            cfg.eval.n_episodes,
            cfg.seed,
            out,
            cfg.eval.batch_size,
            cfg.ray,
        )
