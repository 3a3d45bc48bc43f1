"""Frames as LeRobot's simulation datasets hold them, and whole columns read back fast.

`collect` and `augment` write an env's observations as LeRobot's datasets for that env hold them,
with the per-frame outcome columns of LeRobot's sim datasets (`next.reward`, `next.done`,
`next.success`). Most envs record each raw key under the env config's LeRobot key
(`EnvConfig.features_map`). An env with its own observation processor (`get_env_processors`) is
recorded as that processor leaves it, which is what the policy reads and what the env's datasets
hold: LIBERO's processor builds the 8-D `observation.state` of `lerobot/libero` from the nested
robot state and turns both cameras by 180°, and its `features_map` names neither (its raw pixel
keys are `image`/`image2`, not the mapped `agentview_image`). The critic, the report and the plots
read whole columns in one pass over the Arrow table.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import torch
from lerobot.configs import FeatureType
from lerobot.envs.configs import EnvConfig
from lerobot.envs.utils import preprocess_observation
from lerobot.utils.constants import ACTION, OBS_IMAGES, OBS_STR

# Per-frame outcome columns, as in LeRobot's simulation datasets (e.g. lerobot/pusht).
REWARD, DONE, SUCCESS = "next.reward", "next.done", "next.success"
OUTCOME_FEATURES = {
    REWARD: {"dtype": "float32", "shape": (1,), "names": None},
    DONE: {"dtype": "bool", "shape": (1,), "names": None},
    SUCCESS: {"dtype": "bool", "shape": (1,), "names": None},
}


def dataset_features_for_env(env_cfg: EnvConfig, use_videos: bool = False) -> dict[str, dict]:
    """LeRobotDataset features for what `env_cfg` observes and acts, plus per-frame outcomes; each
    dimension named where the env config says (`feature_names`: e.g. `metaworld_state`'s gripper).
    For an env with an observation processor, the shapes it leaves (read off a zero observation)."""
    if observation_processor(env_cfg) is None:
        shapes = {
            env_cfg.features_map[raw_key]: (tuple(ft.shape), ft.type is FeatureType.VISUAL)
            for raw_key, ft in env_cfg.features.items()
        }
    else:
        zeros = recorded_observation(env_cfg, _zero_observation(env_cfg))
        action = env_cfg.features_map[ACTION]
        shapes = {action: (tuple(env_cfg.features[ACTION].shape), False)}
        shapes |= {key: (value.shape, value.dtype == np.uint8) for key, value in zeros.items()}
    names = getattr(env_cfg, "feature_names", {})
    features = {}
    for key, (shape, is_image) in shapes.items():
        if is_image:
            features[key] = {
                "dtype": "video" if use_videos else "image",
                "shape": shape,
                "names": ["height", "width", "channels"],
            }
        else:
            features[key] = {"dtype": "float32", "shape": shape, "names": names.get(key)}
    return {**features, **OUTCOME_FEATURES}


def policy_feature_keys(env_cfg: EnvConfig) -> set[str]:
    """The observation keys a policy for this env reads: its dataset's, processed as the policy sees them."""
    return {key for key in dataset_features_for_env(env_cfg) if key.startswith(f"{OBS_STR}.")}


def observation_processor(env_cfg: EnvConfig):
    """The env's own observation processor, or None when it has no steps (most envs)."""
    processor, _ = env_cfg.get_env_processors()
    return processor if processor.steps else None


def recorded_observation(env_cfg: EnvConfig, obs: dict[str, Any]) -> dict[str, np.ndarray]:
    """One raw env observation as a dataset row holds it: LeRobot keys, images uint8 (H, W, C)."""
    processor = observation_processor(env_cfg)
    if processor is None:
        recorded = {}
        for raw_key, value in flatten_observation(obs).items():
            if raw_key in env_cfg.features_map:
                value = np.asarray(value)
                recorded[env_cfg.features_map[raw_key]] = (
                    value if value.dtype == np.uint8 else value.astype(np.float32)
                )
        return recorded
    processed = processor(preprocess_observation(batched(obs)))
    return {
        key: _as_stored(value[0])
        for key, value in processed.items()
        if key.startswith(f"{OBS_STR}.") and isinstance(value, torch.Tensor)
    }


def _as_stored(value: torch.Tensor) -> np.ndarray:
    """A processed observation as a dataset stores it: (C, H, W) floats in [0, 1] back to the
    uint8 (H, W, C) they came from (exact: k / 255 * 255 rounds to k), anything else float32."""
    if value.ndim == 3:
        return (value.permute(1, 2, 0) * 255).round().to(torch.uint8).numpy()
    return value.float().numpy()


def batched(value):
    """A raw observation (nested dicts of arrays) with a batch axis of 1, as a vector env gives it."""
    if isinstance(value, dict):
        return {k: batched(v) for k, v in value.items()}
    return np.asarray(value)[None]


def _zero_observation(env_cfg: EnvConfig) -> dict[str, Any]:
    """A raw observation of zeros with the nesting and shapes of `env_cfg.features` ("a/b" -> {a: {b}}).
    A camera is named as `preprocess_observation` must see it to give its mapped key: LIBERO's env
    emits `pixels/image` for the `pixels/agentview_image` its config maps to `observation.images.image`."""
    obs: dict[str, Any] = {}
    for raw_key, feature in env_cfg.features.items():
        if feature.type is FeatureType.ACTION:
            continue
        mapped = env_cfg.features_map.get(raw_key, "")
        if feature.type is FeatureType.VISUAL and mapped.startswith(f"{OBS_IMAGES}."):
            raw_key = f"pixels/{mapped.removeprefix(f'{OBS_IMAGES}.')}"
        *parents, leaf = raw_key.split("/")
        node = obs
        for parent in parents:
            node = node.setdefault(parent, {})
        dtype = np.uint8 if feature.type is FeatureType.VISUAL else np.float32
        node[leaf] = np.zeros(feature.shape, dtype)
    return obs


def flatten_observation(obs: dict[str, Any], prefix: str = "") -> dict[str, np.ndarray]:
    """`{"pixels": {"top": img}, "agent_pos": x}` -> `{"pixels/top": img, "agent_pos": x}`, the
    raw-key spelling of `EnvConfig.features_map`."""
    flat = {}
    for key, value in obs.items():
        if isinstance(value, dict):
            flat.update(flatten_observation(value, f"{prefix}{key}/"))
        else:
            flat[f"{prefix}{key}"] = value
    return flat


def make_frame(
    env_cfg: EnvConfig,
    obs: dict[str, Any],
    action: np.ndarray,
    reward: float,
    done: bool,
    success: bool,
    task: str,
) -> dict[str, Any]:
    """One `add_frame` dict: the observation before `action`, and what the step returned."""
    frame = recorded_observation(env_cfg, obs)
    frame[env_cfg.features_map[ACTION]] = np.asarray(action, dtype=np.float32)
    frame[REWARD] = np.array([reward], dtype=np.float32)
    frame[DONE] = np.array([done], dtype=bool)
    frame[SUCCESS] = np.array([success], dtype=bool)
    frame["task"] = task
    return frame


def read_frame_columns(dataset, keys: list[str]) -> dict[str, np.ndarray]:
    """Whole columns of a LeRobotDataset as arrays ordered by global frame `index`, read in one
    pass over the Arrow table (per-item `__getitem__` is orders of magnitude slower)."""
    table = dataset.hf_dataset.data
    order = np.argsort(table.column("index").to_numpy(), kind="stable")
    columns = {}
    for key in ["index", "episode_index", *keys]:
        values = table.column(key).to_numpy(zero_copy_only=False)
        if values.dtype == object:  # list-valued features come back as arrays of arrays
            values = np.stack(values).astype(np.float32)
        columns[key] = values[order]
    return columns
