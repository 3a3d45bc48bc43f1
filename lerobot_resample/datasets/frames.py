"""Frames as LeRobot's simulation datasets hold them, and whole columns read back fast.

`collect` and `augment` write an env's observations under the env config's LeRobot keys
(`EnvConfig.features_map`) with the per-frame outcome columns of LeRobot's sim datasets
(`next.reward`, `next.done`, `next.success`); the critic, the report and the plots read whole
columns in one pass over the Arrow table.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from lerobot.configs import FeatureType
from lerobot.envs.configs import EnvConfig

# Per-frame outcome columns, as in LeRobot's simulation datasets (e.g. lerobot/pusht).
REWARD, DONE, SUCCESS = "next.reward", "next.done", "next.success"
OUTCOME_FEATURES = {
    REWARD: {"dtype": "float32", "shape": (1,), "names": None},
    DONE: {"dtype": "bool", "shape": (1,), "names": None},
    SUCCESS: {"dtype": "bool", "shape": (1,), "names": None},
}


def dataset_features_for_env(env_cfg: EnvConfig, use_videos: bool = False) -> dict[str, dict]:
    """LeRobotDataset features for what `env_cfg` observes and acts, plus per-frame outcomes; each
    dimension named where the env config says (`feature_names`: e.g. `metaworld_state`'s gripper)."""
    names = getattr(env_cfg, "feature_names", {})
    features = {}
    for raw_key, feature in env_cfg.features.items():
        key = env_cfg.features_map[raw_key]
        if feature.type is FeatureType.VISUAL:
            features[key] = {
                "dtype": "video" if use_videos else "image",
                "shape": tuple(feature.shape),
                "names": ["height", "width", "channels"],
            }
        else:
            features[key] = {"dtype": "float32", "shape": tuple(feature.shape), "names": names.get(key)}
    return {**features, **OUTCOME_FEATURES}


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
    frame = {}
    for raw_key, value in flatten_observation(obs).items():
        if raw_key in env_cfg.features_map:
            value = np.asarray(value)
            frame[env_cfg.features_map[raw_key]] = (
                value if value.dtype == np.uint8 else value.astype(np.float32)
            )
    frame[env_cfg.features_map["action"]] = np.asarray(action, dtype=np.float32)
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
