"""Pure statistics for the experiment: success intervals, paired tests and the paper's MMD (eq. 1)."""

import math

import numpy as np
from scipy.stats import t as student_t


def wilson_interval(successes: int, n: int, z: float = 1.959964) -> tuple[float, float]:
    """95 % Wilson score interval for a success rate (stays inside [0, 1] at 0 % and 100 %)."""
    if n <= 0:
        raise ValueError(f"need at least one episode, got n={n}")
    p = successes / n
    denom = 1 + z * z / n
    centre = (p + z * z / (2 * n)) / denom
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / denom
    return max(0.0, centre - half), min(1.0, centre + half)


def mcnemar_exact(wins: int, losses: int) -> float:
    """Two-sided exact McNemar p-value from the discordant pairs of a paired comparison.

    Args:
        wins: pairs (same training seed, same evaluation seed) that the first condition solved
            and the second did not.
        losses: pairs the second solved and the first did not.

    Returns:
        P(a split at least this uneven | each discordant pair equally likely either way), from the
        binomial(wins + losses, 1/2) distribution; 1.0 with no discordant pair.
    """
    n = wins + losses
    if n == 0:
        return 1.0
    tail = sum(math.comb(n, i) for i in range(min(wins, losses) + 1)) / 2**n
    return min(1.0, 2 * tail)


def paired_outcomes(a: dict, b: dict) -> tuple[int, int, int]:
    """(wins, losses, shared pairs) of condition a over b, from {pair key: success} dicts; only
    the keys both hold count."""
    shared = a.keys() & b.keys()
    wins = sum(a[k] and not b[k] for k in shared)
    losses = sum(b[k] and not a[k] for k in shared)
    return wins, losses, len(shared)


def effect_fraction(
    first: dict, reference: dict, control: dict, n_boot: int = 10_000, seed: int = 0
) -> dict | None:
    """`first`'s effect over `reference` as a fraction of `control`'s, (first - reference) /
    (control - reference) in success rate, on the pairs all three share, with a 95 % percentile
    interval from a paired bootstrap (the pairs resampled with replacement, each resample keeping
    a pair's three outcomes together).

    Args:
        first, reference, control: {pair key: success} of each condition.

    Returns:
        fraction, its interval, both effects (points of success rate) and `undefined_share`, the share
        of resamples in which the control's effect was 0 (left out of the interval); None when the
        control's own effect is 0 on the pairs themselves.
    """
    keys = sorted(first.keys() & reference.keys() & control.keys())
    outcomes = np.array([[first[k], reference[k], control[k]] for k in keys], dtype=float)
    first_effect = outcomes[:, 0].mean() - outcomes[:, 1].mean()
    control_effect = outcomes[:, 2].mean() - outcomes[:, 1].mean()
    if control_effect == 0:
        return None
    rng = np.random.default_rng(seed)
    means = outcomes[rng.integers(0, len(keys), size=(n_boot, len(keys)))].mean(axis=1)
    denominators = means[:, 2] - means[:, 1]
    defined = denominators != 0
    fractions = (means[defined, 0] - means[defined, 1]) / denominators[defined]
    return {
        "fraction": float(first_effect / control_effect),
        "interval": [float(q) for q in np.percentile(fractions, [2.5, 97.5])],
        "first_effect": float(100 * first_effect),
        "control_effect": float(100 * control_effect),
        "control_effect_interval": [float(100 * q) for q in np.percentile(denominators, [2.5, 97.5])],
        "pairs": len(keys),
        "undefined_share": float(1 - defined.mean()),
    }


# Above this many paired units the sign-flip test samples its sign patterns instead of listing them.
EXACT_SIGN_FLIP_UNITS = 16


def sign_flip_test(differences: list[float], n_random: int = 100_000, seed: int = 0) -> float:
    """Two-sided sign-flip (paired permutation) p-value of the mean of paired differences.

    Each difference is one unit's (e.g. one fine-tune replicate's) success of the first condition
    minus the second's. Under "no effect" each difference is as likely negated, so the p-value is
    the share of sign patterns whose mean is at least as far from 0 as the observed one: exact (all
    2^n patterns) up to EXACT_SIGN_FLIP_UNITS units, else from `n_random` random patterns (the
    observed one counted among them). n units can give no p below 2 / 2^n (0.125 for 4, 0.031 for 6).
    """
    d = np.asarray(differences, dtype=float)
    if len(d) == 0:
        raise ValueError("sign_flip_test needs at least one difference.")
    exact = len(d) <= EXACT_SIGN_FLIP_UNITS
    if exact:
        patterns = (np.arange(2 ** len(d))[:, None] >> np.arange(len(d))) & 1
    else:
        patterns = np.random.default_rng(seed).integers(0, 2, size=(n_random, len(d)))
    means = ((1 - 2 * patterns) * d).mean(axis=1)
    as_far = int(np.sum(np.abs(means) >= abs(d.mean()) - 1e-12))
    # Sampled: the observed pattern counted among them, so that p is never 0.
    return as_far / len(means) if exact else (as_far + 1) / (len(means) + 1)


def t_interval(differences: list[float], level: float = 0.95) -> tuple[float, float] | None:
    """The Student-t interval of the mean of paired differences; None with fewer than two."""
    d = np.asarray(differences, dtype=float)
    if len(d) < 2:
        return None
    half = student_t.ppf(0.5 + level / 2, len(d) - 1) * d.std(ddof=1) / math.sqrt(len(d))
    return float(d.mean() - half), float(d.mean() + half)


def replicated_test(differences: list[float], wins: int, losses: int, pairs: int) -> dict | None:
    """A comparison over units (fine-tune replicates): the mean of their differences of success with
    its t interval and the sign-flip test, whose error term is the units' spread (fine-tune and
    training seed together); beside it McNemar's exact test on all their episode pairs (`wins`,
    `losses` of `pairs`), which treats each fine-tune as fixed. None with fewer than two units."""
    if len(differences) < 2:
        return None
    return {
        "units": len(differences),
        "differences": list(differences),
        "mean_difference": float(np.mean(differences)),
        "t_95": list(t_interval(differences)),
        "p_sign_flip": sign_flip_test(differences),
        "pairs": pairs,
        "wins": wins,
        "losses": losses,
        "p_mcnemar": mcnemar_exact(wins, losses),
    }


def subsample(x: np.ndarray, n: int, rng: np.random.Generator) -> np.ndarray:
    return x if len(x) <= n else x[rng.choice(len(x), n, replace=False)]


def median_bandwidth(x: np.ndarray, y: np.ndarray) -> float:
    """Median pairwise distance of the pooled samples (the usual heuristic for an RBF kernel)."""
    z = np.concatenate([x, y])
    d = np.sqrt(np.maximum(_sq_dists(z, z), 0.0))
    return float(np.median(d[np.triu_indices(len(z), k=1)]))


def mmd2_unbiased(x: np.ndarray, y: np.ndarray, bandwidth: float) -> float:
    """Unbiased MMD² between samples x (n, d) and y (m, d) under an RBF kernel of `bandwidth`."""
    n, m = len(x), len(y)
    if n < 2 or m < 2:
        raise ValueError("MMD needs at least two samples on each side")
    gamma = 1.0 / (2 * bandwidth * bandwidth)
    kxx = np.exp(-gamma * _sq_dists(x, x))
    kyy = np.exp(-gamma * _sq_dists(y, y))
    kxy = np.exp(-gamma * _sq_dists(x, y))
    return float(
        (kxx.sum() - np.trace(kxx)) / (n * (n - 1))
        + (kyy.sum() - np.trace(kyy)) / (m * (m - 1))
        - 2 * kxy.mean()
    )


def _sq_dists(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    return (a * a).sum(1)[:, None] + (b * b).sum(1)[None, :] - 2 * a @ b.T


def nearest_distances(
    x: np.ndarray, ref: np.ndarray, exclude: tuple[np.ndarray, np.ndarray] | None = None, block: int = 1024
) -> np.ndarray:
    """Distance from each row of x to its nearest row of ref. `exclude=(x_groups, ref_groups)`
    skips ref rows of x's own group (e.g. a demo's own episode, whose neighbouring frames are
    trivially close)."""
    out = np.empty(len(x))
    for start in range(0, len(x), block):
        d = _sq_dists(x[start : start + block], ref)
        if exclude is not None:
            d[exclude[0][start : start + block, None] == exclude[1][None, :]] = np.inf
        out[start : start + block] = np.sqrt(np.maximum(d.min(1), 0.0))
    return out


def covered_share(targets: np.ndarray, training: np.ndarray, radius: float) -> float:
    """Share of the `targets` rows within `radius` of some row of `training`: how much of a set of
    states (the base policy's failed rollouts) a training set has data near."""
    if len(targets) == 0:
        raise ValueError("covered_share needs at least one target row.")
    return float(np.mean(nearest_distances(targets, training) <= radius))
