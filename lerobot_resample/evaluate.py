"""`lerobot-resample eval`: success rate of any LeRobot policy on fixed seeds, with its rollouts.

    lerobot-resample eval --policy.path=<checkpoint> --env.type=metaworld_state \
        --env.task=pick-place-v3 --n_episodes=50 --output_dir=outputs/eval/base

Episode `i` resets with `seed + i` and seeds torch with it too, so two policies are compared on
the same starts and a rerun gives the same numbers. The default seed (1_000_000) is disjoint
from `collect`'s (0, ...) and `augment`'s (100_000, ...). Writes `eval_info.json` (LeRobot's
`per_episode` / `aggregated` layout plus a 95 % Wilson interval) and `rollouts.npz`, the
state-action pairs the policy visited, for the MMD of the paper's eq. 1.

The policy runs through `PolicyRunner` (its own processors and the env's, like lerobot-eval),
in one process with no video: about half lerobot-eval's time per step on a CPU.
"""

import json
import logging
import os
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import torch
from lerobot.configs import parser
from lerobot.configs.policies import PreTrainedConfig
from lerobot.envs.configs import EnvConfig
from lerobot.policies.factory import make_policy, make_pre_post_processors
from lerobot.utils.constants import ACTION
from tqdm import tqdm

from .augment import check_policy_fits_env
from .cli import validate_or_exit
from .dataset_io import flatten_observation
from .envs import MetaworldStateEnvConfig, make_single_env
from .policy_runner import PolicyRunner
from .stats import wilson_interval

EVAL_SEED = 1_000_000
INFO, ROLLOUTS = "eval_info.json", "rollouts.npz"


@dataclass
class EvalConfig:
    env: EnvConfig = field(default_factory=MetaworldStateEnvConfig)
    n_episodes: int = 50
    seed: int = EVAL_SEED
    output_dir: str = "outputs/eval"
    device: str = "cpu"
    overwrite: bool = False
    # Filled from --policy.path.
    policy_path: str | None = None

    def __post_init__(self):
        self.policy_path = parser.get_path_arg("policy") or self.policy_path

    @classmethod
    def __get_path_fields__(cls) -> list[str]:
        return ["policy"]

    def validate(self) -> PreTrainedConfig:
        if self.n_episodes < 1:
            raise ValueError(f"--n_episodes must be >= 1, got {self.n_episodes}.")
        if not self.policy_path or not Path(self.policy_path, "config.json").is_file():
            raise ValueError(f"--policy.path={self.policy_path} is not a policy checkpoint (no config.json).")
        if Path(self.output_dir, INFO).exists() and not self.overwrite:
            raise ValueError(f"--output_dir={self.output_dir} already holds an evaluation: pass --overwrite=true "
                             "or choose another folder.")
        policy_cfg = PreTrainedConfig.from_pretrained(self.policy_path)
        check_policy_fits_env(policy_cfg, self.env, self.policy_path)
        policy_cfg.device = self.device
        policy_cfg.pretrained_path = Path(self.policy_path)  # make_policy loads weights only when this is set
        return policy_cfg


def evaluate(cfg: EvalConfig, policy_cfg: PreTrainedConfig | None = None) -> dict:
    """Runs the episodes, writes `eval_info.json` and `rollouts.npz`, returns the info dict."""
    policy_cfg = policy_cfg or cfg.validate()
    policy = make_policy(policy_cfg, env_cfg=cfg.env)
    policy.eval()
    pre, post = make_pre_post_processors(policy_cfg, pretrained_path=cfg.policy_path)
    env = make_single_env(cfg.env)
    task = getattr(env.unwrapped, "task_description", None) or cfg.env.task or ""
    action_dim = env.action_space.shape[0]
    runner = PolicyRunner(policy_cfg, policy, pre, post, cfg.env, task, np.ones(action_dim))
    per_episode, visited = [], {}
    start = time.perf_counter()
    for i in tqdm(range(cfg.n_episodes), desc="eval", unit="episode"):
        seed = cfg.seed + i
        torch.manual_seed(seed)
        runner.reset()
        raw_obs, info = env.reset(seed=seed)
        total_reward, steps, done = 0.0, 0, False
        while not done:
            runner.observe(raw_obs)
            action = runner.act()
            _record(visited, cfg.env, raw_obs, action, i)
            raw_obs, reward, terminated, truncated, info = env.step(action)
            total_reward += reward
            steps += 1
            done = terminated or truncated
        per_episode.append({"episode_ix": i, "seed": seed, "success": bool(info.get("is_success", False)),
                            "sum_reward": total_reward, "steps": steps})
    successes = sum(e["success"] for e in per_episode)
    low, high = wilson_interval(successes, cfg.n_episodes)
    info = {
        "policy_path": str(cfg.policy_path), "env": {"type": cfg.env.type, "task": cfg.env.task},
        "per_episode": per_episode,
        "aggregated": {"pc_success": 100.0 * successes / cfg.n_episodes, "successes": successes,
                       "n_episodes": cfg.n_episodes, "wilson_95": [low, high],
                       "avg_steps": float(np.mean([e["steps"] for e in per_episode])),
                       "eval_s": time.perf_counter() - start},
    }
    _write(Path(cfg.output_dir), info, {k: np.stack(v) for k, v in visited.items()})
    return info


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
    tmp = out / f".{ROLLOUTS}.tmp.npz"
    np.savez_compressed(tmp, **arrays)
    os.replace(tmp, out / ROLLOUTS)
    tmp = out / f".{INFO}.tmp"
    tmp.write_text(json.dumps(info, indent=2))
    os.replace(tmp, out / INFO)


def load_rollouts(out: Path) -> dict[str, np.ndarray]:
    with np.load(Path(out) / ROLLOUTS) as data:
        return {k: data[k] for k in data.files}


@parser.wrap()
def eval_main(cfg: EvalConfig) -> dict:
    policy_cfg = validate_or_exit(cfg)
    info = evaluate(cfg, policy_cfg)
    agg = info["aggregated"]
    low, high = agg["wilson_95"]
    logging.info("eval: %d/%d successes", agg["successes"], agg["n_episodes"])
    print(f"success {agg['pc_success']:.1f} % ({agg['successes']}/{agg['n_episodes']}), 95 % Wilson "
          f"[{100 * low:.1f}, {100 * high:.1f}], {agg['eval_s']:.0f} s -> {cfg.output_dir}")
    return info
