"""Scripted experts by env type: the demonstrators for `collect` and the driver for `check-env`; and
LIBERO's scripted reach-and-grasp, a demonstrator of interaction (not of the task) for its trigger
preset."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
from lerobot.envs.configs import EnvConfig

from ..errors import Refusal
from .metaworld_state import join_obs, scripted_expert

ExpertFn = Callable[[dict[str, np.ndarray]], np.ndarray]


def _metaworld_state_expert(env_cfg: EnvConfig) -> ExpertFn:
    expert = scripted_expert(env_cfg.task)

    def act(obs: dict[str, np.ndarray]) -> np.ndarray:
        return expert.get_action(join_obs(obs["agent_pos"], obs["environment_state"]))

    return act


_EXPERT_FACTORIES: dict[str, Callable[[EnvConfig], ExpertFn]] = {
    "metaworld_state": _metaworld_state_expert,
}


def has_scripted_expert(env_type: str) -> bool:
    return env_type in _EXPERT_FACTORIES


def make_scripted_expert(env_cfg: EnvConfig) -> ExpertFn:
    """A function from one raw env observation to one expert action."""
    if env_cfg.type not in _EXPERT_FACTORIES:
        raise Refusal(
            f"--env.type={env_cfg.type} has no scripted expert; "
            f"scripted demonstrations exist for: {', '.join(sorted(_EXPERT_FACTORIES))}."
        )
    return _EXPERT_FACTORIES[env_cfg.type](env_cfg)


# LIBERO's reach-and-grasp: above a point beside the object, down to it, close, lift. The offset is a
# LIBERO-Spatial bowl's rim along +y, where the Panda's fingers (closing along y) take it. Finger
# joint readings (metres): 0.039 open, below CLOSING once it closes (or an object presses it), below
# CLOSED when it holds the rim (or nothing).
GRASP_OFFSET = np.array([0.0, 0.04, 0.025])
ABOVE, LIFT = 0.08, 0.05  # metres above the grasp point to come down from; lift per step's goal
NEAR = 0.01  # metres: close enough to the next waypoint
CLOSING, CLOSED = 0.035, 0.01


def libero_reach_and_grasp(env) -> ExpertFn:
    """A scripted reach-and-grasp of the task's first object of interest in a LIBERO env, from its
    raw observations and the object's position in the live simulation (LIBERO has no scripted
    expert). Delta end-effector actions of LeRobot's LIBERO env (position in [-1, 1] per 5 cm,
    gripper -1 open / +1 closed); it never places, so its episodes show interaction, not success."""

    def act(obs: dict) -> np.ndarray:
        libero = env.unwrapped._env  # a hard reset (every LIBERO episode) builds a new one
        robot = obs["robot_state"]
        eef, finger = np.asarray(robot["eef"]["pos"]), float(robot["gripper"]["qpos"][0])
        target = libero.env.sim.data.get_body_xpos(f"{libero.obj_of_interest[0]}_main") + GRASP_OFFSET
        if finger < CLOSED:
            goal, grip = eef + [0.0, 0.0, LIFT], 1.0
        elif np.linalg.norm(target - eef) < NEAR or finger < CLOSING:
            goal, grip = target, 1.0
        elif np.linalg.norm((target - eef)[:2]) < NEAR:
            goal, grip = target, -1.0
        else:
            goal, grip = target + [0.0, 0.0, ABOVE], -1.0
        action = np.zeros(7, np.float32)
        action[:3] = np.clip((goal - eef) / 0.05, -1.0, 1.0)
        action[6] = grip
        return action

    return act
