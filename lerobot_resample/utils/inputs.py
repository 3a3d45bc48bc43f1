"""Input files checked before any work, each refusal naming the flag, the file and the fix.

A truncated `model.safetensors`, a cut-off `meta/info.json`, a damaged parquet file or a missing
`meta/stats.json` otherwise surface minutes into a run (after the rollouts, or after the sample
cache and the training) as a traceback that names no file, and a coverage critic given where a
policy is expected fails deep inside LeRobot, and a NaN action passes into a mix or a critic's
training without a word. These checks read the size a safetensors header promises, the JSON files,
each parquet file's footer and, in one pass, the float columns of the frames (for NaN and inf).
The torch device a run asks for is checked here too: a missing GPU otherwise shows up as a
traceback at model load.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
from lerobot.configs.policies import PreTrainedConfig
from lerobot.utils.device_utils import is_torch_device_available

from ..errors import Refusal

CRITIC_TYPE = "coverage_critic"


def check_checkpoint(
    path: str | Path | None, flag: str, *, critic: bool = False, overrides: list[str] | None = None
) -> PreTrainedConfig:
    """A saved policy (or, with `critic`, a coverage critic) whose files are whole.

    `overrides` (`["--device=cuda"]`, from `--policy.device=cuda`) change the config as read.

    Returns:
        Its config, as `PreTrainedConfig.from_pretrained` reads it.

    Raises:
        Refusal: no checkpoint there, a damaged file, or the other kind of model.
    """
    kind = "coverage critic" if critic else "policy"
    if not path or not Path(path, "config.json").is_file():
        raise Refusal(f"{flag}={path} is not a {kind} checkpoint (no config.json).")
    root = Path(path)
    _read_json(root / "config.json", flag, path, "save or copy the checkpoint again")
    for weights in sorted(root.glob("*.safetensors")) or [root / "model.safetensors"]:
        check_safetensors(weights, flag, path)
    cfg = PreTrainedConfig.from_pretrained(root, cli_overrides=list(overrides or []))
    if critic and cfg.type != CRITIC_TYPE:
        raise Refusal(f"{flag}={path} is a {cfg.type!r} policy, not a {CRITIC_TYPE}.")
    if not critic and cfg.type == CRITIC_TYPE:
        raise Refusal(
            f"{flag}={path} is a coverage critic, not a policy (`augment` takes a critic as --critic.path "
            "and the base policy it was trained against as --policy.path)."
        )
    return cfg


def check_device(device: str, flag: str) -> None:
    """A torch device this machine has (cpu, cuda[:N], mps, xpu)."""
    try:
        available = is_torch_device_available(device)
    except ValueError:
        raise Refusal(f"{flag}={device!r} is not a torch device: use cpu, cuda, mps or xpu.") from None
    if not available:
        raise Refusal(f"{flag}={device}: this machine has no {device} device; use {flag}=cpu.")


def check_safetensors(file: Path, flag: str, given: str | Path) -> None:
    """The file is as long as its header says: 8 bytes of header length, the JSON header, then
    the tensors up to the largest end offset it lists."""
    fix = "the checkpoint is incomplete or damaged: save or copy it again"
    if not file.is_file():
        raise Refusal(f"{flag}={given}: {file.name} is missing; {fix}.")
    size = file.stat().st_size
    with file.open("rb") as f:
        length = int.from_bytes(f.read(8), "little")
        try:
            header = json.loads(f.read(length)) if 8 + length <= size else None
        except (json.JSONDecodeError, UnicodeDecodeError):
            header = None
    if not isinstance(header, dict):
        raise Refusal(f"{flag}={given}: {file.name} has no readable safetensors header; {fix}.")
    end = max((t["data_offsets"][1] for k, t in header.items() if k != "__metadata__"), default=0)
    if 8 + length + end != size:
        raise Refusal(
            f"{flag}={given}: {file.name} is {size} bytes, its header describes {8 + length + end}; {fix}."
        )


def check_dataset_files(root: Path, flag: str) -> None:
    """A LeRobotDataset whose metadata parses, with statistics, and whose parquet files are whole.

    Args:
        root: the dataset folder.
        flag: its flag, e.g. `--dataset.root`.
    """
    fix = "the dataset is damaged: write or download it again"
    info = _read_json(root / "meta" / "info.json", flag, root, fix)
    if not isinstance(info, dict) or "features" not in info:
        raise Refusal(f"{flag}={root}: meta/info.json lists no features; {fix}.")
    if not (root / "meta" / "stats.json").is_file():
        raise Refusal(
            f"{flag}={root} has no meta/stats.json (policies and mixes need the feature statistics): "
            "recompute them with lerobot-edit-dataset's recompute_stats operation."
        )
    check_stats(_read_json(root / "meta" / "stats.json", flag, root, fix), info["features"], flag, root)
    rows = {}
    for file in sorted((root / "data").rglob("*.parquet")) + sorted((root / "meta").rglob("*.parquet")):
        try:
            rows[file] = pq.read_metadata(file).num_rows
        except Exception as err:  # pyarrow raises several types for a damaged footer
            raise Refusal(
                f"{flag}={root}: {file.relative_to(root)} is not a readable parquet file ({err}); {fix}."
            ) from None
    for total, folder in (("total_frames", "data"), ("total_episodes", "meta/episodes")):
        counted = sum(n for file, n in rows.items() if file.is_relative_to(root / folder))
        if info.get(total) != counted:
            raise Refusal(
                f"{flag}={root}: meta/info.json says {total}={info.get(total)}, the files under {folder}/ "
                f"hold {counted}; {fix}."
            )
    check_finite_frames(root, info["features"], flag)


def check_finite_frames(root: Path, features: dict[str, dict], flag: str) -> None:
    """Every float feature of every frame is finite: a NaN action or state would otherwise pass
    into a mix, a critic's training or a fine-tune without a word. Names the first bad frame."""
    floats = [k for k, f in features.items() if f.get("dtype") in ("float16", "float32", "float64")]
    for file in sorted((root / "data").rglob("*.parquet")):
        columns = [k for k in floats if k in pq.read_schema(file).names]
        table = pq.read_table(file, columns=[*columns, "episode_index", "frame_index"])
        for key in columns:
            values = _flat_rows(table.column(key).combine_chunks())
            bad = np.flatnonzero(~np.isfinite(values).all(axis=1))
            if bad.size:
                row = int(bad[0])
                raise Refusal(
                    f"{flag}={root}: {key} holds non-finite values in {bad.size} frames, the first in episode "
                    f"{table.column('episode_index')[row].as_py()} frame {table.column('frame_index')[row].as_py()} "
                    f"({file.relative_to(root)}): fix or drop those episodes (lerobot-edit-dataset)."
                )


def _flat_rows(column: pa.Array) -> np.ndarray:
    """A (list of lists of ...) float column as one row of numbers per frame."""
    rows = len(column)
    while (
        pa.types.is_list(column.type)
        or pa.types.is_fixed_size_list(column.type)
        or pa.types.is_large_list(column.type)
    ):
        column = column.flatten()
    return column.to_numpy(zero_copy_only=False).astype(np.float64).reshape(rows, -1)


def check_stats(stats, features: dict[str, dict], flag: str, root: Path) -> None:
    """Statistics (mean, std, min, max) for every numeric feature: policies normalise with them."""
    numeric = [k for k, f in features.items() if f.get("dtype") in ("float16", "float32", "float64")]
    lacking = [
        k
        for k in numeric
        if not isinstance(stats, dict) or not {"mean", "std", "min", "max"} <= set(stats.get(k) or {})
    ]
    if lacking:
        raise Refusal(
            f"{flag}={root}: meta/stats.json has no mean/std/min/max for {lacking}: recompute them with "
            "lerobot-edit-dataset's recompute_stats operation."
        )


def _read_json(file: Path, flag: str, given: str | Path, fix: str):
    try:
        return json.loads(file.read_text())
    except (json.JSONDecodeError, UnicodeDecodeError) as err:
        raise Refusal(f"{flag}={given}: {file.name} is not valid JSON ({err}); {fix}.") from None
