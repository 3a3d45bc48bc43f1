"""Candidate scores and selection (paper eqs. 4-6; docs/method.md, "Scoring"). Pure functions.

Coverage along K candidate branches is a (K, H) array of c in [0, 1]; steps a branch did not
take (it reached success before H) are NaN. Steps h < H_e are the exploratory segment, the rest
the recovery segment.
"""

import warnings

import numpy as np

SCORE_MODES = ("affine", "zscore", "raw")
ZSCORE_EPS = 1e-8


def segment_means(coverage: np.ndarray, exploratory_steps: int) -> tuple[np.ndarray, np.ndarray]:
    """Mean coverage over the exploratory and the recovery segment of each candidate.

    A branch that reached success before the recovery segment began has nothing to average
    there; success is an absorbing, fully covered state (the critic's terminal value), so its
    recovery mean is 1.
    """
    coverage = np.asarray(coverage, dtype=np.float64)
    exploratory = coverage[:, :exploratory_steps]
    recovery = coverage[:, exploratory_steps:]
    with warnings.catch_warnings():  # all-NaN rows are expected here
        warnings.simplefilter("ignore", RuntimeWarning)
        dev = np.nanmean(exploratory, axis=1)
        rec = np.nanmean(recovery, axis=1) if recovery.shape[1] else np.full(len(coverage), np.nan)
    return dev, np.where(np.isnan(rec), 1.0, rec)


def candidate_scores(
    coverage: np.ndarray, exploratory_steps: int, mode: str = "affine"
) -> tuple[np.ndarray, np.ndarray]:
    """(J_dev, J_rec) per candidate.

    - "affine" (default): J_dev = 1 - mean_{h<H_e} c, J_rec = mean_{H_e<=h<H} c; both in [0, 1],
      so min(J_dev, J_rec) trades exploration against recovery.
    - "zscore": -mean_exploratory and mean_recovery, each standardised over the K candidates.
    - "raw": the paper's literal J_dev = -mean c <= 0 <= J_rec, so min() always picks J_dev and
      selection ignores recovery (kept for comparison).
    """
    if mode not in SCORE_MODES:
        raise ValueError(f"--score must be one of {SCORE_MODES}, got {mode!r}.")
    dev, rec = segment_means(coverage, exploratory_steps)
    if mode == "affine":
        return 1.0 - dev, rec
    if mode == "raw":
        return -dev, rec
    return _standardise(-dev), _standardise(rec)


def _standardise(x: np.ndarray) -> np.ndarray:
    return (x - x.mean()) / (x.std() + ZSCORE_EPS)


def selection_order(j_dev: np.ndarray, j_rec: np.ndarray) -> np.ndarray:
    """Candidate indices from best to worst by min(J_dev, J_rec); ties keep the lower index."""
    return np.argsort(-np.minimum(j_dev, j_rec), kind="stable")


def actions_valid(actions: np.ndarray, low: np.ndarray, high: np.ndarray) -> bool:
    """Finite and inside the action space: the first half of validity V(τ)."""
    actions = np.asarray(actions)
    return bool(np.isfinite(actions).all() and (actions >= low).all() and (actions <= high).all())
