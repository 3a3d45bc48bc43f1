"""Success rate of a LeRobot policy on fixed seeds, and the state-actions it visited.

Episode `i` resets with `seed + i` and seeds torch with it too, so two policies are compared on
the same starts (paired, episode by episode) and a rerun gives the same numbers. An env of several
tasks (LIBERO's `--env.task_ids='[0,1,...]'`) runs `n_episodes` in each task, on the same seeds, one
task after the other, with one copy of the policy; each episode names its task. The default
seed (1_000_000) is disjoint from `collect`'s (0, ...) and `augment`'s (100_000, ...). Writes
`eval_info.json` (lerobot-eval's `per_task` / `per_group` / `overall` layout, plus each episode's
seed and outcome and a 95 % Wilson interval) and `rollouts.npz`, the state-action pairs the policy visited, for the MMD of the paper's eq. 1.

The policy runs through `PolicyRunner` (its own processors and the env's, like lerobot-eval),
with no video: about half lerobot-eval's time per step on a CPU. The batches run in this process,
or on Ray workers (`--ray.num_workers`), which run the same batches with the same outcomes.
"""

import hashlib
import json
import logging
import time
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import torch
from lerobot.configs.policies import PreTrainedConfig
from lerobot.envs.configs import EnvConfig
from lerobot.utils.constants import ACTION
from tqdm import tqdm

from ..algorithm.policy_runner import PolicyRunner, RunnerState
from ..datasets.frames import dataset_features_for_env, recorded_observation
from ..distributed.config import RayConfig
from ..distributed.pool import RayPool
from ..envs import env_task_ids, make_single_env, single_task_env
from ..policies.loading import load_policy
from ..utils.files import atomic_path, atomic_write
from .pictures import draw_success_strip
from .stats import wilson_interval

EVAL_SEED = 1_000_000
INFO, ROLLOUTS = "eval_info.json", "rollouts.npz"
# The picture of the outcomes: one cell per episode in seed order.
STRIP = "success_per_seed.png"


def evaluate_policy(
    policy_cfg: PreTrainedConfig,
    env_cfg: EnvConfig,
    n_episodes: int,
    seed: int,
    output_dir: Path,
    batch_size: int = 1,
    ray: RayConfig | None = None,
) -> dict:
    """Run `n_episodes` episodes, write `eval_info.json` and `rollouts.npz` to `output_dir`.

    Args:
        policy_cfg: the checkpoint's config, with `pretrained_path` and `device` set.
        env_cfg: the env to evaluate in.
        n_episodes: episodes to run; episode `i` resets with `seed + i`.
        seed: the first episode's seed.
        output_dir: where the two files go (created if needed).
        batch_size: episodes run in lockstep, one batched policy call per step for those that
            need a new chunk. An episode's outcome does not depend on it (`EpisodeNoise`).
        ray: run the batches on Ray workers (`--ray.num_workers >= 1`): the same batches, the same
            outcomes.

    Returns:
        The content of `eval_info.json`.
    """
    batch_size = min(batch_size, n_episodes)
    batches = [
        (task_id, first) for task_id in env_task_ids(env_cfg) for first in range(0, n_episodes, batch_size)
    ]
    args = (policy_cfg, env_cfg, n_episodes, seed, batch_size)
    per_episode, visited = [], {}
    start = time.perf_counter()
    with tqdm(total=n_episodes * len(env_task_ids(env_cfg)), desc="eval", unit="episode") as bar:
        for outcomes, batch_visited in _batch_results(args, batches, ray):
            per_episode += outcomes
            visited.update(batch_visited)
            bar.update(len(outcomes))
    seconds = time.perf_counter() - start
    info = {
        "policy_path": str(policy_cfg.pretrained_path),
        "env": {"type": env_cfg.type, "task": env_cfg.task, **_task_ids_record(env_cfg)},
        "batch_size": batch_size,
        **eval_info_layout(env_cfg.type, per_episode, seconds),
    }
    _write(Path(output_dir), info, _visited_arrays(visited))
    return info


def _task_ids_record(env_cfg: EnvConfig) -> dict:
    task_ids = env_task_ids(env_cfg)
    return {"task_ids": task_ids} if len(task_ids) > 1 else {}


def eval_output_bytes(env_cfg: EnvConfig, n_episodes: int) -> int:
    """An upper bound on what `evaluate_policy` writes: every step's state-like columns and action
    at 8 bytes a number, an episode index per step, and a line of `eval_info.json` per episode."""
    vectors = [f for f in dataset_features_for_env(env_cfg).values() if len(f["shape"]) == 1]
    per_step = 8 * (1 + sum(f["shape"][0] for f in vectors))
    steps = getattr(env_cfg, "episode_length", None) or 1000
    return len(env_task_ids(env_cfg)) * n_episodes * (steps * per_step + 512) + 2**20


def _batch_results(args: tuple, batches: list, ray: RayConfig | None) -> Iterator[tuple[list, dict]]:
    """Each batch's outcomes and visited state-actions, in batch order, run here or on Ray."""
    if ray is None or not ray.enabled:
        runs = EvalBatches(*args)
        yield from (runs.run(batch) for batch in batches)
        return
    with RayPool(ray, EvalBatches, args, "run", "evaluation batch (task, first episode)") as pool:
        yield from (result for _, result in pool.imap(batches))


class EvalBatches:
    """The policy and, for the task at hand, `batch_size` envs and a runner; `run((task_id, first))`
    runs the batch of that task's episodes that starts at episode `first` (in this process, or on a
    Ray worker that builds its own). The first task's envs are built at set-up, so a worker that
    cannot build them fails there; another task's replace them at its first batch."""

    def __init__(
        self, policy_cfg: PreTrainedConfig, env_cfg: EnvConfig, n_episodes: int, seed: int, batch_size: int
    ):
        self.policy = load_policy(policy_cfg, "--policy.path", env_cfg=env_cfg)
        self.policy_cfg, self.env_cfg, self.n_episodes, self.seed = policy_cfg, env_cfg, n_episodes, seed
        self.batch_size = batch_size
        self.noise = EpisodeNoise.for_policy(policy_cfg, batch_size)
        self.task_ids = env_task_ids(env_cfg)
        self.task_id, self.envs = None, []
        self._switch_to(self.task_ids[0])

    def _switch_to(self, task_id: int | None) -> None:
        for env in self.envs:
            env.close()
        self.task_id, self.task_cfg = task_id, single_task_env(self.env_cfg, task_id)
        self.envs = [make_single_env(self.task_cfg) for _ in range(self.batch_size)]
        task = getattr(self.envs[0].unwrapped, "task_description", None) or self.task_cfg.task or ""
        self.runner = PolicyRunner(self.policy_cfg, *self.policy, self.task_cfg, task)

    def run(self, batch: tuple[int | None, int]) -> tuple[list[dict], dict]:
        task_id, first = batch
        if task_id != self.task_id:
            self._switch_to(task_id)
        indices = list(range(first, min(first + self.batch_size, self.n_episodes)))
        visited = {}
        outcomes = _run_lockstep(
            self.envs[: len(indices)], self.runner, self.task_cfg, indices, self.seed, self.noise, visited
        )
        if len(self.task_ids) == 1:
            return outcomes, visited
        offset = self.task_ids.index(task_id) * self.n_episodes  # rollouts.npz numbers episodes across tasks
        for outcome in outcomes:
            outcome["task_id"] = task_id
        return outcomes, {offset + i: pairs for i, pairs in visited.items()}


def eval_info_layout(group: str, per_episode: list[dict], seconds: float) -> dict:
    """lerobot-eval's `per_task` / `per_group` / `overall`, our fields added: every episode (seed,
    a digest of its first observation, outcome, steps, and its task with several) under `per_episode`, and successes, Wilson interval
    and mean steps in `overall` (and in each task's entry of `per_task`)."""
    by_task: dict[int, list[dict]] = {}
    for episode in per_episode:
        by_task.setdefault(episode.get("task_id", 0), []).append(episode)
    overall = {**_aggregate(per_episode), "eval_s": seconds, "eval_ep_s": seconds / len(per_episode)}
    return {
        "per_task": [
            {"task_group": group, "task_id": task_id, "metrics": _metrics(episodes), **_counts(episodes)}
            for task_id, episodes in by_task.items()
        ],
        "per_group": {group: _aggregate(per_episode, counts=False)},
        "overall": overall,
        "per_episode": per_episode,
    }


def _metrics(episodes: list[dict]) -> dict:
    return {
        "sum_rewards": [float(e["sum_reward"]) for e in episodes],
        "max_rewards": [float(e["max_reward"]) for e in episodes],
        "successes": [bool(e["success"]) for e in episodes],
        "video_paths": [],
    }


def _counts(episodes: list[dict]) -> dict:
    successes = sum(e["success"] for e in episodes)
    return {
        "successes": successes,
        "wilson_95": list(wilson_interval(successes, len(episodes))),
        "avg_steps": float(np.mean([e["steps"] for e in episodes])),
    }


def _aggregate(episodes: list[dict], counts: bool = True) -> dict:
    metrics = _metrics(episodes)
    aggregate = {
        "avg_sum_reward": float(np.mean(metrics["sum_rewards"])),
        "avg_max_reward": float(np.mean(metrics["max_rewards"])),
        "pc_success": 100.0 * sum(metrics["successes"]) / len(episodes),
        "n_episodes": len(episodes),
        "video_paths": [],
    }
    return {**aggregate, **(_counts(episodes) if counts else {})}


def overall_metrics(info: dict) -> dict:
    """`overall` of an `eval_info.json` (`aggregated` in files written before the LeRobot layout)."""
    return info["overall"] if "overall" in info else info["aggregated"]


class EpisodeNoise:
    """The initial sampling noise of a diffusion policy, drawn per episode from a generator seeded
    with the episode's seed, so that an episode's actions do not depend on which other episodes
    share its batch (with DDIM, whose denoising steps add no noise). Other randomness comes from
    torch's global RNG, seeded with the first episode of each batch (exact at `batch_size=1`)."""

    def __init__(self, shape: tuple[int, ...] | None):
        self.shape = shape
        self.generators: dict[int, torch.Generator] = {}

    @classmethod
    def for_policy(cls, policy_cfg: PreTrainedConfig, batch_size: int) -> "EpisodeNoise":
        diffusion = policy_cfg.type == "diffusion"
        if batch_size > 1 and not (diffusion and policy_cfg.noise_scheduler_type == "DDIM"):
            logging.warning(
                "--batch_size=%d with a %s policy: part of its sampling noise comes from torch's global RNG, "
                "so an episode's outcome can depend on the batch it ran in (a DDIM diffusion policy draws all "
                "of its noise per episode).",
                batch_size,
                policy_cfg.type,
            )
        return cls((policy_cfg.horizon, policy_cfg.action_feature.shape[0]) if diffusion else None)

    def start(self, seeds: list[int]) -> None:
        """New generators for the episodes of one batch (those of the previous batch are dropped)."""
        self.generators = {s: torch.Generator().manual_seed(s) for s in seeds}

    def draw(self, seeds: list[int]) -> torch.Tensor | None:
        """(len(seeds), *shape) noise, row i from episode seeds[i]'s generator; None without a shape."""
        if self.shape is None:
            return None
        return torch.stack([torch.randn(self.shape, generator=self.generators[s]) for s in seeds])


def _run_lockstep(
    envs: list, runner: PolicyRunner, env_cfg: EnvConfig, indices: list[int], seed: int, noise, visited: dict
) -> list[dict]:
    """Episodes `indices` side by side, one env each; returns their outcomes in that order."""
    seeds = [seed + i for i in indices]
    torch.manual_seed(seeds[0])
    raw, states, outcomes = [], [], []
    noise.start(seeds)
    for env, s in zip(envs, seeds, strict=False):
        raw_obs, _ = env.reset(seed=s)
        raw.append(raw_obs)
        states.append(RunnerState(runner.pushed((), runner.encode(raw_obs)), ()))
    for i, s, first_obs in zip(indices, seeds, raw, strict=True):
        visited[i] = {}
        outcomes.append(
            {
                "episode_ix": i,
                "seed": s,
                "start": observation_digest(first_obs),
                "success": False,
                "sum_reward": 0.0,
                "max_reward": -np.inf,
                "steps": 0,
            }
        )
    active = list(range(len(indices)))

    def rows_noise(rows: list[int]) -> torch.Tensor | None:
        return noise.draw([seeds[j] for j in rows])

    while active:
        states = runner.replanned(states, active, rows_noise)
        for j in list(active):
            action = np.asarray(states[j].queue[0], dtype=np.float32)
            _record(visited[indices[j]], env_cfg, raw[j], action)
            raw[j], reward, terminated, truncated, info = envs[j].step(action)
            outcome = outcomes[j]
            outcome["sum_reward"] += float(reward)
            outcome["max_reward"] = max(outcome["max_reward"], float(reward))
            outcome["steps"] += 1
            if terminated or truncated:
                outcome["success"] = bool(info.get("is_success", False))
                active.remove(j)
                continue
            history = runner.pushed(states[j].history, runner.encode(raw[j]))
            states[j] = RunnerState(history, states[j].queue[1:])
    return outcomes


def observation_digest(raw_obs) -> str:
    """A digest of an env observation (every array, in key order): the episodes of two evaluations
    that share a seed and a digest started from the same state, which is what pairs them."""
    digest = hashlib.sha256()

    def feed(value) -> None:
        if isinstance(value, dict):
            for key in sorted(value):
                digest.update(str(key).encode())
                feed(value[key])
        else:
            digest.update(np.ascontiguousarray(value).tobytes())

    feed(raw_obs)
    return digest.hexdigest()[:16]


def _visited_arrays(visited: dict[int, dict]) -> dict[str, np.ndarray]:
    """Every episode's state-action pairs, in episode order, with their `episode_index`."""
    order = sorted(visited)
    arrays = {k: np.stack([x for i in order for x in visited[i][k]]) for k in visited[order[0]]}
    arrays["episode_index"] = np.concatenate([np.full(len(visited[i][ACTION]), i, np.int64) for i in order])
    return arrays


def _record(visited: dict, env_cfg: EnvConfig, raw_obs: dict, action: np.ndarray) -> None:
    """One episode's state-action pairs under LeRobot keys, so they compare with dataset columns."""
    for key, value in recorded_observation(env_cfg, raw_obs).items():
        if value.ndim == 1:
            visited.setdefault(key, []).append(value)
    visited.setdefault(ACTION, []).append(np.asarray(action, dtype=np.float32))


def _write(out: Path, info: dict, arrays: dict[str, np.ndarray]) -> None:
    """Rollouts and the picture first, info last, each by rename: an `eval_info.json` means a
    finished run."""
    out.mkdir(parents=True, exist_ok=True)
    with atomic_path(out / ROLLOUTS) as tmp, tmp.open("wb") as f:
        np.savez_compressed(f, **arrays)
    with atomic_path(out / STRIP) as tmp:
        draw_success_strip(info, tmp)
    atomic_write(out / INFO, json.dumps(info, indent=2))


def load_rollouts(out: Path) -> dict[str, np.ndarray]:
    with np.load(Path(out) / ROLLOUTS) as data:
        return {k: data[k] for k in data.files}
