"""Crash-safe record of finished rollouts, from which the output dataset is assembled.

A LeRobotDataset being written is unreadable until `finalize()` (parquet footers), so an
interrupted writer loses everything. `augment` instead writes each finished source rollout (its
kept episodes and counters) as one file, atomically (temporary file, then rename), into a work
folder next to the output. A rerun skips the rollouts on record; when the run is complete the
dataset is built from the records in rollout order, finalised in staging and moved into place,
so an interrupted run equals an uninterrupted one and never leaves a dataset that looks complete.
"""

import json
import shutil
from pathlib import Path
from typing import Any

import numpy as np

from ..errors import Refusal
from ..utils.files import atomic_path, atomic_write

CONFIG_FILE = "config.json"
RECORD_KEY = "__record__"


class RolloutJournal:
    def __init__(self, work_dir: Path):
        self.dir = work_dir

    def open(self, config_record: dict[str, Any]) -> None:
        """Start a journal for `config_record`, or continue one written for the same config."""
        stored = self.stored_config()
        if stored is not None and stored != config_record:
            changed = sorted(
                k for k in set(stored) | set(config_record) if stored.get(k) != config_record.get(k)
            )
            raise Refusal(
                f"{self.dir} holds an interrupted run with other settings ({', '.join(changed)}). "
                "Rerun with the same flags to continue it, or pass --overwrite=true to start over."
            )
        self.dir.mkdir(parents=True, exist_ok=True)
        atomic_write(self.dir / CONFIG_FILE, json.dumps(config_record, indent=2, sort_keys=True))

    def stored_config(self) -> dict | None:
        path = self.dir / CONFIG_FILE
        return json.loads(path.read_text()) if path.is_file() else None

    def _path(self, rollout: int) -> Path:
        return self.dir / f"rollout_{rollout:06d}.npz"

    def write(self, rollout: int, record: dict[str, Any], episodes: list[dict[str, np.ndarray]]) -> None:
        arrays = {f"{j}/{key}": value for j, episode in enumerate(episodes) for key, value in episode.items()}
        arrays[RECORD_KEY] = np.frombuffer(
            json.dumps({**record, "n_episodes": len(episodes)}).encode(), np.uint8
        )
        with atomic_path(self._path(rollout), fsync=True) as tmp, tmp.open("wb") as f:
            np.savez(f, **arrays)

    def finished(self) -> list[int]:
        return sorted(int(p.stem.split("_")[1]) for p in self.dir.glob("rollout_*.npz"))

    def record(self, rollout: int) -> dict[str, Any]:
        with np.load(self._path(rollout)) as data:
            return json.loads(data[RECORD_KEY].tobytes())

    def episodes(self, rollout: int) -> list[dict[str, np.ndarray]]:
        with np.load(self._path(rollout)) as data:
            n = json.loads(data[RECORD_KEY].tobytes())["n_episodes"]
            episodes = [{} for _ in range(n)]
            for name in data.files:
                if name != RECORD_KEY:
                    j, key = name.split("/", 1)
                    episodes[int(j)][key] = data[name]
        return episodes

    def remove(self) -> None:
        shutil.rmtree(self.dir, ignore_errors=True)
