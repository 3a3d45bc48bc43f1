"""Does a dataset, a policy or a critic fit an env? Checked from their configs, before any work.

Each check reads only metadata (the dataset's `info.json`, a checkpoint's `config.json`) and
raises a `Refusal` (`errors.py`) that names the flag to change, so a mismatch is refused up front instead
of failing inside a rollout.
"""

import logging

from lerobot.datasets import LeRobotDatasetMetadata
from lerobot.envs.configs import EnvConfig
from lerobot.utils.constants import ACTION, DEFAULT_FEATURES

from ..datasets.frames import OUTCOME_FEATURES, dataset_features_for_env, policy_feature_keys
from ..datasets.outputs import COLLECT_SIDECAR, read_sidecar
from ..datasets.provenance import PROVENANCE
from ..errors import Refusal
from .experts import has_scripted_expert

# How a camera is stored does not change what it records: frames as images or as video.
CAMERA_DTYPES = ("image", "video")


def _stored_as(feature: dict) -> str:
    return "camera" if feature["dtype"] in CAMERA_DTYPES else feature["dtype"]


def check_dataset_matches_env(meta: LeRobotDatasetMetadata, env_cfg: EnvConfig) -> None:
    """The dataset holds the features the env records (so new episodes can join it), its cameras
    stored as images or as video. Per-frame outcome columns (`next.reward`, `next.done`,
    `next.success`) the dataset lacks, as many published datasets do (LeRobot's LIBERO ones among
    them), are not required: recovery episodes are then written without them too.

    Recovery episodes are written at the demos' fps, so demos recorded at another rate than the env
    steps would be joined by episodes whose timestamps say the wrong time: refused for the env types
    whose recordings are made at the env's fps (`collect`'s, by their scripted expert), a warning
    for the others (LeRobot's published LIBERO datasets are at 10 fps, its LIBERO env says 20)."""
    env_fps = getattr(env_cfg, "fps", None)
    if env_fps is not None and meta.fps != env_fps:
        message = (
            f"--dataset.root={meta.root} was recorded at {meta.fps} fps, --env.type={env_cfg.type} steps at "
            f"{env_fps} fps"
        )
        if has_scripted_expert(env_cfg.type):
            raise Refusal(
                f"{message}: use demonstrations recorded in this env (or the env settings they came from)."
            )
        logging.warning("%s; the recovery episodes are written at the demos' %s fps.", message, meta.fps)
    have = {k: v for k, v in meta.features.items() if k not in (*DEFAULT_FEATURES, PROVENANCE)}
    expected = {
        k: v for k, v in dataset_features_for_env(env_cfg).items() if k in have or k not in OUTCOME_FEATURES
    }
    diff = []
    for key in sorted(set(expected) | set(have)):
        a, b = expected.get(key), have.get(key)
        if a is None or b is None or _stored_as(a) != _stored_as(b) or tuple(a["shape"]) != tuple(b["shape"]):
            diff.append(f"{key}: env {_describe(a)} vs dataset {_describe(b)}")
    if diff:
        raise Refusal(
            f"--dataset.root={meta.root} does not have the features --env.type={env_cfg.type} "
            f"--env.task={env_cfg.task} records, so recovery episodes could not be mixed with it: "
            + "; ".join(diff)
            + ". "
            + " ".join(
                _layout_fixes(expected, have, env_cfg, meta) or ["Use the env the demonstrations came from."]
            )
        )


def _layout_fixes(expected: dict, have: dict, env_cfg: EnvConfig, meta: LeRobotDatasetMetadata) -> list[str]:
    """What would make the env record the dataset's layout: its camera size, its camera names
    (LIBERO's `--env.camera_name_mapping`), or dropping columns the env cannot fill."""
    fixes = []
    env_cameras, data_cameras = _cameras(expected), _cameras(have)
    data_sizes = {tuple(v["shape"][:2]) for v in data_cameras.values()}
    if hasattr(env_cfg, "observation_height") and len(data_sizes) == 1:
        (height, width), *_ = data_sizes
        if any(tuple(v["shape"][:2]) != (height, width) for v in env_cameras.values()):
            fixes.append(
                f"The dataset's cameras are {height}x{width}: pass --env.observation_height={height} "
                f"--env.observation_width={width}."
            )
    unnamed = sorted(set(data_cameras) - set(env_cameras))
    if unnamed and hasattr(env_cfg, "camera_name_mapping"):
        fixes.append(
            f"The dataset names its cameras {unnamed}: map the env's cameras to those names with "
            '--env.camera_name_mapping (e.g. \'{"agentview_image": "image", '
            '"robot0_eye_in_hand_image": "wrist_image"}\').'
        )
    extra = sorted(set(have) - set(expected) - set(data_cameras))
    if extra:
        fixes.append(
            f"The env records nothing for {extra}: drop them from a copy of the demos with "
            f"`lerobot-edit-dataset --repo_id={meta.repo_id} --root={meta.root} --new_root=<copy> "
            f'--operation.type=remove_feature --operation.feature_names="{extra}"`.'
        )
    return fixes


def _cameras(features: dict) -> dict:
    return {k: v for k, v in features.items() if v["dtype"] in CAMERA_DTYPES}


def check_demos_task(meta: LeRobotDatasetMetadata, env_cfg: EnvConfig) -> None:
    """Demos that `collect` recorded in another task than `--env.task` (same features, so nothing
    else tells them apart: reach-v3 episodes would be labelled as pick-place)."""
    record = read_sidecar(meta.root, COLLECT_SIDECAR)
    recorded = record["env"].get("task") if record else None
    if recorded is not None and recorded != env_cfg.task:
        raise Refusal(
            f"--dataset.root={meta.root} was collected with --env.task={recorded}, not "
            f"--env.task={env_cfg.task}: pass the task it was collected in."
        )


def _describe(feature) -> str:
    return "missing" if feature is None else f"{feature['dtype']}{list(feature['shape'])}"


def check_policy_fits_env(policy_cfg, env_cfg: EnvConfig, path: str) -> None:
    """The env gives every input the policy reads (as the env's own processor leaves them), in the
    shapes the policy's config says, and acts in the policy's action size."""
    env_keys = policy_feature_keys(env_cfg)
    missing = sorted(k for k in policy_cfg.input_features if k not in env_keys)
    if missing:
        raise Refusal(
            f"--policy.path={path} expects {missing}, which --env.type={env_cfg.type} does not give "
            f"(it gives {sorted(env_keys)}): use a policy trained on this env's observations."
        )
    wrong = shape_mismatches(policy_cfg, dataset_features_for_env(env_cfg))
    if wrong:
        raise Refusal(
            f"--policy.path={path}: its config.json's feature shapes are not those --env.type={env_cfg.type} "
            f"gives ({'; '.join(wrong)}): use the policy trained on this env, with its own config."
        )


def shape_mismatches(policy_cfg, features: dict[str, dict]) -> list[str]:
    """The policy's inputs and action whose shape differs from the recorded `features` (LeRobot keys, as
    a dataset's `info.json` holds them; an image is compared up to the order of its axes, since the
    policy sees it channels-first)."""
    wanted = {
        **policy_cfg.input_features,
        **{k: v for k, v in policy_cfg.output_features.items() if k == ACTION},
    }
    wrong = []
    for key, feature in wanted.items():
        if key not in features:
            continue
        have, want = tuple(features[key]["shape"]), tuple(feature.shape)
        image = features[key]["dtype"] in ("image", "video")
        if (sorted(have) != sorted(want)) if image else (have != want):
            wrong.append(f"{key}: policy {list(want)}, data {list(have)}")
    return wrong


def check_critic_fits_env(critic_cfg, env_cfg: EnvConfig, path: str) -> None:
    """The critic scores actions of the env's size, from observations the env gives."""
    env_action = env_cfg.features[ACTION].shape[0] if ACTION in env_cfg.features else None
    critic_action = critic_cfg.action_feature.shape[0]
    if env_action is not None and critic_action != env_action:
        raise Refusal(
            f"--critic.path={path} scores {critic_action}-d actions, --env.type={env_cfg.type} "
            f"acts in {env_action}: train the critic on this env's demonstrations."
        )
    env_keys = policy_feature_keys(env_cfg)
    missing = sorted(
        k for k in critic_cfg.input_features if k not in env_keys and k.startswith("observation.")
    )
    if missing:
        raise Refusal(f"--critic.path={path} reads {missing}, which --env.type={env_cfg.type} does not give.")
