"""Paired comparisons pooled over several experiments' results JSONs.

One experiment pairs episodes by (training seed, evaluation seed). A pre-registered confirmation and
the run it confirms use different training and evaluation seeds, so their episodes never pair across
files; they can still be pooled, each pair staying inside its own file, task and training seed, over
the conditions that every file holds. The test is the reports' exact McNemar test.

`lerobot-resample pool` (`scripts/pool.py`) prints it for the files it is given.
"""

from ..evaluation.stats import effect_fraction, mcnemar_exact, paired_outcomes, wilson_interval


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
