"""Meta-World v3 with state observations, as a LeRobot env type `metaworld_state`.

LeRobot's own `metaworld` env renders 480x480 pixels on every step and exposes only the 4-d
hand state. This one builds the task without a render mode and splits the 39-d observation
into the robot's part and the rest, so state-only diffusion/ACT policies can train and evaluate.
With `--env.cameras=[corner2]` it also renders those cameras offscreen (`MUJOCO_GL=egl`) at
`--env.image_size`, by default with shadows, reflections and multisampling off: on Mesa's
software rasteriser the 4096² shadow map dominates and these settings render several times faster
(`benchmarks/render_metaworld.py`).
"""

from __future__ import annotations

import difflib
import functools
from dataclasses import dataclass, field
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces
from lerobot.configs import FeatureType, PolicyFeature
from lerobot.envs.configs import EnvConfig
from lerobot.utils.constants import ACTION, OBS_ENV_STATE, OBS_IMAGES, OBS_STATE

from ..errors import Refusal

METAWORLD_FPS = 80
# LeRobot's `metaworld` env flips this camera's frames upside down and left-right; so do we, so
# images from both env types look alike. Other cameras come as MuJoCo renders them.
FLIPPED_CAMERAS = ("corner2",)
# The cameras of the Sawyer scene every v3 task builds on (the env checks its own model too).
METAWORLD_CAMERAS = ("topview", "corner", "corner2", "corner3", "behindGripper", "gripperPOV")
METAWORLD_MAX_PATH_LENGTH = 500
ACTION_DIM = 4
# Raw Meta-World obs: hand xyz + gripper (4), objects (14), the previous frame of both (18), goal (3).
ROBOT_STATE_DIM = 4
RAW_OBS_DIM = 39
ENV_STATE_DIM = RAW_OBS_DIM - ROBOT_STATE_DIM
# Names of each dimension, as LeRobot's name-based options read them (`relative_exclude_joints`).
# Meta-World's 39-d observation: hand xyz, gripper opening, object 1 (pos, quat wxyz), object 2
# (pos, quat), the previous frame of those 18, then the goal position.
ACTION_NAMES = ["delta_x", "delta_y", "delta_z", "gripper"]
STATE_NAMES = ["hand_x", "hand_y", "hand_z", "gripper"]
_OBJECTS = [f"{obj}_{a}" for obj in ("obj1", "obj2") for a in ("x", "y", "z", "qw", "qx", "qy", "qz")]
ENV_STATE_NAMES = [*_OBJECTS, *(f"prev_{n}" for n in STATE_NAMES + _OBJECTS), "goal_x", "goal_y", "goal_z"]
# The seed LeRobot's `metaworld` env gives MT1, so both env types draw the same task variation.
MT1_SEED = 42


def metaworld_task_names() -> list[str]:
    from lerobot.envs.metaworld import TASK_DESCRIPTIONS

    return sorted(TASK_DESCRIPTIONS)


def validate_metaworld_task(task: str | None, flag: str = "--env.task") -> str:
    names = metaworld_task_names()
    if task in names:
        return task
    close = difflib.get_close_matches(str(task), names, n=3)
    hint = f" Did you mean {', '.join(close)}?" if close else ""
    raise Refusal(f"{flag}={task!r} is not a Meta-World v3 task.{hint} Known tasks: {', '.join(names)}.")


def scripted_expert(task: str):
    """Meta-World's scripted expert for `task`; `get_action(raw_obs)` acts on the 39-d obs."""
    from lerobot.envs.metaworld import TASK_POLICY_MAPPING

    return TASK_POLICY_MAPPING[validate_metaworld_task(task)]()


def split_raw_obs(raw_obs: np.ndarray) -> dict[str, np.ndarray]:
    return {
        "agent_pos": raw_obs[:ROBOT_STATE_DIM].copy(),
        "environment_state": raw_obs[ROBOT_STATE_DIM:].copy(),
    }


def camera_names(model) -> list[str]:
    import mujoco

    return [mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_CAMERA, i) for i in range(model.ncam)]


def join_obs(agent_pos: np.ndarray, environment_state: np.ndarray) -> np.ndarray:
    """Inverse of `split_raw_obs`, also for batches (last axis)."""
    return np.concatenate([agent_pos, environment_state], axis=-1)


@functools.cache
def task_benchmark(task: str):
    """Meta-World's MT1 benchmark of `task` at `MT1_SEED`, built once per process.

    Building it resets a scratch env 100 times to draw its 50 goals (1.24 s here, most of an env's
    construction), and what it holds is a pure function of the task and the seed (it restores
    NumPy's global random state after), so every env of the task in a process shares it: an
    evaluation's B lockstep envs cost one build, not B, and are the same envs.
    """
    import metaworld

    return metaworld.MT1(task, seed=MT1_SEED)


class MetaworldStateEnv(gym.Env):
    """One Meta-World MT1 task, obs `{"agent_pos": (4,), "environment_state": (35,)}` plus, with
    `cameras`, `{"pixels": {camera: (image_size, image_size, 3) uint8}}`.

    Seeding follows LeRobot's recipe (MT1 seed 42, first train task, seeded random vector,
    `seed(s)` before each reset): `reset(seed=s)` gives the same start on any instance, any number
    of times. `terminated` is task success, `truncated` the time limit.
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": METAWORLD_FPS}
    placeholder_frame_size = 64

    def __init__(
        self,
        task: str,
        episode_length: int = METAWORLD_MAX_PATH_LENGTH,
        cameras: list[str] = (),
        image_size: int = 64,
        fast_render: bool = True,
        video_camera: str = "corner2",
    ):
        super().__init__()
        self.task = validate_metaworld_task(task)
        from lerobot.envs.metaworld import TASK_DESCRIPTIONS

        self.task_description = TASK_DESCRIPTIONS[self.task]
        self._max_episode_steps = episode_length
        self.render_mode = "rgb_array"

        mt1 = task_benchmark(self.task)
        env = mt1.train_classes[self.task]()
        env.set_task(mt1.train_tasks[0])
        env._freeze_rand_vec = False
        env.seeded_rand_vec = True
        env.max_path_length = episode_length
        self._env = env

        self.cameras = list(cameras)
        self.video_camera = video_camera
        self.image_size = image_size
        self.fast_render = fast_render
        self._renderer = None  # built at the first render: a GL context costs time and memory
        known = camera_names(env.model)
        unknown = [c for c in [*self.cameras, *([video_camera] if video_camera else [])] if c not in known]
        if unknown:
            raise Refusal(f"--env.cameras: {unknown} are not cameras of {self.task}; it has {known}.")
        spaces_ = {
            "agent_pos": spaces.Box(-np.inf, np.inf, (ROBOT_STATE_DIM,), np.float64),
            "environment_state": spaces.Box(-np.inf, np.inf, (ENV_STATE_DIM,), np.float64),
        }
        if self.cameras:
            image = spaces.Box(0, 255, (image_size, image_size, 3), np.uint8)
            spaces_["pixels"] = spaces.Dict(dict.fromkeys(self.cameras, image))
        self.observation_space = spaces.Dict(spaces_)
        self.action_space = spaces.Box(-1.0, 1.0, (ACTION_DIM,), np.float32)

    @property
    def sim_env(self):
        """The underlying Meta-World `SawyerXYZEnv` (MuJoCo model and data, task bookkeeping)."""
        return self._env

    def reset(self, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        if seed is not None:
            self._env.seed(seed)
        raw_obs, _ = self._env.reset()
        return self._observation(raw_obs), {"is_success": False}

    def step(self, action: np.ndarray):
        action = np.asarray(action, dtype=np.float32)
        if action.shape != (ACTION_DIM,):
            raise ValueError(f"Expected an action of shape ({ACTION_DIM},), got {action.shape}.")
        raw_obs, reward, _, truncated, info = self._env.step(action)
        is_success = bool(info["success"])
        info = {key: float(value) for key, value in info.items()}
        info["is_success"] = is_success
        return self._observation(raw_obs), float(reward), is_success, bool(truncated), info

    def _observation(self, raw_obs: np.ndarray) -> dict[str, Any]:
        obs = split_raw_obs(raw_obs)
        if self.cameras:
            obs["pixels"] = {camera: self.render_camera(camera) for camera in self.cameras}
        return obs

    def render_camera(self, camera: str) -> np.ndarray:
        """The current frame of one camera, rendered from the simulation's present state."""
        import mujoco

        if self._renderer is None:
            model = self._env.model
            if self.fast_render:
                model.vis.quality.offsamples = 0  # read when the renderer's framebuffer is made
            self._renderer = mujoco.Renderer(model, self.image_size, self.image_size)
            if self.fast_render:
                self._renderer.scene.flags[mujoco.mjtRndFlag.mjRND_SHADOW] = 0
                self._renderer.scene.flags[mujoco.mjtRndFlag.mjRND_REFLECTION] = 0
        self._renderer.update_scene(self._env.data, camera=camera)
        image = self._renderer.render()
        return np.flip(image, (0, 1)).copy() if camera in FLIPPED_CAMERAS else image

    def render(self) -> np.ndarray:
        """What lerobot-eval's videos show: the first observed camera, else `video_camera` (black
        frames only when that is set empty, for evaluation that needs no GL context at all)."""
        if self.cameras or self.video_camera:
            return self.render_camera(self.cameras[0] if self.cameras else self.video_camera)
        size = self.placeholder_frame_size
        return np.zeros((size, size, 3), dtype=np.uint8)

    def close(self):
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None
        self._env.close()


@EnvConfig.register_subclass("metaworld_state")
@dataclass
class MetaworldStateEnvConfig(EnvConfig):
    """`--env.type=metaworld_state --env.task=pick-place-v3`: Meta-World v3, state observations."""

    # The Meta-World v3 task (MT1), e.g. pick-place-v3, push-v3.
    task: str | None = "pick-place-v3"
    # Frames per second recorded in datasets.
    fps: int = METAWORLD_FPS
    # Time limit of an episode, in env steps.
    episode_length: int = METAWORLD_MAX_PATH_LENGTH
    # Cameras to render into `observation.images.<camera>` (METAWORLD_CAMERAS); none: state
    # only, no GL context at all.
    cameras: list[str] = field(default_factory=list)
    # Side of the rendered square images, in pixels.
    image_size: int = 64
    # Shadows, reflections and multisampling off (several times faster on a CPU rasteriser).
    fast_render: bool = True
    # The camera lerobot-eval's videos show when --env.cameras is empty, at --env.image_size;
    # "" renders black frames and needs no GL context.
    video_camera: str = "corner2"
    # The observation and action features (set from --env.cameras; not a flag to change).
    features: dict[str, PolicyFeature] = field(
        default_factory=lambda: {
            "action": PolicyFeature(type=FeatureType.ACTION, shape=(ACTION_DIM,)),
            "agent_pos": PolicyFeature(type=FeatureType.STATE, shape=(ROBOT_STATE_DIM,)),
            "environment_state": PolicyFeature(type=FeatureType.ENV, shape=(ENV_STATE_DIM,)),
        }
    )
    features_map: dict[str, str] = field(
        default_factory=lambda: {
            "action": ACTION,
            "agent_pos": OBS_STATE,
            "environment_state": OBS_ENV_STATE,
        }
    )

    @property
    def feature_names(self) -> dict[str, list[str]]:
        """Per-dimension names of the state and action features, by LeRobot key."""
        return {ACTION: ACTION_NAMES, OBS_STATE: STATE_NAMES, OBS_ENV_STATE: ENV_STATE_NAMES}

    def __post_init__(self):
        self.task = validate_metaworld_task(self.task)
        if self.episode_length <= 0:
            raise Refusal(f"--env.episode_length must be positive, got {self.episode_length}.")
        if self.image_size <= 0:
            raise Refusal(f"--env.image_size must be positive, got {self.image_size}.")
        unknown = [
            c
            for c in [*self.cameras, *([self.video_camera] if self.video_camera else [])]
            if c not in METAWORLD_CAMERAS
        ]
        if unknown:
            raise Refusal(
                f"--env.cameras / --env.video_camera: {unknown} are not Meta-World cameras; choose from "
                f"{list(METAWORLD_CAMERAS)}."
            )
        for camera in self.cameras:
            raw = f"pixels/{camera}"
            self.features[raw] = PolicyFeature(
                type=FeatureType.VISUAL, shape=(self.image_size, self.image_size, 3)
            )
            self.features_map[raw] = f"{OBS_IMAGES}.{camera}"

    @property
    def robot_type(self) -> str:
        return "sawyer"

    @property
    def gym_kwargs(self) -> dict[str, Any]:
        kwargs = {"task": self.task, "episode_length": self.episode_length}
        if self.cameras:  # state-only kwargs stay as before, so datasets recorded without cameras resume
            kwargs.update(
                cameras=list(self.cameras), image_size=self.image_size, fast_render=self.fast_render
            )
        if self.video_camera != "corner2":  # likewise: only a changed video setting enters the record
            kwargs.update(video_camera=self.video_camera)
        if not self.cameras and self.image_size != 64:
            kwargs.update(image_size=self.image_size)
        return kwargs

    def create_envs(self, n_envs: int, use_async_envs: bool = False):
        from gymnasium.vector import AutoresetMode

        def make_one():
            return MetaworldStateEnv(**self.gym_kwargs)

        if use_async_envs and n_envs > 1:
            vec = gym.vector.AsyncVectorEnv(
                [make_one] * n_envs, autoreset_mode=AutoresetMode.SAME_STEP, context="forkserver"
            )
        else:
            vec = gym.vector.SyncVectorEnv([make_one] * n_envs, autoreset_mode=AutoresetMode.SAME_STEP)
        return {self.task: {0: vec}}
