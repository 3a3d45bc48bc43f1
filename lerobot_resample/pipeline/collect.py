"""Scripted demonstrations as a LeRobotDataset v3.

Episode attempt `i` runs the env's scripted expert from `reset(seed=seed + i)` with Gaussian
action noise drawn from `default_rng(seed + i)`, stops at the first success or the time limit,
and is kept only if it succeeded. Seeds of kept and rejected attempts are recorded in
`meta/resample_collect.json`.
"""

import logging
import shutil
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from lerobot.datasets import LeRobotDataset
from lerobot.envs.configs import EnvConfig
from tqdm import tqdm

from ..configs.collect import CollectConfig
from ..datasets import outputs
from ..datasets.frames import dataset_features_for_env, make_frame
from ..datasets.outputs import COLLECT_SIDECAR
from ..envs import env_record, make_single_env
from ..envs.experts import make_scripted_expert
from ..errors import NothingKept
from ..utils.locks import OutputLock


@dataclass
class CollectSummary:
    root: str
    attempted: int
    kept: int
    frames: int
    seconds: float

    def __str__(self) -> str:
        return (
            f"collect: {self.kept} episodes kept of {self.attempted} attempted, "
            f"{self.frames} frames, {self.seconds:.1f} s -> {self.root}"
        )


def run_expert_episode(env, env_cfg: EnvConfig, expert, seed: int, noise_std: float):
    """One noisy expert episode; returns its frames and whether it reached success."""
    rng = np.random.default_rng(seed)
    low, high = env.action_space.low, env.action_space.high
    task = env.unwrapped.task_description
    obs, _ = env.reset(seed=seed)
    frames = []
    while True:
        action = np.clip(expert(obs) + rng.normal(0.0, noise_std, size=low.shape), low, high)
        next_obs, reward, terminated, truncated, info = env.step(action.astype(np.float32))
        success = bool(info["is_success"])
        done = terminated or truncated
        frames.append(make_frame(env_cfg, obs, action, reward, done, success, task))
        if success or done:
            return frames, success
        obs = next_obs


def collect(cfg: CollectConfig) -> CollectSummary:
    """Collect successful scripted-expert episodes into a LeRobotDataset at `cfg.root`.

    Args:
        cfg: the settings; checked here before any episode runs.

    Returns:
        What was attempted and kept. With `--resume=true` on a dataset that already holds the
        episodes asked for, nothing runs and the summary describes that dataset.

    Raises:
        Refusal: bad settings (naming the flag), another run is writing the output, or the
            disk filled up (the staging folder is removed).
        RuntimeError: no attempt succeeded; nothing is written.
    """
    cfg.validate()
    with OutputLock(cfg.root, "--dataset.root"):
        cfg.check_output()  # another run may have written it since
        return _collect(cfg)


def _collect(cfg: CollectConfig) -> CollectSummary:
    start = time.perf_counter()
    root = cfg.root
    resuming = cfg.resume and outputs.is_dataset(root)
    if resuming:
        done = outputs.read_sidecar(root, COLLECT_SIDECAR)
        if len(done["episodes"]) >= cfg.dataset.num_episodes:
            logging.info("%s already holds %d episodes: nothing to collect.", root, len(done["episodes"]))
            return _summary(root, done, time.perf_counter() - start)
    stage = outputs.prepare_staging(root)
    with outputs.removed_if_disk_fills(root, "--dataset.root", stage):
        return _collect_into(cfg, stage, resuming, start)


def _collect_into(cfg: CollectConfig, stage: Path, resuming: bool, start: float) -> CollectSummary:
    root = cfg.root
    dataset, record = _open_dataset(cfg, stage, resuming)
    attempted = _collect_episodes(cfg, dataset, record)
    dataset.finalize()
    kept = len(record["episodes"])
    if kept < cfg.dataset.num_episodes:
        logging.warning(
            "Only %d of %d episodes succeeded in %d attempts: lower --noise_std, raise "
            "--max_attempts, or rerun with --resume=true to add more.",
            kept,
            cfg.dataset.num_episodes,
            attempted,
        )
    if kept == 0:
        shutil.rmtree(stage)
        raise NothingKept(f"No successful episode in {attempted} attempts; nothing was written.")
    outputs.write_sidecar(stage, COLLECT_SIDECAR, record)
    outputs.commit_staged(stage, root)
    return _summary(root, record, time.perf_counter() - start)


def _summary(root: Path, record: dict, seconds: float) -> CollectSummary:
    kept = len(record["episodes"])
    frames = sum(e["length"] for e in record["episodes"])
    return CollectSummary(str(root), kept + len(record["rejected_seeds"]), kept, frames, seconds)


def _open_dataset(cfg: CollectConfig, stage: Path, resuming: bool) -> tuple[LeRobotDataset, dict]:
    """The dataset being written in `stage` (a copy of the output when resuming) and its record."""
    if resuming:
        outputs.copy_dataset(cfg.root, stage, "--dataset.root")
        dataset = LeRobotDataset.resume(cfg.dataset.repo_id, root=stage)
        return dataset, outputs.read_sidecar(cfg.root, COLLECT_SIDECAR)
    dataset = LeRobotDataset.create(
        cfg.dataset.repo_id,
        fps=cfg.env.fps,
        features=dataset_features_for_env(cfg.env, use_videos=cfg.dataset.video),
        root=stage,
        robot_type=getattr(cfg.env, "robot_type", cfg.env.type),
        use_videos=cfg.dataset.video,
    )
    record = {
        "env": env_record(cfg.env),
        "noise_std": cfg.noise_std,
        "seed": cfg.seed,
        "episodes": [],
        "rejected_seeds": [],
    }
    return dataset, record


def _collect_episodes(cfg: CollectConfig, dataset: LeRobotDataset, record: dict) -> int:
    """Attempt episodes on the next unused seeds until enough succeeded or the attempts run out;
    successes go into `dataset`, every seed into `record`. Returns the attempts made in total."""
    env = make_single_env(cfg.env)
    expert = make_scripted_expert(cfg.env)
    max_attempts = cfg.max_attempts or 5 * cfg.dataset.num_episodes
    kept = len(record["episodes"])
    attempted = kept + len(record["rejected_seeds"])
    used = [e["seed"] for e in record["episodes"]] + record["rejected_seeds"]
    next_seed = max(used, default=cfg.seed - 1) + 1
    with tqdm(total=cfg.dataset.num_episodes, initial=kept, desc="collect", unit="episode") as bar:
        while kept < cfg.dataset.num_episodes and attempted < max_attempts:
            seed, next_seed, attempted = next_seed, next_seed + 1, attempted + 1
            frames, success = run_expert_episode(env, cfg.env, expert, seed, cfg.noise_std)
            if success:
                for frame in frames:
                    dataset.add_frame(frame)
                dataset.save_episode()
                record["episodes"].append({"episode_index": kept, "seed": seed, "length": len(frames)})
                kept += 1
                bar.update(1)
            else:
                record["rejected_seeds"].append(seed)
            bar.set_postfix(attempted=attempted)
    env.close()
    return attempted
