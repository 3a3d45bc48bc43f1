"""Stage processes forked from one that has already imported LeRobot.

Every stage command spends about 12 s of CPU importing LeRobot (torch, torchvision, transformers,
every policy type) before its first step, and an experiment of many short stages spends more on
that than on its work. So a `StageRunner` starts this module (one process per stage slot, on its
first stage) with the console scripts its stages call; it imports their entry points, and nothing
that starts a thread, a GL context or a simulator, then forks itself for each stage. A stage still
runs in a process of its own (its own log, exit code, peak memory; nothing of one stage is left in
the next), started from a copy of an interpreter whose imports are done, with the environment the
launcher was started with (read at import time by torch's thread pool and the Hub client). Its
LeRobotDatasets read through column views and kept items (`datasets/fast_reads.py`): the same
tensors as LeRobot's own reads, at a fraction of their cost.

Protocol, one stage at a time: a JSON line `{"argv": [...], "stdout": "<path>", "stderr": "<path>"}`
(and optionally `"cwd"`) on stdin; the launcher forks, answers `{"pid": <stage pid>}`, waits for the stage and answers
`{"code": <exit code>, "max_rss_mb": <peak memory>, "cpu_s": <user + system seconds>}`. The end of stdin ends it, after the stage
it runs.
"""

import json
import os
import sys
import warnings
from importlib.metadata import entry_points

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


def main() -> None:
    # Replies go on a copy of stdout; whatever an import prints goes to stderr, not into them.
    replies = os.fdopen(os.dup(1), "w")
    os.dup2(2, 1)
    scripts = {name: console_script(name) for name in sys.argv[1:]}
    from ..datasets.fast_reads import use_fast_dataset_reads

    use_fast_dataset_reads()
    serve(scripts, replies)


if __name__ == "__main__":
    main()
