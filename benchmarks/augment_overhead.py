"""What `augment` costs per env step and per trigger, measured side by side in one run.

    .venv/bin/python benchmarks/augment_overhead.py --dataset-root outputs/acc/demos \
        --policy outputs/acc/diffusion/checkpoints/last/pretrained_model \
        --critic outputs/acc/critic/checkpoints/last/pretrained_model --rollouts 5

On LIBERO (inputs from `benchmarks/libero_inputs.py`, which prints these flags):

    MUJOCO_GL=egl .venv/bin/python benchmarks/augment_overhead.py --env-type libero --size 128 \
        --dataset-root ... --repo-id local/libero_bench --policy ... --critic ... --rollouts 1

1. Wall time per executed env step: `augment`'s rollouts (main path, K candidates, recovery,
   continuation; every step counted) vs LeRobot's own `lerobot_eval.rollout` of the same policy
   and env on the same seeds. Goal: ratio <= 1.15.
2. The candidate phase at the same trigger states with K=8 vs K=1 (lockstep branches, batched
   policy calls). Goal: K=8 / K=1 <= 2.
3. Where `augment`'s time goes: policy, env, critic, snapshot/restore, writing; and per trigger,
   the env steps and seconds of each.
"""

import argparse
import os
import time

os.environ.setdefault("HF_HUB_OFFLINE", "1")

import numpy as np  # noqa: E402
import torch  # noqa: E402
from lerobot.envs.configs import LiberoEnv  # noqa: E402
from lerobot.envs.factory import make_env_pre_post_processors  # noqa: E402
from lerobot.scripts.lerobot_eval import rollout  # noqa: E402

from lerobot_resample.algorithm.exploration import Explorer
from lerobot_resample.configs.augment import AugmentConfig  # noqa: E402
from lerobot_resample.datasets.outputs import DatasetRef, OutputRef  # noqa: E402
from lerobot_resample.envs import MetaworldStateEnvConfig  # noqa: E402
from lerobot_resample.pipeline.augment import load_context
from lerobot_resample.utils.timing import Timers  # noqa: E402


def plain_rollouts(cfg: AugmentConfig, ctx, seeds: list[int]) -> tuple[float, int]:
    """LeRobot's eval rollout, one env, the same policy and processors."""
    vec = next(iter(next(iter(cfg.env.create_envs(n_envs=1).values())).values()))
    runner = ctx.runner
    env_pre, env_post = make_env_pre_post_processors(env_cfg=cfg.env, policy_cfg=runner.cfg)
    seconds, steps = 0.0, 0
    for seed in seeds:
        torch.manual_seed(seed)
        start = time.perf_counter()
        out = rollout(vec, runner.policy, env_pre, env_post, runner.pre, runner.post, seeds=[seed])
        seconds += time.perf_counter() - start
        done = out["done"][0].numpy()
        steps += int(np.argmax(done) + 1) if done.any() else len(done)
    vec.close()
    return seconds, steps


def candidate_phase_seconds(
    explorer: Explorer, seeds: list[int], k: int, repeats: int = 3
) -> tuple[float, float]:
    """Mean time of (sampling K chunks, sampling them and running the K lockstep branches), at the
    state each seed reaches after 40 policy steps (the same states for every K)."""
    cfg, ctx, brancher = explorer.cfg, explorer.ctx, explorer.brancher
    sampling, total, count = 0.0, 0.0, 0
    for seed in seeds:
        ctx.runner.reset()
        raw_obs, _ = ctx.env.reset(seed=seed)
        for _ in range(40):
            obs = brancher.observe(raw_obs)
            step, raw_obs = brancher.step(raw_obs, obs)
            if step.done:
                break
        obs = brancher.observe(raw_obs)
        trigger = brancher.snapshot()
        cfg.num_candidates = k
        rng = np.random.default_rng(seed)
        for _ in range(repeats):
            start = time.perf_counter()
            first = explorer._first_actions(rng)
            sampled = time.perf_counter()
            brancher.run_candidates(trigger, raw_obs, obs, first, cfg.horizon)
            brancher.restore(*trigger)
            sampling += sampled - start
            total += time.perf_counter() - start
            count += 1
    return sampling / count, total / count


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--dataset-root", required=True)
    parser.add_argument("--repo-id", default="local/pick_place")
    parser.add_argument("--policy", required=True)
    parser.add_argument("--critic", required=True)
    parser.add_argument("--env-type", choices=["metaworld_state", "libero"], default="metaworld_state")
    parser.add_argument("--task", default=None, help="pick-place-v3 / libero_spatial by default")
    parser.add_argument("--task-id", type=int, default=0, help="LIBERO task id")
    parser.add_argument("--size", type=int, default=128, help="LIBERO camera size")
    parser.add_argument("--episode-length", type=int, default=100, help="LIBERO episode length")
    parser.add_argument("--rollouts", type=int, default=5)
    args = parser.parse_args()

    if args.env_type == "libero":
        env_cfg = LiberoEnv(
            task=args.task or "libero_spatial",
            task_ids=[args.task_id],
            observation_height=args.size,
            observation_width=args.size,
            episode_length=args.episode_length,
        )
    else:
        env_cfg = MetaworldStateEnvConfig(task=args.task or "pick-place-v3")
    cfg = AugmentConfig(
        dataset=DatasetRef(args.repo_id, args.dataset_root),
        env=env_cfg,
        output=OutputRef("local/benchmark", "/nonexistent/benchmark"),
        policy_path=args.policy,
        critic_path=args.critic,
    )
    ctx = load_context(cfg, cfg.validate())
    explorer = Explorer(cfg.exploration(ctx.runner.cfg), ctx)
    seeds = [cfg.seed + i for i in range(args.rollouts)]

    plain_s, plain_steps = plain_rollouts(cfg, ctx, seeds)
    timers, aug_s, aug_steps, kept, triggers, main_steps = Timers(), 0.0, 0, 0, 0, 0
    for i in range(args.rollouts):
        start = time.perf_counter()
        record, _ = explorer.rollout(i)
        aug_s += time.perf_counter() - start
        aug_steps += record["env_steps"]
        kept += len(record["episodes"])
        triggers += record["triggers"]
        main_steps += record["rollout_steps"]
        timers.add(record["seconds"])
    k = cfg.num_candidates  # the candidate phase below sets it to 8, then 1
    k8 = candidate_phase_seconds(explorer, seeds, 8)
    k1 = candidate_phase_seconds(explorer, seeds, 1)

    plain_ms, aug_ms = 1e3 * plain_s / plain_steps, 1e3 * aug_s / aug_steps
    print(
        f"policy {ctx.runner.cfg.type}, env {cfg.env.type}/{cfg.env.task}, {args.rollouts} rollouts, "
        f"torch threads {torch.get_num_threads()}"
    )
    print(f"plain LeRobot rollout   {plain_steps:6d} env steps  {plain_ms:7.2f} ms/step")
    print(
        f"augment (K={8}, H_e={cfg.exploratory_steps}, H={cfg.horizon})  {aug_steps:6d} env steps  "
        f"{aug_ms:7.2f} ms/step  ({kept} kept)"
    )
    print(f"  ratio augment / plain per env step  {aug_ms / plain_ms:.2f}   (goal <= 1.15)")
    print(
        f"K chunks from one batched call  K=8 {k8[0] * 1e3:7.1f} ms   K=1 {k1[0] * 1e3:7.1f} ms   "
        f"ratio {k8[0] / k1[0]:.2f}   (goal <= 2)"
    )
    print(
        f"whole candidate phase (sampling + K x H lockstep steps)  K=8 {k8[1] * 1e3:7.1f} ms   "
        f"K=1 {k1[1] * 1e3:7.1f} ms   ratio {k8[1] / k1[1]:.2f}"
    )
    breakdown = ", ".join(f"{name} {100 * s / aug_s:.1f}%" for name, s in sorted(timers.seconds.items()))
    print(f"augment time: {breakdown}, other {100 * (1 - sum(timers.seconds.values()) / aug_s):.1f}%")
    if triggers:
        # The main path costs what a plain rollout does; the rest is what the triggers added.
        branch_steps = aug_steps - main_steps
        branch_s = aug_s - main_steps * plain_s / plain_steps
        print(
            f"per trigger ({triggers} triggers, K={k}, {cfg.validity_checks} validity checks): "
            f"{branch_steps / triggers:.0f} env steps, {branch_s / triggers:.1f} s beyond the main path "
            f"(the main path's steps at the plain rollout's rate)"
        )


if __name__ == "__main__":
    main()
