"""`lerobot-resample check-env`: verify that an env type branches exactly.

Along seeded rollouts (scripted expert plus noise where the env type has one, random actions
otherwise) it snapshots at random branch points, records a continuation, contaminates the env
(random steps within the episode, then a reset to another seed), restores and replays the same
actions. Observations, rewards, termination flags and every info value must match bitwise.
"""

import sys
import time
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from lerobot.configs import parser
from lerobot.envs.configs import EnvConfig

from ..branching import get_branching_backend
from ..datasets.frames import flatten_observation
from ..envs import MetaworldStateEnvConfig, make_single_env, require_simulator
from ..envs.experts import has_scripted_expert, make_scripted_expert
from .common import validate_or_exit

CONTAMINATION_STEPS = 20
OTHER_SEED_OFFSET = 100_003


@dataclass
class CheckEnvConfig:
    env: EnvConfig = field(default_factory=MetaworldStateEnvConfig)
    n_branch_points: int = 20
    # Steps recorded after each branch point and replayed after each restore.
    replay_steps: int = 50
    # Branch points are drawn uniformly from the first `max_branch_step` steps of an episode.
    max_branch_step: int = 150
    noise_std: float = 0.3
    seed: int = 0

    def validate(self) -> None:
        for flag, value, low in (
            ("--n_branch_points", self.n_branch_points, 1),
            ("--replay_steps", self.replay_steps, 1),
            ("--max_branch_step", self.max_branch_step, 0),
        ):
            if value < low:
                raise ValueError(f"{flag} must be >= {low}, got {value}.")
        if self.noise_std < 0:
            raise ValueError(f"--noise_std must be >= 0, got {self.noise_std}.")
        require_simulator(self.env)
        get_branching_backend(self.env.type)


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

    def __init__(self, cfg: CheckEnvConfig, env, rng: np.random.Generator):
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


def check_env(cfg: CheckEnvConfig) -> CheckEnvReport:
    cfg.validate()
    backend = get_branching_backend(cfg.env.type)
    env = make_single_env(cfg.env)
    rng = np.random.default_rng(cfg.seed)
    driver = _Driver(cfg, env, rng)
    step_times, snapshot_times, restore_times = [], [], []
    mismatches: list[str] = []
    max_diff = 0.0
    restores = replayed = 0

    def timed_step(action):
        start = time.perf_counter()
        result = env.step(action)
        step_times.append(time.perf_counter() - start)
        return result

    try:
        for point in range(cfg.n_branch_points):
            episode_seed = cfg.seed + point
            obs, _ = env.reset(seed=episode_seed)
            branch_step = int(rng.integers(0, cfg.max_branch_step + 1))
            done = False
            for _ in range(branch_step):
                obs, _, terminated, truncated, _ = timed_step(driver(obs))
                if terminated or truncated:
                    done = True
                    break
            if done:  # branch where the episode ended early: re-run up to a shorter point
                obs, _ = env.reset(seed=episode_seed)
                branch_step = 0

            start = time.perf_counter()
            state = backend.snapshot(env)
            snapshot_times.append(time.perf_counter() - start)

            actions, expected = [], []
            for _ in range(cfg.replay_steps):
                action = driver(obs)
                transition = timed_step(action)
                actions.append(action)
                expected.append(transition)
                obs = transition[0]
                if transition[2] or transition[3]:
                    break

            for reset_seed in (None, episode_seed + OTHER_SEED_OFFSET):
                _contaminate(env, driver, reset_seed)
                start = time.perf_counter()
                backend.restore(env, state)
                restore_times.append(time.perf_counter() - start)
                restores += 1
                where = "in-episode" if reset_seed is None else "cross-reset"
                for h, (action, want) in enumerate(zip(actions, expected, strict=True)):
                    got = env.step(action)
                    replayed += 1
                    max_diff = max(max_diff, _max_obs_diff(want[0], got[0]))
                    wrong = _transition_mismatch(want, got)
                    if wrong:
                        mismatches.append(
                            f"seed {episode_seed}, branch step {branch_step}, {where} restore, "
                            f"replay step {h}: {wrong} differ"
                        )
                        break
    finally:
        env.close()

    return CheckEnvReport(
        env_type=cfg.env.type,
        task=cfg.env.task,
        branch_points=cfg.n_branch_points,
        restores=restores,
        replayed_steps=replayed,
        mismatches=mismatches,
        max_abs_obs_diff=max_diff,
        snapshot_s=float(np.median(snapshot_times)),
        restore_s=float(np.median(restore_times)),
        step_s=float(np.median(step_times)),
    )


@parser.wrap()
def check_env_main(cfg: CheckEnvConfig) -> None:
    validate_or_exit(cfg)
    report = check_env(cfg)
    print(report.summary())
    if not report.exact:
        sys.exit(1)
