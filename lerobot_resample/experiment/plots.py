"""The experiment's figures (PNG), drawn from its stage outputs; `make_plots` redraws them all.

- coverage separation: the critic's c on the base policy's own actions (its evaluation
  rollouts) vs on the actions RESample inserted (exploratory segments of kept episodes), and
  the random strategy's inserted actions when present;
- coverage along kept branches: c per step from the trigger, exploratory then recovery;
- coverage map: c over two action dimensions at one interaction state, critic trained on the
  demos vs critic trained on the RESample mix (before / after augmentation);
- success vs the recovery share of the fine-tuning data;
- success of every condition (RESample variants included) with its 95 % Wilson interval.
"""

import json
import logging
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import torch  # noqa: E402
from lerobot.datasets import LeRobotDataset  # noqa: E402
from lerobot.utils.constants import ACTION  # noqa: E402

from ..algorithm.transitions import chunk_indices  # noqa: E402
from ..configs.experiment import condition_names, ratio_condition  # noqa: E402
from ..datasets.frames import read_frame_columns  # noqa: E402
from ..datasets.outputs import AUGMENT_SIDECAR  # noqa: E402
from ..evaluation.rollouts import INFO, load_rollouts, overall_metrics  # noqa: E402
from ..utils.paths import LAST_CHECKPOINT  # noqa: E402

MAX_POINTS = 3000


def _critic(path: Path):
    from ..policies.coverage_critic import CoverageCriticPolicy

    critic = CoverageCriticPolicy.from_pretrained(str(path))
    critic.eval()
    return critic


@torch.inference_mode()
def _score(critic, columns: dict, rows: np.ndarray, chunks: np.ndarray) -> np.ndarray:
    """c for observation rows `rows` of `columns` and (len(rows), L, A) action chunks."""
    obs = {k: torch.as_tensor(columns[k][rows]) for k in critic.observation_keys}
    return critic.coverage(obs, torch.as_tensor(chunks)).numpy()


def _chunks(columns: dict, length: int, starts: np.ndarray) -> np.ndarray:
    idx = chunk_indices(columns["episode_index"], length)[starts]
    return columns[ACTION][idx]


def _recovery_columns(plan, task, seed, strategy, keys) -> tuple[dict, dict] | None:
    root = plan.recovery(task, seed, strategy)
    if not (root / "meta" / AUGMENT_SIDECAR).is_file():
        return None
    sidecar = json.loads((root / "meta" / AUGMENT_SIDECAR).read_text())
    columns = read_frame_columns(
        LeRobotDataset(plan.repo(task, "recovery_" + strategy), root=root), [*keys, ACTION]
    )
    return columns, sidecar


def _exploratory_coverage(sidecar: dict) -> np.ndarray:
    """c of the inserted actions: the first H_e steps of each kept episode's coverage trace, as the
    critic scored them during `augment` (the frames themselves may have been dropped)."""
    h_e = sidecar["config"]["exploratory_steps"]
    traces = [e["coverage"][:h_e] for e in sidecar["episodes"] if e.get("coverage")]
    return np.array([c for trace in traces for c in trace if c is not None], dtype=np.float64)


def plot_separation(plan, task, seed, path: Path) -> bool:
    critic_path = plan.critic(task, seed) / LAST_CHECKPOINT
    base_eval = plan.eval_dir(task, seed, "base")
    if not (critic_path.is_dir() and (base_eval / INFO).is_file()):
        return False
    critic = _critic(critic_path)
    length = critic.config.chunk_length
    rng = np.random.default_rng(0)
    rollouts = load_rollouts(base_eval)
    rows = rng.choice(len(rollouts[ACTION]), min(MAX_POINTS, len(rollouts[ACTION])), replace=False)
    scores = {
        "base policy's actions (its eval rollouts)": _score(
            critic, rollouts, rows, _chunks(rollouts, length, rows)
        )
    }
    for strategy, label in (("resample", "RESample-inserted actions"), ("random", "random-inserted actions")):
        sidecar_path = plan.recovery(task, seed, strategy) / "meta" / AUGMENT_SIDECAR
        if sidecar_path.is_file():
            inserted = _exploratory_coverage(json.loads(sidecar_path.read_text()))
            if len(inserted):
                scores[label] = inserted
    fig, ax = plt.subplots(figsize=(6, 3.5))
    bins = np.linspace(0, 1, 41)
    for label, c in scores.items():
        ax.hist(c, bins=bins, alpha=0.5, density=True, label=f"{label} (mean {c.mean():.3f}, n={len(c)})")
    return _save(
        fig, ax, path, "normalised coverage c", "density", f"Coverage separation, {task} seed {seed}", 7
    )


def plot_branch_coverage(plan, task, seed, path: Path) -> bool:
    sidecar_path = plan.recovery(task, seed, "resample") / "meta" / AUGMENT_SIDECAR
    if not sidecar_path.is_file():
        return False
    sidecar = json.loads(sidecar_path.read_text())
    traces = np.array(
        [
            [np.nan if c is None else c for c in e["coverage"]]
            for e in sidecar["episodes"]
            if e.get("coverage")
        ],
        dtype=float,
    )
    if not len(traces):
        return False
    h_e = sidecar["config"]["exploratory_steps"]
    steps = np.arange(traces.shape[1])
    fig, ax = plt.subplots(figsize=(6, 3.5))
    for trace in traces:
        ax.plot(steps, trace, color="tab:blue", alpha=0.15, lw=0.8)
    ax.plot(
        steps,
        np.nanmedian(traces, axis=0),
        color="tab:blue",
        lw=2,
        label=f"median of {len(traces)} kept branches",
    )
    ax.axvline(h_e - 0.5, color="k", ls="--", lw=1)
    ax.text(
        h_e / 2, 0.97, "exploratory", ha="center", va="top", transform=ax.get_xaxis_transform(), fontsize=8
    )
    ax.text(
        (h_e + steps[-1]) / 2,
        0.97,
        "policy recovers",
        ha="center",
        va="top",
        transform=ax.get_xaxis_transform(),
        fontsize=8,
    )
    return _save(
        fig,
        ax,
        path,
        "step after the trigger",
        "coverage c of the executed chunk",
        f"Coverage along kept RESample branches, {task} seed {seed}",
    )


def plot_coverage_map(plan, task, seed, path: Path, dims=(0, 1), n=41) -> bool:
    before, after = (
        plan.critic(task, seed) / LAST_CHECKPOINT,
        plan.critic(task, seed, after=True) / LAST_CHECKPOINT,
    )
    if not before.is_dir():
        return False
    critics = {"critic on demos (before)": _critic(before)}
    if after.is_dir():
        critics["critic on demos + RESample (after)"] = _critic(after)
    first = next(iter(critics.values()))
    found = _recovery_columns(plan, task, seed, "resample", first.observation_keys)
    if found is None:
        return False
    columns, sidecar = found
    if sidecar["config"].get("exploratory_frames") == "drop":
        logging.info(
            "coverage map of %s seed %s: no trigger frame stored (exploratory frames dropped)", task, seed
        )
        return False
    scores = [e.get("score") if e.get("score") is not None else -np.inf for e in sidecar["episodes"]]
    episode = int(np.argmax(scores))
    row = int(np.flatnonzero(columns["episode_index"] == episode)[0]) + sidecar["config"]["prefix_steps"]
    length = first.config.chunk_length
    inserted = _chunks(columns, length, np.array([row]))[0]
    grid = np.linspace(-1, 1, n)
    gx, gy = np.meshgrid(grid, grid)
    chunks = np.repeat(inserted[None], n * n, axis=0)
    chunks[:, :, dims[0]] = gx.reshape(-1, 1)
    chunks[:, :, dims[1]] = gy.reshape(-1, 1)
    rows = np.full(n * n, row)
    maps = {
        label: _score(critic, columns, rows, chunks.astype(np.float32)).reshape(n, n)
        for label, critic in critics.items()
    }
    vmax = max(float(c.max()) for c in maps.values())  # one colour scale, so the panels compare
    fig, axes = plt.subplots(
        1, len(maps), figsize=(4.8 * len(maps), 4.2), squeeze=False, layout="constrained"
    )
    for ax, (label, c) in zip(axes[0], maps.items(), strict=True):
        image = ax.imshow(c, origin="lower", extent=(-1, 1, -1, 1), vmin=0, vmax=vmax, cmap="viridis")
        ax.plot(*inserted[:, list(dims)].mean(0), "rx", ms=9, label="inserted chunk (mean)")
        ax.set_title(label, fontsize=9)
        ax.set_xlabel(f"action[{dims[0]}]")
        ax.set_ylabel(f"action[{dims[1]}]")
        ax.legend(fontsize=7, loc="lower left")
    fig.colorbar(image, ax=axes[0].tolist(), label="c")
    fig.suptitle(f"Coverage at an interaction state, {task} seed {seed}", fontsize=10)
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return True


def plot_ratio_sweep(cfg, plan, task, seed, path: Path) -> bool:
    """Success against the recovery share reached, one line per `ratio_sweep_from` source."""
    if not cfg.ratio_sweep:
        return False
    fig, ax = plt.subplots(figsize=(5, 3.5))
    drawn = 0
    for source in cfg.ratio_sweep_from:
        points = [
            (0.0, "refine"),
            (cfg.ratio, source),
            *((r, ratio_condition(source, r)) for r in cfg.ratio_sweep),
        ]
        measured = sorted(m for m in (_sweep_point(plan, task, seed, c, r) for r, c in points) if m)
        if len(measured) < 2:
            continue
        # Ordered by the share reached: the equal-budget point can lie below a nominally smaller one.
        xs, ys, low, high = zip(*measured, strict=True)
        yerr = [[y - w for y, w in zip(ys, low, strict=True)], [w - y for y, w in zip(ys, high, strict=True)]]
        ax.errorbar(xs, ys, yerr=yerr, marker="o", capsize=3, label=f"{source} mix, fine-tuned")
        drawn += 1
    if not drawn:
        plt.close(fig)
        return False
    base_info = plan.eval_dir(task, seed, "base") / INFO
    if base_info.is_file():
        ax.axhline(
            overall_metrics(json.loads(base_info.read_text()))["pc_success"],
            color="gray",
            ls="--",
            label="base",
        )
    return _save(
        fig,
        ax,
        path,
        "recovery share of fine-tuning frames reached (%)",
        "success (%)",
        f"Success vs mixing ratio, {task} seed {seed}",
    )


def _sweep_point(plan, task, seed, condition: str, ratio: float) -> tuple | None:
    """(share reached %, success %, Wilson low %, high %) of an evaluated condition."""
    info_path = plan.eval_dir(task, seed, condition) / INFO
    if not info_path.is_file():
        return None
    agg = overall_metrics(json.loads(info_path.read_text()))
    mix_sidecar = plan.mix(task, seed, condition) / "meta" / "resample_mix.json"
    if mix_sidecar.is_file():  # the share reached, which falls short when recovery frames ran out
        ratio = json.loads(mix_sidecar.read_text())["summary"]["achieved_ratio"]
    return 100 * ratio, agg["pc_success"], 100 * agg["wilson_95"][0], 100 * agg["wilson_95"][1]


def plot_success(cfg, plan, task, seed, path: Path) -> bool:
    rows = []
    for condition in condition_names(cfg):
        info_path = plan.eval_dir(task, seed, condition) / INFO
        if info_path.is_file():
            agg = overall_metrics(json.loads(info_path.read_text()))
            rows.append((condition, agg["pc_success"], [100 * w for w in agg["wilson_95"]]))
    if len(rows) < 2:
        return False
    fig, ax = plt.subplots(figsize=(5.5, 0.9 + 0.32 * len(rows)))
    ys = np.arange(len(rows))[::-1]
    for y, (condition, success, (lo, hi)) in zip(ys, rows, strict=True):
        color = "tab:green" if condition.startswith("resample") else "tab:gray"
        ax.errorbar(success, y, xerr=[[success - lo], [hi - success]], fmt="o", color=color, capsize=3)
    ax.set_yticks(ys, [r[0] for r in rows])
    ax.set_xlim(0, 100)
    ax.grid(axis="x", alpha=0.3)
    ax.set_xlabel(f"success (%), {cfg.eval_episodes} episodes, 95 % Wilson interval")
    ax.set_title(f"{task} seed {seed}")
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return True


def _save(fig, ax, path: Path, xlabel: str, ylabel: str, title: str, legend_size: int = 8) -> bool:
    ax.set_xlabel(xlabel)
    ax.set_ylabel(ylabel)
    ax.set_title(title)
    ax.legend(fontsize=legend_size)
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return True


def make_plots(cfg, plan) -> list[Path]:
    """Redraw every figure the finished stages allow, under `<report_dir>/plots/<name>/`.

    Args:
        cfg: the experiment's `ExperimentConfig`.
        plan: its `Plan` (where the stage outputs are).

    Returns:
        The paths of the figures drawn.
    """
    out = cfg.report_root / "plots" / cfg.name
    out.mkdir(parents=True, exist_ok=True)
    figures = [("success", lambda p, t, s, f: plot_success(cfg, p, t, s, f))]
    # The coverage figures read RESample's outputs: an experiment without it (a task screen) would
    # only redraw another experiment's.
    if "resample" in cfg.conditions:
        figures += [
            ("coverage_separation", plot_separation),
            ("branch_coverage", plot_branch_coverage),
            ("coverage_map", plot_coverage_map),
            ("ratio_sweep", lambda p, t, s, f: plot_ratio_sweep(cfg, p, t, s, f)),
        ]
    made = []
    for task in cfg.tasks:
        for seed in cfg.seeds:
            for name, draw in figures:
                path = out / f"{name}_{task}_seed{seed}.png"
                path.unlink(missing_ok=True)  # a figure these settings no longer draw must not stay
                try:
                    if draw(plan, task, seed, path):
                        made.append(path)
                except Exception:  # a figure that cannot be drawn must not hide the results
                    logging.exception("could not draw %s", path)
    return made
