"""Input files checked before any work, each refusal naming the flag, the file and the fix.

A truncated `model.safetensors`, a cut-off `meta/info.json`, a damaged parquet file or a missing
`meta/stats.json` otherwise surface minutes into a run (after the rollouts, or after the sample
cache and the training) as a traceback that names no file, and a coverage critic given where a
policy is expected fails deep inside LeRobot. These checks read headers and footers only: the
size a safetensors header promises, the JSON files, each parquet file's footer.
"""

from __future__ import annotations

import json
from pathlib import Path

import pyarrow.parquet as pq
from lerobot.configs.policies import PreTrainedConfig

CRITIC_TYPE = "coverage_critic"


def check_checkpoint(
    path: str | Path | None, flag: str, *, critic: bool = False, overrides: list[str] | None = None
) -> PreTrainedConfig:
    """A saved policy (or, with `critic`, a coverage critic) whose files are whole.

    `overrides` (`["--device=cuda"]`, from `--policy.device=cuda`) change the config as read.

    Returns:
        Its config, as `PreTrainedConfig.from_pretrained` reads it.

    Raises:
        ValueError: no checkpoint there, a damaged file, or the other kind of model.
    """
    kind = "coverage critic" if critic else "policy"
    if not path or not Path(path, "config.json").is_file():
        raise ValueError(f"{flag}={path} is not a {kind} checkpoint (no config.json).")
    root = Path(path)
    _read_json(root / "config.json", flag, path, "save or copy the checkpoint again")
    for weights in sorted(root.glob("*.safetensors")) or [root / "model.safetensors"]:
        check_safetensors(weights, flag, path)
    cfg = PreTrainedConfig.from_pretrained(root, cli_overrides=list(overrides or []))
    if critic and cfg.type != CRITIC_TYPE:
        raise ValueError(f"{flag}={path} is a {cfg.type!r} policy, not a {CRITIC_TYPE}.")
    if not critic and cfg.type == CRITIC_TYPE:
        raise ValueError(
            f"{flag}={path} is a coverage critic, not a policy (`augment` takes a critic as --critic.path "
            "and the base policy it was trained against as --policy.path)."
        )
    return cfg


def check_safetensors(file: Path, flag: str, given: str | Path) -> None:
    """The file is as long as its header says: 8 bytes of header length, the JSON header, then
    the tensors up to the largest end offset it lists."""
    fix = "the checkpoint is incomplete or damaged: save or copy it again"
    if not file.is_file():
        raise ValueError(f"{flag}={given}: {file.name} is missing; {fix}.")
    size = file.stat().st_size
    with file.open("rb") as f:
        length = int.from_bytes(f.read(8), "little")
        try:
            header = json.loads(f.read(length)) if 8 + length <= size else None
        except (json.JSONDecodeError, UnicodeDecodeError):
            header = None
    if not isinstance(header, dict):
        raise ValueError(f"{flag}={given}: {file.name} has no readable safetensors header; {fix}.")
    end = max((t["data_offsets"][1] for k, t in header.items() if k != "__metadata__"), default=0)
    if 8 + length + end != size:
        raise ValueError(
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
        raise ValueError(f"{flag}={root}: meta/info.json lists no features; {fix}.")
    if not (root / "meta" / "stats.json").is_file():
        raise ValueError(
            f"{flag}={root} has no meta/stats.json (policies and mixes need the feature statistics): "
            "recompute them with lerobot-edit-dataset's recompute_stats operation."
        )
    _read_json(root / "meta" / "stats.json", flag, root, fix)
    for file in sorted((root / "data").rglob("*.parquet")) + sorted((root / "meta").rglob("*.parquet")):
        try:
            pq.read_metadata(file)
        except Exception as err:  # pyarrow raises several types for a damaged footer
            raise ValueError(
                f"{flag}={root}: {file.relative_to(root)} is not a readable parquet file ({err}); {fix}."
            ) from None


def _read_json(file: Path, flag: str, given: str | Path, fix: str):
    try:
        return json.loads(file.read_text())
    except (json.JSONDecodeError, UnicodeDecodeError) as err:
        raise ValueError(f"{flag}={given}: {file.name} is not valid JSON ({err}); {fix}.") from None
