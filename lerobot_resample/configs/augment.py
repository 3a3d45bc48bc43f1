"""`augment`'s settings: every flag, checked before any rollout, and the record a resume compares.

`validate()` reads only files' metadata (the dataset's `info.json`, the checkpoints'
`config.json`) and has no side effects; loading the env, the policy and the critic is a
separate step (`pipeline/augment.py: load_context`). The knobs are those of docs/method.md:
K, H_e, H, the score, validity, the trigger and the strategy (resample, or the paper's
baselines naive and random).
"""

import dataclasses
import math
import os
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import ClassVar

from lerobot.datasets import LeRobotDatasetMetadata
from lerobot.envs.configs import EnvConfig

from ..algorithm.exploration import ExplorationSettings
from ..algorithm.labellers import check_labeller
from ..algorithm.scoring import SCORE_MODES
from ..algorithm.triggers import InteractionConfig
from ..branching import get_branching_backend
from ..calibration.trigger_points import check_replayable
from ..datasets import outputs
from ..datasets.mixing import dropped_last_frames
from ..datasets.outputs import DatasetRef, OutputRef, relative_path
from ..distributed.config import RayConfig
from ..envs import MetaworldStateEnvConfig, env_record, env_task_ids, require_simulator, single_task_env
from ..envs.compatibility import (
    check_critic_fits_env,
    check_dataset_matches_env,
    check_demos_task,
    check_policy_fits_env,
)
from ..errors import Refusal
from ..policies.coverage_critic.sample_cache import policy_fingerprint
from ..policies.support import check_rollout_support
from ..utils.inputs import check_checkpoint, check_dataset_files, check_device, requested_device
from ..utils.paths import LAST_CHECKPOINT, PathFlags

STRATEGIES = ("resample", "naive", "random")
# Where source rollouts start (`--source`): every seed of the range, or where the base fails.
SOURCES = ("all", "failures")
RANDOM_MODES = ("uniform", "gaussian")
EXPLORATORY_FRAMES = ("keep", "drop")
SELECTIONS = ("critic", "random")


def min_trainable_frames(policy_cfg) -> int:
    """The shortest episode that holds a frame `lerobot-train` samples for this policy: its
    sampler never starts a training window in an episode's last `drop_n_last_frames` frames."""
    return dropped_last_frames(policy_cfg) + 1


@dataclass
class MixOptions:
    # Fraction of the mix's frames that come from recovery episodes; None: do not mix.
    ratio: float | None = None
    # Repo id of the mix; default: --output.repo_id + `_mix`.
    repo_id: str = ""
    # Folder of the mix; default: beside --output.root, + `_mix`.
    root: str | None = None


@dataclass
class AugmentConfig(PathFlags):
    # The demonstrations: their episodes calibrate the trigger; recovery data joins them.
    dataset: DatasetRef = field(default_factory=DatasetRef)
    # The simulator to roll out and branch in: --env.type, then its own flags. Several LIBERO tasks
    # (`--env.task_ids='[0,1]'`) make a multi-task run: source rollout i runs in task id i mod n.
    env: EnvConfig = field(default_factory=MetaworldStateEnvConfig)
    # Where the recovery episodes go, and their upload (--output.push_to_hub, --output.private).
    output: OutputRef = field(default_factory=lambda: OutputRef("local/recovery"))
    # resample (K candidates scored by the critic), naive (plain rollouts) or random (a random branch).
    strategy: str = "resample"
    # Source rollouts to run at most (rollout i resets with seed + i).
    n_episodes: int = 50
    # Added-frame budget: stop once the kept episodes hold this many frames. Or give it as the
    # fraction of recovery frames in demos + recovery (`target_ratio`); neither: no budget.
    max_frames: int | None = None
    # The added-frame budget as the recovery share of demos + recovery frames.
    target_ratio: float | None = None
    num_candidates: int = 8  # K
    exploratory_steps: int = 8  # H_e
    horizon: int = 32  # H: exploratory + recovery steps scored per candidate
    # How J_dev and J_rec rank the K candidates: rank (default, best measured), affine, zscore, log or
    # raw (docs/method.md).
    score: str = "rank"
    # How --strategy=resample orders its K policy-sampled candidates for the validity check: `critic`
    # (by min(J_dev, J_rec) of the coverage critic, eqs. 4-6) or `random` (a seeded random order: the
    # critic-free arm, everything else as RESample; a --critic.path given still scores, for the record).
    selection: str = "critic"
    # Validity needs task success within the time limit (docs/method.md, "Validity").
    require_success: bool = True
    # Candidates continued to the time limit per trigger, best first, until one is valid. The
    # paper checks only the selected one (Alg. 1); more trade compute for yield.
    validity_checks: int = 1
    # Frames of the main rollout before the trigger to prepend to a kept episode.
    prefix_steps: int = 0
    # The exploratory segment's frames in a kept episode: `keep` them (their labels are the inserted
    # actions, so the fine-tune also imitates the deviation) or `drop` them (the episode starts in the
    # state the deviation led to, and every label is the policy's own recovery).
    exploratory_frames: str = "drop"
    # Shortest kept episode, in stored frames. Unset: the fewest the fine-tuned policy can train on
    # (`min_trainable_frames`: 8 for LeRobot's diffusion policy), so a branch triggered just before
    # success, a frame or two long and scored high, never fills the mix with frames nothing samples.
    min_episode_frames: int | None = None
    # Who labels the kept episodes' frames: `policy` (the executed actions) or `expert` (the env's
    # scripted expert's action at each stored state: DAgger's corrective labels).
    relabel: str = "policy"
    # Who drives a kept branch after its exploratory segment: `policy` or `expert` (the episode is
    # then the expert's correction from the deviated state).
    recovery_driver: str = "policy"
    # --strategy=random: uniform actions in the action space, or gaussian around the policy's chunk.
    random_mode: str = "uniform"
    # Std of the Gaussian random mode, in action units around the policy's chunk.
    random_noise_std: float = 0.3
    # When to branch: the interaction cues and threshold (`--trigger.<field>`).
    trigger: InteractionConfig = field(default_factory=InteractionConfig)
    # Noise (in action stds) that makes a deterministic policy's K candidates differ.
    deterministic_noise_std: float = 0.1
    # Source rollout i resets with seed + i.
    seed: int = 100_000
    # Which initial states the source rollouts start from: `all` (rollout i resets with seed + i) or,
    # beyond the paper, `failures`: only those where the base policy fails, found by a probe of
    # --probe_episodes plain rollouts of the base on seeds seed, seed + 1, ... (docs/method.md).
    source: str = "all"
    # Plain rollouts of the base `--source=failures` probes; unset: 2 x --n_episodes.
    probe_episodes: int | None = None
    # Torch device for the policy and the critic (cpu, cuda, mps).
    device: str = "cpu"
    # Continue an interrupted run into --output.root (finished rollouts are kept).
    resume: bool = False
    # Replace the datasets --output.root (and --mix.root) already hold.
    overwrite: bool = False
    # With --output.push_to_hub: write the card, list every file and tag a push creates, send nothing.
    dry_run: bool = False
    # Also mix the result with the demos (`--mix.ratio`), as the `mix` command does.
    mix: MixOptions = field(default_factory=MixOptions)
    # Where the source rollouts run: here (`--ray.num_workers=0`) or on N Ray actors, same result.
    ray: RayConfig = field(default_factory=RayConfig)
    # Accept a critic trained against another base policy than --policy.path (its config records which).
    any_critic_base: bool = False
    # Filled from --policy.path and --critic.path.
    policy_path: str | None = None
    # Filled from --critic.path: the coverage critic that --strategy=resample scores with; for several
    # tasks, a folder with one critic per task id, `task_<id>/` (the paper trains one per task).
    critic_path: str | None = None

    PATH_FLAGS: ClassVar[dict[str, str]] = {"policy": "policy_path", "critic": "critic_path"}
    # Fields that say where the result goes or how the run is driven, not what it contains: a
    # resumed run may change them. Every other field is part of `record()`.
    RUN_ONLY_FIELDS: ClassVar[tuple[str, ...]] = (
        "output",
        "device",
        "resume",
        "overwrite",
        "dry_run",
        "any_critic_base",
        "mix",
        "ray",
    )

    def _take_policy_device(self) -> None:
        """`--policy.device` (lerobot-train's and lerobot-eval's spelling) and `--device` are one
        setting: the policy's and the critic's device, a device this machine has."""
        given = requested_device(self.path_overrides.get("policy", []))
        if given is not None and self.device not in ("cpu", given):
            raise Refusal(
                f"--device={self.device} and --policy.device={given} name one setting twice: give one."
            )
        self.device = given or self.device
        check_device(self.device, "--device")

    def validate(self) -> LeRobotDatasetMetadata:
        """Every check that needs no rollout and loads no model; returns the demos' metadata.

        Raises:
            Refusal: naming the flag to change and how.
        """
        trigger = self._validate_flags()
        root = self.dataset.path
        inputs = {
            "--dataset.root": root,
            "--policy.path": self.policy_path,
            "--critic.path": self.critic_path,
        }
        outputs.check_apart("--output.root", self.output.path, inputs)
        if self.mix.ratio is not None:
            outputs.check_apart(
                "--mix.root", self.mix_ref.path, {**inputs, "--output.root": self.output.path}
            )
        if not outputs.is_dataset(root):
            raise Refusal(f"--dataset.root={root} holds no LeRobotDataset (no meta/info.json).")
        check_dataset_files(root, "--dataset.root")
        meta = LeRobotDatasetMetadata(self.dataset.repo_id, root=root)
        check_dataset_matches_env(meta, self.env)
        check_demos_task(meta, self.env)
        trigger.check_fits(meta.features)
        if trigger.calibrate and self.strategy != "naive":
            check_replayable(trigger, root, self.env)
        self._validate_policy()
        if self.uses_critic:
            self._validate_critic()
        if self.strategy != "naive":
            get_branching_backend(self.env.type)
        outputs.check_output_root(
            self.output.path, resume=self.resume, overwrite=self.overwrite, flag="--output.root"
        )
        self._check_free_space(meta, trigger)
        self._check_candidate_memory(meta)
        if self.mix.ratio is not None:
            outputs.check_output_root(
                self.mix_ref.path, resume=None, overwrite=self.overwrite, flag="--mix.root"
            )
        return meta

    def _check_candidate_memory(self, meta: LeRobotDatasetMetadata) -> None:
        """The K candidate branches of one trigger fit in memory: each holds H steps of observations
        and actions, and the policy's batched call takes K observations at float32 (an estimate
        that leaves out the policy's own activations, so it errs low). Refused when over half of
        the memory this machine has free, naming --num_candidates."""
        if self.strategy == "naive":
            return
        frame = outputs.frame_bytes(meta.features)
        needed = self.num_candidates * (self.horizon + 4) * frame
        free = os.sysconf("SC_AVPHYS_PAGES") * os.sysconf("SC_PAGE_SIZE")
        if needed > free // 2:
            per = (self.horizon + 4) * frame
            raise Refusal(
                f"--num_candidates={self.num_candidates} x --horizon={self.horizon} needs about "
                f"{needed / 2**30:.1f} GiB for one trigger's branches ({per / 2**10:.0f} KiB each), over half "
                f"the {free / 2**30:.1f} GiB free: use --num_candidates={max(1, free // 2 // per)} or fewer."
            )

    def _check_free_space(self, meta: LeRobotDatasetMetadata, trigger: InteractionConfig) -> None:
        """Room for the most frames this run can keep, twice (the journal, then the dataset)."""
        episode_length = getattr(self.env, "episode_length", 1000)
        frames = self.n_episodes * max(episode_length, trigger.max_triggers_per_episode * self.horizon)
        budget = self.frame_budget(meta.total_frames)
        if budget is not None:
            frames = min(frames, budget + episode_length)
        outputs.check_free_space(
            self.output.path,
            2 * frames * outputs.frame_bytes(meta.features),
            "--output.root",
            f"{frames} recovery frames at most, twice: the journal, then the dataset",
        )

    def _validate_flags(self) -> InteractionConfig:
        """The checks of the flags alone; returns the trigger settings resolved for the env type."""
        require_simulator(self.env)
        self.ray.validate()
        self.dataset.check("dataset", " (the demonstrations the recovery data extends)")
        self.output.check("output")
        self.output.check_push()
        if self.mix.ratio is not None:
            self.mix_ref.check("mix")
        if self.strategy not in STRATEGIES:
            raise Refusal(f"--strategy must be one of {STRATEGIES}, got {self.strategy!r}.")
        if self.num_candidates < 1:
            raise Refusal(f"--num_candidates (K) must be >= 1, got {self.num_candidates}.")
        if not 1 <= self.exploratory_steps < self.horizon:
            raise Refusal(
                f"Need 1 <= --exploratory_steps (H_e) < --horizon (H), got H_e={self.exploratory_steps}, "
                f"H={self.horizon}: the recovery segment would be empty."
            )
        if self.score not in SCORE_MODES:
            raise Refusal(f"--score must be one of {SCORE_MODES}, got {self.score!r}.")
        if self.selection not in SELECTIONS:
            raise Refusal(f"--selection must be one of {SELECTIONS}, got {self.selection!r}.")
        if self.selection != "critic" and self.strategy != "resample":
            raise Refusal(
                f"--selection={self.selection} orders RESample's policy-sampled candidates; "
                f"--strategy={self.strategy} has its own: use --strategy=resample, or drop --selection."
            )
        if self.random_mode not in RANDOM_MODES:
            raise Refusal(f"--random_mode must be one of {RANDOM_MODES}, got {self.random_mode!r}.")
        if not 1 <= self.validity_checks <= self.num_candidates:
            raise Refusal(
                f"--validity_checks must be in [1, --num_candidates={self.num_candidates}], "
                f"got {self.validity_checks}."
            )
        if self.n_episodes < 1:
            raise Refusal(f"--n_episodes must be >= 1, got {self.n_episodes}.")
        if self.seed < 0:
            raise Refusal(f"--seed must be >= 0 (source rollout i resets with seed + i), got {self.seed}.")
        self._validate_source()
        self._take_policy_device()
        for flag in ("deterministic_noise_std", "random_noise_std"):
            value = getattr(self, flag)
            if not (math.isfinite(value) and value >= 0):
                raise Refusal(f"--{flag} must be finite and >= 0, got {value}.")
        if self.max_frames is not None and self.target_ratio is not None:
            raise Refusal("Give the budget as --max_frames or as --target_ratio, not both.")
        for flag, ratio in (("--target_ratio", self.target_ratio), ("--mix.ratio", self.mix.ratio)):
            if ratio is not None and not 0 <= ratio < 1:
                raise Refusal(f"{flag} is a fraction of frames in [0, 1), got {ratio}.")
        if self.max_frames is not None and self.max_frames < 1:
            raise Refusal(f"--max_frames must be >= 1, got {self.max_frames}.")
        if self.prefix_steps < 0:
            raise Refusal(f"--prefix_steps must be >= 0, got {self.prefix_steps}.")
        if self.min_episode_frames is not None and self.min_episode_frames < 1:
            raise Refusal(f"--min_episode_frames must be >= 1, got {self.min_episode_frames}.")
        if self.exploratory_frames not in EXPLORATORY_FRAMES:
            raise Refusal(
                f"--exploratory_frames must be one of {EXPLORATORY_FRAMES}, got {self.exploratory_frames!r}."
            )
        for flag, name in (("--relabel", self.relabel), ("--recovery_driver", self.recovery_driver)):
            check_labeller(name, self.env.type, flag)
        if self.recovery_driver != "policy" and self.strategy == "naive":
            raise Refusal(
                f"--recovery_driver={self.recovery_driver} drives a branch after its exploratory segment; "
                "--strategy=naive has none: use --strategy=resample or random, or --relabel instead."
            )
        if self.exploratory_frames == "drop" and self.prefix_steps:
            raise Refusal(
                "--prefix_steps > 0 with --exploratory_frames=drop would join the main rollout to the "
                "deviated state across the dropped frames: set --prefix_steps=0 or --exploratory_frames=keep."
            )
        self.trigger.validate()
        return self.trigger.resolved(self.env.type)

    def _validate_policy(self) -> None:
        check_rollout_support(self.policy_path, "--policy.path")
        policy_cfg = check_checkpoint(self.policy_path, "--policy.path")
        check_policy_fits_env(policy_cfg, self.env, self.policy_path)
        trainable = min_trainable_frames(policy_cfg)
        if self.min_episode_frames is not None and self.min_episode_frames < trainable:
            raise Refusal(
                f"--min_episode_frames={self.min_episode_frames} keeps episodes in which the {policy_cfg.type} "
                f"policy trains on no frame (lerobot-train never samples an episode's last "
                f"drop_n_last_frames={trainable - 1}): use --min_episode_frames>={trainable}, or leave it unset."
            )
        chunk = getattr(policy_cfg, "n_action_steps", None)
        if self.strategy == "resample" and chunk is not None and self.exploratory_steps > chunk:
            raise Refusal(
                f"--exploratory_steps (H_e) = {self.exploratory_steps} exceeds the policy's chunk of "
                f"{chunk} actions (n_action_steps): lower --exploratory_steps."
            )

    def _validate_critic(self) -> None:
        for task_id in self.task_ids:
            self._validate_critic_at(self.critic_path_for(task_id), task_id)

    def _validate_critic_at(self, path: str | None, task_id: int | None) -> None:
        if not path or not Path(path, "config.json").is_file():
            each = (
                f"; with --env.task_ids={self.task_ids} it is a folder with one critic per task, "
                f"{self.critic_path}/task_<id> (each `lerobot-resample train-critic --task=<its task> --output_dir=...`)"
                if self.multi_task
                else ""
            )
            raise Refusal(
                f"--critic.path={path} is not a coverage critic checkpoint{each}; --strategy=resample "
                "needs one (train it with `lerobot-resample train-critic`)."
            )
        cfg = check_checkpoint(path, "--critic.path", critic=True)
        check_critic_fits_env(cfg, self.env, path)
        other_base = cfg.base_policy and cfg.base_policy != policy_fingerprint(Path(self.policy_path))
        if other_base and not self.any_critic_base:
            raise Refusal(
                f"--critic.path={path} was trained against another base policy than "
                f"--policy.path={self.policy_path}: its coverage scores that policy's actions. Train one "
                f"against this policy (`lerobot-resample train-critic --policy.path={self.policy_path}`), "
                "or pass --any_critic_base=true to use it anyway."
            )

    @property
    def task_ids(self) -> list[int | None]:
        """The env's task ids (LIBERO's `--env.task_ids`), or [None] for an env of one task."""
        return env_task_ids(self.env)

    @property
    def multi_task(self) -> bool:
        return len(self.task_ids) > 1

    def task_of_rollout(self, index: int) -> int | None:
        """The task id source rollout `index` runs in: round-robin over --env.task_ids, so each task
        gets n_episodes / n rollouts (+-1), in the same order on every rerun and every Ray worker."""
        return self.task_ids[index % len(self.task_ids)]

    def task_env(self, task_id: int | None) -> EnvConfig:
        """The env config of one task of the run (the run's own when it has one task)."""
        return single_task_env(self.env, task_id)

    def critic_path_for(self, task_id: int | None) -> str | None:
        """The critic of one task: --critic.path itself, or for several tasks its `task_<id>`: a
        checkpoint, or the `--output_dir` of `train-critic --task=<that task's string>`."""
        if not self.multi_task or not self.critic_path:
            return self.critic_path
        task_dir = Path(self.critic_path) / f"task_{task_id}"
        trained = task_dir / LAST_CHECKPOINT
        return str(trained if trained.is_dir() else task_dir)

    def _validate_source(self) -> None:
        if self.source not in SOURCES:
            raise Refusal(f"--source must be one of {SOURCES}, got {self.source!r}.")
        if self.probe_episodes is not None and self.probe_episodes < 1:
            raise Refusal(f"--probe_episodes must be >= 1, got {self.probe_episodes}.")
        if self.source == "failures" and (self.multi_task or self.ray.enabled):
            raise Refusal(
                "--source=failures probes one task's base rollouts in this process: run it with one "
                "--env.task_ids entry and --ray.num_workers=0, or use --source=all."
            )

    @property
    def n_probes(self) -> int:
        """The plain rollouts of the base `--source=failures` probes."""
        return self.probe_episodes or 2 * self.n_episodes

    def exploration(self, policy_cfg, source_seeds: tuple[int, ...] | None = None) -> ExplorationSettings:
        """The settings the exploration loop reads, for the base policy of config `policy_cfg` (and
        the seeds of the source rollouts, where they are not seed + i): each field of
        `ExplorationSettings` is this config's own field or property of that name, but for those
        derived here."""
        derived = {"min_frames": self.episode_min_frames(policy_cfg), "source_seeds": source_seeds}
        names = [f.name for f in dataclasses.fields(ExplorationSettings) if f.name not in derived]
        return ExplorationSettings(**{name: getattr(self, name) for name in names}, **derived)

    def episode_min_frames(self, policy_cfg) -> int:
        """`--min_episode_frames`, or the policy's `min_trainable_frames` when unset."""
        return self.min_episode_frames or min_trainable_frames(policy_cfg)

    @property
    def first_kept_step(self) -> int:
        """Index, within a branch from the trigger, of its first stored frame."""
        return self.exploratory_steps if self.exploratory_frames == "drop" else 0

    @property
    def uses_critic(self) -> bool:
        return bool(self.critic_path) or (self.strategy == "resample" and self.selection == "critic")

    @property
    def mix_ref(self) -> OutputRef:
        root = self.mix.root or str(self.output.path.parent / f"{self.output.path.name}_mix")
        return OutputRef(self.mix.repo_id or f"{self.output.repo_id}_mix", root)

    def frame_budget(self, demo_frames: int) -> int | None:
        if self.max_frames is not None:
            return self.max_frames
        if self.target_ratio is not None:
            return math.ceil(self.target_ratio / (1 - self.target_ratio) * demo_frames)
        return None

    def record(self) -> dict:
        """What decides the result: a rerun with another record cannot continue this one. Its paths
        (the demos, the policy, the critic) are relative to --output.root, so no file the run writes
        names an absolute local path."""
        record = {}
        for f in dataclasses.fields(self):
            if f.name in self.RUN_ONLY_FIELDS:
                continue
            value = getattr(self, f.name)
            if isinstance(value, EnvConfig):
                value = env_record(value)
            elif dataclasses.is_dataclass(value):
                value = asdict(value)
            record[f.name] = value
        out = self.output.path
        record["dataset"]["root"] = relative_path(self.dataset.path, out)
        record["policy_path"] = relative_path(self.policy_path, out)
        record["critic_path"] = relative_path(self.critic_path, out)
        return record
