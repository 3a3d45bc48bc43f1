"""LeRobotDataset plumbing shared by the commands that write datasets.

Every writer builds its dataset in a hidden staging folder next to the output and moves it into
place only after `finalize()`, so a crash never leaves a half-written dataset at the output path.
"""

from __future__ import annotations

import json
import logging
import shutil
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from lerobot.configs import FeatureType
from lerobot.envs.configs import EnvConfig
from lerobot.utils.constants import HF_LEROBOT_HOME

# Per-frame outcome columns, as in LeRobot's simulation datasets (e.g. lerobot/pusht).
REWARD, DONE, SUCCESS = "next.reward", "next.done", "next.success"
OUTCOME_FEATURES = {
    REWARD: {"dtype": "float32", "shape": (1,), "names": None},
    DONE: {"dtype": "bool", "shape": (1,), "names": None},
    SUCCESS: {"dtype": "bool", "shape": (1,), "names": None},
}


def resolve_root(repo_id: str, root: str | Path | None) -> Path:
    return Path(root) if root is not None else HF_LEROBOT_HOME / repo_id


@dataclass
class DatasetRef:
    """`--<name>.repo_id` / `--<name>.root` of a local LeRobotDataset."""

    repo_id: str = ""
    # Defaults to $HF_LEROBOT_HOME/<repo_id>.
    root: str | None = None

    @property
    def path(self) -> Path:
        return resolve_root(self.repo_id, self.root)


def is_dataset(root: Path) -> bool:
    return (root / "meta" / "info.json").is_file()


def staging_root(root: Path) -> Path:
    return root.parent / f".{root.name}.partial"


def check_output_root(root: Path, *, resume: bool, overwrite: bool, flag: str = "--dataset.root") -> None:
    """Refuse to touch an existing output unless the user said what to do with it."""
    if resume and overwrite:
        raise ValueError("--resume and --overwrite exclude each other: pick one.")
    if not root.exists() or (root.is_dir() and not any(root.iterdir())):
        return
    if not is_dataset(root):
        raise ValueError(f"{flag}={root} exists and is not a LeRobotDataset: choose another folder.")
    if not (resume or overwrite):
        raise ValueError(
            f"{flag}={root} already holds a dataset. Pass --resume=true to add to it or "
            "--overwrite=true to replace it, or choose another folder."
        )


def prepare_staging(root: Path) -> Path:
    stage = staging_root(root)
    if stage.exists():
        logging.warning("Discarding %s, left by an interrupted run.", stage)
        shutil.rmtree(stage)
    stage.parent.mkdir(parents=True, exist_ok=True)
    return stage


def commit_staged(stage: Path, root: Path) -> None:
    """Move a finalised dataset from its staging folder to `root`, replacing what was there."""
    old = root.parent / f".{root.name}.old"
    if old.exists():
        shutil.rmtree(old)
    if root.exists():
        root.rename(old)
    stage.rename(root)
    if old.exists():
        shutil.rmtree(old)


def write_sidecar(root: Path, name: str, content: dict[str, Any]) -> None:
    path = root / "meta" / name
    tmp = path.with_suffix(".tmp")
    tmp.write_text(json.dumps(content, indent=2))
    tmp.replace(path)


def read_sidecar(root: Path, name: str) -> dict[str, Any] | None:
    path = root / "meta" / name
    return json.loads(path.read_text()) if path.is_file() else None


def dataset_features_for_env(env_cfg: EnvConfig, use_videos: bool = False) -> dict[str, dict]:
    """LeRobotDataset features for what `env_cfg` observes and acts, plus per-frame outcomes."""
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
            features[key] = {"dtype": "float32", "shape": tuple(feature.shape), "names": None}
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
            frame[env_cfg.features_map[raw_key]] = value if value.dtype == np.uint8 else value.astype(np.float32)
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
