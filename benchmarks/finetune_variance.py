"""How much one fine-tune's own randomness moves success: the same data, the same base, other seeds.

    .venv/bin/python benchmarks/finetune_variance.py --stage-marker <experiment>/stages/<...>__finetune_refine.json \
        --eval-marker <experiment>/stages/<...>__eval_refine.json --seeds 103 203 --out <folder> \
        [--compare refine=<eval_info.json> more_demos=<eval_info.json>] [--json docs/results/<name>.json]

An experiment fine-tunes each condition once (`lerobot-train --seed=<training seed>`), and its paired
test counts evaluation seeds only, so the minibatch order and the diffusion noise of that one
fine-tune are part of every condition's difference. This reruns a finished fine-tune stage
(its recorded command) with other `--seed`s, each into `--out/seed<s>`, evaluates each on the stage's
own evaluation seeds (its recorded `eval` command), and prints every replicate's success and the
exact McNemar test of each pair of replicates and of each replicate against the `--compare`
evaluations: the spread of the same condition is the noise floor that a data effect of one
fine-tune per condition has to clear. Commands run forked from a warm launcher with the experiment's
fast dataset reads, as experiment stages do (`utils/launcher.py`).
"""

import argparse
import itertools
import json
import sys
from pathlib import Path

from lerobot_resample.evaluation.rollouts import INFO
from lerobot_resample.evaluation.stats import mcnemar_exact, paired_outcomes, wilson_interval
from lerobot_resample.experiment.stages import FORKED_SCRIPTS, STAGE_SETUP, stage_env
from lerobot_resample.utils.launcher import Launchers
from lerobot_resample.utils.paths import LAST_CHECKPOINT

BIN = Path(sys.executable).parent


def with_flags(argv: list[str], **flags: object) -> list[str]:
    """`argv` with each `--<flag>=` replaced by (or, if absent, given) the new value."""
    out = [a for a in argv if a.split("=", 1)[0].removeprefix("--") not in flags]
    return out + [f"--{name}={value}" for name, value in flags.items()]


def outcomes(eval_info: Path) -> dict[int, bool]:
    """{evaluation seed: success} of an `eval` output."""
    return {e["seed"]: bool(e["success"]) for e in json.loads(eval_info.read_text())["per_episode"]}


def run(launchers: Launchers, argv: list[str], log: Path) -> None:
    log.parent.mkdir(parents=True, exist_ok=True)
    code, _, _ = launchers.run([str(BIN / argv[0]), *argv[1:]], log, log)
    if code != 0:
        raise SystemExit(f"{argv[0]} exited {code}; see {log}")


def replicate(
    launchers: Launchers, train_argv: list[str], eval_argv: list[str], seed: int, out: Path
) -> Path:
    """Fine-tune with `seed` into `out/seed<seed>` and evaluate it (each step skipped if done)."""
    run_dir = out / f"seed{seed}"
    train_dir, eval_dir = run_dir / "train", run_dir / "eval"
    if not (train_dir / LAST_CHECKPOINT / "model.safetensors").is_file():
        run(launchers, with_flags(train_argv, seed=seed, output_dir=train_dir), run_dir / "train.log")
    if not (eval_dir / INFO).is_file():
        policy = train_dir / LAST_CHECKPOINT
        run(
            launchers,
            with_flags(eval_argv, **{"policy.path": policy, "output_dir": eval_dir}),
            run_dir / "eval.log",
        )
    return eval_dir / INFO


def comparison(name_a: str, a: dict, name_b: str, b: dict) -> dict:
    wins, losses, n = paired_outcomes(a, b)
    return {
        "a": name_a,
        "b": name_b,
        "wins": wins,
        "losses": losses,
        "pairs": n,
        "p": mcnemar_exact(wins, losses),
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument(
        "--stage-marker", type=Path, required=True, help="a finished fine-tune stage's record"
    )
    parser.add_argument("--eval-marker", type=Path, required=True, help="that condition's eval stage record")
    parser.add_argument("--seeds", type=int, nargs="+", required=True, help="fine-tune seeds to rerun with")
    parser.add_argument("--out", type=Path, required=True)
    parser.add_argument("--compare", nargs="*", default=[], help="name=<eval_info.json> to pair against")
    parser.add_argument("--json", type=Path, help="write the results here")
    args = parser.parse_args()
    train_stage = json.loads(args.stage_marker.read_text())
    eval_argv = json.loads(args.eval_marker.read_text())["argv"]
    recorded_seed = int(next(a for a in train_stage["argv"] if a.startswith("--seed=")).split("=", 1)[1])
    launchers = Launchers(stage_env(None), args.out / "launchers.log", FORKED_SCRIPTS, STAGE_SETUP)
    args.out.mkdir(parents=True, exist_ok=True)
    try:
        runs = {
            f"seed{s}": outcomes(replicate(launchers, train_stage["argv"], eval_argv, s, args.out))
            for s in args.seeds
        }
    finally:
        launchers.close()
    compare = {name: outcomes(Path(path)) for name, path in (c.split("=", 1) for c in args.compare)}
    rows = {}
    print(f"{'run':<24} {'success':>8} {'95 % interval':>16}")
    for name, result in {**compare, **runs}.items():
        k, n = sum(result.values()), len(result)
        lo, hi = wilson_interval(k, n)
        rows[name] = {"successes": k, "episodes": n, "interval": [lo, hi]}
        print(f"{name:<24} {k:>4}/{n:<3} [{100 * lo:5.1f}, {100 * hi:5.1f}]")
    tests = [comparison(a, runs[a], b, runs[b]) for a, b in itertools.combinations(runs, 2)]
    tests += [comparison(a, runs[a], b, compare[b]) for a in runs for b in compare]
    tests += [comparison(a, compare[a], b, compare[b]) for a, b in itertools.combinations(compare, 2)]
    for t in tests:
        print(
            f"{t['a']} vs {t['b']}: {t['wins']} / {t['losses']} of {t['pairs']} pairs, McNemar exact p = {t['p']:.3g}"
        )
    if args.json:
        record = {
            "stage": train_stage["name"],
            "recorded_seed": recorded_seed,
            "train_argv": train_stage["argv"],
            "eval_argv": eval_argv,
            "runs": rows,
            "tests": tests,
        }
        args.json.write_text(json.dumps(record, indent=2) + "\n")


if __name__ == "__main__":
    main()
