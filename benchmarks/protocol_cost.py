"""The CPU cost of a small protocol per stage kind, from two commits side by side, and whether the
two runs computed the same things.

    .venv/bin/python benchmarks/protocol_cost.py --old <commit> --new <commit> \
        [--config protocol_cost] [--workdir /tmp/protocol_cost]

Checks each commit out as a git worktree and runs `lerobot-resample experiment --config_path=<config>`
from each (one thread per stage, stages one at a time), the two at once on the machine's two cores,
so that the load of the one falls on the other too. Prints, per stage kind (demos, base, critic,
augment, mix, finetune, eval, collect) and in total, the CPU seconds of the stages of each commit
(each stage process's user + system time, as its stage record holds it, else its wall seconds on its
single thread), the ratio new / old, and for every stage whether its outputs are the same: the
data files of a dataset and the weights of a checkpoint byte for byte, `meta/stats.json` parsed and
compared as numbers, and an evaluation's per-episode seeds, outcomes and lengths.
"""

import argparse
import hashlib
import json
import os
import re
import shutil
import subprocess
import sys
from collections import defaultdict
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq

REPO = Path(__file__).resolve().parents[1]
KINDS = ("demos", "base", "critic", "augment", "mix", "finetune", "eval", "collect")


def worktree(commit: str, where: Path) -> Path:
    if where.exists():
        subprocess.run(["git", "-C", str(REPO), "worktree", "remove", "--force", str(where)], check=False)
        shutil.rmtree(where, ignore_errors=True)
    subprocess.run(["git", "-C", str(REPO), "worktree", "add", "--detach", str(where), commit], check=True)
    return where


def start(tree: Path, config: str, out: Path) -> subprocess.Popen:
    env = {**os.environ, "PYTHONPATH": str(tree), "OMP_NUM_THREADS": "1", "HF_HUB_OFFLINE": "1"}
    argv = [sys.executable, "-m", "lerobot_resample.scripts.cli", "experiment", f"--config_path={config}"]
    argv += [f"--output_dir={out}", f"--report_dir={out / 'report'}", "--jobs=1"]
    log = open(out.parent / f"{out.name}.log", "w")  # noqa: SIM115 (open while the run lives)
    return subprocess.Popen(argv, cwd=tree, env=env, stdout=log, stderr=subprocess.STDOUT)


def kind_of(stage: str) -> str:
    last = stage.rsplit("/", 1)[-1]
    return next((k for k in KINDS if last.startswith(k)), last)


def stage_records(out: Path) -> dict[str, dict]:
    return {
        (record := json.loads(marker.read_text()))["name"]: record
        for marker in sorted((out / "stages").glob("*.json"))
    }


def measure(records: dict[str, dict[str, dict]]) -> str:
    """`cpu_s` where every stage record of both commits holds it, else the wall `seconds` for both
    (a commit before stage records held CPU time; one thread a stage, so close to CPU time alone)."""
    every = [r for side in records.values() for r in side.values()]
    return "cpu_s" if all("cpu_s" in r for r in every) else "seconds"


def _files(root: Path, patterns: tuple[str, ...]) -> dict[str, str]:
    return {
        str(f.relative_to(root)): hashlib.sha256(f.read_bytes()).hexdigest()
        for pattern in patterns
        for f in sorted(root.glob(pattern))
        if f.is_file()
    }


def fingerprint(path: Path) -> dict:
    """What a stage output holds that the comparison looks at (see the module docstring)."""
    if (path / "meta" / "info.json").is_file():  # a LeRobotDataset
        stats = json.loads((path / "meta" / "stats.json").read_text())
        return {
            "files": _files(path, ("data/**/*.parquet", "meta/episodes/**/*.parquet", "meta/tasks.parquet")),
            "stats": {f"{k}.{s}": np.asarray(v, float) for k, d in stats.items() for s, v in d.items()},
        }
    if (path / "eval_info.json").is_file():
        episodes = json.loads((path / "eval_info.json").read_text())["per_episode"]
        return {"episodes": [(e["seed"], e["start"], e["success"], e["steps"]) for e in episodes]}
    return {"files": _files(path, ("**/model.safetensors",))}


def shared_columns_equal(a: Path, b: Path) -> str | None:
    """For two datasets whose data files differ: None if their shared columns hold the same values
    (then the columns only one has are named), else what differs."""
    tables = [pq.read_table(sorted((root / "data").rglob("*.parquet"))) for root in (a, b)]
    names = [set(t.column_names) for t in tables]
    shared = sorted(names[0] & names[1])
    if any(tables[0].column(c).to_pylist() != tables[1].column(c).to_pylist() for c in shared):
        return "differs (values)"
    return f"same values in the shared columns; only old: {sorted(names[0] - names[1])}, only new: {sorted(names[1] - names[0])}"


def same(a: dict, b: dict) -> str:
    if a.get("files") != b.get("files"):
        return "differs (bytes)"
    if a.get("episodes") != b.get("episodes"):
        return "differs (episodes)"
    sa, sb = a.get("stats", {}), b.get("stats", {})
    if sa.keys() != sb.keys() or any(
        sa[k].shape != sb[k].shape or not np.array_equal(sa[k], sb[k]) for k in sa
    ):
        return "differs (stats)"
    return "same"


def stage_outputs(out: Path) -> dict[str, list[Path]]:
    """Stage name -> its output paths, from the stage records' command lines."""
    outputs = {}
    for marker in sorted((out / "stages").glob("*.json")):
        record = json.loads(marker.read_text())
        found = [
            Path(m.group(1))
            for arg in record["argv"]
            if (m := re.fullmatch(r"--(?:output_dir|output\.root|dataset\.root)=(.*)", arg))
            and Path(m.group(1)).is_relative_to(out)
        ]
        outputs[record["name"]] = found[-1:]
    return outputs


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--old", required=True)
    parser.add_argument("--new", required=True)
    parser.add_argument("--config", default="protocol_cost", help="a shipped experiment config or a file")
    parser.add_argument("--workdir", type=Path, default=Path("/tmp/protocol_cost"))
    args = parser.parse_args()
    args.workdir.mkdir(parents=True, exist_ok=True)
    sides = {side: worktree(getattr(args, side), args.workdir / f"tree_{side}") for side in ("old", "new")}
    outs = {side: args.workdir / f"run_{side}" for side in sides}
    for out in outs.values():
        shutil.rmtree(out, ignore_errors=True)
        out.mkdir()
    shipped = REPO / "lerobot_resample" / "configs" / "experiments" / f"{args.config}.yaml"
    config = str(shipped if shipped.is_file() else Path(args.config).resolve())  # the same file for both
    runs = {side: start(tree, config, outs[side]) for side, tree in sides.items()}
    failed = [side for side, proc in runs.items() if proc.wait() != 0]
    for side in failed:
        log = outs[side].parent / f"{outs[side].name}.log"
        print(f"{side}: the experiment failed; the end of {log}:\n{log.read_text()[-2000:]}")
    if failed:
        raise SystemExit(1)
    records = {side: stage_records(out) for side, out in outs.items()}
    field = measure(records)
    by_kind = {side: defaultdict(float) for side in sides}
    for side, stages in records.items():
        for name, record in stages.items():
            by_kind[side][kind_of(name)] += record[field]
    what = (
        "CPU seconds"
        if field == "cpu_s"
        else "wall seconds (one thread a stage; old records hold no CPU time)"
    )
    print(f"{args.config}: old {args.old}, new {args.new}, {what} per stage kind")
    print(f"{'kind':<10}{'old':>10}{'new':>10}{'new/old':>9}")
    for kind in [k for k in KINDS if k in by_kind["old"] or k in by_kind["new"]]:
        old, new = by_kind["old"][kind], by_kind["new"][kind]
        print(f"{kind:<10}{old:>10.0f}{new:>10.0f}{new / old if old else float('nan'):>9.2f}")
    total_old, total_new = sum(by_kind["old"].values()), sum(by_kind["new"].values())
    print(f"{'total':<10}{total_old:>10.0f}{total_new:>10.0f}{total_new / total_old:>9.2f}")
    outputs = {side: stage_outputs(out) for side, out in outs.items()}
    print("outputs, stage by stage:")
    for name in sorted(set(outputs["old"]) & set(outputs["new"])):
        pairs = zip(outputs["old"][name], outputs["new"][name], strict=True)
        verdicts = []
        for a, b in pairs:
            verdict = same(fingerprint(a), fingerprint(b))
            if verdict == "differs (bytes)" and (a / "meta" / "info.json").is_file():
                verdict = shared_columns_equal(a, b) or verdict
            verdicts.append(verdict)
        verdicts = verdicts or ["no output compared"]
        print(f"  {name}: {', '.join(verdicts)}")


if __name__ == "__main__":
    main()
