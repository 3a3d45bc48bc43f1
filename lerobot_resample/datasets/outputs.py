"""Output datasets that are complete or absent, and the sidecar files that record provenance.

Every writer builds its dataset in a hidden staging folder next to the output and moves it into
place only after `finalize()`, so a crash never leaves a half-written dataset at the output path.
Each command records how a dataset was made in a JSON sidecar under `meta/`.
"""

from __future__ import annotations

import errno
import json
import logging
import os
import shutil
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from lerobot.utils.constants import HF_LEROBOT_HOME

from ..errors import Refusal
from ..utils.files import atomic_write
from ..utils.names import check_folder, check_hub_repo_id, check_repo_id, check_resolvable

# Sidecars under meta/: how `collect`, `augment` and `mix` made the dataset.
COLLECT_SIDECAR = "resample_collect.json"
AUGMENT_SIDECAR = "resample_augment.json"
MIX_SIDECAR = "resample_mix.json"
# `augment`'s picture of where branches were taken and kept, and the table it prints, beside its sidecar.
AUGMENT_PICTURE = "resample_augment.png"
AUGMENT_TABLE = "resample_augment.txt"


@dataclass
class DatasetRef:
    """`--<name>.repo_id` / `--<name>.root` of a local LeRobotDataset."""

    # The dataset's repo id (<user>/<name>).
    repo_id: str = ""
    # Defaults to $HF_LEROBOT_HOME/<repo_id>.
    root: str | None = None

    @property
    def path(self) -> Path:
        return Path(self.root) if self.root is not None else HF_LEROBOT_HOME / self.repo_id

    def check(self, name: str, why: str = "") -> None:
        """`--<name>.repo_id` is given (`why`: what for) and a safe `<owner>/<name>`."""
        if not self.repo_id:
            raise Refusal(f"--{name}.repo_id is required{why}.")
        check_repo_id(self.repo_id, f"--{name}.repo_id")
        if self.root is not None:
            check_folder(self.root, f"--{name}.root")


# The namespace of repo ids that never leave the disk (LeRobot's own examples use it too).
LOCAL_NAMESPACE = "local/"


@dataclass
class OutputRef(DatasetRef):
    """`--output.*` of a command that writes a dataset: where it goes and, as LeRobot's record config
    spells it, its upload."""

    # Upload the dataset with LeRobot's push_to_hub, as the Hub dataset --output.repo_id (<user>/<name>).
    push_to_hub: bool = False
    # The Hub repo's visibility; unset: the Hub's default (an organisation's own setting).
    private: bool | None = None

    def check(self, name: str, why: str = "") -> None:
        """As `DatasetRef.check`, and a repo id the Hub accepts: what is written may be pushed."""
        super().check(name, why)
        check_hub_repo_id(self.repo_id, f"--{name}.repo_id")

    def check_push(self) -> None:
        """A push goes to a Hub dataset id, not to the offline `local/` namespace."""
        if self.push_to_hub and (self.repo_id.count("/") != 1 or self.repo_id.startswith(LOCAL_NAMESPACE)):
            raise Refusal(
                f"--output.push_to_hub=true uploads the dataset as --output.repo_id, which must be the Hub "
                f"dataset <user>/<name> (not the offline {LOCAL_NAMESPACE}...), got {self.repo_id!r}."
            )


def relative_path(path: str | Path | None, base: Path) -> str | None:
    """`path` relative to the folder `base` (a dataset's root): what a file inside `base` can record
    of another place without naming the machine's absolute paths."""
    if path is None:
        return None
    return os.path.relpath(Path(path).resolve(), base.resolve())


def is_dataset(root: Path) -> bool:
    return (root / "meta" / "info.json").is_file()


def staging_root(root: Path) -> Path:
    return root.parent / f".{root.name}.partial"


# Bytes the longest hidden sibling name (`.<name>.partial`) adds to an output's folder name; a file
# system's names end at 255 bytes.
_SIBLING_EXTRA = len("..partial")
MAX_NAME_BYTES = 255 - _SIBLING_EXTRA


def check_output_root(
    root: Path, *, resume: bool | None, overwrite: bool, flag: str = "--dataset.root"
) -> None:
    """Refuse to touch an existing output unless the user said what to do with it.

    `resume=None`: the output cannot be resumed (the command has no `--resume`, or not for it).
    """
    if resume and overwrite:
        raise Refusal("--resume and --overwrite exclude each other: pick one.")
    if len(root.name.encode()) > MAX_NAME_BYTES:
        raise Refusal(
            f"{flag}: the folder name {root.name[:40]}... is {len(root.name.encode())} bytes; its staging "
            f"folder beside it needs it at most {MAX_NAME_BYTES} bytes (a name ends at 255). Shorten it."
        )
    check_not_inside_a_dataset(root, flag)
    if root.is_symlink():
        raise Refusal(
            f"{flag}={root} is a symbolic link (to {root.resolve()}): a finished output replaces the folder "
            "at its path, which would replace the link. Give the folder it points to."
        )
    if not root.exists() or (root.is_dir() and not any(root.iterdir())):
        return
    if not is_dataset(root):
        raise Refusal(f"{flag}={root} exists and is not a LeRobotDataset: choose another folder.")
    if not (resume or overwrite):
        add = "" if resume is None else "--resume=true to add to it or "
        raise Refusal(
            f"{flag}={root} already holds a dataset. Pass {add}--overwrite=true to replace it, or "
            "choose another folder."
        )


def check_not_inside_a_dataset(root: Path, flag: str) -> None:
    """Refuse an output folder inside an existing LeRobotDataset (whichever command's input that is):
    its files would sit among that dataset's. A default root under `$HF_LEROBOT_HOME` is held to the
    rule of a given one."""
    absolute = Path(os.path.abspath(root))
    inside = next((parent for parent in absolute.parents if is_dataset(parent)), None)
    if inside is None:
        return
    default = HF_LEROBOT_HOME in absolute.parents
    where = f" (under HF_LEROBOT_HOME={HF_LEROBOT_HOME}, the default root)" if default else ""
    raise Refusal(
        f"{flag}={root}{where} is inside the LeRobotDataset {inside}: writing there would mix files "
        f"into that dataset. Give {flag} a folder outside it."
    )


def check_apart(output_flag: str, output: Path, inputs: dict[str, str | Path | None]) -> None:
    """Refuse an output that equals, holds or sits inside one of the command's inputs.

    Writing it would replace or pollute that input, so no flag (`--overwrite` included) allows it.

    Args:
        output_flag: the output's flag, for the message.
        output: the output folder.
        inputs: each input's flag and path (None: not given).
    """
    check_resolvable(output, output_flag)
    out = output.resolve()
    for flag, path in inputs.items():
        if path is None:
            continue
        check_resolvable(path, flag)
        given = Path(path).resolve()
        if out == given or given in out.parents or out in given.parents:
            relation = "is" if out == given else ("is inside" if given in out.parents else "holds")
            raise Refusal(
                f"{output_flag}={output} {relation} the input {flag}={path}: writing it would destroy "
                f"that input, whatever --overwrite says. Choose an output folder apart from the inputs."
            )


def frame_bytes(features: dict[str, dict]) -> int:
    """An upper bound on one frame's bytes on disk: 8 per number, 1 per pixel, plus LeRobot's own
    columns (index, timestamps); parquet's compression only makes it smaller."""
    per_value = {"image": 1, "video": 1, "uint8": 1}
    return 64 + sum(int(np.prod(f["shape"])) * per_value.get(f["dtype"], 8) for f in features.values())


def check_free_space(root: Path, needed: int, flag: str, what: str) -> None:
    """Refuse a run whose output would not fit on the disk it goes to, before any work.

    Args:
        root: the output folder (it need not exist yet).
        needed: the bytes the run writes at most (its staging copy included).
        flag: the output's flag, for the message.
        what: how `needed` was estimated, for the message.
    """
    existing = next(p for p in [root, *root.parents] if p.exists())
    free = shutil.disk_usage(existing).free
    if free < needed:
        raise Refusal(
            f"{flag}={root}: {free / 2**20:.1f} MiB free there, and this run needs about "
            f"{needed / 2**20:.1f} MiB ({what}): free some space or choose another folder."
        )


@contextmanager
def removed_if_disk_fills(root: Path, flag: str, *scratch: Path) -> Iterator[None]:
    """Remove the run's scratch folders (staging, parts) when the disk fills up mid-write, so the
    failed run does not keep the disk full, and say so naming the output's flag. A full disk is an
    `OSError` with `ENOSPC`, or another library's error carrying the OS's message (safetensors'
    `SafetensorError` does)."""
    try:
        yield
    except Exception as err:
        full = isinstance(err, OSError) and err.errno == errno.ENOSPC
        if not (full or "No space left on device" in str(err)):
            raise
        for path in scratch:
            shutil.rmtree(path, ignore_errors=True)
        raise Refusal(
            f"{flag}={root}: the disk filled up while writing it; its partial copy was removed. Free "
            "some space and run the command again."
        ) from None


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


def check_links_inside(src: Path, flag: str) -> None:
    """Every symbolic link in the folder `src` points inside it, by a relative path.

    Raises:
        Refusal: a link leaves `src`, or names an absolute path (which a moved copy would still
            follow), naming `flag` and the link.
    """
    top = src.resolve()
    entries = (Path(folder, name) for folder, dirs, files in os.walk(src) for name in [*dirs, *files])
    for link in sorted(p for p in entries if p.is_symlink()):
        target = os.readlink(link)
        if os.path.isabs(target) or not (link.parent / target).resolve().is_relative_to(top):
            raise Refusal(
                f"{flag}={src}: {link.relative_to(src)} is a symbolic link to {target}, outside the dataset: "
                "replace it by the file itself, or remove it."
            )


def copy_dataset(src: Path, dst: Path, flag: str) -> None:
    """Copy the dataset folder `src` to `dst` without following symbolic links: a link is copied as
    the link it is, and one that leaves the dataset is refused before anything is copied
    (`check_links_inside`): following it would copy, or let a later write reach, a file outside."""
    check_links_inside(src, flag)
    shutil.copytree(src, dst, symlinks=True)


def write_sidecar(root: Path, name: str, content: dict[str, Any]) -> None:
    atomic_write(root / "meta" / name, json.dumps(content, indent=2))


def read_sidecar(root: Path, name: str) -> dict[str, Any] | None:
    path = root / "meta" / name
    return json.loads(path.read_text()) if path.is_file() else None
