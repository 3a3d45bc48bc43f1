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
import zipfile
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

    def verify(self, features: dict[str, dict]) -> None:
        """Every rollout on record reads back whole, as this run would have written it: its record, and
        each kept episode's frames of every feature in `features` (name -> LeRobot feature), of the
        recorded length and the feature's size. Checked when the journal is opened, so an altered or
        damaged journal is refused before any rollout runs, not after the last one."""
        for rollout in self.finished():
            path = self._path(rollout)
            try:
                problem = _record_problem(path, features)
            except (OSError, ValueError, KeyError, EOFError, zipfile.BadZipFile) as err:
                problem = f"unreadable ({type(err).__name__}: {err})"
            if problem:
                raise Refusal(
                    f"{path}: the interrupted run's record of source rollout {rollout} is {problem}. "
                    "Pass --overwrite=true to start over (its finished rollouts run again)."
                )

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


def _record_problem(path: Path, features: dict[str, dict]) -> str | None:
    """What is wrong with one rollout file (None: nothing); raises what reading it raises."""
    with np.load(path) as data:  # allow_pickle=False: an object array is refused, never unpickled
        record = json.loads(data[RECORD_KEY].tobytes())
        episodes = record.get("episodes") if isinstance(record, dict) else None
        if not isinstance(episodes, list) or record.get("n_episodes") != len(episodes):
            return "altered (its counts of kept episodes disagree)"
        for j, episode in enumerate(episodes):
            length = episode.get("length") if isinstance(episode, dict) else None
            for key, feature in features.items():
                name = f"{j}/{key}"
                if name not in data.files:
                    return f"missing episode {j}'s {key}"
                frames = data[name]
                size = int(np.prod(feature["shape"]))
                if frames.dtype.kind not in "biuf" or len(frames) != length or frames[0].size != size:
                    return (
                        f"altered (episode {j}'s {key}: {frames.dtype} {frames.shape}, the record says "
                        f"{length} frames of {size} values)"
                    )
    return None
