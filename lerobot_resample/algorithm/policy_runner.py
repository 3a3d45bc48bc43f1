"""Any LeRobot policy as a branchable controller: own observation history, own action queue.

`select_action` hides a policy's history and queued actions inside the policy, where they can be
neither snapshot with the simulator nor reused to draw K chunks from one state. The runner
keeps both itself and calls `predict_action_chunk` with the policy's queues empty (the offline
mode every LeRobot policy supports: `(B, n_obs_steps, ...)` inputs when the policy has history),
through the policy's own pre/post processors and the env's processors, as lerobot-eval does.

Stochastic policies (diffusion, SmolVLA, pi0, ...) sample their own noise per batch row when
`predict_action_chunk` gets no `noise=`, so one call on K copies of an observation gives K
independent chunks. A deterministic policy (ACT at eval) gives K identical chunks; the exploration
loop spreads them (`noise.DeterministicNoise`), the runner itself adds no noise.
"""

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import torch
from lerobot.envs.factory import make_env_pre_post_processors
from lerobot.envs.utils import preprocess_observation
from lerobot.utils.constants import ACTION, OBS_IMAGE, OBS_IMAGES

from ..datasets.frames import batched

# Policy types whose `predict_action_chunk` stacks the policy's own observation queues (which
# `select_action` fills) and ignores the observations in its batch.
QUEUE_READERS = ("vqbet", "tdmpc")


@dataclass(frozen=True)
class RunnerState:
    history: tuple  # LeRobot-keyed observations, oldest first, each {key: (1, ...)}
    queue: tuple  # actions still to execute, each (A,) numpy


class PolicyRunner:
    def __init__(
        self,
        policy_cfg,
        policy,
        preprocessor,
        postprocessor,
        env_cfg,
        task: str,
    ):
        self.cfg = policy_cfg
        self.policy = policy
        self.pre, self.post = preprocessor, postprocessor
        self.env_pre, self.env_post = make_env_pre_post_processors(env_cfg=env_cfg, policy_cfg=policy_cfg)
        self.task = task
        self.n_obs_steps = history_length(policy_cfg)
        self.n_action_steps = getattr(policy_cfg, "n_action_steps", None)
        self.input_keys = [k for k in policy_cfg.input_features if k.startswith("observation.")]
        self.history: list[dict] = []
        self.queue: list[np.ndarray] = []

    # ---- episode ---------------------------------------------------------------------

    def reset(self) -> None:
        self.history, self.queue = [], []

    def encode(self, raw_obs: dict) -> dict[str, torch.Tensor]:
        """One env observation with LeRobot keys, batch 1, through the env's preprocessor."""
        return self.env_pre(preprocess_observation(batched(raw_obs)))

    def pushed(self, history: tuple, obs: dict) -> tuple:
        """`history` with `obs` appended (the first observation fills it, like LeRobot's queues)."""
        if not history:
            return (obs,) * self.n_obs_steps
        return (*history[1:], obs) if self.n_obs_steps > 1 else (obs,)

    def observe(self, raw_obs: dict) -> dict[str, torch.Tensor]:
        """Push one env observation into the history; returns it with LeRobot keys, batch 1."""
        obs = self.encode(raw_obs)
        self.history = list(self.pushed(tuple(self.history), obs))
        return obs

    def act(self) -> np.ndarray:
        """The next action: from the queue, or from a fresh chunk when the queue is empty."""
        if not self.queue:
            self.queue = self.executed(self.predict(1)[0])
        return self.queue.pop(0)

    def executed(self, chunk: np.ndarray) -> list[np.ndarray]:
        """The part of a predicted chunk the policy executes before re-planning (TDMPC repeats its
        first action `n_action_repeats` times, as its `select_action` does)."""
        repeats = getattr(self.cfg, "n_action_repeats", 1)
        if self.cfg.type == "tdmpc" and repeats > 1:
            return [chunk[0]] * repeats
        return list(chunk[: self.n_action_steps or len(chunk)])

    def state(self) -> RunnerState:
        return RunnerState(tuple(self.history), tuple(self.queue))

    def set_state(self, state: RunnerState) -> None:
        self.history = list(state.history)
        self.queue = list(state.queue)

    # ---- sampling --------------------------------------------------------------------

    def replanned(
        self,
        states: list[RunnerState],
        rows: list[int],
        noise: Callable[[list[int]], torch.Tensor | None] | None = None,
    ) -> list[RunnerState]:
        """The lockstep step that candidate branches and batched evaluation share: every row of
        `rows` whose queue is empty gets the executed part of a fresh chunk, all from ONE batched
        policy call (`noise(rows needing one)` gives a sampling policy its initial noise)."""
        replan = [j for j in rows if not states[j].queue]
        if not replan:
            return states
        extra = noise(replan) if noise is not None else None
        chunks = self.predict_for([states[j].history for j in replan], noise=extra)
        states = list(states)
        for j, chunk in zip(replan, chunks, strict=True):
            states[j] = RunnerState(states[j].history, tuple(self.executed(chunk)))
        return states

    def predict(self, k: int) -> np.ndarray:
        """(k, T, A) raw action chunks for the current history, from one batched call."""
        return self.predict_for([tuple(self.history)] * k)

    @torch.inference_mode()
    def predict_for(self, histories: list[tuple], noise: torch.Tensor | None = None) -> np.ndarray:
        """(len(histories), T, A) raw action chunks, one per history, from one batched call;
        `noise` is passed on to a policy that samples from it (diffusion's initial noise)."""
        batch = {}
        for key in self.input_keys:
            per_row = [
                torch.stack([obs[key][0] for obs in h]) if self.n_obs_steps > 1 else h[-1][key][0]
                for h in histories
            ]
            batch[key] = torch.stack(per_row)
        batch["task"] = [self.task] * len(histories)
        chunk = predict_chunks(self.cfg, self.policy, self.pre, self.post, batch, noise)
        chunk = self.env_post({ACTION: chunk})[ACTION]
        return chunk.detach().cpu().float().numpy()


def history_length(policy_cfg) -> int:
    """The observations one prediction reads (`n_obs_steps`); `observation_delta_indices` is the
    training window, which for TDMPC also holds future steps."""
    return getattr(policy_cfg, "n_obs_steps", None) or len(policy_cfg.observation_delta_indices or [0])


@torch.inference_mode()
def predict_chunks(
    policy_cfg, policy, pre, post, batch: dict, noise: torch.Tensor | None = None
) -> torch.Tensor:
    """(B, T, A) action chunks, through the policy's processors, for a batch of LeRobot-keyed
    observations (`(B, n_obs_steps, ...)` with a history, `(B, ...)` without) and its `task` list:
    what `augment`'s branches, `eval` and `train-critic`'s sample cache all draw from.
    `noise` is passed on to a policy that samples from it (diffusion's initial noise)."""
    policy.reset()  # queues filled by a `select_action` elsewhere would override the batch
    batch = pre(batch)
    if policy_cfg.type in QUEUE_READERS:
        return post(_chunk_from_queues(policy_cfg, policy, batch))
    extra = {} if noise is None else {"noise": noise.to(policy_cfg.device)}
    return post(policy.predict_action_chunk(batch, **extra))


def _chunk_from_queues(policy_cfg, policy, batch: dict) -> torch.Tensor:
    """`predict_action_chunk` of a policy that reads its own observation queues instead of the
    batch (VQBeT, TDMPC: `select_action` fills them), as (B, T, A). The batch's history goes into
    the queues one entry per step, under the keys `select_action` gives them (VQBeT's stacked
    cameras, TDMPC's one image); the policy's `reset()` before every call empties them again, so
    nothing carries over from one call to the next."""
    history = history_length(policy_cfg) > 1
    steps = {
        k: list(v.unbind(1)) if history else [v]
        for k, v in batch.items()
        if k.startswith("observation.") and k in policy_cfg.input_features
    }
    image_keys = list(policy_cfg.image_features)
    if image_keys and policy_cfg.type == "vqbet":
        frames = zip(*(steps[k] for k in image_keys), strict=True)
        steps[OBS_IMAGES] = [torch.stack(frame, dim=-4) for frame in frames]
    if image_keys and policy_cfg.type == "tdmpc":
        steps[OBS_IMAGE] = steps[image_keys[0]]
    queued = {k: q for k, q in policy._queues.items() if k in steps}
    for key, queue in queued.items():
        queue.extend(steps[key])
    chunk = policy.predict_action_chunk({k: steps[k][-1] for k in queued})
    return chunk.transpose(0, 1) if policy_cfg.type == "tdmpc" else chunk  # TDMPC plans time-first
