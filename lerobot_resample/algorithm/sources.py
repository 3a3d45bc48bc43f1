"""Where source rollouts start, beyond the paper: from the initial states where the base policy fails.

RESample branches along the base policy's own rollouts. On a task the base mostly solves, most of
them succeed, and the kept branches are recoveries near the demonstrations, not from the states
where the base goes wrong (measured: docs/experiments.md). `--source=failures` first probes the base
with plain rollouts on seeds `seed, seed + 1, ...` and runs the source rollouts only from the seeds
whose probe failed, in probe order. The probe is the exploration loop's own main rollout (same
seed, same sampling noise), so a source rollout follows its probe until its first trigger.
"""

from __future__ import annotations

from collections.abc import Sequence


def probe_seeds(seed: int, n_probes: int) -> list[int]:
    """The seeds the probe's plain rollouts reset with: the augment seed range, from its start."""
    return [seed + i for i in range(n_probes)]


def failure_sources(outcomes: Sequence[tuple[int, bool]], n_rollouts: int) -> tuple[int, ...]:
    """The seeds of the first `n_rollouts` probed rollouts that failed, in probe order.

    Args:
        outcomes: (seed, succeeded) of each probed rollout, in the order they were probed.
        n_rollouts: how many source rollouts the run may make (`--n_episodes`).
    """
    return tuple(seed for seed, succeeded in outcomes if not succeeded)[:n_rollouts]
