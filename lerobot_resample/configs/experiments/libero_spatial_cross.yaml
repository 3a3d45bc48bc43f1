# The paper's cross-task experiment (Fig. 3) on LIBERO-Spatial: recovery data generated on tasks
# {2, 4, 5, 8} only, mixed with the whole suite's demos, and every condition evaluated on the six
# other tasks, against refine (the demos alone, same fine-tuning) on the same tasks. Otherwise as
# libero_spatial.yaml, in a folder of its own (its augment, mixes and evaluations are other ones);
# to reuse that run's base policy instead of training one, add
# --base_checkpoint=outputs/experiments/libero_spatial/libero_spatial/seed0/base/checkpoints/last/pretrained_model
#   lerobot-resample experiment --config_path=libero_spatial_cross --device=cuda --ray.num_workers=16
# Not run here (2 CPU cores): tests/test_libero.py runs a cross-task mix at test sizes.
name: libero_spatial_cross
output_dir: outputs/experiments/libero_spatial_cross
env_type: libero
tasks: [libero_spatial]
task_ids: [2, 4, 5, 8]
recovery_tasks: [2, 4, 5, 8]
eval_task_ids: [0, 1, 3, 6, 7, 9]
env_args: ["--env.observation_height=256", "--env.observation_width=256"]
episode_length: 280
seeds: [0]
demos_dataset: {repo_id: lerobot/libero_spatial_image, root: outputs/datasets/libero_spatial_image}
base_policy: ["--policy.type=diffusion", "--policy.horizon=16", "--policy.n_action_steps=8",
              "--policy.noise_scheduler_type=DDIM", "--policy.num_inference_steps=10",
              "--policy.crop_shape=[224,224]"]
batch_size: 64
base_steps: 50000
critic_steps: 10000
critic_args: ["--critic.optimizer_lr=1e-4", "--batch_size=256"]
augment_episodes: 80  # 20 source rollouts a source task
augment_args: ["--score=rank", "--exploratory_frames=drop"]
conditions: [base, refine, resample]
ratio: 0.2
fair_mixes: true
finetune_steps: 50000
eval_episodes: 50
eval_batch_size: 10
critic_after: false
