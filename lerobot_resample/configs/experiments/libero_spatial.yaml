# The paper's LIBERO setting (Table III) on LIBERO-Spatial, at the paper's sizes, for a machine with
# a GPU: one diffusion policy for the suite's ten tasks, a coverage critic per task, one `augment`
# over the ten tasks (source rollout i in task i mod 10), every condition fine-tuned from the base
# and evaluated on 50 episodes of each task (evaluation seed s starts from init state s mod 50, so
# seeds 1 000 000-1 000 049 are the task's 50 init states, the same in every condition).
# Needs LIBERO (`pip install -e ".[libero-offline]"`) and LeRobot's LIBERO-Spatial demos on disk
# (downloaded once on a connected machine; docs/libero.md), at the path below or given with
# --demos_dataset.root. Run on the GPU:
#   lerobot-resample experiment --config_path=libero_spatial --device=cuda --ray.num_workers=16
# Not run here (2 CPU cores): tests/test_libero.py runs the same stages at test sizes.
name: libero_spatial
output_dir: outputs/experiments/libero_spatial
env_type: libero
tasks: [libero_spatial]
task_ids: [0, 1, 2, 3, 4, 5, 6, 7, 8, 9]
env_args: ["--env.observation_height=256", "--env.observation_width=256"]
episode_length: 280  # LeRobot's LIBERO-Spatial limit (its longest demo has 193 steps)
seeds: [0]
demos_dataset: {repo_id: lerobot/libero_spatial_image, root: outputs/datasets/libero_spatial_image}
# The paper's Diffusion Policy schedule: 50 epochs at batch 64 (steps = 50 x demo frames / 64:
# set base_steps and finetune_steps from your dataset's frame count), AdamW, cosine from 1e-4.
base_policy: ["--policy.type=diffusion", "--policy.horizon=16", "--policy.n_action_steps=8",
              "--policy.noise_scheduler_type=DDIM", "--policy.num_inference_steps=10",
              "--policy.crop_shape=[224,224]"]
batch_size: 64
base_steps: 50000
# The paper's coverage function: per task, batch 256, learning rate 1e-4.
critic_steps: 10000
critic_args: ["--critic.optimizer_lr=1e-4", "--batch_size=256"]
augment_episodes: 200  # 20 source rollouts a task; augment stops at the frame budget
augment_args: ["--score=rank", "--exploratory_frames=drop"]
variants:
  nocritic: {augment_args: ["--selection=random"]}
ratio: 0.2
fair_mixes: true
finetune_steps: 50000
eval_episodes: 50
eval_batch_size: 10
critic_after: false
