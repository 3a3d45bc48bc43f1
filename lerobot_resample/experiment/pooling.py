"""Paired comparisons pooled over several experiments' results JSONs.

One experiment pairs episodes by (training seed, evaluation seed). A pre-registered confirmation and
the run it confirms use different training and evaluation seeds, so their episodes never pair across
files; they can still be pooled, each pair staying inside its own file, task and training seed, over
the conditions that every file holds. The test is the reports' exact McNemar test. Conditions with
fine-tune replicates are also compared over those units (a training seed's replicate r of each), the
units of every file together, by the sign-flip test (`evaluation/stats.py:replicated_test`).

`lerobot-resample pool` (`scripts/pool.py`) prints it for the files it is given.
"""

from ..evaluation.stats import (
    effect_fraction,
    mcnemar_exact,
    paired_outcomes,
    replicated_test,
    wilson_interval,
)


def outcomes(results: dict, name: str) -> dict[str, dict[tuple, bool]]:
    """condition -> {(results name, task, training seed, evaluation seed): success} of one results JSON."""
    by_condition: dict[str, dict[tuple, bool]] = {}
    for run in results["runs"]:
        for condition, entry in run["conditions"].items():
            pairs = by_condition.setdefault(condition, {})
            for episode in entry.get("episodes") or []:
                pairs[(name, run["task"], run["seed"], episode["seed"])] = bool(episode["success"])
    return by_condition


def pool(files: list[dict[str, dict[tuple, bool]]]) -> dict[str, dict[tuple, bool]]:
    """The conditions every file holds, their pairs joined (keys never collide: each names its file)."""
    shared = set.intersection(*(set(f) for f in files))
    return {c: {k: v for f in files for k, v in f[c].items()} for c in sorted(shared)}


def comparisons(pooled: dict[str, dict[tuple, bool]], first: str) -> list[dict]:
    """`first` against every other pooled condition: wins, losses, shared pairs and the p-value."""
    rows = []
    for other in pooled:
        if other == first:
            continue
        wins, losses, n = paired_outcomes(pooled[first], pooled[other])
        rows.append(
            {"vs": other, "wins": wins, "losses": losses, "pairs": n, "p": mcnemar_exact(wins, losses)}
        )
    return rows


def replicate_outcomes(runs: list[dict], condition: str) -> dict[tuple, dict]:
    """{(task or suite, training seed, replicate): {(task id, evaluation seed): success}} of a
    condition's fine-tune replicates over runs (a suite's tasks' runs share each fine-tune)."""
    units: dict[tuple, dict] = {}
    for run in runs:
        for r in run["conditions"].get(condition, {}).get("replicates", []):
            outcomes = units.setdefault((run.get("suite", run["task"]), run["seed"], r["replicate"]), {})
            outcomes.update({(e.get("task_id"), e["seed"]): e["success"] for e in r["episodes"]})
    return units


def replicate_differences(runs: list[dict], a: str, b: str) -> tuple[list[float], int, int, int]:
    """One difference per unit that both `a` and `b` evaluated (a training seed's replicate r of each):
    a's success minus b's on the evaluation seeds they share; and the units' episode pairs summed
    (wins, losses, pairs)."""
    first, second = replicate_outcomes(runs, a), replicate_outcomes(runs, b)
    differences, wins, losses, pairs = [], 0, 0, 0
    for unit in sorted(first.keys() & second.keys()):
        w, lost, n = paired_outcomes(first[unit], second[unit])
        if n:
            differences.append((w - lost) / n)
            wins, losses, pairs = wins + w, losses + lost, pairs + n
    return differences, wins, losses, pairs


def replicated_rows(results: list[dict], first: str) -> list[dict]:
    """`first` against every other condition with fine-tune replicates (`replicated_test`), the units
    of all files together (a unit never pairs across files: each file's are its own)."""
    replicated = {
        c for r in results for run in r["runs"] for c, e in run["conditions"].items() if e.get("replicates")
    }
    rows = []
    for other in sorted(replicated - {first}):
        differences, wins, losses, pairs = [], 0, 0, 0
        for r in results:
            d, w, lost, n = replicate_differences(r["runs"], first, other)
            differences, wins, losses, pairs = differences + d, wins + w, losses + lost, pairs + n
        found = replicated_test(differences, wins, losses, pairs)
        if found is not None:
            rows.append({"vs": other, **found})
    return rows


def replicated_line(row: dict, first: str) -> str:
    low, high = row["t_95"]
    return (
        f"{first} vs {row['vs']} over {row['units']} fine-tune replicates: {100 * row['mean_difference']:+.2f} "
        f"points [{100 * low:+.2f}, {100 * high:+.2f}], sign-flip p = {row['p_sign_flip']:.3g} "
        f"(all replicates paired {row['wins']} / {row['losses']} of {row['pairs']}, McNemar p = {row['p_mcnemar']:.3g})"
    )


def summary(pooled: dict[str, dict[tuple, bool]], first: str) -> str:
    lines = []
    for condition, pairs in pooled.items():
        successes = sum(pairs.values())
        low, high = wilson_interval(successes, len(pairs))
        lines.append(
            f"{condition}: {100 * successes / len(pairs):.2f} % [{100 * low:.1f}, {100 * high:.1f}] "
            f"of {len(pairs)} episodes"
        )
    for row in comparisons(pooled, first):
        lines.append(
            f"{first} vs {row['vs']}: {row['wins']} / {row['losses']} of {row['pairs']} pairs, "
            f"McNemar exact p = {row['p']:.3g}"
        )
    return "\n".join(lines)


def fraction_line(pooled: dict[str, dict[tuple, bool]], first: str, reference: str, control: str) -> str:
    """`first`'s effect over `reference` as a fraction of `control`'s, in one line."""
    found = effect_fraction(pooled[first], pooled[reference], pooled[control])
    if found is None:
        return f"{first} as a fraction of {control} over {reference}: undefined ({control} - {reference} = 0)"
    low, high = found["interval"]
    c_low, c_high = found["control_effect_interval"]
    return (
        f"{first} as a fraction of {control} over {reference}: {found['fraction']:.2f} [{low:.2f}, {high:.2f}] "
        f"({first} {found['first_effect']:+.2f} points, {control} {found['control_effect']:+.2f} "
        f"[{c_low:+.2f}, {c_high:+.2f}]; paired bootstrap over {found['pairs']} pairs, "
        f"{100 * found['undefined_share']:.1f} % of resamples undefined)"
    )
