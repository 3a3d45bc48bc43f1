"""Contact cues from a MuJoCo simulation: is the end-effector touching something it can move?

The paper's interaction-critical stage is a slow end-effector with the gripper engaged *or in
contact*. Pressing, pulling, sliding and turning (Meta-World's button-press, window-open,
plate-slide, faucet-open, ...) never close the gripper, so a gripper cue alone never fires there.

A contact counts when a geom of the end-effector (the bodies named by `--trigger.contact_bodies`
and everything below them) touches a geom of a body that is not part of the robot (it lies in
another kinematic tree) and can move (it is not welded to the world): the object, a button, a
handle, a door; not the table, a wall or a mocap target. Backends with a MuJoCo simulation expose
its live model and data through `mujoco_handles(env)`, so every such env type gets the cue.
"""

from __future__ import annotations

from collections.abc import Callable

import mujoco
import numpy as np

from ..errors import Refusal


def body_names(model: mujoco.MjModel) -> list[str]:
    return [mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_BODY, b) or "" for b in range(model.nbody)]


class ContactCue:
    """Called after each step: whether the end-effector touches a movable non-robot body.

    `handles` gives the env's live MuJoCo model and data; it is asked again at every call, since an
    env may build a new simulation at a reset (robosuite's hard reset: every LIBERO episode), and
    the body tables are rebuilt when it did."""

    def __init__(
        self, handles: Callable[[], tuple[mujoco.MjModel, mujoco.MjData]], effector_bodies: list[str]
    ):
        self.handles = handles
        self.effector_bodies = effector_bodies
        self._bind(*handles())

    def _bind(self, model: mujoco.MjModel, data: mujoco.MjData) -> None:
        names = body_names(model)
        missing = [n for n in self.effector_bodies if n not in names]
        if missing:
            raise Refusal(
                f"--trigger.contact_bodies: {missing} are not bodies of this simulation; it has "
                f"{[n for n in names if n]}."
            )
        effector = [names.index(n) for n in self.effector_bodies]
        # The end-effector's subtree: MuJoCo numbers every body after its parent.
        below = np.zeros(model.nbody, dtype=bool)
        below[effector] = True
        for b in range(1, model.nbody):
            below[b] |= below[model.body_parentid[b]]
        robot = np.isin(model.body_rootid, model.body_rootid[effector])
        movable = model.body_weldid != 0
        self.model, self.data = model, data
        self.geom_body = model.geom_bodyid.copy()
        self.effector = below
        self.partner = movable & ~robot

    def __call__(self) -> bool:
        model, data = self.handles()
        if model is not self.model or data is not self.data:
            self._bind(model, data)
        contacts = self.data.contact[: self.data.ncon]
        if not len(contacts):
            return False
        b1, b2 = self.geom_body[contacts.geom1], self.geom_body[contacts.geom2]
        return bool(np.any((self.effector[b1] & self.partner[b2]) | (self.effector[b2] & self.partner[b1])))


def contact_cue(backend, env, effector_bodies: list[str], env_type: str) -> ContactCue:
    """The cue for a branching backend's env, or a Refusal naming the flag to turn it off."""
    handles = getattr(backend, "mujoco_handles", None)
    if handles is None:
        raise Refusal(
            f"--env.type={env_type} has no MuJoCo simulation for the contact cue: "
            "set --trigger.contact_cue=false."
        )
    return ContactCue(lambda: handles(env), effector_bodies)
