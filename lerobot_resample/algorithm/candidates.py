"""Executing candidate branches from a restored simulator state.

A branch starts at a snapshot of (simulator, policy runner): its first `H_e` actions are given
(a candidate chunk, or random actions), then the policy runs closed-loop. `run_candidates` records
every step up to the horizon, success, or the end of the episode, and keeps the state each
candidate stopped in, so that only the selected candidate has to be continued to success.
"""

from dataclasses import dataclass, field
from typing import Any

import numpy as np
import torch

from ..utils.timing import Timers
from .policy_runner import PolicyRunner, RunnerState
from .transitions import chunk_indices


@dataclass
class Step:
    raw_obs: dict  # env observation before the action (what is written to the dataset)
    obs: dict  # the same with LeRobot keys, batch 1 (what the critic scores)
    action: np.ndarray
    reward: float
    done: bool
    success: bool
    # Who chose the action: the policy, the exploration (a candidate chunk or random actions), or a
    # labeller driving the branch (`labellers.py`).
    actor: str = "policy"


@dataclass
class Segment:
    steps: list[Step] = field(default_factory=list)
    success: bool = False
    done: bool = False  # the episode ended (success, termination or time limit)
    # Where the segment stopped, to continue it later: next raw observation, env snapshot, runner.
    next_raw_obs: Any = None
    env_state: Any = None
    runner_state: RunnerState | None = None


class Brancher:
    """Steps one env with one policy runner, snapshotting and restoring both together."""

    def __init__(self, env, backend, runner: PolicyRunner, timers: Timers):
        self.env, self.backend, self.runner, self.timers = env, backend, runner, timers

    def snapshot(self):
        with self.timers("snapshot/restore"):
            return self.backend.snapshot(self.env), self.runner.state()

    def restore(self, env_state, runner_state: RunnerState) -> None:
        with self.timers("snapshot/restore"):
            self.backend.restore(self.env, env_state)
        self.runner.set_state(runner_state)

    def step(self, raw_obs: dict, obs: dict) -> tuple[Step, dict]:
        """The runner's next action from `raw_obs` (already observed), one env step."""
        with self.timers("policy"):
            action = np.asarray(self.runner.act(), dtype=np.float32)
        with self.timers("env"):
            next_raw_obs, reward, terminated, truncated, info = self.env.step(action)
        success = bool(info.get("is_success", False))
        step = Step(raw_obs, obs, action, float(reward), bool(terminated or truncated or success), success)
        return step, next_raw_obs

    def observe(self, raw_obs: dict) -> dict:
        with self.timers("policy"):
            return self.runner.observe(raw_obs)

    def run_candidates(
        self, trigger: tuple, raw_obs: dict, obs: dict, first_actions: np.ndarray, horizon: int
    ) -> list[Segment]:
        """K branches from the trigger snapshot `(env state, runner state)` taken at `raw_obs`,
        in lockstep: each starts with its own `first_actions[k]` (H_e actions) and then follows
        the policy, for `horizon` steps or to the episode's end. Candidates that need a new chunk
        at the same step get it from ONE batched policy call; the env switches between them by
        snapshot/restore. The env is left in some candidate's state: restore the trigger after."""
        trigger_env, trigger_runner = trigger
        k_count = len(first_actions)
        segments = [Segment() for _ in range(k_count)]
        env_states = [trigger_env] * k_count
        runners = [RunnerState(trigger_runner.history, tuple(first)) for first in first_actions]
        current = [(raw_obs, obs)] * k_count
        loaded = None  # the candidate whose state the env holds
        for _ in range(horizon):
            active = [k for k in range(k_count) if not segments[k].done]
            if not active:
                break
            with self.timers("policy"):
                runners = self.runner.replanned(runners, active)
            for k in active:
                if loaded != k:
                    with self.timers("snapshot/restore"):
                        self.backend.restore(self.env, env_states[k])
                action = np.asarray(runners[k].queue[0], dtype=np.float32)
                with self.timers("env"):
                    next_raw_obs, reward, terminated, truncated, info = self.env.step(action)
                success = bool(info.get("is_success", False))
                done = bool(terminated or truncated or success)
                actor = "exploration" if len(segments[k].steps) < len(first_actions[k]) else "policy"
                step = Step(*current[k], action, float(reward), done, success, actor)
                segments[k].steps.append(step)
                if step.done:
                    segments[k].success, segments[k].done = step.success, True
                    loaded = None
                    continue
                with self.timers("policy"):
                    next_obs = self.runner.encode(next_raw_obs)
                runners[k] = RunnerState(
                    self.runner.pushed(runners[k].history, next_obs), runners[k].queue[1:]
                )
                current[k] = (next_raw_obs, next_obs)
                with self.timers("snapshot/restore"):
                    env_states[k] = self.backend.snapshot(self.env)
                loaded = k
        for k, segment in enumerate(segments):
            if not segment.done:
                segment.next_raw_obs, segment.env_state, segment.runner_state = (
                    current[k],
                    env_states[k],
                    runners[k],
                )
        return segments

    def continue_segment(self, segment: Segment) -> Segment:
        """Run a stopped segment on with the policy to the end of the episode; returns the
        continuation."""
        self.restore(segment.env_state, segment.runner_state)
        raw_obs, obs = segment.next_raw_obs
        rest = Segment()
        while not rest.done:
            step, raw_obs = self.step(raw_obs, obs)
            rest.steps.append(step)
            rest.success, rest.done = step.success, step.done
            if not step.done:
                obs = self.observe(raw_obs)
        return rest

    def drive(self, trigger: tuple, raw_obs: dict, first_actions: np.ndarray, driver) -> Segment:
        """From the trigger snapshot taken at `raw_obs`: `first_actions` (the exploratory segment,
        replayed exactly), then `driver.act(raw_obs)` at every step to the episode's end; the policy
        takes no part. The env is left at the end: restore the trigger after."""
        self.restore(*trigger)
        segment = Segment()
        while not segment.done:
            t = len(segment.steps)
            exploring = t < len(first_actions)
            action = np.asarray(first_actions[t] if exploring else driver.act(raw_obs), dtype=np.float32)
            with self.timers("env"):
                next_raw_obs, reward, terminated, truncated, info = self.env.step(action)
            success = bool(info.get("is_success", False))
            done = bool(terminated or truncated or success)
            actor = "exploration" if exploring else driver.name
            segment.steps.append(Step(raw_obs, None, action, float(reward), done, success, actor))
            segment.success, segment.done = success, done
            raw_obs = next_raw_obs
        return segment


def branch_coverage(critic, segments: list[Segment], horizon: int, timers: Timers) -> np.ndarray:
    """(K, H) coverage c(s_t, a_{t:t+L}) along each candidate's first H steps, NaN past its end,
    from one batched critic call. Chunks past a segment's end repeat its last action."""
    coverage = np.full((len(segments), horizon), np.nan)
    keys = critic.observation_keys
    obs, chunks, where = {k: [] for k in keys}, [], []
    for k, segment in enumerate(segments):
        steps = segment.steps[:horizon]
        actions = np.stack([s.action for s in steps])
        idx = chunk_indices(np.zeros(len(steps), dtype=np.int64), critic.config.chunk_length)
        chunks.append(actions[idx])
        for key in keys:
            obs[key].extend(s.obs[key][0] for s in steps)
        where.extend((k, h) for h in range(len(steps)))
    with timers("critic"):
        c = critic.coverage(
            {k: torch.stack(v) for k, v in obs.items()}, torch.from_numpy(np.concatenate(chunks))
        )
    rows, cols = zip(*where, strict=True)
    coverage[list(rows), list(cols)] = c.numpy()
    return coverage
