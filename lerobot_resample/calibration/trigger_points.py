"""Where triggers fall along recorded episodes, and a trigger threshold calibrated from the demos.

`collect` records each episode's reset seed (`meta/resample_collect.json`) next to its actions, so
an episode replays exactly from `reset(seed)`. The replay gives what the dataset does not store:
the simulator's contact cue. Every replayed observation must equal the recorded one, so a dataset
recorded in another task or simulator version is refused, not misread.

Calibration (`--trigger.calibrate`, on whenever the demos can be replayed) lowers the threshold
only as far as needed for at least `--trigger.calibrate_share` of the demos to hold a trigger
point, so the fixed threshold stays wherever the demos already trigger. Where the engagement cues
stay off in too many demos (a task with no physical interaction, such as reach), it falls back to
speed alone (both cues off) and says so.
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np
from lerobot.datasets import LeRobotDataset
from lerobot.envs.configs import EnvConfig
from lerobot.utils.constants import ACTION

from ..algorithm.triggers import InteractionConfig, TriggerSchedule
from ..branching import get_branching_backend
from ..branching.contact import ContactCue, contact_cue
from ..datasets.frames import policy_feature_keys, read_frame_columns, recorded_observation
from ..datasets.outputs import COLLECT_SIDECAR, read_sidecar
from ..errors import Refusal

REPLAY_ATOL = 1e-4


@dataclass
class EpisodeTriggers:
    episode: int
    frames: int
    # eta at every frame (0 before `min_step` counts too), and the steps where the schedule fired,
    # with the cues engaged there (None: no cue in use).
    eta: np.ndarray
    steps: list[int]
    cues: list[list[str] | None]


def episode_contacts(
    env,
    env_cfg: EnvConfig,
    contact,
    seed: int,
    actions: np.ndarray,
    recorded: dict[str, np.ndarray],
    episode: int,
) -> np.ndarray:
    """The contact cue at every frame of a recorded episode, replayed from `reset(seed)`.

    Raises:
        Refusal: a replayed observation differs from the recorded one (another task or env).
    """
    raw, _ = env.reset(seed=seed)
    flags = np.zeros(len(actions), dtype=bool)
    for t, action in enumerate(actions):
        for key, value in recorded_observation(env_cfg, raw).items():
            if key in recorded and not np.allclose(value, recorded[key][t], atol=REPLAY_ATOL):
                raise Refusal(
                    f"Replaying episode {episode} (seed {seed}) in --env.type={env_cfg.type} --env.task={env_cfg.task} "
                    f"diverged from the dataset at frame {t} ({key}): the dataset was recorded in another env or "
                    "task. Use the flags it was collected with."
                )
        flags[t] = contact()
        raw, *_ = env.step(np.asarray(action, dtype=np.float32))
    return flags


def episode_triggers(
    cfg: InteractionConfig, episode: int, observations: np.ndarray, contacts: np.ndarray | None
) -> EpisodeTriggers:
    """Run the trigger schedule along one recorded episode (`observations`: its `cfg.observation_key` rows)."""
    schedule = TriggerSchedule(cfg)
    eta, steps, cues = np.zeros(len(observations)), [], []
    for t, row in enumerate(observations):
        contact = None if contacts is None else bool(contacts[t])
        if schedule(t, {cfg.observation_key: row}, contact):
            steps.append(t)
            cues.append(schedule.last_cues)
        eta[t] = schedule.last_eta if t >= cfg.min_step else 0.0
    return EpisodeTriggers(episode, len(observations), eta, steps, cues)


def scripted_episode_triggers(
    env, env_cfg: EnvConfig, expert, cfg: InteractionConfig, seed: int, steps: int
) -> EpisodeTriggers:
    """Where `cfg` (resolved) fires along one scripted episode run live in `env` from `reset(seed)`,
    the contact cue read from the live simulation: for an env whose demos cannot be replayed here
    (LIBERO's, which record no reset seeds)."""
    obs, _ = env.reset(seed=seed)
    contact = trigger_contact(cfg, env, env_cfg.type)
    rows, contacts = [], []
    for _ in range(steps):
        rows.append(recorded_observation(env_cfg, obs)[cfg.observation_key])
        contacts.append(contact() if contact is not None else False)
        obs, _, terminated, truncated, _ = env.step(expert(obs))
        if terminated or truncated:
            break
    return episode_triggers(cfg, seed, np.stack(rows), np.array(contacts) if contact is not None else None)


def along_episodes(
    cfg: InteractionConfig, columns: dict[str, np.ndarray], contacts: dict[int, np.ndarray] | None
) -> list[EpisodeTriggers]:
    """`episode_triggers` for every episode of dataset `columns` (`datasets.frames.read_frame_columns`)."""
    episodes = columns["episode_index"]
    return [
        episode_triggers(
            cfg,
            int(e),
            columns[cfg.observation_key][episodes == e],
            None if contacts is None else contacts[int(e)],
        )
        for e in np.unique(episodes)
    ]


def replay_contacts(
    env, env_cfg: EnvConfig, contact, columns: dict[str, np.ndarray], seeds: dict[int, int], actions_key: str
) -> dict[int, np.ndarray]:
    """`episode_contacts` of every episode in `columns`, which holds the recorded observations."""
    recorded_keys = [k for k in policy_feature_keys(env_cfg) if k in columns]
    out = {}
    for e in np.unique(columns["episode_index"]):
        rows = columns["episode_index"] == e
        recorded = {k: columns[k][rows] for k in recorded_keys}
        out[int(e)] = episode_contacts(
            env, env_cfg, contact, seeds[int(e)], columns[actions_key][rows], recorded, int(e)
        )
    return out


def calibrated_threshold(cfg: InteractionConfig, etas: list[np.ndarray], share: float) -> float | None:
    """The threshold under which at least `share` of the demos (their eta traces under `cfg`) hold a
    step above it: `cfg.threshold` if that already does, else just below the peak eta of the demo
    that makes up the share; None when the cues leave too many demos at eta 0."""
    need = max(1, math.ceil(share * len(etas)))
    peaks = np.sort([float(e.max()) if len(e) else 0.0 for e in etas])[::-1]
    if peaks[need - 1] <= 0:
        return None
    return min(cfg.threshold, float(np.nextafter(peaks[need - 1], -np.inf)))


def speed_only(cfg: InteractionConfig) -> InteractionConfig:
    return replace(cfg, gripper_cue=False, contact_cue=False)


def calibrate_on(cfg: InteractionConfig, etas_under, share: float) -> tuple[InteractionConfig, str]:
    """`cfg` with the calibrated threshold, falling back to speed alone when the engagement cues
    leave too many demos without any; and a line saying what was chosen.

    Args:
        etas_under: `cfg -> the demos' eta traces` under that config.
    """
    threshold = calibrated_threshold(cfg, etas_under(cfg), share)
    fallback = ""
    if threshold is None:
        cfg = speed_only(cfg)
        threshold = calibrated_threshold(cfg, etas_under(cfg), share)
        fallback = "; the engagement cues stayed off in too many demos, so speed alone decides"
    if threshold is None:
        raise Refusal(
            f"Trigger calibration: too few demos are longer than --trigger.min_step={cfg.min_step} frames "
            "(or set --trigger.calibrate=false)."
        )
    chosen = replace(cfg, threshold=threshold)
    etas = etas_under(chosen)
    held = sum(float(e.max(initial=0.0)) > threshold for e in etas)
    note = (
        f"trigger calibration: threshold {threshold:.4g} (fixed {cfg.threshold:g}), {held} of {len(etas)} "
        f"demos hold a trigger point{fallback}"
    )
    logging.info(note)
    return chosen, note


def collect_record(root: Path, env_cfg: EnvConfig, flag: str = "--dataset.root") -> dict | None:
    """The dataset's `collect` record (reset seeds per episode), None if `collect` did not write it.

    Raises:
        Refusal: `collect` recorded it in another env type or task than the flags say.
    """
    record = read_sidecar(root, COLLECT_SIDECAR)
    if record is None:
        return None
    recorded = (record["env"]["type"], record["env"].get("task"))
    if recorded != (env_cfg.type, env_cfg.task):
        raise Refusal(
            f"{flag}={root} was collected with --env.type={recorded[0]} --env.task={recorded[1]}, not "
            f"--env.type={env_cfg.type} --env.task={env_cfg.task}: pass the flags it was collected with."
        )
    return record


def check_replayable(
    trigger: InteractionConfig, root: Path, env_cfg: EnvConfig, flag: str = "--dataset.root"
) -> None:
    """The contact cue along recorded episodes needs their reset seeds, which `collect` records."""
    if not replayable(trigger, root, env_cfg, flag):
        raise Refusal(
            f"{flag}={root} has no {COLLECT_SIDECAR} (the reset seed of each episode, written by "
            "`lerobot-resample collect`), so its episodes cannot be replayed for the contact cue: "
            "set --trigger.contact_cue=false to use the recorded observations alone."
        )


def replayable(
    trigger: InteractionConfig, root: Path, env_cfg: EnvConfig, flag: str = "--dataset.root"
) -> bool:
    """Whether `trigger`'s cues can be computed along the dataset's episodes."""
    return not trigger.contact_cue or collect_record(root, env_cfg, flag) is not None


def wants_calibration(trigger: InteractionConfig, root: Path, env_cfg: EnvConfig) -> bool:
    """`--trigger.calibrate`, its unset default resolved: calibrate whenever the demos allow it."""
    if trigger.calibrate is not None or not trigger.uses_cues:
        return bool(trigger.calibrate) and trigger.uses_cues
    if replayable(trigger, root, env_cfg):
        return True
    logging.warning(
        "Trigger threshold not calibrated: the demos have no %s to replay them for the contact cue "
        "(fixed --trigger.threshold=%g).",
        COLLECT_SIDECAR,
        trigger.threshold,
    )
    return False


def trigger_contact(trigger: InteractionConfig, env, env_type: str) -> ContactCue | None:
    """The contact test of `env` that `trigger` (resolved) asks for; None with the cue off."""
    if not (trigger.uses_cues and trigger.contact_cue):
        return None
    return contact_cue(get_branching_backend(env_type), env, trigger.contact_bodies, env_type)


def check_episodes_fit(env_cfg: EnvConfig, lengths: list[int]) -> None:
    """The env's time limit must hold every episode replayed in it for the contact cue."""
    limit = getattr(env_cfg, "episode_length", None)
    if limit is not None and lengths and limit < max(lengths):
        raise Refusal(
            f"--env.episode_length={limit} is shorter than the longest demo ({max(lengths)} frames), which "
            f"is replayed for the contact cue: use --env.episode_length>={max(lengths)}, or "
            "--trigger.contact_cue=false."
        )


def dataset_triggers(
    trigger: InteractionConfig,
    env_cfg: EnvConfig,
    env,
    contact,
    repo_id: str,
    root: Path,
    calibrate: bool,
) -> tuple[InteractionConfig, list[EpisodeTriggers], str | None]:
    """Where `trigger` (resolved for the env type) fires along a dataset's episodes, replayed in
    `env` for the contact cue; with `calibrate` (`wants_calibration`), calibrated on them first.

    Returns:
        The settings used (calibrated or not), each episode's trigger points, the calibration note.
    """
    dataset = LeRobotDataset(repo_id, root=root)
    features = dataset.meta.features
    state_keys = [
        k
        for k in policy_feature_keys(env_cfg)
        if k in features and features[k]["dtype"] not in ("image", "video")
    ]
    columns = read_frame_columns(dataset, sorted({*state_keys, trigger.observation_key, ACTION} - {None}))
    contacts = None
    if trigger.contact_cue and trigger.uses_cues and replayable(trigger, root, env_cfg):
        seeds = {e["episode_index"]: e["seed"] for e in collect_record(root, env_cfg)["episodes"]}
        check_episodes_fit(env_cfg, [int(n) for n in dataset.meta.episodes["length"]])
        contacts = replay_contacts(env, env_cfg, contact, columns, seeds, ACTION)
    note = None
    if calibrate:
        trigger, note = calibrate_on(
            trigger, lambda c: [t.eta for t in along_episodes(c, columns, contacts)], trigger.calibrate_share
        )
    return trigger, along_episodes(trigger, columns, contacts), note
