"""Success rate of a LeRobot policy on fixed seeds, and the state-actions it visited.

Episode `i` resets with `seed + i` and seeds torch with it too, so two policies are compared on
the same starts (paired, episode by episode) and a rerun gives the same numbers. The default
seed (1_000_000) is disjoint from `collect`'s (0, ...) and `augment`'s (100_000, ...). Writes
`eval_info.json` (LeRobot's `per_episode` / `aggregated` layout plus a 95 % Wilson interval)
and `rollouts.npz`, the state-action pairs the policy visited, for the MMD of the paper's eq. 1.

The policy runs through `PolicyRunner` (its own processors and the env's, like lerobot-eval),
in one process with no video: about half lerobot-eval's time per step on a CPU.
"""

import json
import time
from pathlib import Path

import numpy as np
import torch
from lerobot.configs.policies import PreTrainedConfig
from lerobot.envs.configs import EnvConfig
from lerobot.policies.factory import make_policy, make_pre_post_processors
from lerobot.utils.constants import ACTION
from tqdm import tqdm

from ..algorithm.policy_runner import PolicyRunner
from ..datasets.frames import flatten_observation
from ..envs import make_single_env
from ..utils.files import atomic_path, atomic_write
from .stats import wilson_interval

EVAL_SEED = 1_000_000
INFO, ROLLOUTS = "eval_info.json", "rollouts.npz"


def evaluate_policy(
    policy_cfg: PreTrainedConfig, env_cfg: EnvConfig, n_episodes: int, seed: int, output_dir: Path
) -> dict:
    """Run `n_episodes` episodes, write `eval_info.json` and `rollouts.npz` to `output_dir`.

    Args:
        policy_cfg: the checkpoint's config, with `pretrained_path` and `device` set.
        env_cfg: the env to evaluate in.
        n_episodes: episodes to run; episode `i` resets with `seed + i`.
        seed: the first episode's seed.
        output_dir: where the two files go (created if needed).

    Returns:
        The content of `eval_info.json`.
    """
    policy = make_policy(policy_cfg, env_cfg=env_cfg)
    policy.eval()
    pre, post = make_pre_post_processors(policy_cfg, pretrained_path=str(policy_cfg.pretrained_path))
    env = make_single_env(env_cfg)
    task = getattr(env.unwrapped, "task_description", None) or env_cfg.task or ""
    runner = PolicyRunner(policy_cfg, policy, pre, post, env_cfg, task, np.ones(env.action_space.shape[0]))
    per_episode, visited = [], {}
    start = time.perf_counter()
    for i in tqdm(range(n_episodes), desc="eval", unit="episode"):
        per_episode.append(_run_episode(env, runner, env_cfg, i, seed + i, visited))
    successes = sum(e["success"] for e in per_episode)
    low, high = wilson_interval(successes, n_episodes)
    info = {
        "policy_path": str(policy_cfg.pretrained_path),
        "env": {"type": env_cfg.type, "task": env_cfg.task},
        "per_episode": per_episode,
        "aggregated": {
            "pc_success": 100.0 * successes / n_episodes,
            "successes": successes,
            "n_episodes": n_episodes,
            "wilson_95": [low, high],
            "avg_steps": float(np.mean([e["steps"] for e in per_episode])),
            "eval_s": time.perf_counter() - start,
        },
    }
    _write(Path(output_dir), info, {k: np.stack(v) for k, v in visited.items()})
    return info


def _run_episode(env, runner: PolicyRunner, env_cfg: EnvConfig, index: int, seed: int, visited: dict) -> dict:
    torch.manual_seed(seed)
    runner.reset()
    raw_obs, info = env.reset(seed=seed)
    total_reward, steps, done = 0.0, 0, False
    while not done:
        runner.observe(raw_obs)
        action = runner.act()
        _record(visited, env_cfg, raw_obs, action, index)
        raw_obs, reward, terminated, truncated, info = env.step(action)
        total_reward += reward
        steps += 1
        done = terminated or truncated
    return {
        "episode_ix": index,
        "seed": seed,
        "success": bool(info.get("is_success", False)),
        "sum_reward": total_reward,
        "steps": steps,
    }


def _record(visited: dict, env_cfg: EnvConfig, raw_obs: dict, action: np.ndarray, episode: int) -> None:
    """State-action pairs under LeRobot keys, so they compare directly with dataset columns."""
    for raw_key, value in flatten_observation(raw_obs).items():
        value = np.asarray(value)
        if raw_key in env_cfg.features_map and value.ndim == 1:
            visited.setdefault(env_cfg.features_map[raw_key], []).append(value.astype(np.float32))
    visited.setdefault(ACTION, []).append(np.asarray(action, dtype=np.float32))
    visited.setdefault("episode_index", []).append(np.int64(episode))


def _write(out: Path, info: dict, arrays: dict[str, np.ndarray]) -> None:
    """Rollouts first, info last, each by rename: an `eval_info.json` means a finished run."""
    out.mkdir(parents=True, exist_ok=True)
    with atomic_path(out / ROLLOUTS) as tmp, tmp.open("wb") as f:
        np.savez_compressed(f, **arrays)
    atomic_write(out / INFO, json.dumps(info, indent=2))


def load_rollouts(out: Path) -> dict[str, np.ndarray]:
    with np.load(Path(out) / ROLLOUTS) as data:
        return {k: data[k] for k in data.files}
