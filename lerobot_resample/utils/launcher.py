"""Console-script processes forked from one that has already imported LeRobot.

Every LeRobot command spends about 12 s of CPU importing LeRobot (torch, torchvision, transformers,
every policy type) before its first step, and an experiment of many short stages (or a test suite
of many short commands) spends more on that than on its work. So `Launchers` starts this module
(one process per command running at once, on its first command) with the console scripts it may
run and an optional setup function (`module:function`, called once before the first fork); it
imports their entry points, and nothing that starts a thread, a GL context or a simulator, then
forks itself for each command. A command still runs in a process of its own (its own log, exit
code, peak memory; nothing of one is left in the next), started from a copy of an interpreter whose
imports are done, with the environment the launcher was started with (read at import time by
torch's thread pool and the Hub client). The experiment's setup (`experiment/stages.py`) registers
the plugin's LeRobot types and makes LeRobotDatasets read through column views and kept items
(`datasets/fast_reads.py`): the same tensors as LeRobot's own reads, at a fraction of their cost.

Protocol, one command at a time: a JSON line
`{"argv": [...], "stdout": "<path>", "stderr": "<path>"}` (and optionally `"cwd"`) on stdin; the
launcher forks, answers `{"pid": <pid>}`, waits for the command and answers
`{"code": <exit code>, "max_rss_mb": <peak memory>, "cpu_s": <user + system seconds>}`. The end of
stdin ends it, after the command it runs.
"""

import contextlib
import importlib
import json
import os
import queue
import signal
import subprocess
import sys
import threading
import warnings
from importlib.metadata import entry_points
from pathlib import Path

# The launcher's other threads are parked thread pools (OpenBLAS, jemalloc) whose libraries handle
# a fork, as they do for the fork start method of multiprocessing (a DataLoader's workers).
warnings.filterwarnings("ignore", message=r"This process .* is multi-threaded", category=DeprecationWarning)


def console_script(name: str):
    """The function a console script of this environment calls (`lerobot-train` ->
    `lerobot.scripts.lerobot_train:main`)."""
    (entry,) = entry_points(group="console_scripts", name=name)
    return entry.load()


def run_stage(main, request: dict) -> None:
    """In the forked child: become the console script, in the request's working directory and
    writing to its files. Like a console script's `sys.exit(main())`, an uncaught error prints its
    traceback (into the stderr file) and exits 1."""
    for fd, path in ((1, request["stdout"]), (2, request["stderr"])):
        opened = os.open(path, os.O_WRONLY | os.O_APPEND | os.O_CREAT)
        os.dup2(opened, fd)
        os.close(opened)
    null = os.open(os.devnull, os.O_RDONLY)
    os.dup2(null, 0)
    os.close(null)
    sys.stdin = open(os.devnull)  # noqa: SIM115 (the stage's stdin while it lives)
    if request.get("cwd"):
        os.chdir(request["cwd"])
    sys.argv = request["argv"]
    sys.exit(main())


def serve(scripts: dict, replies) -> None:
    for line in sys.stdin:
        request = json.loads(line)
        sys.stdout.flush()
        sys.stderr.flush()
        pid = os.fork()
        if pid == 0:
            replies.close()
            run_stage(scripts[os.path.basename(request["argv"][0])], request)  # never returns
        replies.write(json.dumps({"pid": pid}) + "\n")
        replies.flush()
        _, status, usage = os.wait4(pid, 0)
        code = os.waitstatus_to_exitcode(status)
        cpu_s = usage.ru_utime + usage.ru_stime
        replies.write(json.dumps({"code": code, "max_rss_mb": usage.ru_maxrss / 1024, "cpu_s": cpu_s}) + "\n")
        replies.flush()


def call_setup(spec: str) -> None:
    """Call the `module:function` the launcher was started with (no setup: an empty `spec`)."""
    if spec:
        module, function = spec.split(":")
        getattr(importlib.import_module(module), function)()


def main() -> None:
    # Replies go on a copy of stdout; whatever an import prints goes to stderr, not into them.
    replies = os.fdopen(os.dup(1), "w")
    os.dup2(2, 1)
    setup, *names = sys.argv[1:]
    scripts = {name: console_script(name) for name in names}
    call_setup(setup)
    serve(scripts, replies)


class Launchers:
    """Idle launcher processes of this module: one per command running at once, each started on its
    first command and kept for the next, running the console `scripts` after `setup`
    (`module:function`, or None)."""

    def __init__(self, env: dict, log: Path, scripts: tuple[str, ...], setup: str | None = None):
        self.env, self.log, self.scripts, self.setup = env, log, scripts, setup
        self.idle: queue.SimpleQueue[subprocess.Popen] = queue.SimpleQueue()
        self.started: list[subprocess.Popen] = []

    def _start(self) -> subprocess.Popen:
        with open(self.log, "a") as log:  # -P: nothing of the working directory on sys.path
            proc = subprocess.Popen(
                [sys.executable, "-P", "-m", __name__, self.setup or "", *self.scripts],
                stdin=subprocess.PIPE,
                stdout=subprocess.PIPE,
                stderr=log,
                env=self.env,
                text=True,
            )
        self.started.append(proc)
        return proc

    def run(
        self,
        argv: list[str],
        stdout: Path,
        stderr: Path,
        cwd: Path | None = None,
        timeout: float | None = None,
    ) -> tuple[int, float, float]:
        """Exit code, peak memory (MiB) and CPU seconds of `argv` forked from an idle launcher, its output
        appended to `stdout` and `stderr`; killed (exit -9) after `timeout` seconds."""
        try:
            proc = self.idle.get_nowait()
        except queue.Empty:
            proc = self._start()
        request = {"argv": argv, "stdout": str(stdout), "stderr": str(stderr), "cwd": cwd and str(cwd)}
        proc.stdin.write(json.dumps(request) + "\n")
        proc.stdin.flush()
        pid = self._reply(proc)["pid"]
        deadline = threading.Timer(timeout, os.kill, (pid, signal.SIGKILL)) if timeout else None
        try:
            if deadline:
                deadline.start()
            done = self._reply(proc)
        except BaseException:
            with contextlib.suppress(ProcessLookupError):  # as a plain stage process is killed
                os.kill(pid, signal.SIGKILL)
            proc.kill()
            raise
        finally:
            if deadline:
                deadline.cancel()
        self.idle.put(proc)
        return done["code"], done["max_rss_mb"], done["cpu_s"]

    def _reply(self, proc: subprocess.Popen) -> dict:
        line = proc.stdout.readline()
        if not line:
            raise RuntimeError(f"a stage launcher ended (exit {proc.wait()}); its output: {self.log}")
        return json.loads(line)

    def close(self) -> None:
        for proc in self.started:
            if proc.poll() is None:
                proc.stdin.close()
                proc.wait()


if __name__ == "__main__":
    main()
