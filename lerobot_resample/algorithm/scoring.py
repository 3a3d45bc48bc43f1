"""Candidate scores and selection (paper eqs. 4-6; docs/method.md, "Scoring"). Pure functions.

Coverage along K candidate branches is a (K, H) array of c in [0, 1]; steps a branch did not
take (it reached success before H) are NaN. Steps h < H_e are the exploratory segment, the rest
the recovery segment.
"""

import warnings

import numpy as np

from ..errors import Refusal

SCORE_MODES = ("affine", "zscore", "rank", "log", "raw")
ZSCORE_EPS = 1e-8
# Floor of c under the logarithm of the "log" mode (c is a sigmoid, never exactly 0 in practice).
LOG_FLOOR = 1e-6


def segment_means(
    coverage: np.ndarray, exploratory_steps: int, covered: float = 1.0
) -> tuple[np.ndarray, np.ndarray]:
    """Mean coverage over the exploratory and the recovery segment of each candidate.

    A branch that reached success before the recovery segment began has nothing to average
    there; success is an absorbing, fully covered state (the critic's terminal value), so its
    recovery mean is `covered` (1 for c, 0 for log c).
    """
    coverage = np.asarray(coverage, dtype=np.float64)
    exploratory = coverage[:, :exploratory_steps]
    recovery = coverage[:, exploratory_steps:]
    with warnings.catch_warnings():  # all-NaN rows are expected here
        warnings.simplefilter("ignore", RuntimeWarning)
        dev = np.nanmean(exploratory, axis=1)
        rec = np.nanmean(recovery, axis=1) if recovery.shape[1] else np.full(len(coverage), np.nan)
    return dev, np.where(np.isnan(rec), covered, rec)


def candidate_scores(
    coverage: np.ndarray, exploratory_steps: int, mode: str = "rank"
) -> tuple[np.ndarray, np.ndarray]:
    """(J_dev, J_rec) per candidate.

    - "affine": J_dev = 1 - mean_{h<H_e} c, J_rec = mean_{H_e<=h<H} c; both in [0, 1].
      With c small almost everywhere, J_dev > J_rec at every trigger and min() is J_rec alone.
    - "zscore": -mean_exploratory and mean_recovery, each standardised over the K candidates.
    - "rank" (`augment`'s default): the ranks of -mean_exploratory and of mean_recovery among the K candidates, in
      [0, 1] (ties share their mean rank): scale-free, so neither objective dominates min().
    - "log": the paper's signed form on a log scale around a pivot p, the geometric mean coverage
      of all K candidates over the horizon (the base policy's typical coverage at this state):
      J_dev = log p - mean_{h<H_e} log c, J_rec = mean_{H_e<=h<H} log c - log p.
    - "raw": the paper's literal J_dev = -mean c <= 0 <= J_rec, so min() always picks J_dev and
      selection ignores recovery (kept for comparison).
    """
    if mode not in SCORE_MODES:
        raise Refusal(f"--score must be one of {SCORE_MODES}, got {mode!r}.")
    if mode == "log":
        return _log_scores(coverage, exploratory_steps)
    dev, rec = segment_means(coverage, exploratory_steps)
    if mode == "affine":
        return 1.0 - dev, rec
    if mode == "raw":
        return -dev, rec
    if mode == "rank":
        return _ranks01(-dev), _ranks01(rec)
    return _standardise(-dev), _standardise(rec)


def _standardise(x: np.ndarray) -> np.ndarray:
    return (x - x.mean()) / (x.std() + ZSCORE_EPS)


def mean_ranks(x: np.ndarray) -> np.ndarray:
    """Ranks 1..n of x (1 the smallest), tied values sharing the mean of their ranks."""
    x = np.asarray(x)
    ranks = np.empty(len(x))
    ranks[np.argsort(x, kind="stable")] = np.arange(1, len(x) + 1)
    for value in np.unique(x):
        tied = x == value
        ranks[tied] = ranks[tied].mean()
    return ranks


def _ranks01(x: np.ndarray) -> np.ndarray:
    """Ranks of x in [0, 1] (0 the smallest), ties sharing their mean rank; 1 for one candidate."""
    if len(x) == 1:
        return np.ones(1)
    return (mean_ranks(x) - 1) / (len(x) - 1)


def _log_scores(coverage: np.ndarray, exploratory_steps: int) -> tuple[np.ndarray, np.ndarray]:
    log_c = np.log(np.maximum(np.asarray(coverage, dtype=np.float64), LOG_FLOOR))  # NaN stays NaN
    pivot = np.nanmean(log_c)
    dev, rec = segment_means(log_c, exploratory_steps, covered=0.0)
    return pivot - dev, rec - pivot


def selection_order(j_dev: np.ndarray, j_rec: np.ndarray) -> np.ndarray:
    """Candidate indices from best to worst by min(J_dev, J_rec); ties keep the lower index."""
    return np.argsort(-np.minimum(j_dev, j_rec), kind="stable")


def critic_free_order(num_candidates: int, rollout_seed: int, trigger_index: int) -> np.ndarray:
    """Candidate indices in a random order that no score touches: the critic-free arm's selection.

    Seeded by the source rollout and the trigger's index in it, so the same run gives the same
    order wherever it runs (and however many draws the exploration itself made before).
    """
    return np.random.default_rng([rollout_seed, trigger_index]).permutation(num_candidates)


def coverage_traces(scored_triggers: list[dict]) -> list[np.ndarray]:
    """The (K, H) coverage arrays of recorded triggers (`{"coverage": [[c or None, ...], ...]}`,
    as `augment` stores them), NaN where a candidate had ended."""
    return [
        np.array([[np.nan if c is None else c for c in row] for row in t["coverage"]])
        for t in scored_triggers
    ]


def selection_diagnostics(traces: list[np.ndarray], exploratory_steps: int, mode: str) -> dict:
    """How a scoring mode chooses over recorded triggers, each a (K, H) coverage trace of its K
    candidates: the share of triggers where the top-ranked candidate is not the one that
    recovers most (argmax mean c_r) and not the one that deviates most (argmin mean c_e), and
    the selected candidates' mean c on both segments next to the mean over all candidates."""
    picked_dev, picked_rec, all_dev, all_rec = [], [], [], []
    not_rec = not_dev = 0
    for coverage in traces:
        dev, rec = segment_means(coverage, exploratory_steps)
        top = int(selection_order(*candidate_scores(coverage, exploratory_steps, mode))[0])
        not_rec += top != int(np.argmax(rec))
        not_dev += top != int(np.argmin(dev))
        picked_dev.append(dev[top])
        picked_rec.append(rec[top])
        all_dev.append(dev.mean())
        all_rec.append(rec.mean())
    n = len(traces)
    if n == 0:
        return {"triggers": 0}
    return {
        "triggers": n,
        "not_argmax_recovery": not_rec / n,
        "not_argmax_deviation": not_dev / n,
        "selected_c_exploratory": float(np.mean(picked_dev)),
        "selected_c_recovery": float(np.mean(picked_rec)),
        "all_c_exploratory": float(np.mean(all_dev)),
        "all_c_recovery": float(np.mean(all_rec)),
    }


def actions_valid(actions: np.ndarray, low: np.ndarray, high: np.ndarray) -> bool:
    """Finite and inside the action space: the first half of validity V(τ)."""
    actions = np.asarray(actions)
    return bool(np.isfinite(actions).all() and (actions >= low).all() and (actions <= high).all())
