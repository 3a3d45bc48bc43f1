"""Wall time per named phase (policy, env, critic, snapshot/restore, writing), accumulated."""

import time
from collections import defaultdict
from contextlib import contextmanager


class Timers:
    def __init__(self):
        self.seconds: dict[str, float] = defaultdict(float)

    @contextmanager
    def __call__(self, name: str):
        start = time.perf_counter()
        try:
            yield
        finally:
            self.seconds[name] += time.perf_counter() - start

    def add(self, other: dict[str, float]) -> None:
        for name, seconds in other.items():
            self.seconds[name] += seconds
