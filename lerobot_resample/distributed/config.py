"""`--ray.*`: where `augment`'s source rollouts and `eval`'s episodes run.

Both are embarrassingly parallel (a rollout or an evaluation batch is a pure function of its
index), so they scale out on Ray: `--ray.num_workers=0` (the default) runs everything in this
process and never imports Ray; `N >= 1` runs the work on N Ray actors, in a local Ray instance
started for the run or, with `--ray.address`, in a running cluster. The output does not depend on
N (`distributed.pool`). These settings say how a run is driven, not what it makes, so a resumed
run may change them.
"""

import importlib.util
import math
import socket
from dataclasses import dataclass

from ..errors import Refusal

RAY_PIP = 'pip install "lerobot_policy_resample[ray]"'


@dataclass
class RayConfig:
    # Ray actors running the work; 0 runs it in this process (no Ray).
    num_workers: int = 0
    # A running Ray cluster to join (`auto`: the one `ray start --head` started on this machine, or
    # RAY_ADDRESS; `<host>:<port>`: its GCS address). Unset: start a local Ray instance for the run.
    address: str | None = None
    # Torch threads of each worker (intra-op); the CPUs each worker asks Ray for.
    torch_threads: int = 1
    # GPUs each worker asks Ray for (fractions share one: 0.25 puts four workers on a GPU); Ray
    # sets the worker's CUDA_VISIBLE_DEVICES. Use with --policy.device / --device=cuda.
    gpus_per_worker: float = 0.0

    def validate(self) -> None:
        """Refuse bad settings before any work: negative counts, Ray missing, an address no one
        answers at. Imports nothing when `num_workers` is 0."""
        if self.num_workers < 0:
            raise Refusal(f"--ray.num_workers must be >= 0 (0 runs in this process), got {self.num_workers}.")
        if self.torch_threads < 1:
            raise Refusal(f"--ray.torch_threads must be >= 1, got {self.torch_threads}.")
        if not (math.isfinite(self.gpus_per_worker) and self.gpus_per_worker >= 0):
            raise Refusal(f"--ray.gpus_per_worker must be finite and >= 0, got {self.gpus_per_worker}.")
        if self.num_workers == 0:
            if self.address is not None:
                raise Refusal("--ray.address needs --ray.num_workers >= 1 (workers to run there).")
            return
        if importlib.util.find_spec("ray") is None:
            raise Refusal(
                f"--ray.num_workers={self.num_workers} needs Ray, which is not installed: {RAY_PIP}"
            )
        if self.address not in (None, "auto"):
            check_reachable(self.address)

    @property
    def enabled(self) -> bool:
        return self.num_workers >= 1

    def flags(self) -> list[str]:
        """These settings as a command's flags (none when the work runs in-process)."""
        if not self.enabled:
            return []
        flags = [f"--ray.num_workers={self.num_workers}", f"--ray.torch_threads={self.torch_threads}"]
        flags += [f"--ray.gpus_per_worker={self.gpus_per_worker:g}"] if self.gpus_per_worker else []
        return flags + ([f"--ray.address={self.address}"] if self.address else [])


def check_reachable(address: str, timeout_s: float = 3.0) -> None:
    """Raise Refusal unless something accepts a TCP connection at `address` (`host:port`, or a
    Ray Client `ray://host:port`)."""
    host, _, port = address.removeprefix("ray://").rpartition(":")
    if not host or not port.isdigit():
        raise Refusal(
            f"--ray.address={address} is not `<host>:<port>` (or `ray://<host>:<port>`, or `auto`)."
        )
    try:
        with socket.create_connection((host, int(port)), timeout=timeout_s):
            pass
    except OSError as err:
        raise Refusal(
            f"--ray.address={address}: nothing answers there ({err.strerror or err}). Start the head node "
            "with `ray start --head`, pass its address, or leave --ray.address unset for a local Ray instance."
        ) from err
