"""lerobot-resample from Python: demos, a mix, recovery rollouts and an evaluation, no command line.

    python examples/python/api_tour.py --policy <a Meta-World pretrained_model folder> --out outputs/api_tour

Every function takes the command's config (the same fields as its flags: `--dataset.root` is
`dataset.root`), checks it before any work, raises `lerobot_resample.Refusal` on bad input and
returns the command's summary. The policy must be a LeRobot checkpoint for `metaworld_state`
(4-D state, 35-D environment state, 4-D action), e.g. the quickstart's base policy.
"""

import argparse
from pathlib import Path

import lerobot_resample as r


def tour(policy: str, out: Path) -> dict:
    env = r.MetaworldStateEnvConfig(task="reach-v3", episode_length=60)

    # Scripted demos, and more of them from other seeds (the `more_demos` control's data).
    demos = r.DatasetRef("local/reach_demos", str(out / "demos"))
    more = r.DatasetRef("local/reach_more", str(out / "more"))
    for ref, seed in ((demos, 0), (more, 500)):
        dataset = r.CollectDatasetConfig(repo_id=ref.repo_id, root=ref.root, num_episodes=3)
        print(r.collect(r.CollectConfig(env=env, dataset=dataset, seed=seed)))

    # The extra demos mixed in at 20 % of the frames the policy can train on, with its own normaliser
    # stats (so that lerobot-train --policy.path fine-tunes from exactly that policy).
    mixed = r.mix(
        r.MixConfig(
            demos=demos,
            recovery=more,
            output=r.OutputRef("local/reach_mix", str(out / "mix")),
            ratio=0.2,
            count="trainable",
            order="rollout",
            policy_path=policy,
        )
    )
    print(mixed)

    # The policy's own rollouts, kept whether or not they succeed (the `naive` strategy needs no critic).
    recovery = r.augment(
        r.AugmentConfig(
            dataset=demos,
            env=env,
            output=r.OutputRef("local/reach_rollouts", str(out / "rollouts")),
            strategy="naive",
            n_episodes=2,
            require_success=False,
            policy_path=policy,
        )
    )
    print(f"augment: {recovery.kept} episodes, {recovery.frames} frames")

    # Success on fixed evaluation seeds.
    info = r.evaluate(
        r.EvalConfig(
            policy_path=policy, env=env, eval=r.EvalEpisodes(n_episodes=2), output_dir=str(out / "eval")
        )
    )
    print(f"eval: {info['overall']['successes']} / {info['overall']['n_episodes']}")
    return {"mix": mixed, "augment": recovery, "eval": info}


if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--policy", required=True, help="a metaworld_state policy checkpoint folder")
    parser.add_argument("--out", type=Path, default=Path("outputs/api_tour"))
    args = parser.parse_args()
    tour(args.policy, args.out)
