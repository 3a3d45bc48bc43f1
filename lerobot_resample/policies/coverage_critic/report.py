"""How well a coverage critic separates demonstrated actions from everything else.

On held-out demo frames it scores four kinds of action at the same states: the demo action, the
base policy's samples, the demo action plus Gaussian noise, and uniform random actions. A useful
critic orders them demo > policy > random and separates demo from noisy (AUROC near 1): the
paper's "coverage separation" figure.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np
import torch
from lerobot.datasets import LeRobotDataset
from lerobot.utils.constants import ACTION

from ...algorithm.scoring import mean_ranks
from ...algorithm.transitions import chunk_indices
from ...datasets.frames import read_frame_columns
from .modeling_coverage_critic import CoverageCriticPolicy


def auroc(positive: np.ndarray, negative: np.ndarray) -> float:
    """P(score of a random positive > score of a random negative), ties counting one half."""
    ranks = mean_ranks(np.concatenate([positive, negative]))
    n_pos, n_neg = len(positive), len(negative)
    return float((ranks[:n_pos].sum() - n_pos * (n_pos + 1) / 2) / (n_pos * n_neg))


PROGRESS_BINS = 5


def by_progress(values: np.ndarray, episode_index: np.ndarray, bins: int = PROGRESS_BINS) -> list[float]:
    """Mean of per-frame `values` in `bins` equal bins of each frame's progress through its
    episode (frame t of an episode of length n sits at t / n), pooled over the episodes."""
    progress = np.empty(len(values))
    for episode in np.unique(episode_index):
        where = np.flatnonzero(episode_index == episode)
        progress[where] = np.arange(len(where)) / len(where)
    which = np.minimum((progress * bins).astype(int), bins - 1)
    return [float(values[which == b].mean()) if (which == b).any() else float("nan") for b in range(bins)]


@dataclass
class CriticReport:
    episodes: list[int]
    frames: int
    noise_std: float
    c_demo: float
    c_policy: float
    c_noisy: float
    c_random: float
    auroc_demo_vs_noisy: float
    # Fraction of states where the demo action outscores its noisy copy: action discrimination
    # without the state-to-state spread of c (time to success) that the pooled AUROC includes.
    paired_win_demo_vs_noisy: float
    # Mean c of the demo actions by progress through their episode, in PROGRESS_BINS equal bins
    # (first to last frame): does coverage mean support along the whole demo, or only "a few
    # steps before success"?
    c_demo_by_progress: list[float] | None = None

    @property
    def ordered(self) -> bool:
        return self.c_demo > self.c_policy > self.c_random

    @property
    def finite(self) -> bool:
        """Every mean and rate is a number (a diverged critic scores NaN)."""
        values = [self.c_demo, self.c_policy, self.c_noisy, self.c_random, self.auroc_demo_vs_noisy]
        return all(math.isfinite(v) for v in values + [self.paired_win_demo_vs_noisy])

    def summary(self) -> str:
        return "\n".join(
            [
                f"critic report on {len(self.episodes)} held-out episodes ({self.frames} frames):",
                f"  mean coverage  demo {self.c_demo:.3f} | base-policy samples {self.c_policy:.3f} | "
                f"demo + N(0, {self.noise_std:g}) {self.c_noisy:.3f} | uniform random {self.c_random:.3f}",
                f"  AUROC demo vs noisy {self.auroc_demo_vs_noisy:.3f} (same-state win rate "
                f"{self.paired_win_demo_vs_noisy:.3f}); "
                f"order demo > policy > random: {'yes' if self.ordered else 'NO'}",
                *(
                    [
                        "  mean c of demo actions along the episode (5 bins, start to end): "
                        + " ".join(f"{c:.3f}" for c in self.c_demo_by_progress)
                    ]
                    if self.c_demo_by_progress
                    else []
                ),
            ]
        )

    def to_dict(self) -> dict:
        return {**asdict(self), "ordered": self.ordered}


def critic_report(
    critic: CoverageCriticPolicy,
    repo_id: str,
    root: Path,
    episodes: list[int],
    policy_samples: torch.Tensor,
    noise_std: float = 0.3,
    seed: int = 0,
) -> tuple[CriticReport, dict[str, np.ndarray]]:
    """Scores on every frame of `episodes`; returns the report and the raw per-kind scores."""
    dataset = LeRobotDataset(repo_id, root=root)
    columns = read_frame_columns(dataset, [*critic.observation_keys, ACTION])
    rows = np.flatnonzero(np.isin(columns["episode_index"], episodes))
    index = columns["index"][rows]
    observation = {k: torch.from_numpy(columns[k][rows]) for k in critic.observation_keys}
    chunks = chunk_indices(columns["episode_index"], critic.config.chunk_length)
    demo = columns[ACTION][chunks][rows]

    rng = np.random.default_rng(seed)
    stats = dataset.meta.stats[ACTION]
    low, high = np.asarray(stats["min"], np.float32), np.asarray(stats["max"], np.float32)
    noisy = np.clip(demo + rng.normal(0.0, noise_std, demo.shape), low, high).astype(np.float32)
    uniform = rng.uniform(low, high, demo.shape).astype(np.float32)

    scores = {
        "demo": critic.coverage(observation, torch.from_numpy(demo)).numpy(),
        "policy": critic.coverage(observation, policy_samples[torch.from_numpy(index)]).numpy().reshape(-1),
        "noisy": critic.coverage(observation, torch.from_numpy(noisy)).numpy(),
        "random": critic.coverage(observation, torch.from_numpy(uniform)).numpy(),
    }
    report = CriticReport(
        episodes=list(map(int, episodes)),
        frames=len(rows),
        noise_std=noise_std,
        c_demo=float(scores["demo"].mean()),
        c_policy=float(scores["policy"].mean()),
        c_noisy=float(scores["noisy"].mean()),
        c_random=float(scores["random"].mean()),
        auroc_demo_vs_noisy=auroc(scores["demo"], scores["noisy"]),
        paired_win_demo_vs_noisy=float((scores["demo"] > scores["noisy"]).mean()),
        c_demo_by_progress=by_progress(scores["demo"], columns["episode_index"][rows]),
    )
    return report, scores


@torch.inference_mode()
def coverage_along_rollouts(
    critic: CoverageCriticPolicy,
    rollouts: dict[str, np.ndarray],
    succeeded: dict[int, bool],
    batch: int = 8192,
) -> dict[str, list[float] | None]:
    """Mean c of the chunks a policy executed, by progress through its rollouts, for the rollouts that
    succeeded and those that failed: a critic whose coverage means support should see the failing
    ones leave it, well before their end.

    Args:
        rollouts: frames under LeRobot keys with their `episode_index` (`evaluation.rollouts.load_rollouts`).
        succeeded: each rollout's outcome, by episode index.
    """
    episodes = rollouts["episode_index"]
    chunks = rollouts[ACTION][chunk_indices(episodes, critic.config.chunk_length)]
    c = np.concatenate(
        [
            critic.coverage(
                {k: torch.from_numpy(rollouts[k][i : i + batch]) for k in critic.observation_keys},
                torch.from_numpy(chunks[i : i + batch]),
            ).numpy()
            for i in range(0, len(chunks), batch)
        ]
    )
    outcome = np.array([succeeded[int(e)] for e in episodes])
    return {
        name: by_progress(c[outcome == value], episodes[outcome == value])
        if (outcome == value).any()
        else None
        for name, value in (("succeeded", True), ("failed", False))
    }


def plot_coverage_separation(scores: dict[str, np.ndarray], path: Path, noise_std: float) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    labels = {
        "demo": "demo actions",
        "policy": "base-policy samples",
        "noisy": f"demo + N(0, {noise_std:g})",
        "random": "uniform random",
    }
    fig, ax = plt.subplots(figsize=(6, 3.5), dpi=100)
    bins = np.linspace(0, 1, 41)
    for key, label in labels.items():
        ax.hist(scores[key], bins=bins, alpha=0.5, density=True, label=label)
    ax.set_xlabel("normalised coverage c(s, a)")
    ax.set_ylabel("density")
    ax.set_title("Coverage separation on held-out demo states")
    ax.legend(fontsize=8)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path)
    plt.close(fig)
