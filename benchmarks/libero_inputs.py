"""Offline inputs for the LIBERO benchmarks: demos, a small image diffusion policy and a critic.

    MUJOCO_GL=egl .venv/bin/python benchmarks/libero_inputs.py --out outputs/libero_bench [--size 128]

No LIBERO data or policy comes without the Hub, and LIBERO has no scripted expert, so the demos
are a scripted sweep over the table (recorded in the layout of LeRobot's LIBERO datasets) and the
policy and critic are trained for a few steps: what they cost per call is what a benchmark needs,
not what they do. Prints the three `augment_overhead.py` flags that point at them.
"""

import argparse
import os
import subprocess
import sys
from pathlib import Path

os.environ.setdefault("MUJOCO_GL", "egl")
os.environ.setdefault("HF_HUB_OFFLINE", "1")

import numpy as np  # noqa: E402
from lerobot.datasets import LeRobotDataset  # noqa: E402
from lerobot.envs.configs import LiberoEnv  # noqa: E402

from lerobot_resample.datasets.frames import dataset_features_for_env, make_frame  # noqa: E402
from lerobot_resample.envs import make_single_env  # noqa: E402

BIN = Path(sys.executable).parent


def sweep(t: int, episode: int) -> np.ndarray:
    phase = t / 4 + episode
    return np.array(
        [0.4 * np.sin(phase), 0.4 * np.cos(phase), -0.3, 0, 0, 0, -1 if t < 10 else 1], np.float32
    )


def record_demos(env_cfg: LiberoEnv, root: Path, episodes: int, length: int) -> None:
    env = make_single_env(env_cfg)
    dataset = LeRobotDataset.create(
        "local/libero_bench", fps=env_cfg.fps, features=dataset_features_for_env(env_cfg), root=root
    )
    for episode in range(episodes):
        obs, _ = env.reset(seed=episode)
        for t in range(length):
            action = sweep(t, episode)
            next_obs, reward, terminated, truncated, info = env.step(action)
            done = terminated or truncated
            task = env.unwrapped.task_description
            dataset.add_frame(make_frame(env_cfg, obs, action, reward, done, bool(info["is_success"]), task))
            obs = next_obs
        dataset.save_episode()
    dataset.finalize()
    env.close()


def run(*args: str) -> None:
    subprocess.run([str(BIN / args[0]), *args[1:]], check=True)


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--out", type=Path, required=True)
    parser.add_argument("--task_id", type=int, default=0)
    parser.add_argument("--size", type=int, default=128)
    parser.add_argument("--episodes", type=int, default=2)
    parser.add_argument("--length", type=int, default=40)
    # LeRobot's diffusion defaults (the paper's base policy on LIBERO), sampled with 10 DDIM steps.
    parser.add_argument("--down_dims", default="[512,1024,2048]")
    parser.add_argument("--inference_steps", type=int, default=10)
    args = parser.parse_args()
    env_cfg = LiberoEnv(
        task="libero_spatial",
        task_ids=[args.task_id],
        observation_height=args.size,
        observation_width=args.size,
    )
    demos, policy_dir, critic_dir = args.out / "demos", args.out / "policy", args.out / "critic"
    record_demos(env_cfg, demos, args.episodes, args.length)
    dataset = ["--dataset.repo_id=local/libero_bench", f"--dataset.root={demos}"]
    crop = int(args.size * 0.9)
    run(
        "lerobot-train",
        *dataset,
        "--policy.type=diffusion",
        "--policy.n_action_steps=8",
        f"--policy.down_dims={args.down_dims}",
        "--policy.noise_scheduler_type=DDIM",
        f"--policy.num_inference_steps={args.inference_steps}",
        f"--policy.crop_shape=[{crop},{crop}]",
        "--policy.pretrained_backbone_weights=null",
        "--policy.device=cpu",
        "--policy.push_to_hub=false",
        "--batch_size=4",
        "--steps=2",
        "--save_freq=2",
        "--num_workers=0",
        "--wandb.enable=false",
        f"--output_dir={policy_dir}",
    )
    policy = policy_dir / "checkpoints" / "last" / "pretrained_model"
    run(
        "lerobot-resample",
        "train-critic",
        *dataset,
        f"--policy.path={policy}",
        f"--output_dir={critic_dir}",
        "--steps=20",
        "--holdout_episodes=1",
        f"--cache_dir={args.out / 'cache'}",
    )
    critic = critic_dir / "checkpoints" / "last" / "pretrained_model"
    print(f"--dataset-root {demos} --repo-id local/libero_bench --policy {policy} --critic {critic}")


if __name__ == "__main__":
    main()
