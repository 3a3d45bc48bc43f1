"""When to branch: the interaction score and the trigger schedule (docs/method.md, "When to branch").

    eta_t = engaged_t * exp(-|Δx_t| / v0),   trigger when eta_t > threshold
    engaged_t = gripper engaged (g_t below/above a value)  or  end-effector in contact

`Δx_t` is the end-effector displacement since the last step and `g_t` the gripper reading, both
read from one observation key at configurable indices; the contact cue comes from the simulator
(`branching.contact`). Either cue can be switched off; with neither, the end-effector counts as
always engaged and speed alone decides. Env types with known cues have presets; an env with neither
a preset nor explicit indices triggers every `every_n_steps` steps instead. A cooldown and a
per-episode cap keep one episode from producing many near-identical branches.
"""

import logging
import math
from dataclasses import dataclass, replace

import numpy as np
from lerobot.utils.constants import OBS_STATE

from ..errors import Refusal

# Where each env type keeps its cues. Meta-World's `observation.state` is hand xyz (metres) and
# the gripper opening (1 open, ~0.5 around a grasped object, 0 closed); demos move 2-15 mm a step
# and slow to ~2 mm while closing on the object.
PRESETS: dict[str, dict] = {
    "metaworld_state": {
        "observation_key": OBS_STATE,
        "ee_indices": [0, 1, 2],
        "gripper_index": 3,
        "gripper_engaged_below": 0.9,
        "v0": 0.005,
        # The Sawyer's wrist (`right_hand`, with collision geoms of its own: it is what touches a
        # window or door handle) and everything below it, the `hand` with both fingers and pads.
        "contact_cue": True,
        "contact_bodies": ["right_hand"],
    },
    # LIBERO's `observation.state` as LeRobot's env processor builds it: end-effector xyz (metres),
    # its axis-angle, the two finger joints (+-0.039 open, ~0 closed; index 6 the first). Delta
    # actions move it up to 2 cm a step, about 1 mm while closing on an object. Contact: the Panda's
    # hand and everything below it (gripper, fingers) against a movable body (a bowl, a ramekin).
    "libero": {
        "observation_key": OBS_STATE,
        "ee_indices": [0, 1, 2],
        "gripper_index": 6,
        "gripper_engaged_below": 0.035,
        "v0": 0.005,
        "contact_cue": True,
        "contact_bodies": ["robot0_right_hand"],
    },
}


@dataclass
class InteractionConfig:
    # Observation key (LeRobot spelling) holding the cues; None = the env type's preset.
    observation_key: str | None = None
    # Indices of the end-effector position in that observation; None: the preset.
    ee_indices: list[int] | None = None
    # Index of the gripper reading in that observation; None: the preset.
    gripper_index: int | None = None
    # The gripper counts as engaged when its reading is below / above this value.
    gripper_engaged_below: float | None = None
    # The gripper counts as engaged when its reading is above this value (see gripper_engaged_below).
    gripper_engaged_above: float | None = None
    # The gripper cue (the two settings above); off: the gripper reading plays no part.
    gripper_cue: bool = True
    # The contact cue: the end-effector (these bodies and their children) touches a movable body that
    # is not part of the robot. None: the env type's preset (off where it names no bodies).
    contact_cue: bool | None = None
    # The end-effector's bodies for the contact cue; None: the env type's preset.
    contact_bodies: list[str] | None = None
    # Speed scale of exp(-|Δx| / v0), in observation units per step.
    v0: float | None = None
    # A step triggers when its interaction score exceeds this (-1: every allowed step).
    threshold: float = 0.5
    # Lower the threshold from the demos (replayed for the contact cue) until at least `calibrate_share`
    # of them hold a trigger point; speed alone where the cues stay off (docs/method.md). None: whenever
    # the demos can be replayed (`collect` recorded their reset seeds) or the contact cue is off.
    calibrate: bool | None = None
    # Share of demos that must hold a trigger point after calibration.
    calibrate_share: float = 0.9
    # Steps after a trigger before the next one may fire.
    cooldown: int = 16
    # Triggers at most per source rollout.
    max_triggers_per_episode: int = 3
    # Fallback for envs without cues: trigger every N steps.
    every_n_steps: int = 20
    # Ignore the first steps of an episode (the policy's history is still being filled).
    min_step: int = 2

    def validate(self) -> None:
        if self.cooldown < 0 or self.max_triggers_per_episode < 1 or self.every_n_steps < 1:
            raise Refusal(
                "--trigger.cooldown must be >= 0, --trigger.max_triggers_per_episode and "
                "--trigger.every_n_steps >= 1."
            )
        if not 0 < self.calibrate_share <= 1:
            raise Refusal(f"--trigger.calibrate_share must be in (0, 1], got {self.calibrate_share}.")
        if self.gripper_engaged_below is not None and self.gripper_engaged_above is not None:
            raise Refusal(
                "Set one of --trigger.gripper_engaged_below / --trigger.gripper_engaged_above, not both."
            )
        if not (math.isfinite(self.threshold) and -1 <= self.threshold < 1):
            raise Refusal(
                f"--trigger.threshold must be in [-1, 1) (the interaction score lies in [0, 1]; -1 triggers at "
                f"every allowed step), got {self.threshold}."
            )
        if self.v0 is not None and not (math.isfinite(self.v0) and self.v0 > 0):
            raise Refusal(f"--trigger.v0 must be a finite speed scale > 0, got {self.v0}.")
        for flag in ("gripper_engaged_below", "gripper_engaged_above"):
            value = getattr(self, flag)
            if value is not None and not math.isfinite(value):
                raise Refusal(f"--trigger.{flag} must be finite, got {value}.")
        if self.min_step < 0:
            raise Refusal(f"--trigger.min_step must be >= 0, got {self.min_step}.")

    def check_fits(self, features: dict[str, dict]) -> None:
        """The cues' indices lie inside the observation they read (`features`: the demos', as stored)."""
        if not self.uses_cues:
            return
        if self.observation_key not in features:
            raise Refusal(
                f"--trigger.observation_key={self.observation_key} is not a feature of the demos: use one of "
                f"{sorted(k for k in features if k.startswith('observation.'))}."
            )
        size = int(np.prod(features[self.observation_key]["shape"]))
        for flag, indices in (("ee_indices", self.ee_indices), ("gripper_index", [self.gripper_index])):
            outside = [i for i in indices if not 0 <= i < size]
            if outside:
                raise Refusal(
                    f"--trigger.{flag}: {outside} lie outside {self.observation_key}, which holds {size} "
                    f"values: use indices in [0, {size})."
                )

    def resolved(self, env_type: str) -> "InteractionConfig":
        """This config with unset cue fields filled from the env type's preset."""
        preset = PRESETS.get(env_type, {})
        filled = {k: v for k, v in preset.items() if getattr(self, k) is None}
        if self.gripper_engaged_below is not None or self.gripper_engaged_above is not None:
            filled.pop("gripper_engaged_below", None)
            filled.pop("gripper_engaged_above", None)
        cfg = replace(self, **filled)
        if cfg.uses_cues and cfg.v0 is None:
            raise Refusal("--trigger.v0 (end-effector speed scale) is required with --trigger.ee_indices.")
        if cfg.contact_cue is None:
            cfg = replace(cfg, contact_cue=False)
        if cfg.contact_cue and not cfg.contact_bodies:
            raise Refusal(
                "--trigger.contact_cue=true needs --trigger.contact_bodies (the end-effector's body names), "
                f"which --env.type={env_type} has no preset for."
            )
        return cfg

    @property
    def uses_cues(self) -> bool:
        return (
            self.ee_indices is not None
            and self.gripper_index is not None
            and self.observation_key is not None
        )


def gripper_engaged(gripper: float, below: float | None, above: float | None) -> bool | None:
    """Whether the gripper reading says engaged; None when no threshold is set (no gripper cue)."""
    if below is not None:
        return gripper < below
    if above is not None:
        return gripper > above
    return None


def active_cues(gripper: bool | None, contact: bool | None) -> list[str] | None:
    """The cues that say engaged; None when no cue is in use (always engaged: speed alone decides)."""
    cues = {"gripper": gripper, "contact": contact}
    if all(v is None for v in cues.values()):
        return None
    return [name for name, value in cues.items() if value]


def interaction_score(ee_prev: np.ndarray, ee: np.ndarray, engaged: bool, v0: float) -> float:
    """eta = engaged * exp(-|Δx| / v0): high when the end-effector is slow and the gripper engaged."""
    return float(engaged) * math.exp(-float(np.linalg.norm(ee - ee_prev)) / v0)


class TriggerSchedule:
    """Decides, step by step along one episode, where to branch."""

    def __init__(self, cfg: InteractionConfig):
        self.cfg = cfg
        self.triggers = 0
        self.last_trigger: int | None = None
        self.prev_ee: np.ndarray | None = None
        # The cues that said engaged at the latest trigger ([] none, None: no cue in use).
        self.last_cues: list[str] | None = None
        self.last_eta = 0.0  # eta at the latest step

    def score(self, observation: dict, contact: bool | None = None) -> tuple[float, list[str] | None]:
        """eta at this observation, and the engagement cues active there."""
        cfg = self.cfg
        state = np.asarray(observation[cfg.observation_key]).reshape(-1)
        ee = state[cfg.ee_indices]
        prev = ee if self.prev_ee is None else self.prev_ee
        self.prev_ee = ee
        gripper = (
            gripper_engaged(state[cfg.gripper_index], cfg.gripper_engaged_below, cfg.gripper_engaged_above)
            if cfg.gripper_cue
            else None
        )
        cues = active_cues(gripper, contact if cfg.contact_cue else None)
        return interaction_score(prev, ee, cues is None or bool(cues), cfg.v0), cues

    def __call__(self, step: int, observation: dict, contact: bool | None = None) -> bool:
        """Whether to branch at `step`, given the observation (LeRobot keys) there and, with the
        contact cue on, whether the end-effector touches a movable body."""
        cfg = self.cfg
        eta, cues = self.score(observation, contact) if cfg.uses_cues else (None, None)
        self.last_eta = eta or 0.0
        if step < cfg.min_step or self.triggers >= cfg.max_triggers_per_episode:
            return False
        if self.last_trigger is not None and step - self.last_trigger < max(cfg.cooldown, 1):
            return False
        fire = eta > cfg.threshold if eta is not None else step % cfg.every_n_steps == 0
        if fire:
            self.triggers += 1
            self.last_trigger = step
            self.last_cues = cues
        return fire


def log_trigger_mode(cfg: InteractionConfig, env_type: str) -> None:
    if cfg.uses_cues:
        cues = [
            *([f"gripper [{cfg.gripper_index}]"] if cfg.gripper_cue else []),
            *([f"contact of {cfg.contact_bodies}"] if cfg.contact_cue else []),
        ]
        logging.info(
            "Triggers on %s[%s] (end-effector), engaged by %s: eta = engaged * exp(-|dx|/%g) > %g.",
            cfg.observation_key,
            ",".join(map(str, cfg.ee_indices)),
            " or ".join(cues) or "nothing (always engaged)",
            cfg.v0,
            cfg.threshold,
        )
    else:
        logging.warning(
            "--env.type=%s has no interaction-cue preset and no --trigger.ee_indices/--trigger.gripper_index: "
            "branching every %d steps instead (--trigger.every_n_steps).",
            env_type,
            cfg.every_n_steps,
        )
