"""Soak: many writers at once, random `kill -9`s, and afterwards every output absent or whole.

    .venv/bin/python benchmarks/soak.py [--rounds 3] [--writers 4] [--workdir /tmp/soak]
        [--task reach-v3] [--kinds collect,augment,mix,eval] [--kill_within 150] [--policy_path CKPT]

Every output-writing command is soaked: `collect`, `augment --strategy=naive`, `mix` and `eval`.
Each round starts `--writers` runs of every kind at once (half on one shared output per kind, half
on outputs of their own), kills a random share of all of them with SIGKILL at random moments, and
waits for the rest. Then every output must be absent or whole: a dataset loads with LeRobot and
holds data files byte-identical to one uninterrupted run of the same command; an evaluation holds
the same episodes (seeds, outcomes, steps) and the same rollout arrays. The absent ones are run
again and must then be identical too. Prints one summary line per round and the totals, for all
kinds and for each: runs, killed, refused (another writer held the output, or had finished it),
failed, outputs checked, identical, absent, broken. Kills should fall while the runs write, not
only while they start: `--kill_within` about as long as a round's runs take with everything at once.

Before the rounds, a trust case: a hostile checkpoint (a processor step naming `os.system`), a hostile
dataset (a link out of it) and a planted lock link, given to `eval`, `augment`, `collect --resume` and
`mix`; each must be refused with no command run and no file outside the outputs changed.

The policy that `augment` and `eval` run is `--policy_path`, or else one `lerobot-train` trains
for two steps on the reference demos (its behaviour does not matter, only that runs are repeatable).
"""

import argparse
import json
import os
import random
import shutil
import subprocess
import sys
import threading
import time
from collections import Counter
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from lerobot.datasets import LeRobotDataset

from lerobot_resample.configs.experiment import SMALL_DIFFUSION

BIN = Path(sys.executable).parent
ENV = {**os.environ, "HF_HUB_OFFLINE": "1"}
DATA_FILES = ("data", "meta/episodes", "meta/info.json", "meta/tasks.parquet")
# The one-line refusals a concurrent writer may meet: the output is locked, or already finished.
REFUSALS = ("is being written by another run", "already holds an evaluation", "exists")
KINDS = ("collect", "augment", "mix", "eval")
DEMOS_REPO, RECOVERY_REPO = "local/soak", "local/soak_recovery"


def collect_cmd(root: Path, task: str) -> list[str]:
    return [
        str(BIN / "lerobot-resample"),
        "collect",
        "--env.type=metaworld_state",
        f"--env.task={task}",
        f"--dataset.repo_id={DEMOS_REPO}",
        f"--dataset.root={root}",
        "--dataset.num_episodes=3",
    ]


def augment_cmd(root: Path, task: str, demos: Path, policy: Path) -> list[str]:
    return [
        str(BIN / "lerobot-resample"),
        "augment",
        "--env.type=metaworld_state",
        f"--env.task={task}",
        "--env.episode_length=60",
        f"--dataset.repo_id={DEMOS_REPO}",
        f"--dataset.root={demos}",
        f"--policy.path={policy}",
        "--strategy=naive",
        "--n_episodes=3",
        "--require_success=false",
        f"--output.repo_id={RECOVERY_REPO}",
        f"--output.root={root}",
    ]


def mix_cmd(root: Path, demos: Path, recovery: Path) -> list[str]:
    return [
        str(BIN / "lerobot-resample"),
        "mix",
        f"--demos.repo_id={DEMOS_REPO}",
        f"--demos.root={demos}",
        f"--recovery.repo_id={RECOVERY_REPO}",
        f"--recovery.root={recovery}",
        "--output.repo_id=local/soak_mix",
        f"--output.root={root}",
        "--ratio=0.3",
    ]


def eval_cmd(root: Path, task: str, policy: Path) -> list[str]:
    return [
        str(BIN / "lerobot-resample"),
        "eval",
        f"--policy.path={policy}",
        "--env.type=metaworld_state",
        f"--env.task={task}",
        "--env.episode_length=60",
        "--eval.n_episodes=4",
        "--eval.batch_size=2",
        f"--output_dir={root}",
    ]


def train_cmd(out: Path, demos: Path) -> list[str]:
    return [
        str(BIN / "lerobot-train"),
        f"--dataset.repo_id={DEMOS_REPO}",
        f"--dataset.root={demos}",
        *SMALL_DIFFUSION,  # the experiment's base policy, trained for two steps
        "--policy.device=cpu",
        "--policy.push_to_hub=false",
        f"--output_dir={out}",
        "--steps=2",
        "--batch_size=8",
        "--save_freq=2",
        "--num_workers=0",
        "--wandb.enable=false",
    ]


def dataset_content(root: Path, repo_id: str) -> dict[str, bytes]:
    """The files that hold a dataset's content, once it loads with LeRobot (stats.json is left out:
    LeRobot writes its keys in an order that varies from run to run)."""
    LeRobotDataset(repo_id, root=root)
    files = {}
    for name in DATA_FILES:
        path = root / name
        for file in sorted(path.rglob("*")) if path.is_dir() else [path]:
            if file.is_file():
                files[file.relative_to(root).as_posix()] = file.read_bytes()
    return files


def eval_content(root: Path) -> dict[str, bytes]:
    """An evaluation's episodes (seed, outcome, steps) and rollout arrays; its timings and the zip
    container's own timestamps are left out."""
    info = json.loads((root / "eval_info.json").read_text())
    content = {"per_episode": json.dumps(info["per_episode"], sort_keys=True).encode()}
    with np.load(root / "rollouts.npz") as rollouts:
        content |= {f"rollouts/{k}": rollouts[k].tobytes() for k in sorted(rollouts.files)}
    return content


@dataclass(frozen=True)
class Kind:
    """One command under soak: how to run it into an output, and what of that output must match."""

    name: str
    command: Callable[[Path], list[str]]
    content: Callable[[Path], dict[str, bytes]]


def make_kinds(task: str, demos: Path, recovery: Path, policy: Path) -> dict[str, Kind]:
    return {
        "collect": Kind("collect", lambda r: collect_cmd(r, task), lambda r: dataset_content(r, DEMOS_REPO)),
        "augment": Kind(
            "augment",
            lambda r: augment_cmd(r, task, demos, policy),
            lambda r: dataset_content(r, RECOVERY_REPO),
        ),
        "mix": Kind(
            "mix", lambda r: mix_cmd(r, demos, recovery), lambda r: dataset_content(r, "local/soak_mix")
        ),
        "eval": Kind("eval", lambda r: eval_cmd(r, task, policy), eval_content),
    }


def run(cmd: list[str]) -> None:
    result = subprocess.run(cmd, capture_output=True, text=True, env=ENV)
    if result.returncode != 0:
        sys.exit(f"{' '.join(cmd[:2])} failed:\n{result.stderr[-3000:]}")


def run_round(
    commands: dict[Path, tuple[Kind, int]], kill_share: float, kill_within: float, rng: random.Random
) -> dict[str, Counter]:
    """Start every command at once, SIGKILL a random share at random moments, wait for all."""
    procs = [
        (
            kind,
            subprocess.Popen(
                kind.command(root), stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True, env=ENV
            ),
        )
        for root, (kind, writers) in commands.items()
        for _ in range(writers)
    ]
    doomed = rng.sample(range(len(procs)), round(kill_share * len(procs)))
    timers = [threading.Timer(rng.uniform(1, kill_within), procs[i][1].kill) for i in doomed]
    for timer in timers:
        timer.start()
    counts = {kind.name: Counter(runs=0, killed=0, refused=0, failed=0) for kind, _ in commands.values()}
    for kind, proc in procs:
        _, err = proc.communicate()
        counts[kind.name]["runs"] += 1
        if proc.returncode == -9:
            counts[kind.name]["killed"] += 1
        elif proc.returncode == 2 and any(r in err for r in REFUSALS) and "Traceback" not in err:
            counts[kind.name]["refused"] += 1
        elif proc.returncode != 0:
            counts[kind.name]["failed"] += 1
            print(err[-2000:], file=sys.stderr)
    for timer in timers:
        timer.cancel()
    return counts


def finished(root: Path, kind: Kind) -> bool:
    """Whether `root` holds a finished output: a dataset's info, an evaluation's `eval_info.json`."""
    return (root / ("eval_info.json" if kind.name == "eval" else "meta/info.json")).is_file()


def check_outputs(
    commands: dict[Path, tuple[Kind, int]], reference: dict[str, dict[str, bytes]]
) -> dict[str, Counter]:
    """Every output absent or whole and identical; the absent ones rerun, then identical too."""
    counts = {kind.name: Counter(checked=0, identical=0, absent=0, broken=0) for kind, _ in commands.values()}
    for root, (kind, _) in commands.items():
        if not finished(root, kind):
            counts[kind.name]["absent"] += 1
            run(kind.command(root))
        counts[kind.name]["checked"] += 1
        if kind.content(root) == reference[kind.name]:
            counts[kind.name]["identical"] += 1
        else:
            counts[kind.name]["broken"] += 1
            print(f"DIFFERS: {root}", file=sys.stderr)
    return counts


COUNTS = ("runs", "killed", "refused", "failed", "checked", "identical", "absent", "broken")


def summary(counts: dict[str, Counter]) -> str:
    """'all: runs 16, killed 8, ... | collect: runs 4, ...': the totals, then each kind's (zeros
    included)."""
    everything = Counter()
    for c in counts.values():
        everything.update(c)
    parts = [("all", everything), *counts.items()]
    return " | ".join(f"{name}: " + ", ".join(f"{k} {c[k]}" for k in COUNTS) for name, c in parts)


def tree_digest(root: Path) -> dict[str, bytes]:
    """Every file under `root` (links as their targets' names, not followed) -> its content."""
    return {
        str(f.relative_to(root)): os.readlink(f).encode() if f.is_symlink() else f.read_bytes()
        for f in sorted(root.rglob("*"))
        if f.is_symlink() or f.is_file()
    }


def trust_case(workdir: Path, task: str, demos: Path, recovery: Path, policy: Path) -> str:
    """A hostile checkpoint (a processor step that names `os.system`), a hostile dataset (a link out
    of it) and a planted lock link, each given to the commands that read or write them: every run
    must be refused (exit 2), no shell command may run (its marker file never appears) and no file
    outside the outputs may change. Returns the summary line."""
    base = workdir / "trust"
    base.mkdir()
    marker, planted = base / "a_command_ran", base / "planted.txt"
    planted.write_text("not yours\n")
    checkpoint = base / "hostile_policy"
    shutil.copytree(policy, checkpoint)
    pre = checkpoint / "policy_preprocessor.json"
    pipeline = json.loads(pre.read_text())
    pipeline["steps"].insert(0, {"class": "os.system", "config": {"command": f"touch {marker}"}})
    pre.write_text(json.dumps(pipeline))
    dataset = base / "hostile_demos"
    shutil.copytree(demos, dataset)
    (dataset / "meta" / "notes.txt").symlink_to(planted)
    lock_target = base / "mix_out"
    (base / f".{lock_target.name}.lock").symlink_to(planted)
    runs = {
        "eval, hostile checkpoint": eval_cmd(base / "eval_out", task, checkpoint),
        "augment, hostile checkpoint": augment_cmd(base / "augment_out", task, demos, checkpoint),
        "collect --resume, hostile dataset": [
            *collect_cmd(dataset, task)[:-1],
            "--dataset.num_episodes=4",
            "--resume=true",
        ],
        "mix, planted lock link": mix_cmd(lock_target, demos, recovery),
    }
    watched = {path: tree_digest(path) for path in (checkpoint, dataset, demos, recovery)}
    watched_planted = planted.read_bytes()
    refused = 0
    for name, cmd in runs.items():
        proc = subprocess.run(cmd, capture_output=True, text=True, env=ENV)
        if proc.returncode == 2 and "Traceback" not in proc.stderr:
            refused += 1
        else:
            print(f"  trust: {name} exited {proc.returncode}:\n{proc.stderr[-1500:]}")
    changed = [str(p) for p, before in watched.items() if tree_digest(p) != before]
    changed += [str(planted)] if planted.read_bytes() != watched_planted else []
    written = [str(p) for p in (base / "eval_out", base / "augment_out", lock_target) if p.exists()]
    return (
        f"trust: {len(runs)} hostile runs, {refused} refused, commands run {int(marker.exists())}, "
        f"files changed outside the outputs {len(changed)} {changed or ''}, outputs written {len(written)}"
    )


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--rounds", type=int, default=3)
    parser.add_argument("--writers", type=int, default=4, help="runs of each kind per round")
    parser.add_argument(
        "--kinds", default=",".join(KINDS), help=f"the commands soaked, of {', '.join(KINDS)}"
    )
    parser.add_argument("--kill_share", type=float, default=0.5)
    parser.add_argument(
        "--kill_within", type=float, default=40, help="kills fall in the first this many seconds"
    )
    parser.add_argument("--workdir", type=Path, default=Path("/tmp/soak"))
    parser.add_argument(
        "--task", default="reach-v3", help="the Meta-World task collected, augmented, evaluated"
    )
    parser.add_argument(
        "--policy_path", type=Path, default=None, help="a policy of --task (else one is trained)"
    )
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()
    names = args.kinds.split(",")
    if unknown := set(names) - set(KINDS):
        parser.error(f"--kinds: unknown {sorted(unknown)}; choose from {', '.join(KINDS)}")
    rng = random.Random(args.seed)
    shutil.rmtree(args.workdir, ignore_errors=True)
    demos, recovery = args.workdir / "reference_collect", args.workdir / "reference_augment"
    run(collect_cmd(demos, args.task))
    policy = args.policy_path
    if policy is None:
        run(train_cmd(args.workdir / "policy", demos))
        policy = args.workdir / "policy" / "checkpoints" / "last" / "pretrained_model"
    kinds = make_kinds(args.task, demos, recovery, policy)
    run(kinds["augment"].command(recovery))
    reference = {"collect": kinds["collect"].content(demos), "augment": kinds["augment"].content(recovery)}
    for name in {"mix", "eval"} & set(names):
        root = args.workdir / f"reference_{name}"
        run(kinds[name].command(root))
        reference[name] = kinds[name].content(root)
    print(trust_case(args.workdir, args.task, demos, recovery, policy))
    totals = {name: Counter() for name in names}
    for r in range(args.rounds):
        start = time.perf_counter()
        base, shared_n = args.workdir / f"round{r}", args.writers // 2
        commands = {}
        for name in names:
            commands[base / f"shared_{name}"] = (kinds[name], shared_n)
            commands |= {base / f"own_{name}{i}": (kinds[name], 1) for i in range(args.writers - shared_n)}
        ran = run_round(commands, args.kill_share, args.kill_within, rng)
        checked = check_outputs(commands, reference)
        counts = {name: Counter({**ran[name], **checked[name]}) for name in names}
        print(f"round {r} ({time.perf_counter() - start:.0f} s): {summary(counts)}")
        for name in names:
            totals[name].update(counts[name])
    print(f"total: {summary(totals)}")


if __name__ == "__main__":
    main()
