"""Cached, resumable experiment stages: each one a real CLI call in its own process (forked from a
launcher that has already imported LeRobot, `utils/launcher.py`, for the package's and LeRobot's
commands).

A stage's key hashes its normalised record (the console script, its flags as a sorted mapping in
which a repeated flag keeps its last value, as draccus reads them), the package version and the keys
of the stages it reads from: changing a setting upstream, or the code's version, reruns everything
downstream and nothing else, and the order flags are written in changes nothing. A finished stage leaves a marker
`stages/<name>.json` (key, command, wall time, peak memory), written only after the command
exits 0: a stage interrupted mid-way has no marker and is run again, from scratch or, for a
command that continues its own partial output (`collect`, `augment` with `--resume`), from
where it stopped.

Experiments on different seeds of one config may run side by side (one process per core), and
they share the per-task stages (the demos). A stage is run under an exclusive lock on its own name,
so the second run to reach it waits for the first and then finds it current.
"""

import fcntl
import hashlib
import json
import logging
import os
import shutil
import subprocess
import sys
import time
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path

from .. import __version__
from ..utils.files import atomic_write
from ..utils.launcher import Launchers
from ..utils.paths import relink_last_checkpoint

# Stage commands forked from a launcher that has imported them (`utils/launcher.py`), not started
# afresh, after the launcher's setup (`prepare_stage_launcher`).
FORKED_SCRIPTS = ("lerobot-resample", "lerobot-train", "lerobot-eval", "lerobot-edit-dataset")
STAGE_SETUP = f"{__name__}:prepare_stage_launcher"


def prepare_stage_launcher() -> None:
    """Done once in a launcher, before its first fork, so that no stage does it again: the plugin's
    LeRobot types registered (their modules import Meta-World and the envs), and LeRobotDatasets
    read through column views and kept items (`datasets/fast_reads.py`)."""
    from .. import register_lerobot_types
    from ..datasets.fast_reads import use_fast_dataset_reads

    register_lerobot_types()
    use_fast_dataset_reads()


class StageFailed(RuntimeError):
    pass


@dataclass
class Stage:
    name: str  # unique, path-like: "pick-place-v3/seed0/base"
    argv: list[str]  # console script and flags, e.g. ["lerobot-train", "--steps=3000", ...]
    outputs: list[Path]  # what the command writes; removed before a fresh (non-resumable) run
    inputs: list[str] = field(default_factory=list)  # stages whose results this one reads
    resumable: bool = False
    # Flags that say how the command runs, not what it makes (`--ray.*`): not part of the key.
    run_flags: list[str] = field(default_factory=list)
    # A command that continues an interrupted run instead of `argv` (`lerobot-train --resume=true`
    # on its last checkpoint's config), run when `resume_from` exists; not part of the key.
    resume_argv: list[str] | None = None
    resume_from: Path | None = None
    # A training's `checkpoints/` folder, whose `last` link `resume_from` reads through (put back
    # before a resume where a kill removed it, `utils/paths.py:relink_last_checkpoint`).
    checkpoints: Path | None = None


def stage_record(argv: list[str]) -> dict:
    """What a stage's command makes, independent of how it is spelled: the console script and its
    positional words, its `--flag=value`s as a sorted mapping (a repeated flag keeps its last value, as
    draccus reads it; a bare `--flag` is `true`), and the package version that runs it."""
    words = [a for a in argv if not a.startswith("--")]
    flags = dict(a[2:].split("=", 1) if "=" in a else (a[2:], "true") for a in argv if a.startswith("--"))
    return {"command": words, "flags": dict(sorted(flags.items())), "version": __version__}


def bin_dir() -> Path:
    """Console scripts of the running interpreter's environment (the project's .venv)."""
    return Path(sys.executable).parent


class StageRunner:
    def __init__(self, root: Path, threads: int | None = None):
        self.root = root
        self.env = stage_env(threads)
        self.markers = root / "stages"
        self.logs = root / "logs"
        self.markers.mkdir(parents=True, exist_ok=True)
        self.logs.mkdir(parents=True, exist_ok=True)
        self.launchers = Launchers(self.env, self.logs / "launchers.log", FORKED_SCRIPTS, STAGE_SETUP)

    def close(self) -> None:
        """End the stage launchers (each after the stage it runs)."""
        self.launchers.close()

    def _marker_path(self, name: str) -> Path:
        return self.markers / f"{name.replace('/', '__')}.json"

    def marker(self, name: str) -> dict | None:
        path = self._marker_path(name)
        return json.loads(path.read_text()) if path.is_file() else None

    def key(self, stage: Stage) -> str:
        upstream = []
        for name in stage.inputs:
            marker = self.marker(name)
            if marker is None:
                raise StageFailed(f"stage {stage.name} needs {name}, which has not finished")
            upstream.append(marker["key"])
        blob = json.dumps({**stage_record(stage.argv), "inputs": upstream}, sort_keys=True)
        return hashlib.sha256(blob.encode()).hexdigest()[:16]

    def is_current(self, stage: Stage) -> bool:
        marker = self.marker(stage.name)
        return (
            marker is not None
            and marker["key"] == self.key(stage)
            and all(Path(p).exists() for p in stage.outputs)
        )

    @contextmanager
    def _only_runner(self, stage: Stage) -> Iterator[None]:
        """Hold `stage` against every other runner on this folder, waiting while one runs it."""
        with open(self.markers / f".{stage.name.replace('/', '__')}.lock", "a") as lock:
            try:
                fcntl.flock(lock, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except BlockingIOError:
                logging.info("stage %s: another run of this experiment is running it, waiting", stage.name)
                fcntl.flock(lock, fcntl.LOCK_EX)
            yield  # the lock goes with the file, however this process ends

    def run(self, stage: Stage) -> dict:
        """Run `stage` unless its outputs are current; returns its marker."""
        with self._only_runner(stage):
            return self._run(stage)

    def _run(self, stage: Stage) -> dict:
        key = self.key(stage)
        if self.is_current(stage):
            logging.info("stage %s: up to date, skipped", stage.name)
            return self.marker(stage.name)
        self._marker_path(stage.name).unlink(missing_ok=True)
        started = self._marker_path(stage.name).with_suffix(".started")
        continuing = stage.resumable and started.is_file() and started.read_text() == key
        if continuing and stage.checkpoints is not None and relink_last_checkpoint(stage.checkpoints):
            logging.info(
                "stage %s: %s/last put back (a kill fell as LeRobot moved it)", stage.name, stage.checkpoints
            )
        resumed = continuing and stage.resume_from is not None and Path(stage.resume_from).is_file()
        if not continuing or (stage.resume_argv is not None and not resumed):
            for path in stage.outputs:
                _remove(Path(path))
        started.write_text(key)
        log = self.logs / f"{stage.name.replace('/', '__')}.log"
        argv = stage.resume_argv if resumed else stage.argv
        logging.info("stage %s: %s (log: %s)", stage.name, "resuming" if resumed else "running", log)
        seconds, max_rss_mb, cpu_s, code = _run_measured(
            [str(bin_dir() / argv[0]), *argv[1:], *stage.run_flags],
            log,
            self.env,
            self.launchers,
            append=resumed,
        )
        if code != 0:
            tail = "".join(log.read_text(errors="replace").splitlines(keepends=True)[-15:])
            raise StageFailed(f"stage {stage.name} failed (exit {code}); last lines of {log}:\n{tail}")
        marker = {
            "name": stage.name,
            "key": key,
            "argv": stage.argv,
            "seconds": seconds,
            "max_rss_mb": max_rss_mb,
            "cpu_s": cpu_s,  # user + system seconds of the stage's processes
            "finished_at": time.strftime("%Y-%m-%dT%H:%M:%S"),
            # Continued from its last checkpoint after an interruption (`seconds`: the last run only).
            **({"resumed": True, "resume_argv": stage.resume_argv} if resumed else {}),
        }
        atomic_write(self._marker_path(stage.name), json.dumps(marker, indent=2))
        started.unlink(missing_ok=True)
        logging.info("stage %s: done in %.0f s, peak memory %.0f MiB", stage.name, seconds, max_rss_mb)
        return marker


def stage_env(threads: int | None) -> dict:
    """A stage's environment: offline, no wandb, `threads` torch threads unless the caller set them."""
    env = {**os.environ, "HF_HUB_OFFLINE": "1", "WANDB_MODE": "disabled"}
    if threads is not None:
        env.setdefault("OMP_NUM_THREADS", str(threads))
    return env


def _run_measured(
    argv: list[str], log: Path, env: dict, launchers: Launchers, append: bool = False
) -> tuple[float, float, float, int]:
    """Wall time, peak resident memory (MiB, of the stage's largest process), CPU seconds (user +
    system, of the stage's processes) and exit code; the log
    starts with the command line (after the interrupted run's log, with `append`)."""
    start = time.perf_counter()
    with open(log, "a" if append else "w") as out:
        out.write(" ".join(argv) + "\n\n")
    if Path(argv[0]).name in FORKED_SCRIPTS:
        code, max_rss_mb, cpu_s = launchers.run(argv, log, log)
        return time.perf_counter() - start, max_rss_mb, cpu_s, code
    with open(log, "a") as out:
        proc = subprocess.Popen(argv, stdout=out, stderr=subprocess.STDOUT, env=env)
        try:
            _, status, usage = os.wait4(proc.pid, 0)
        except BaseException:
            proc.kill()
            raise
    cpu_s = usage.ru_utime + usage.ru_stime
    return time.perf_counter() - start, usage.ru_maxrss / 1024, cpu_s, os.waitstatus_to_exitcode(status)


def _remove(path: Path) -> None:
    if path.is_dir():
        shutil.rmtree(path)
    elif path.exists():
        path.unlink()
    for hidden in (path.parent / f".{path.name}.partial", path.parent / f".{path.name}.work"):
        if hidden.exists():
            shutil.rmtree(hidden)
