"""The exploration loop of RESample (paper Alg. 1): source rollouts, branches at triggers, selection.

Source rollout `i` runs the policy from `reset(seed=seed + i)` (or, with `--source=failures`, from
the i-th seed where the base failed: `sources.py`). At interaction-critical states
(`triggers.py`) it snapshots simulator and policy together, draws K candidate chunks in one
batched call, executes each for H_e steps (the exploratory segment) and lets the policy recover
for H - H_e steps (the recovery segment), all from the same snapshot (`candidates.py`). The
critic scores every step of every candidate; the candidates are ranked by min(J_dev, J_rec)
(`scoring.py`, eqs. 4-6) and continued in that order to the time limit until one is valid
(finite in-bounds actions and, by default, task success). That branch, from the trigger state (or,
with `--exploratory_frames=drop`, from where the exploratory segment led) to success, is a
recovery episode when it holds at least the frames the fine-tuned policy can train on. The main
rollout then goes on from the snapshot along the policy's own path, so later triggers lie where
the policy itself goes.

Baselines (paper Table III): `naive` keeps successful plain rollouts; `random` replaces the
candidate chunks by random actions and picks among the valid branches at random. Beyond the paper
(`labellers.py`): `--relabel=expert` gives every kept frame the scripted expert's action at that
state (DAgger's labels), `--recovery_driver=expert` lets the expert, not the policy, drive the
selected branch on from the end of its exploratory segment.
See docs/method.md for every choice made here.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import torch
from lerobot.datasets import LeRobotDatasetMetadata
from lerobot.utils.constants import ACTION

from ..datasets.frames import make_frame
from ..utils.timing import Timers
from .candidates import Brancher, Step, branch_coverage
from .labellers import make_labeller, relabelled
from .noise import DeterministicNoise
from .policy_runner import PolicyRunner
from .scoring import actions_valid, candidate_scores, critic_free_order, selection_order
from .triggers import InteractionConfig, TriggerSchedule


@dataclass(frozen=True)
class ExplorationSettings:
    """What the exploration loop reads of a run's settings (`configs.augment.AugmentConfig.
    exploration()` builds it), in the paper's terms where it has them."""

    strategy: str  # "resample", "naive" or "random" (Table III)
    selection: str  # "critic" (eqs. 4-6) or "random" (the critic-free arm)
    num_candidates: int  # K
    exploratory_steps: int  # H_e
    horizon: int  # H: exploratory plus recovery steps scored per candidate
    score: str  # how J_dev and J_rec combine (`scoring.candidate_scores`)
    validity_checks: int  # candidates continued to the time limit, best first, until one is valid
    require_success: bool  # a kept branch must reach task success
    first_kept_step: int  # index, within a branch from the trigger, of its first stored frame
    min_frames: int  # the fewest frames a kept episode may hold (the policy's training window)
    prefix_steps: int  # main-rollout steps before the trigger stored with the branch
    random_mode: str  # the `random` baseline's actions: "uniform" or the policy's chunk plus noise
    random_noise_std: float
    relabel: str  # "none" or "expert": the actions stored for kept frames
    recovery_driver: str  # "policy" or "expert": who drives the branch after its exploratory segment
    seed: int  # source rollout i resets with seed + i
    env: object  # the run's `EnvConfig`, for frames and the scripted expert
    # Source rollout i resets with source_seeds[i] instead (`sources.failure_sources`).
    source_seeds: tuple[int, ...] | None = None


@dataclass
class AugmentContext:
    """What a run needs loaded: the demos' metadata, the env, its branching backend, the base
    policy as a branchable runner, the critic, the task string of the recovery episodes and, with
    the contact trigger cue on, the env's contact test (`branching.contact.ContactCue`), the
    trigger settings resolved for the env type (and calibrated on the demos if asked), and the
    noise that makes a deterministic policy's K candidate chunks differ."""

    meta: LeRobotDatasetMetadata
    env: object
    backend: object
    runner: PolicyRunner
    critic: object
    task: str
    trigger: InteractionConfig
    spread: DeterministicNoise
    contact: Callable[[], bool] | None = None


class Explorer:
    """Runs source rollouts and returns, per rollout, its kept episodes and counters."""

    def __init__(self, cfg: ExplorationSettings, ctx: AugmentContext):
        self.cfg, self.ctx = cfg, ctx
        self.brancher = Brancher(ctx.env, ctx.backend, ctx.runner, Timers())
        space = ctx.env.action_space
        self.low, self.high = space.low, space.high
        self.trigger_cfg = ctx.trigger
        self.min_frames = cfg.min_frames
        self.relabeller = make_labeller(cfg.relabel, cfg.env, self.low, self.high)
        self.driver = make_labeller(cfg.recovery_driver, cfg.env, self.low, self.high)

    @property
    def timers(self) -> Timers:
        return self.brancher.timers

    def rollout(self, index: int) -> tuple[dict, list[dict]]:
        cfg, brancher = self.cfg, self.brancher
        seed = cfg.seed + index if cfg.source_seeds is None else cfg.source_seeds[index]
        torch.manual_seed(seed)  # the policy's sampling noise
        rng = np.random.default_rng(seed)
        brancher.timers = Timers()  # this rollout's time split, stored in its record
        counts = {
            "triggers": 0,
            "candidates": 0,
            "checked": 0,
            "rejected_invalid": 0,
            "rejected_short": 0,
            "env_steps": 0,
        }
        kept: list[tuple[list[Step], dict]] = []
        scored: list[dict] = []  # every trigger's (K, H) coverage, for the selection diagnostics
        schedule = TriggerSchedule(self.trigger_cfg)
        self.ctx.runner.reset()
        with self.timers("env"):
            raw_obs, _ = self.ctx.env.reset(seed=seed)
        main: list[Step] = []
        while True:
            obs = brancher.observe(raw_obs)
            contact = self.ctx.contact() if self.ctx.contact is not None else None
            if cfg.strategy != "naive" and schedule(len(main), obs, contact):
                counts["triggers"] += 1
                branch, coverage = self._branch(raw_obs, obs, rng, counts, seed)
                if self.ctx.critic is not None:
                    scored.append(
                        {"step": len(main), "coverage": [[_float(c) for c in row] for row in coverage]}
                    )
                if branch is not None:
                    steps, provenance = branch
                    prefix = main[max(0, len(main) - cfg.prefix_steps) :] if cfg.prefix_steps else []
                    where = {"trigger_step": len(main), "trigger_cues": schedule.last_cues, "seed": seed}
                    kept.append(([*prefix, *steps], {**provenance, **where}))
            step, raw_obs = brancher.step(raw_obs, obs)
            main.append(step)
            counts["env_steps"] += 1
            if step.done:
                break
        succeeded = main[-1].success or not cfg.require_success
        if cfg.strategy == "naive" and succeeded and self._valid(main):
            kept.append((main, {"seed": seed, "trigger_step": None, "strategy": "naive"}))
        with self.timers("writing"):
            episodes = [self._episode_arrays(steps) for steps, _ in kept]
        labels = [self._labels(steps, arrays) for (steps, _), arrays in zip(kept, episodes, strict=True)]
        record = {
            "seed": seed,
            "rollout_success": main[-1].success,
            "rollout_steps": len(main),
            **counts,
            "episodes": [
                {**prov, **label, "length": len(steps)}
                for (steps, prov), label in zip(kept, labels, strict=True)
            ],
            "scored_triggers": scored,
            "seconds": dict(self.timers.seconds),
        }
        return record, episodes

    def _branch(self, raw_obs: dict, obs: dict, rng: np.random.Generator, counts: dict, seed: int):
        """Alg. 1 at one trigger state: K candidates from one snapshot, scored, and the first valid
        one in selection order (`_order`) kept.

        Returns (the steps from the trigger to the episode's end and their provenance, or None
        when no candidate was valid) and the (K, H) coverage of all candidates. The env and the
        runner are back at the trigger state afterwards.
        """
        cfg = self.cfg
        trigger = self.brancher.snapshot()
        segments = self.brancher.run_candidates(trigger, raw_obs, obs, self._first_actions(rng), cfg.horizon)
        counts["env_steps"] += sum(len(s.steps) for s in segments)
        counts["candidates"] += len(segments)
        coverage, j_dev, j_rec = self._score(segments)
        order = self._order(j_dev, j_rec, rng, seed, counts["triggers"])
        first_actions = [[s.action for s in seg.steps[: cfg.exploratory_steps]] for seg in segments]
        chosen = self._first_valid(
            segments, order[: cfg.validity_checks], counts, (trigger, raw_obs, first_actions)
        )
        self.brancher.restore(*trigger)
        if chosen is None:
            return None, coverage
        k, steps = chosen
        return (steps, self._provenance(k, coverage, j_dev, j_rec)), coverage

    def _order(
        self, j_dev: np.ndarray, j_rec: np.ndarray, rng: np.random.Generator, seed: int, trigger: int
    ) -> np.ndarray:
        """The order in which the candidates are checked for validity: by min(J_dev, J_rec) for
        RESample, at random for `random` and for RESample's critic-free arm (`--selection=random`)."""
        if self.cfg.strategy == "random":
            return rng.permutation(len(j_dev))
        if self.cfg.selection == "random":
            return critic_free_order(len(j_dev), seed, trigger)
        return selection_order(j_dev, j_rec)

    def _score(self, segments: list) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(K, H) coverage c along each candidate and its (J_dev, J_rec); NaN without a critic."""
        cfg = self.cfg
        if self.ctx.critic is None:
            nan = np.full(len(segments), np.nan)
            return np.full((len(segments), cfg.horizon), np.nan), nan, nan
        coverage = branch_coverage(self.ctx.critic, segments, cfg.horizon, self.timers)
        return coverage, *candidate_scores(coverage, cfg.exploratory_steps, cfg.score)

    def _first_valid(
        self, segments: list, order: np.ndarray, counts: dict, start: tuple
    ) -> tuple[int, list[Step]] | None:
        """Candidates in `order`, each run on to the episode's end (by the policy, or from the trigger
        `start` = (snapshot, raw obs, each candidate's exploratory actions) by the recovery driver):
        the first valid one whose stored steps (from the trigger, or from the end of the exploratory
        segment when its frames are dropped) are at least `min_frames` long, as (its index, those
        steps)."""
        for k in order:
            counts["checked"] += 1
            if self.driver is None:
                steps, success = self._continued(segments[k], counts)
            else:
                trigger, raw_obs, first_actions = start
                driven = self.brancher.drive(trigger, raw_obs, np.asarray(first_actions[k]), self.driver)
                counts["env_steps"] += len(driven.steps)
                steps, success = driven.steps, driven.success
            if not (self._valid(steps) and (success or not self.cfg.require_success)):
                counts["rejected_invalid"] += 1
            elif len(steps) - self.cfg.first_kept_step < self.min_frames:
                counts["rejected_short"] += 1
            else:
                return int(k), steps[self.cfg.first_kept_step :]
        return None

    def _continued(self, segment, counts: dict) -> tuple[list[Step], bool]:
        """The candidate's steps, run on with the policy to the episode's end unless they already
        ended it or left the action space, and whether they reached success."""
        steps = list(segment.steps)
        if segment.done or not self._valid(steps):
            return steps, segment.success
        rest = self.brancher.continue_segment(segment)
        counts["env_steps"] += len(rest.steps)
        return steps + rest.steps, rest.success

    def _valid(self, steps: list[Step]) -> bool:
        return actions_valid(np.stack([s.action for s in steps]), self.low, self.high)

    def _provenance(self, k: int, coverage: np.ndarray, j_dev: np.ndarray, j_rec: np.ndarray) -> dict:
        """What the kept episode's record says about its selection: all K scores, its coverage."""
        h_e = self.cfg.exploratory_steps
        critic_free = self.cfg.strategy == "resample" and self.cfg.selection == "random"
        return {
            "strategy": self.cfg.strategy,
            # Who ordered the candidates: the critic, or a random order. The critic-free arm's
            # episodes have no `score`, so no mix ranks them by the critic either (j_dev and j_rec
            # stay, for the record).
            "selection": "critic" if self.cfg.strategy == "resample" and not critic_free else "random",
            "candidate": k,
            # Steps after the trigger at which the stored episode starts (H_e when dropped).
            "first_step": self.cfg.first_kept_step,
            "j_dev": _float(j_dev[k]),
            "j_rec": _float(j_rec[k]),
            "score": None if critic_free else _float(min(j_dev[k], j_rec[k])),
            "c_exploratory": _nanmean(coverage[k, :h_e]),
            "c_recovery": _nanmean(coverage[k, h_e:]),
            "coverage": [_float(c) for c in coverage[k]],
            "candidate_scores": [_float(x) for x in np.minimum(j_dev, j_rec)],
            "candidate_j_dev": [_float(x) for x in j_dev],
            "candidate_j_rec": [_float(x) for x in j_rec],
        }

    def _labels(self, steps: list[Step], arrays: dict[str, np.ndarray]) -> dict:
        """Relabel a kept episode's actions in place (`--relabel`) and say who labelled each frame:
        `labellers` as runs [[who, frames], ...], and with relabelling how far the labels are from the
        executed actions (mean L2: how much correction the episode carries)."""
        actors = [s.actor for s in steps]
        record = {}
        if self.relabeller is not None:
            labels = relabelled(self.relabeller, [s.raw_obs for s in steps])
            executed = arrays[ACTION]
            record["label_disagreement"] = float(np.linalg.norm(labels - executed, axis=1).mean())
            arrays[ACTION] = labels
            actors = [self.relabeller.name] * len(steps)
        runs = []
        for actor in actors:
            if runs and runs[-1][0] == actor:
                runs[-1][1] += 1
            else:
                runs.append([actor, 1])
        return {**record, "labellers": runs}

    def _first_actions(self, rng: np.random.Generator) -> np.ndarray:
        """(K, H_e, A) actions of the exploratory segments."""
        cfg = self.cfg
        shape = (cfg.num_candidates, cfg.exploratory_steps, len(self.low))
        if cfg.strategy == "resample":
            with self.timers("policy"):
                chunks = self._candidate_chunks(rng)
            return chunks[:, : cfg.exploratory_steps]
        if cfg.random_mode == "uniform":
            return rng.uniform(self.low, self.high, shape).astype(np.float32)
        with self.timers("policy"):
            chunk = self.ctx.runner.predict(1)[0, : cfg.exploratory_steps]
        return np.clip(chunk + rng.normal(0, cfg.random_noise_std, shape), self.low, self.high).astype(
            np.float32
        )

    def _candidate_chunks(self, rng: np.random.Generator) -> np.ndarray:
        """K policy chunks at the current state from one batched call, spread by Gaussian noise if
        the policy gives K identical ones (deterministic at eval)."""
        chunks = self.ctx.runner.predict(self.cfg.num_candidates)
        return self.ctx.spread(chunks, 0, lambda shape: rng.normal(0.0, 1.0, shape))

    def _episode_arrays(self, steps: list[Step]) -> dict[str, np.ndarray]:
        frames = [
            make_frame(self.cfg.env, s.raw_obs, s.action, s.reward, s.done, s.success, self.ctx.task)
            for s in steps
        ]
        return {key: np.stack([f[key] for f in frames]) for key in frames[0] if key != "task"}


def _float(x) -> float | None:
    x = float(x)
    return None if math.isnan(x) else x


def _nanmean(x: np.ndarray) -> float | None:
    x = np.asarray(x, dtype=np.float64)
    x = x[~np.isnan(x)]
    return float(x.mean()) if len(x) else None
