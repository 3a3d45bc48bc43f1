"""Loading a pretrained LeRobot policy with its own processors, for `augment`, `train-critic` and
`eval`, refusing one whose weights are not the model its config describes.

LeRobot's `from_pretrained` loads with `strict=False`: a checkpoint folder that holds another
model's `model.safetensors` runs randomly initialised after a missing-keys warning, and a config
whose feature shapes differ from the weights ends in a state-dict traceback. Both are bad input
(the checkpoint's two files do not belong together), so both are refused naming the checkpoint.
"""

from __future__ import annotations

from pathlib import Path

from lerobot.configs.policies import PreTrainedConfig
from lerobot.datasets import LeRobotDatasetMetadata
from lerobot.policies.factory import make_policy, make_pre_post_processors
from lerobot.utils.constants import ACTION
from safetensors import safe_open

from ..envs.compatibility import shape_mismatches
from ..errors import Refusal
from ..utils.inputs import check_processor_stats

WEIGHTS = "model.safetensors"


def check_base_policy(
    policy_path: Path, ds_meta: LeRobotDatasetMetadata, device: str = "cpu"
) -> PreTrainedConfig:
    """The policy checkpoint's config, checked against the dataset (no weights loaded)."""
    cfg = PreTrainedConfig.from_pretrained(policy_path)
    cfg.pretrained_path = policy_path  # else processors load without stats (lerobot issue #4647)
    cfg.device = device
    missing = sorted(set(cfg.input_features) - set(ds_meta.features))
    if missing:
        raise Refusal(
            f"--policy.path={policy_path} expects input features {missing} that the dataset lacks "
            f"(it has {sorted(k for k in ds_meta.features if k.startswith('observation.'))})."
        )
    policy_dim = cfg.action_feature.shape[0]
    dataset_dim = ds_meta.features[ACTION]["shape"][0]
    if policy_dim != dataset_dim:
        raise Refusal(
            f"--policy.path={policy_path} acts in {policy_dim} dimensions, the dataset's `action` has "
            f"{dataset_dim}: use a policy trained on this kind of data."
        )
    wrong = shape_mismatches(cfg, ds_meta.features)
    if wrong:
        raise Refusal(
            f"--policy.path={policy_path}: its config.json's feature shapes are not the dataset's "
            f"({'; '.join(wrong)}): use a policy trained on this kind of data, with its own config."
        )
    return cfg


def load_base_policy(policy_path: Path, ds_meta: LeRobotDatasetMetadata, device: str):
    """(config, policy, preprocessor, postprocessor) of a pretrained policy checked against the dataset."""
    cfg = check_base_policy(policy_path, ds_meta, device)
    return (cfg, *load_policy(cfg, "--policy.path", ds_meta=ds_meta))


def load_policy(cfg: PreTrainedConfig, flag: str, **make_policy_kwargs):
    """(policy, preprocessor, postprocessor) of the checkpoint at `cfg.pretrained_path`, in eval mode.

    Args:
        cfg: the checkpoint's config, `pretrained_path` set.
        flag: the checkpoint's flag, for a refusal.
        make_policy_kwargs: `ds_meta=` or `env_cfg=`, as LeRobot's `make_policy` takes them.

    Raises:
        Refusal: the weights are not those of the model the config describes.
    """
    path = Path(cfg.pretrained_path)
    try:
        policy = make_policy(cfg, **make_policy_kwargs)
    except RuntimeError as err:
        if "state_dict" not in str(err):
            raise
        raise Refusal(
            f"{flag}={path}: {WEIGHTS} does not fit the model config.json describes "
            f"({str(err).splitlines()[-1].strip()}); use the config saved with these weights."
        ) from None
    check_weights_complete(policy, path / WEIGHTS, flag)
    policy.eval()
    check_processor_stats(path, cfg, flag)
    pre, post = make_pre_post_processors(cfg, pretrained_path=str(path))
    return policy, pre, post


def check_weights_complete(policy, weights: Path, flag: str) -> None:
    """Every tensor of the model came from the file and the file holds nothing else (a tensor tied to
    another is stored once, under one of its names)."""
    with safe_open(str(weights), "pt") as f:
        stored = set(f.keys())
    state = policy.state_dict()
    loaded = {state[k].data_ptr() for k in state if k in stored}
    missing = sorted(k for k in state if k not in stored and state[k].data_ptr() not in loaded)
    unexpected = sorted(stored - set(state))
    if missing or unexpected:
        raise Refusal(
            f"{flag}={weights.parent}: {WEIGHTS} is not the weights of the {policy.config.type} model its "
            f"config.json describes ({len(missing)} of its tensors missing, e.g. {missing[:2]}; "
            f"{len(unexpected)} unknown, e.g. {unexpected[:2]}): copy the checkpoint's files together."
        )
