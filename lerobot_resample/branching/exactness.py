"""The exactness check behind `check-env`: verify that an env type branches exactly.

Along seeded rollouts (scripted expert plus noise where the env type has one, random actions
otherwise) it snapshots at random branch points, records a continuation, contaminates the env
(random steps within the episode, then a reset to another seed), restores and replays the same
actions. Observations, rewards, termination flags and every info value must match bitwise.
"""

import time
from dataclasses import dataclass
from typing import Any, Protocol

import numpy as np
from lerobot.envs.configs import EnvConfig

from ..branching import get_branching_backend
from ..datasets.frames import flatten_observation
from ..envs import make_single_env
from ..envs.experts import has_scripted_expert, make_scripted_expert


class ExactnessCheck(Protocol):
    """What the check reads of its settings (`configs.check_env.CheckEnvConfig` is one)."""

    env: EnvConfig
    n_branch_points: int
    replay_steps: int
    max_branch_step: int
    noise_std: float
    seed: int


CONTAMINATION_STEPS = 20
OTHER_SEED_OFFSET = 100_003


@dataclass
class CheckEnvReport:
    env_type: str
    task: str | None
    branch_points: int
    restores: int
    replayed_steps: int
    mismatches: list[str]
    max_abs_obs_diff: float
    snapshot_s: float  # medians
    restore_s: float
    step_s: float

    @property
    def exact(self) -> bool:
        return not self.mismatches

    @property
    def branch_cost_in_steps(self) -> float:
        return (self.snapshot_s + self.restore_s) / self.step_s

    def summary(self) -> str:
        verdict = (
            "bitwise identical (observations, rewards, terminated/truncated, every info value)"
            if self.exact
            else f"MISMATCH in {len(self.mismatches)} replays"
        )
        lines = [
            f"check-env {self.env_type}/{self.task}: {self.branch_points} branch points, "
            f"{self.restores} restores, {self.replayed_steps} replayed steps",
            f"  replays: {verdict}; max |obs diff| {self.max_abs_obs_diff:.3g}",
            f"  snapshot {self.snapshot_s * 1e3:.3f} ms + restore {self.restore_s * 1e3:.3f} ms "
            f"= {self.branch_cost_in_steps:.2f}x one env step ({self.step_s * 1e3:.3f} ms)",
        ]
        lines += [f"  - {m}" for m in self.mismatches[:10]]
        return "\n".join(lines)


def _max_obs_diff(a: Any, b: Any) -> float:
    fa, fb = flatten_observation({"obs": a}), flatten_observation({"obs": b})
    if fa.keys() != fb.keys():
        return float("inf")
    diffs = [np.max(np.abs(np.subtract(fa[k], fb[k], dtype=np.float64)), initial=0.0) for k in fa]
    return float(max(diffs, default=0.0))


def _equal(a: Any, b: Any) -> bool:
    if isinstance(a, dict) and isinstance(b, dict):
        return a.keys() == b.keys() and all(_equal(a[k], b[k]) for k in a)
    if isinstance(a, np.ndarray) or isinstance(b, np.ndarray):
        return np.array_equal(a, b)
    return a == b


def _transition_mismatch(expected: tuple, actual: tuple) -> str | None:
    names = ("observation", "reward", "terminated", "truncated", "info")
    wrong = [name for name, x, y in zip(names, expected, actual, strict=True) if not _equal(x, y)]
    return ", ".join(wrong) if wrong else None


class _Driver:
    """Actions for the rollouts: the scripted expert plus Gaussian noise, or uniform random."""

    def __init__(self, cfg: ExactnessCheck, env, rng: np.random.Generator):
        self.expert = make_scripted_expert(cfg.env) if has_scripted_expert(cfg.env.type) else None
        self.noise_std = cfg.noise_std
        self.low, self.high = env.action_space.low, env.action_space.high
        self.rng = rng

    def __call__(self, obs) -> np.ndarray:
        if self.expert is None:
            action = self.rng.uniform(self.low, self.high)
        else:
            action = self.expert(obs) + self.rng.normal(0.0, self.noise_std, size=self.low.shape)
        return np.clip(action, self.low, self.high).astype(np.float32)


def _contaminate(env, driver: _Driver, reset_seed: int | None) -> None:
    if reset_seed is not None:
        env.reset(seed=reset_seed)
    for _ in range(CONTAMINATION_STEPS):
        _, _, terminated, truncated, _ = env.step(
            driver.rng.uniform(driver.low, driver.high).astype(np.float32)
        )
        if terminated or truncated:
            break


class _Checker:
    """One env, its backend and the action driver; counts, timings and mismatches so far."""

    def __init__(self, cfg: ExactnessCheck):
        self.cfg = cfg
        self.backend = get_branching_backend(cfg.env.type)
        self.env = make_single_env(cfg.env)
        self.rng = np.random.default_rng(cfg.seed)
        self.driver = _Driver(cfg, self.env, self.rng)
        self.step_times, self.snapshot_times, self.restore_times = [], [], []
        self.mismatches: list[str] = []
        self.max_diff = 0.0
        self.restores = self.replayed = 0

    def timed_step(self, action):
        start = time.perf_counter()
        result = self.env.step(action)
        self.step_times.append(time.perf_counter() - start)
        return result

    def branch_point(self, episode_seed: int) -> None:
        """Run to a random step, snapshot, record a continuation, then restore and replay it
        twice: after random steps in the same episode, and after a reset to another seed."""
        obs, branch_step = self._run_to_branch_point(episode_seed)
        start = time.perf_counter()
        state = self.backend.snapshot(self.env)
        self.snapshot_times.append(time.perf_counter() - start)
        actions, expected = self._record_continuation(obs)
        for reset_seed in (None, episode_seed + OTHER_SEED_OFFSET):
            _contaminate(self.env, self.driver, reset_seed)
            start = time.perf_counter()
            self.backend.restore(self.env, state)
            self.restore_times.append(time.perf_counter() - start)
            self.restores += 1
            where = f"seed {episode_seed}, branch step {branch_step}, " + (
                "in-episode restore" if reset_seed is None else "cross-reset restore"
            )
            self._replay(actions, expected, where)

    def _run_to_branch_point(self, episode_seed: int):
        obs, _ = self.env.reset(seed=episode_seed)
        branch_step = int(self.rng.integers(0, self.cfg.max_branch_step + 1))
        for _ in range(branch_step):
            obs, _, terminated, truncated, _ = self.timed_step(self.driver(obs))
            if terminated or truncated:  # the episode ended first: branch at its start instead
                obs, _ = self.env.reset(seed=episode_seed)
                return obs, 0
        return obs, branch_step

    def _record_continuation(self, obs) -> tuple[list, list]:
        actions, expected = [], []
        for _ in range(self.cfg.replay_steps):
            action = self.driver(obs)
            transition = self.timed_step(action)
            actions.append(action)
            expected.append(transition)
            obs = transition[0]
            if transition[2] or transition[3]:
                break
        return actions, expected

    def _replay(self, actions: list, expected: list, where: str) -> None:
        for h, (action, want) in enumerate(zip(actions, expected, strict=True)):
            got = self.env.step(action)
            self.replayed += 1
            self.max_diff = max(self.max_diff, _max_obs_diff(want[0], got[0]))
            wrong = _transition_mismatch(want, got)
            if wrong:
                self.mismatches.append(f"{where}, replay step {h}: {wrong} differ")
                return


def check_env(cfg: ExactnessCheck) -> CheckEnvReport:
    """Snapshot, contaminate, restore and replay at `--n_branch_points` points of seeded rollouts.

    Args:
        cfg: the env and the size of the check (`CheckEnvConfig`, its `validate()` passed).

    Returns:
        The report: whether every replay was bitwise identical, the mismatches, and the median
        snapshot, restore and step times.
    """
    checker = _Checker(cfg)
    try:
        for point in range(cfg.n_branch_points):
            checker.branch_point(cfg.seed + point)
    finally:
        checker.env.close()
    return CheckEnvReport(
        env_type=cfg.env.type,
        task=cfg.env.task,
        branch_points=cfg.n_branch_points,
        restores=checker.restores,
        replayed_steps=checker.replayed,
        mismatches=checker.mismatches,
        max_abs_obs_diff=checker.max_diff,
        snapshot_s=float(np.median(checker.snapshot_times)),
        restore_s=float(np.median(checker.restore_times)),
        step_s=float(np.median(checker.step_times)),
    )
