"""Run indexed work on Ray actors and get the results back in index order.

`augment`'s source rollouts and `eval`'s batches are each a pure function of their index (the
seeds derive from it), so where one runs does not change what it returns. `RayPool` starts N
actors; each builds its worker once (`factory(*args)`: the env, the policy, the critic) and then
runs one index at a time, so at most N indices are in flight. `imap` hands the next index to
whichever actor is free, calls `on_result` as each one finishes (the caller journals it there),
and yields the results in the order of the indices asked for: the caller's loop, and a frame
budget applied to its ordered prefix, are then the in-process loop's, whatever N and whatever the
order in which actors finish.

Faults: an actor that dies (its process killed, out of memory, its node gone) has its index run
again on a fresh actor; an actor whose worker raises stops the run with that error (`WorkerFailed`).
Ray is imported only here, when a pool is opened.
"""

import logging
import os
from collections import deque
from collections.abc import Callable, Iterable, Iterator
from typing import Any, NoReturn

from ..errors import Refusal
from .config import RayConfig

# Environment a worker on another node needs as the driver has it (forwarded when joining a cluster;
# a local instance's workers inherit the driver's environment).
FORWARDED_ENV = ("MUJOCO_GL", "PYOPENGL_PLATFORM", "HF_HUB_OFFLINE", "HF_LEROBOT_HOME", "HF_HOME")


class WorkerFailed(RuntimeError):
    """A worker raised; the run stops with its error."""


class PoolWorker:
    """The process Ray runs on a worker: holds one worker object and runs its method by index."""

    def __init__(self, torch_threads: int):
        import torch

        torch.set_num_threads(torch_threads)
        self.worker = None

    def setup(self, factory: Callable, args: tuple) -> int:
        self.worker = factory(*args)
        return os.getpid()

    def run(self, method: str, index: int) -> Any:
        return getattr(self.worker, method)(index)


class RayPool:
    """`cfg.num_workers` Ray actors, each holding `factory(*args)`; use as a context manager.

    Args:
        cfg: the `--ray.*` settings (`num_workers >= 1`), validated.
        factory: a module-level callable (Ray pickles it by reference) that builds a worker.
        args: its arguments (pickled to every actor).
        method: the worker's method that takes an index and returns its result.
        what: what an index is, for messages ("rollout", "batch").
    """

    def __init__(self, cfg: RayConfig, factory: Callable, args: tuple, method: str, what: str):
        self.cfg, self.factory, self.args, self.method, self.what = cfg, factory, args, method, what
        self.actors: list = []
        self.pids: dict = {}  # actor -> worker process id
        self.replaced = 0
        self._started_ray = False

    def __enter__(self) -> "RayPool":
        import ray

        self._started_ray = connect(self.cfg)
        self._remote = ray.remote(
            num_cpus=self.cfg.torch_threads, num_gpus=self.cfg.gpus_per_worker, max_restarts=0
        )(PoolWorker)
        try:
            self.actors = self._start_actors(self.cfg.num_workers)
        except BaseException:
            self.__exit__(None, None, None)
            raise
        return self

    def __exit__(self, *exc) -> None:
        import ray

        for actor in self.actors:
            ray.kill(actor)
        self.actors = []
        if self._started_ray:
            ray.shutdown()

    @property
    def max_replacements(self) -> int:
        """Actor deaths tolerated in one run before it stops (a crash that follows the work)."""
        return 2 * self.cfg.num_workers + 2

    def _start_actors(self, n: int) -> list:
        """`n` actors with their workers built; a worker that raises while building stops the run."""
        import ray

        actors = [self._remote.remote(self.cfg.torch_threads) for _ in range(n)]
        setups = [actor.setup.remote(self.factory, self.args) for actor in actors]
        for actor, setup in zip(actors, setups, strict=True):
            try:
                self.pids[actor] = ray.get(setup)
            except ray.exceptions.RayTaskError as err:
                _raise_worker_error(err, "A Ray worker could not set up")
        return actors

    def imap(
        self, indices: Iterable[int], on_result: Callable[[int, Any], None] | None = None
    ) -> Iterator[tuple[int, Any]]:
        """`(index, worker.method(index))` for each of `indices`, in their order.

        `on_result(index, result)` runs as each result arrives, in any order. Stopping the
        iteration early leaves the indices not yet handed out undone.
        """
        import ray

        order = list(indices)
        todo, retry = deque(order), deque()
        idle, in_flight, finished = list(self.actors), {}, {}
        position = 0
        while position < len(order):
            while idle and (retry or todo):
                index = retry.popleft() if retry else todo.popleft()
                actor = idle.pop()
                in_flight[actor.run.remote(self.method, index)] = (actor, index)
            (ref,), _ = ray.wait(list(in_flight), num_returns=1)
            actor, index = in_flight.pop(ref)
            try:
                result = ray.get(ref)
            except ray.exceptions.RayTaskError as err:
                _raise_worker_error(
                    err, f"A Ray worker (pid {self.pids.get(actor)}) failed on {self.what} {index}"
                )
            except ray.exceptions.RayActorError:
                retry.appendleft(index)
                idle.append(self._replace(actor, index))
                continue
            idle.append(actor)
            finished[index] = result
            if on_result is not None:
                on_result(index, result)
            while position < len(order) and order[position] in finished:
                index = order[position]
                position += 1
                yield index, finished.pop(index)

    def _replace(self, dead, index: int):
        import ray

        self.replaced += 1
        pid = self.pids.pop(dead, None)
        ray.kill(dead)
        self.actors.remove(dead)
        if self.replaced > self.max_replacements:
            raise WorkerFailed(
                f"Ray workers died {self.replaced} times (the last, pid {pid}, during {self.what} {index}): "
                "check the workers' memory and logs (ray logs), or run with --ray.num_workers=0."
            )
        logging.warning(
            "Ray worker (pid %s) died during %s %d: running it again on a new worker.", pid, self.what, index
        )
        (actor,) = self._start_actors(1)
        self.actors.append(actor)
        return actor


def connect(cfg: RayConfig) -> bool:
    """Join `--ray.address`, or start a local instance; returns whether this call started Ray.

    Raises:
        Refusal: nothing to join at the address, or too few CPUs or GPUs for the workers asked for.
    """
    import ray

    if ray.is_initialized():
        started = False
    elif cfg.address is None:
        ray.init(
            num_cpus=max(os.cpu_count() or 1, cfg.num_workers * cfg.torch_threads),  # GPUs: detected
            include_dashboard=False,
            logging_level=logging.WARNING,
        )
        started = True
    else:
        env = {k: os.environ[k] for k in FORWARDED_ENV if k in os.environ}
        try:
            ray.init(address=cfg.address, runtime_env={"env_vars": env}, logging_level=logging.WARNING)
        except ConnectionError as err:
            raise Refusal(
                f"--ray.address={cfg.address}: no Ray cluster to join ({err}). Start one with "
                "`ray start --head`, or leave --ray.address unset for a local Ray instance."
            ) from None
        started = True
    resources = ray.cluster_resources()
    for resource, each, flag in (
        ("CPU", cfg.torch_threads, "--ray.torch_threads"),
        ("GPU", cfg.gpus_per_worker, "--ray.gpus_per_worker"),
    ):
        needed, there = cfg.num_workers * each, resources.get(resource, 0)
        if needed > there:
            if started:
                ray.shutdown()
            raise Refusal(
                f"--ray.num_workers={cfg.num_workers} with {flag}={each:g} needs {needed:g} {resource}s; "
                f"the Ray cluster has {there:g}: ask for fewer workers, or add nodes."
            )
    return started


def _raise_worker_error(err, what: str) -> NoReturn:
    """A worker's error as the driver's: a refusal (bad input found on the worker's side) stays a
    refusal, one line; anything else is a `WorkerFailed` chained to Ray's error, whose traceback
    holds the worker's own, so a bug on a worker reads as a bug."""
    cause = getattr(err, "cause", None)
    if isinstance(cause, Refusal):
        raise Refusal(str(cause)) from None
    raise WorkerFailed(f"{what}: {_cause(err)}") from err


def _cause(err) -> str:
    cause = getattr(err, "cause", None)
    return f"{type(cause).__name__}: {cause}" if cause is not None else str(err)
