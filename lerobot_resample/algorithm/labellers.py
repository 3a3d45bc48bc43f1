"""Who labels a recovery episode's actions, and who drives it after the deviation.

RESample's recovery labels are the base policy's own actions: the fine-tune can only imitate what
the policy already does. DAgger and DART gain from corrective labels at the states the learner
reaches; in simulation a scripted expert gives them, on a robot a teleoperator. A `Labeller` is
that source of actions, behind one interface:

- `label(raw_obs)`: the action it would take at one stored observation (`--relabel`: every frame
  of a kept episode gets this label instead of the action that was executed);
- `act(raw_obs)`: the same, used closed-loop (`--recovery_driver`: after the exploratory segment
  the labeller, not the policy, drives the branch to the episode's end).

`policy` keeps today's behaviour (no relabelling, the policy drives). `expert` is the env's scripted
expert (Meta-World's, as `collect` uses). Meta-World's experts are threshold machines: a waypoint
chosen by distance tests, a saturated proportional step toward it and a gripper that is open or
shut, so their labels jump where a test flips and a fine-tune imitates the jump. `expert_smooth` is
that expert averaged over a fixed cloud of hand positions around the observed one (randomized
smoothing): the same labels far from a threshold, a blend of the two sides near one. A human
labeller is the same two methods over a teleop device: `label` shows the stored observation (or
restores the simulator state, `Step` keeps it) and returns the operator's action; `act` reads the
device once per env step. Register it with `register_labeller` and pass its name to `--relabel` /
`--recovery_driver`.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Protocol

import numpy as np
from lerobot.envs.configs import EnvConfig

from ..envs.experts import has_scripted_expert, make_scripted_expert
from ..errors import Refusal


class Labeller(Protocol):
    name: str

    def label(self, raw_obs: dict) -> np.ndarray: ...

    def act(self, raw_obs: dict) -> np.ndarray: ...


class ExpertLabeller:
    """The env type's scripted expert, its actions clipped to the action space (as `collect`)."""

    name = "expert"

    def __init__(self, env_cfg: EnvConfig, low: np.ndarray, high: np.ndarray):
        self.expert = make_scripted_expert(env_cfg)
        self.low, self.high = low, high

    def label(self, raw_obs: dict) -> np.ndarray:
        return np.clip(self.expert(raw_obs), self.low, self.high).astype(np.float32)

    act = label


class SmoothedExpertLabeller(ExpertLabeller):
    """The scripted expert's mean clipped action over `SMOOTHING_SAMPLES` hand positions around the
    observed one, offset by fixed draws of N(0, SMOOTHING_STD^2 I_3) (the same offsets at every call:
    a deterministic, continuous function of the state). Meta-World's raw observation starts with the
    hand position (`agent_pos[:3]`)."""

    name = "expert_smooth"

    def __init__(self, env_cfg: EnvConfig, low: np.ndarray, high: np.ndarray):
        super().__init__(env_cfg, low, high)
        rng = np.random.default_rng(SMOOTHING_SEED)
        self.offsets = rng.normal(0.0, SMOOTHING_STD, size=(SMOOTHING_SAMPLES, 3))

    def label(self, raw_obs: dict) -> np.ndarray:
        actions = []
        for offset in self.offsets:
            agent_pos = np.array(raw_obs["agent_pos"], dtype=np.float64)
            agent_pos[:3] += offset
            actions.append(super().label({**raw_obs, "agent_pos": agent_pos}))
        return np.mean(actions, axis=0).astype(np.float32)

    act = label


# `expert_smooth`'s cloud: metres of hand offset (a fraction of Meta-World's distance tests,
# 1-4 cm), samples per label, and the seed of its fixed offsets.
SMOOTHING_STD = 0.005
SMOOTHING_SAMPLES = 32
SMOOTHING_SEED = 0

POLICY = "policy"
_FACTORIES: dict[str, Callable[[EnvConfig, np.ndarray, np.ndarray], Labeller]] = {
    "expert": ExpertLabeller,
    "expert_smooth": SmoothedExpertLabeller,
}
# Env types each labeller can serve; None: any.
_ENV_CHECKS: dict[str, Callable[[str], bool]] = {
    "expert": has_scripted_expert,
    "expert_smooth": has_scripted_expert,
}


def register_labeller(
    name: str,
    factory: Callable[[EnvConfig, np.ndarray, np.ndarray], Labeller],
    serves: Callable[[str], bool] | None = None,
) -> None:
    """Make `--relabel=<name>` / `--recovery_driver=<name>` use `factory(env_cfg, low, high)`."""
    _FACTORIES[name] = factory
    if serves is not None:
        _ENV_CHECKS[name] = serves


def labeller_names() -> tuple[str, ...]:
    return (POLICY, *_FACTORIES)


def check_labeller(name: str, env_type: str, flag: str) -> None:
    """Refuse, naming `flag`, a labeller that does not exist or cannot serve `env_type`."""
    if name not in labeller_names():
        raise Refusal(f"{flag} must be one of {labeller_names()}, got {name!r}.")
    serves = _ENV_CHECKS.get(name)
    if serves is not None and not serves(env_type):
        raise Refusal(
            f"{flag}={name}: --env.type={env_type} has no {name} to label with (a scripted expert exists "
            f"for metaworld_state); use {flag}={POLICY}."
        )


def make_labeller(name: str, env_cfg: EnvConfig, low: np.ndarray, high: np.ndarray) -> Labeller | None:
    """The labeller called `name`; None for `policy` (the executed actions stay the labels)."""
    return None if name == POLICY else _FACTORIES[name](env_cfg, low, high)


def relabelled(labeller: Labeller, raw_observations: list[dict]) -> np.ndarray:
    """(T, A) labels of a stored episode's observations."""
    return np.stack([labeller.label(obs) for obs in raw_observations])


def label_agreement(labels: np.ndarray, actions: np.ndarray) -> float:
    """Mean Euclidean distance between a labeller's (T, A) labels and the (T, A) actions taken at the
    same states: on a demo set's own states, how far the labeller is from the demonstrator."""
    return float(np.linalg.norm(np.asarray(labels) - np.asarray(actions), axis=1).mean())


def noise_distance(noise_std: float, dim: int) -> float:
    """The mean length of isotropic Gaussian noise N(0, noise_std^2 I_dim) (a chi distribution's
    mean): what `label_agreement` is, without clipping, for a labeller that *is* the demonstrator
    whose actions carry that noise."""
    return float(noise_std * math.sqrt(2) * math.exp(math.lgamma((dim + 1) / 2) - math.lgamma(dim / 2)))
