"""Samples that differ even when the policy does not: exploration noise for deterministic policies.

RESample draws K candidate chunks (and the critic's sample cache M chunks) from the base policy
at one state in one batched call. A stochastic policy (diffusion, flow matching) gives K
different chunks; a deterministic one (ACT at eval) gives K copies, which would make every
candidate the same branch. Both callers detect that here and add Gaussian noise of
`noise_std` dataset action stds, warning once (docs/method.md, "Candidates").
"""

import logging
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

# Below this spread across the samples of one state a policy counts as deterministic.
DETERMINISTIC_STD = 1e-6


@dataclass
class DeterministicNoise:
    """Adds noise to a batch of samples only when they are all the same along `axis`."""

    noise_std: float  # in units of the dataset's action std
    action_std: np.ndarray  # (A,)
    who: str  # names the policy in the warning
    flag: str = "--deterministic_noise_std"
    warned: bool = False

    def __call__(
        self, samples: np.ndarray, axis: int, standard_normal: Callable[[tuple], np.ndarray]
    ) -> np.ndarray:
        """`samples` (..., A), several draws along `axis`; noise from `standard_normal(shape)`."""
        if samples.shape[axis] < 2 or samples.std(axis=axis).max() >= DETERMINISTIC_STD:
            return samples
        if not self.warned:
            logging.warning(
                "%s gives identical chunks for one observation (deterministic at eval): adding Gaussian "
                "noise of %.3g action std so that the %d samples differ (%s).",
                self.who,
                self.noise_std,
                samples.shape[axis],
                self.flag,
            )
            self.warned = True
        noise = self.noise_std * self.action_std * standard_normal(samples.shape)
        return (samples + noise).astype(np.float32)
