"""Success rate of a LeRobot policy on fixed seeds, and the state-actions it visited.

Episode `i` resets with `seed + i` and seeds torch with it too, so two policies are compared on
the same starts (paired, episode by episode) and a rerun gives the same numbers. The default
seed (1_000_000) is disjoint from `collect`'s (0, ...) and `augment`'s (100_000, ...). Writes
`eval_info.json` (lerobot-eval's `per_task` / `per_group` / `overall` layout, plus each episode's
seed and outcome and a 95 % Wilson interval) and `rollouts.npz`, the state-action pairs the policy visited, for the MMD of the paper's eq. 1.

The policy runs through `PolicyRunner` (its own processors and the env's, like lerobot-eval),
with no video: about half lerobot-eval's time per step on a CPU. The batches run in this process,
or on Ray workers (`--ray.num_workers`), which run the same batches with the same outcomes.
"""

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
from ..envs import make_single_env
from ..policies.loading import load_policy
from ..utils.files import atomic_path, atomic_write
from .stats import wilson_interval

EVAL_SEED = 1_000_000
INFO, ROLLOUTS = "eval_info.json", "rollouts.npz"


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
    firsts = range(0, n_episodes, batch_size)
    args = (policy_cfg, env_cfg, n_episodes, seed, batch_size)
    per_episode, visited = [], {}
    start = time.perf_counter()
    with tqdm(total=n_episodes, desc="eval", unit="episode") as bar:
        for outcomes, batch_visited in _batch_results(args, firsts, ray):
            per_episode += outcomes
            visited.update(batch_visited)
            bar.update(len(outcomes))
    seconds = time.perf_counter() - start
    info = {
        "policy_path": str(policy_cfg.pretrained_path),
        "env": {"type": env_cfg.type, "task": env_cfg.task},
        "batch_size": batch_size,
        **eval_info_layout(env_cfg.type, per_episode, seconds),
    }
    _write(Path(output_dir), info, _visited_arrays(visited))
    return info


def eval_output_bytes(env_cfg: EnvConfig, n_episodes: int) -> int:
    """An upper bound on what `evaluate_policy` writes: every step's state-like columns and action
    at 8 bytes a number, an episode index per step, and a line of `eval_info.json` per episode."""
    vectors = [f for f in dataset_features_for_env(env_cfg).values() if len(f["shape"]) == 1]
    per_step = 8 * (1 + sum(f["shape"][0] for f in vectors))
    steps = getattr(env_cfg, "episode_length", None) or 1000
    return n_episodes * (steps * per_step + 512) + 2**20


def _batch_results(args: tuple, firsts: range, ray: RayConfig | None) -> Iterator[tuple[list, dict]]:
    """Each batch's outcomes and visited state-actions, in batch order, run here or on Ray."""
    if ray is None or not ray.enabled:
        batches = EvalBatches(*args)
        yield from (batches.run(first) for first in firsts)
        return
    with RayPool(ray, EvalBatches, args, "run", "evaluation batch starting at episode") as pool:
        yield from (result for _, result in pool.imap(firsts))


class EvalBatches:
    """The policy, its runner and `batch_size` envs; `run(first)` runs the batch of episodes that
    starts at episode `first` (in this process, or on a Ray worker that builds its own)."""

    def __init__(
        self, policy_cfg: PreTrainedConfig, env_cfg: EnvConfig, n_episodes: int, seed: int, batch_size: int
    ):
        policy, pre, post = load_policy(policy_cfg, "--policy.path", env_cfg=env_cfg)
        self.envs = [make_single_env(env_cfg) for _ in range(batch_size)]
        task = getattr(self.envs[0].unwrapped, "task_description", None) or env_cfg.task or ""
        self.runner = PolicyRunner(policy_cfg, policy, pre, post, env_cfg, task)
        self.noise = EpisodeNoise.for_policy(policy_cfg, batch_size)
        self.env_cfg, self.n_episodes, self.seed = env_cfg, n_episodes, seed

    def run(self, first: int) -> tuple[list[dict], dict]:
        indices = list(range(first, min(first + len(self.envs), self.n_episodes)))
        visited = {}
        outcomes = _run_lockstep(
            self.envs, self.runner, self.env_cfg, indices, self.seed, self.noise, visited
        )
        return outcomes, visited


def eval_info_layout(group: str, per_episode: list[dict], seconds: float) -> dict:
    """lerobot-eval's `per_task` / `per_group` / `overall` for one task, our fields added: every
    episode (seed, outcome, steps) under `per_episode`, and successes, Wilson interval and mean steps
    in `overall`."""
    n = len(per_episode)
    successes = sum(e["success"] for e in per_episode)
    low, high = wilson_interval(successes, n)
    rewards = [float(e["sum_reward"]) for e in per_episode]
    metrics = {
        "sum_rewards": rewards,
        "max_rewards": [float(e["max_reward"]) for e in per_episode],
        "successes": [bool(e["success"]) for e in per_episode],
        "video_paths": [],
    }
    aggregate = {
        "avg_sum_reward": float(np.mean(rewards)),
        "avg_max_reward": float(np.mean(metrics["max_rewards"])),
        "pc_success": 100.0 * successes / n,
        "n_episodes": n,
        "video_paths": [],
    }
    overall = {
        **aggregate,
        "eval_s": seconds,
        "eval_ep_s": seconds / n,
        "successes": successes,
        "wilson_95": [low, high],
        "avg_steps": float(np.mean([e["steps"] for e in per_episode])),
    }
    return {
        "per_task": [{"task_group": group, "task_id": 0, "metrics": metrics}],
        "per_group": {group: aggregate},
        "overall": overall,
        "per_episode": per_episode,
    }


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
    for i, s in zip(indices, seeds, strict=True):
        visited[i] = {}
        outcomes.append(
            {
                "episode_ix": i,
                "seed": s,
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
    """Rollouts first, info last, each by rename: an `eval_info.json` means a finished run."""
    out.mkdir(parents=True, exist_ok=True)
    with atomic_path(out / ROLLOUTS) as tmp, tmp.open("wb") as f:
        np.savez_compressed(f, **arrays)
    atomic_write(out / INFO, json.dumps(info, indent=2))


def load_rollouts(out: Path) -> dict[str, np.ndarray]:
    with np.load(Path(out) / ROLLOUTS) as data:
        return {k: data[k] for k in data.files}
