"""What a command did, as one picture a user looks at before reading numbers.

`augment` draws its source rollouts as bars along their steps (green where the rollout succeeded,
red where it failed), a tick where a trigger fired and the critic scored candidates, and a dot where
a recovery episode was kept from; `eval` draws one cell per episode in seed order, green for a
success. Both are drawn from what the command records anyway (`augment`'s sidecar, `eval_info.json`),
so a picture can be redrawn from a finished output.
"""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")  # files only; no display needed

import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from .stats import wilson_interval  # noqa: E402

SUCCESS, FAILURE, KEPT, TRIGGER = "#2e7d32", "#c62828", "#1b5e20", "#212121"


def draw_branches(record: dict, path: Path) -> Path:
    """`augment`'s picture, from its sidecar `record`: where branches were taken and kept along each
    source rollout."""
    rollouts = record["rollouts"]
    fig, ax = plt.subplots(figsize=(9, 0.35 * len(rollouts) + 1.6))
    for i, rollout in enumerate(rollouts):
        color = SUCCESS if rollout["success"] else FAILURE
        ax.barh(i, rollout["steps"], color=color, alpha=0.25, height=0.7)
    scored = [(t["rollout"], t["step"]) for t in record.get("scored_triggers", [])]
    if scored:
        rows, steps = zip(*scored, strict=True)
        ax.scatter(steps, rows, marker="|", s=120, color=TRIGGER, label="trigger (candidates scored)")
    kept = [(e["rollout"], e.get("trigger_step")) for e in record["episodes"]]
    branched = [(r, s) for r, s in kept if s is not None]
    if branched:
        rows, steps = zip(*branched, strict=True)
        ax.scatter(steps, rows, s=60, color=KEPT, zorder=3, label="recovery episode kept from here")
    whole = sorted({r for r, s in kept if s is None})
    for row in whole:  # naive: the whole rollout is the kept episode
        ax.barh(row, rollouts[row]["steps"], fill=False, edgecolor=KEPT, linewidth=2, height=0.7)
    ax.set_yticks(range(len(rollouts)), [f"seed {r['seed']}" for r in rollouts], fontsize=7)
    ax.invert_yaxis()
    ax.set_xlabel("step of the source rollout")
    summary = record["summary"]
    ax.set_title(
        f"augment ({summary['strategy']}): {summary['kept']} episodes kept, {summary['triggers']} "
        f"triggers, {len(rollouts)} source rollouts (bar: green succeeded, red failed)",
        fontsize=9,
    )
    if scored or branched:
        ax.legend(fontsize=7, loc="lower right")
    return _save(fig, path)


def draw_success_strip(info: dict, path: Path) -> Path:
    """`eval`'s picture, from its `eval_info.json`: one cell per episode in seed order."""
    episodes = sorted(info["per_episode"], key=lambda e: e["seed"])
    success = np.array([bool(e["success"]) for e in episodes])
    columns = min(50, len(episodes))
    rows = -(-len(episodes) // columns)
    grid = np.full(rows * columns, np.nan)
    grid[: len(success)] = success
    fig, ax = plt.subplots(figsize=(max(5, 0.2 * columns + 1.5), 0.22 * rows + 0.9))
    cmap = matplotlib.colors.ListedColormap(["#bdbdbd", SUCCESS])
    cells = np.ma.masked_invalid(grid.reshape(rows, columns))
    ax.pcolormesh(cells, cmap=cmap, vmin=0, vmax=1, edgecolors="white", linewidth=1)
    ax.set_aspect("equal")
    ax.invert_yaxis()
    ax.set_xticks([])
    ax.set_yticks(
        np.arange(rows) + 0.5, [f"seed {episodes[r * columns]['seed']}" for r in range(rows)], fontsize=7
    )
    for side in ax.spines.values():
        side.set_visible(False)
    low, high = wilson_interval(int(success.sum()), len(success))
    ax.set_title(
        f"{int(success.sum())}/{len(success)} successes ({success.mean():.0%}, 95 % Wilson "
        f"[{low:.0%}, {high:.0%}]): green succeeded, grey failed",
        fontsize=9,
    )
    return _save(fig, path)


def _save(fig, path: Path) -> Path:
    fig.tight_layout()
    fig.savefig(path, dpi=100, format="png")  # `path` may be a temporary name without the suffix
    plt.close(fig)
    return path
