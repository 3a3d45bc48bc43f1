"""`lerobot-resample eval`: success rate of any LeRobot policy on fixed seeds, with its rollouts.

    lerobot-resample eval --policy.path=<checkpoint> --env.type=metaworld_state \
        --env.task=pick-place-v3 --eval.n_episodes=50 --output_dir=outputs/eval/base

With several tasks (LIBERO's `--env.task_ids='[0,1,2]'`) each task runs `--eval.n_episodes` on the
same seeds and the success of each is printed before the overall one. The flags are lerobot-eval's (`--eval.n_episodes`, `--eval.batch_size`, `--policy.device`, any other
`--policy.<field>` over the checkpoint's config). The episodes, their seeds and the files written are
`evaluation.rollouts`'s.
"""

import logging

from lerobot.configs import parser

from ..configs.evaluate import EvalConfig
from ..pipeline.evaluate import evaluate
from .common import refuse_or_exit, validate_or_exit


@parser.wrap()
def eval_main(cfg: EvalConfig) -> dict:
    policy_cfg = validate_or_exit(cfg)
    # A refusal on a Ray worker is one line (exit 2); a worker's bug keeps its traceback (`WorkerFailed`).
    info = refuse_or_exit(evaluate, cfg, policy_cfg)
    agg = info["overall"]
    logging.info("eval: %d/%d successes", agg["successes"], agg["n_episodes"])
    if len(info["per_task"]) > 1:
        for task in info["per_task"]:
            print(
                f"task {task['task_id']}: {_success_text(task['successes'], len(task['metrics']['successes']), task)}"
            )
    print(
        f"success {_success_text(agg['successes'], agg['n_episodes'], agg)}, {agg['eval_s']:.0f} s -> {cfg.output_dir}"
    )
    return info


def _success_text(successes: int, n: int, counts: dict) -> str:
    low, high = counts["wilson_95"]
    return f"{100 * successes / n:.1f} % ({successes}/{n}), 95 % Wilson [{100 * low:.1f}, {100 * high:.1f}]"
