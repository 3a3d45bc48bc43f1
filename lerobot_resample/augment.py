"""`lerobot-resample augment`: recovery episodes by exploratory sampling (paper Alg. 1).

    lerobot-resample augment --dataset.repo_id=local/pick_place --dataset.root=DEMOS \
        --policy.path=<base policy> --critic.path=<coverage critic> \
        --env.type=metaworld_state --env.task=pick-place-v3 \
        --output.repo_id=local/pick_place_recovery --output.root=OUT --n_episodes=50

Source rollout `i` runs the policy from `reset(seed=seed + i)`. At interaction-critical states
(see `interaction.py`) it snapshots simulator and policy, draws K candidate chunks in one
batched call, executes each for H_e steps and lets the policy recover for H - H_e steps,
scores the candidates by coverage (`scoring.py`) and continues the best ones, in order, until one
reaches success within the time limit; that branch, from the trigger state to success, is a
recovery episode. The main rollout then continues from the snapshot along the policy's own path.
`--strategy=naive` keeps successful plain rollouts instead, `--strategy=random` replaces the
candidate chunks by random actions and picks among valid branches at random (paper Table III).
"""

import logging
import math
import sys
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np
import torch
from lerobot.configs import parser
from lerobot.configs.policies import PreTrainedConfig
from lerobot.datasets import LeRobotDataset, LeRobotDatasetMetadata
from lerobot.envs.configs import EnvConfig
from lerobot.envs.utils import env_to_policy_features
from lerobot.utils.constants import ACTION, DEFAULT_FEATURES
from tqdm import tqdm

from . import dataset_io
from .branches import Brancher, Step, branch_coverage
from .branching import get_branching_backend
from .cli import validate_or_exit
from .dataset_io import DatasetRef
from .envs import MetaworldStateEnvConfig, make_single_env, require_simulator
from .interaction import InteractionConfig, TriggerSchedule, log_trigger_mode
from .journal import RolloutJournal
from .policy_runner import PolicyRunner
from .sample_cache import load_base_policy
from .scoring import SCORE_MODES, actions_valid, candidate_scores, selection_order
from .timing import Timers

STRATEGIES = ("resample", "naive", "random")
RANDOM_MODES = ("uniform", "gaussian")
SIDECAR = "resample_augment.json"


@dataclass
class MixOptions:
    # Fraction of the mix's frames that come from recovery episodes; None: do not mix.
    ratio: float | None = None
    repo_id: str = ""
    root: str | None = None


@dataclass
class AugmentConfig:
    dataset: DatasetRef = field(default_factory=DatasetRef)
    env: EnvConfig = field(default_factory=MetaworldStateEnvConfig)
    output: DatasetRef = field(default_factory=lambda: DatasetRef("local/recovery"))
    strategy: str = "resample"
    # Source rollouts to run at most (rollout i resets with seed + i).
    n_episodes: int = 50
    # Added-frame budget: stop once the kept episodes hold this many frames. Or give it as the
    # fraction of recovery frames in demos + recovery (`target_ratio`); neither: no budget.
    max_frames: int | None = None
    target_ratio: float | None = None
    num_candidates: int = 8  # K
    exploratory_steps: int = 8  # H_e
    horizon: int = 32  # H: exploratory + recovery steps scored per candidate
    score: str = "affine"
    # Validity needs task success within the time limit (METHOD.md §2.5).
    require_success: bool = True
    # Candidates continued to the time limit per trigger, best first, until one is valid. The
    # paper checks only the selected one (Alg. 1); more trade compute for yield.
    validity_checks: int = 1
    # Frames of the main rollout before the trigger to prepend to a kept episode.
    prefix_steps: int = 0
    # Shortest branch (trigger to success) worth keeping: one triggered just before success holds
    # a frame or two of "recovery", and a high coverage score would put it first in the mix.
    min_episode_frames: int = 1
    random_mode: str = "uniform"
    # Std of the Gaussian random mode, in action units around the policy's chunk.
    random_noise_std: float = 0.3
    trigger: InteractionConfig = field(default_factory=InteractionConfig)
    # Noise (in action stds) that makes a deterministic policy's K candidates differ.
    deterministic_noise_std: float = 0.1
    seed: int = 100_000
    device: str = "cpu"
    resume: bool = False
    overwrite: bool = False
    mix: MixOptions = field(default_factory=MixOptions)
    # Filled from --policy.path and --critic.path.
    policy_path: str | None = None
    critic_path: str | None = None

    def __post_init__(self):
        self.policy_path = parser.get_path_arg("policy") or self.policy_path
        self.critic_path = parser.get_path_arg("critic") or self.critic_path

    @classmethod
    def __get_path_fields__(cls) -> list[str]:
        return ["policy", "critic"]

    def validate(self) -> "AugmentContext":
        """Every check that needs no rollout; returns what the run needs, already loaded."""
        self._validate_flags()
        root = self.dataset.path
        if not dataset_io.is_dataset(root):
            raise ValueError(f"--dataset.root={root} holds no LeRobotDataset (no meta/info.json).")
        meta = LeRobotDatasetMetadata(self.dataset.repo_id, root=root)
        _check_dataset_matches_env(meta, self.env)
        if not self.policy_path or not Path(self.policy_path, "config.json").is_file():
            raise ValueError(f"--policy.path={self.policy_path} is not a policy checkpoint (no config.json).")
        policy_cfg = PreTrainedConfig.from_pretrained(self.policy_path)
        check_policy_fits_env(policy_cfg, self.env, self.policy_path)
        chunk = getattr(policy_cfg, "n_action_steps", None)
        if self.strategy == "resample" and chunk is not None and self.exploratory_steps > chunk:
            raise ValueError(
                f"--exploratory_steps (H_e) = {self.exploratory_steps} exceeds the policy's chunk of "
                f"{chunk} actions (n_action_steps): lower --exploratory_steps."
            )
        critic = self._load_critic() if self.critic_path or self.strategy == "resample" else None
        backend = get_branching_backend(self.env.type) if self.strategy != "naive" else None
        dataset_io.check_output_root(self.output.path, resume=self.resume, overwrite=self.overwrite,
                                     flag="--output.root")
        if self.mix.ratio is not None:
            dataset_io.check_output_root(self.mix_ref.path, resume=False, overwrite=self.overwrite, flag="--mix.root")
        env = make_single_env(self.env)
        _, info = env.reset(seed=self.seed)
        if self.require_success and "is_success" not in info:
            raise ValueError(
                f"--env.type={self.env.type} reports no `is_success` in its info, and validity requires task "
                "success: pass --require_success=false (keep branches that stay valid to the time limit)."
            )
        _, policy, pre, post = load_base_policy(Path(self.policy_path), meta, self.device)
        task = _task_string(env, meta)
        runner = PolicyRunner(policy_cfg, policy, pre, post, self.env, task,
                              np.asarray(meta.stats[ACTION]["std"]), self.deterministic_noise_std)
        return AugmentContext(meta, env, backend, runner, critic, task)

    def _validate_flags(self) -> None:
        require_simulator(self.env)
        if not self.dataset.repo_id:
            raise ValueError("--dataset.repo_id is required (the demonstrations the recovery data extends).")
        if self.strategy not in STRATEGIES:
            raise ValueError(f"--strategy must be one of {STRATEGIES}, got {self.strategy!r}.")
        if self.num_candidates < 1:
            raise ValueError(f"--num_candidates (K) must be >= 1, got {self.num_candidates}.")
        if not 1 <= self.exploratory_steps < self.horizon:
            raise ValueError(
                f"Need 1 <= --exploratory_steps (H_e) < --horizon (H), got H_e={self.exploratory_steps}, "
                f"H={self.horizon}: the recovery segment would be empty."
            )
        if self.score not in SCORE_MODES:
            raise ValueError(f"--score must be one of {SCORE_MODES}, got {self.score!r}.")
        if self.random_mode not in RANDOM_MODES:
            raise ValueError(f"--random_mode must be one of {RANDOM_MODES}, got {self.random_mode!r}.")
        if not 1 <= self.validity_checks <= self.num_candidates:
            raise ValueError(
                f"--validity_checks must be in [1, --num_candidates={self.num_candidates}], got {self.validity_checks}."
            )
        if self.n_episodes < 1:
            raise ValueError(f"--n_episodes must be >= 1, got {self.n_episodes}.")
        if self.max_frames is not None and self.target_ratio is not None:
            raise ValueError("Give the budget as --max_frames or as --target_ratio, not both.")
        for flag, ratio in (("--target_ratio", self.target_ratio), ("--mix.ratio", self.mix.ratio)):
            if ratio is not None and not 0 <= ratio < 1:
                raise ValueError(f"{flag} is a fraction of frames in [0, 1), got {ratio}.")
        if self.max_frames is not None and self.max_frames < 1:
            raise ValueError(f"--max_frames must be >= 1, got {self.max_frames}.")
        if self.prefix_steps < 0:
            raise ValueError(f"--prefix_steps must be >= 0, got {self.prefix_steps}.")
        if self.min_episode_frames < 1:
            raise ValueError(f"--min_episode_frames must be >= 1, got {self.min_episode_frames}.")
        self.trigger.validate()

    def _load_critic(self):
        from .policies.coverage_critic import CoverageCriticPolicy

        if not self.critic_path or not Path(self.critic_path, "config.json").is_file():
            raise ValueError(
                f"--critic.path={self.critic_path} is not a coverage critic checkpoint; --strategy=resample "
                "needs one (train it with `lerobot-resample train-critic`)."
            )
        cfg = PreTrainedConfig.from_pretrained(self.critic_path)
        if cfg.type != "coverage_critic":
            raise ValueError(f"--critic.path={self.critic_path} is a {cfg.type!r} policy, not a coverage_critic.")
        env_action = self.env.features[ACTION].shape[0] if ACTION in self.env.features else None
        critic_action = cfg.action_feature.shape[0]
        if env_action is not None and critic_action != env_action:
            raise ValueError(
                f"--critic.path={self.critic_path} scores {critic_action}-d actions, --env.type={self.env.type} "
                f"acts in {env_action}: train the critic on this env's demonstrations."
            )
        env_keys = set(env_to_policy_features(self.env))
        missing = sorted(k for k in cfg.input_features if k not in env_keys and k.startswith("observation."))
        if missing:
            raise ValueError(f"--critic.path={self.critic_path} reads {missing}, which --env.type={self.env.type} "
                             "does not give.")
        critic = CoverageCriticPolicy.from_pretrained(self.critic_path)
        critic.to(self.device)
        return critic

    @property
    def mix_ref(self) -> DatasetRef:
        root = self.mix.root or str(self.output.path.parent / f"{self.output.path.name}_mix")
        return DatasetRef(self.mix.repo_id or f"{self.output.repo_id}_mix", root)

    def frame_budget(self, demo_frames: int) -> int | None:
        if self.max_frames is not None:
            return self.max_frames
        if self.target_ratio is not None:
            return math.ceil(self.target_ratio / (1 - self.target_ratio) * demo_frames)
        return None

    def record(self) -> dict:
        """What decides the result: a rerun with another record cannot continue this one."""
        return {
            "dataset": asdict(self.dataset), "env": {"type": self.env.type, "task": self.env.task,
                                                   "gym_kwargs": self.env.gym_kwargs},
            "policy_path": str(self.policy_path), "critic_path": str(self.critic_path), "strategy": self.strategy,
            "n_episodes": self.n_episodes, "max_frames": self.max_frames, "target_ratio": self.target_ratio,
            "num_candidates": self.num_candidates, "exploratory_steps": self.exploratory_steps,
            "horizon": self.horizon, "score": self.score, "require_success": self.require_success,
            "validity_checks": self.validity_checks,
            "prefix_steps": self.prefix_steps, "min_episode_frames": self.min_episode_frames, "random_mode": self.random_mode,
            "random_noise_std": self.random_noise_std, "trigger": asdict(self.trigger),
            "deterministic_noise_std": self.deterministic_noise_std, "seed": self.seed,
        }


@dataclass
class AugmentContext:
    meta: LeRobotDatasetMetadata
    env: object
    backend: object
    runner: PolicyRunner
    critic: object
    task: str


def _check_dataset_matches_env(meta: LeRobotDatasetMetadata, env_cfg: EnvConfig) -> None:
    expected = dataset_io.dataset_features_for_env(env_cfg)
    have = {k: v for k, v in meta.features.items() if k not in DEFAULT_FEATURES}
    diff = []
    for key in sorted(set(expected) | set(have)):
        a, b = expected.get(key), have.get(key)
        if a is None or b is None or a["dtype"] != b["dtype"] or tuple(a["shape"]) != tuple(b["shape"]):
            diff.append(f"{key}: env {_describe(a)} vs dataset {_describe(b)}")
    if diff:
        raise ValueError(
            f"--dataset.root={meta.root} does not have the features --env.type={env_cfg.type} "
            f"--env.task={env_cfg.task} records, so recovery episodes could not be mixed with it: "
            + "; ".join(diff) + ". Use the env the demonstrations came from."
        )


def _describe(feature) -> str:
    return "missing" if feature is None else f"{feature['dtype']}{list(feature['shape'])}"


def check_policy_fits_env(policy_cfg, env_cfg: EnvConfig, path: str) -> None:
    env_features = env_to_policy_features(env_cfg)
    env_keys = set(env_features)
    missing = sorted(k for k in policy_cfg.input_features if k not in env_keys)
    if missing:
        raise ValueError(
            f"--policy.path={path} expects {missing}, which --env.type={env_cfg.type} does not give "
            f"(it gives {sorted(env_keys)}): use a policy trained on this env's observations."
        )


def _task_string(env, meta: LeRobotDatasetMetadata) -> str:
    task = getattr(env.unwrapped, "task_description", None) or getattr(env.unwrapped, "task", None)
    tasks = list(meta.tasks.index)
    if task in tasks:
        return task
    if len(tasks) == 1:
        logging.warning("The env's task %r is not among the dataset's tasks; recovery episodes use %r.",
                        task, tasks[0])
        return tasks[0]
    raise ValueError(f"The env's task {task!r} is not one of the dataset's tasks {tasks}: check --env.task.")


# ---- one source rollout --------------------------------------------------------------------


class Explorer:
    """Runs source rollouts and returns, per rollout, its kept episodes and counters."""

    def __init__(self, cfg: AugmentConfig, ctx: AugmentContext):
        self.cfg, self.ctx = cfg, ctx
        self.brancher = Brancher(ctx.env, ctx.backend, ctx.runner, Timers())
        space = ctx.env.action_space
        self.low, self.high = space.low, space.high
        self.trigger_cfg = cfg.trigger.resolved(cfg.env.type)

    @property
    def timers(self) -> Timers:
        return self.brancher.timers

    def rollout(self, index: int) -> tuple[dict, list[dict]]:
        cfg, brancher = self.cfg, self.brancher
        seed = cfg.seed + index
        torch.manual_seed(seed)  # the policy's sampling noise
        rng = np.random.default_rng(seed)
        brancher.timers = Timers()  # this rollout's time split, stored in its record
        counts = {"triggers": 0, "candidates": 0, "checked": 0, "rejected_invalid": 0, "rejected_short": 0,
                  "env_steps": 0}
        kept: list[tuple[list[Step], dict]] = []
        schedule = TriggerSchedule(self.trigger_cfg)
        self.ctx.runner.reset()
        with self.timers("env"):
            raw_obs, _ = self.ctx.env.reset(seed=seed)
        main: list[Step] = []
        while True:
            obs = brancher.observe(raw_obs)
            if cfg.strategy != "naive" and schedule(len(main), obs):
                counts["triggers"] += 1
                branch = self._branch(raw_obs, obs, rng, counts)
                if branch is not None:
                    steps, provenance = branch
                    prefix = main[max(0, len(main) - cfg.prefix_steps):] if cfg.prefix_steps else []
                    kept.append(([*prefix, *steps], {**provenance, "trigger_step": len(main), "seed": seed}))
            step, raw_obs = brancher.step(raw_obs, obs)
            main.append(step)
            counts["env_steps"] += 1
            if step.done:
                break
        if cfg.strategy == "naive" and (main[-1].success or not cfg.require_success):
            if actions_valid(np.stack([s.action for s in main]), self.low, self.high):
                kept.append((main, {"seed": seed, "trigger_step": None, "strategy": "naive"}))
        with self.timers("writing"):
            episodes = [self._episode_arrays(steps) for steps, _ in kept]
        record = {
            "seed": seed, "rollout_success": main[-1].success, "rollout_steps": len(main), **counts,
            "episodes": [{**prov, "length": len(steps)} for steps, prov in kept],
            "seconds": dict(self.timers.seconds),
        }
        return record, episodes

    def _branch(self, raw_obs: dict, obs: dict, rng: np.random.Generator, counts: dict):
        """Candidates at the current state; returns (steps to success, provenance) or None.

        Candidates are ranked (by score, or at random for `random`) and the first
        `validity_checks` of them continued with the policy to the time limit; the first valid
        one is kept.

        The env and runner are back at the trigger state afterwards."""
        cfg, brancher = self.cfg, self.brancher
        trigger = brancher.snapshot()
        first = self._first_actions(rng)
        segments = brancher.run_candidates(trigger, raw_obs, obs, first, cfg.horizon)
        counts["env_steps"] += sum(len(s.steps) for s in segments)
        counts["candidates"] += len(segments)
        if self.ctx.critic is not None:
            coverage = branch_coverage(self.ctx.critic, segments, cfg.horizon, self.timers)
            j_dev, j_rec = candidate_scores(coverage, cfg.exploratory_steps, cfg.score)
        else:
            coverage = np.full((len(segments), cfg.horizon), np.nan)
            j_dev = j_rec = np.full(len(segments), np.nan)
        order = selection_order(j_dev, j_rec) if cfg.strategy == "resample" else rng.permutation(len(segments))
        chosen = None
        for k in order[: cfg.validity_checks]:
            counts["checked"] += 1
            segment = segments[k]
            steps = list(segment.steps)
            valid = actions_valid(np.stack([s.action for s in steps]), self.low, self.high)
            if valid and not segment.done:
                rest = brancher.continue_segment(segment)
                counts["env_steps"] += len(rest.steps)
                steps += rest.steps
                valid = actions_valid(np.stack([s.action for s in rest.steps]), self.low, self.high)
                success = rest.success
            else:
                success = segment.success
            if valid and (success or not cfg.require_success):
                if len(steps) >= cfg.min_episode_frames:
                    chosen = (int(k), steps)
                    break
                counts["rejected_short"] += 1
                continue
            counts["rejected_invalid"] += 1
        brancher.restore(*trigger)
        if chosen is None:
            return None
        k, steps = chosen
        explore = coverage[k, : cfg.exploratory_steps]
        recover = coverage[k, cfg.exploratory_steps:]
        provenance = {
            "strategy": cfg.strategy, "candidate": k, "j_dev": _float(j_dev[k]), "j_rec": _float(j_rec[k]),
            "score": _float(min(j_dev[k], j_rec[k])), "c_exploratory": _nanmean(explore),
            "c_recovery": _nanmean(recover), "coverage": [_float(c) for c in coverage[k]],
            "candidate_scores": [_float(x) for x in np.minimum(j_dev, j_rec)],
        }
        return steps, provenance

    def _first_actions(self, rng: np.random.Generator) -> np.ndarray:
        """(K, H_e, A) actions of the exploratory segments."""
        cfg = self.cfg
        shape = (cfg.num_candidates, cfg.exploratory_steps, len(self.low))
        if cfg.strategy == "resample":
            with self.timers("policy"):
                chunks = self.ctx.runner.sample_chunks(cfg.num_candidates, rng)
            return chunks[:, : cfg.exploratory_steps]
        if cfg.random_mode == "uniform":
            return rng.uniform(self.low, self.high, shape).astype(np.float32)
        with self.timers("policy"):
            chunk = self.ctx.runner.predict(1)[0, : cfg.exploratory_steps]
        return np.clip(chunk + rng.normal(0, cfg.random_noise_std, shape), self.low, self.high).astype(np.float32)

    def _episode_arrays(self, steps: list[Step]) -> dict[str, np.ndarray]:
        frames = [
            dataset_io.make_frame(self.cfg.env, s.raw_obs, s.action, s.reward, s.done, s.success, self.ctx.task)
            for s in steps
        ]
        return {key: np.stack([f[key] for f in frames]) for key in frames[0] if key != "task"}


def _float(x) -> float | None:
    x = float(x)
    return None if math.isnan(x) else x


def _nanmean(x: np.ndarray) -> float | None:
    x = np.asarray(x, dtype=np.float64)
    x = x[~np.isnan(x)]
    return float(x.mean()) if len(x) else None


# ---- the command ---------------------------------------------------------------------------


@dataclass
class AugmentSummary:
    root: str
    strategy: str
    rollouts: int
    rollout_success: float
    triggers: int
    candidates: int
    kept: int
    rejected_invalid: int
    c_exploratory: float | None
    c_recovery: float | None
    frames: int
    budget: int | None
    env_steps: int
    seconds: dict
    rejected_short: int = 0

    def table(self) -> str:
        def fmt(x):
            return "n/a" if x is None else f"{x:.3f}"

        budget = "none" if self.budget is None else str(self.budget)
        rows = [
            ("strategy", self.strategy), ("source rollouts", self.rollouts),
            ("rollout success", f"{self.rollout_success:.0%}"), ("triggers", self.triggers),
            ("candidates", self.candidates), ("kept episodes", self.kept),
            ("rejected by validity", self.rejected_invalid),
            ("rejected as too short", self.rejected_short),
            ("mean c, exploratory segment", fmt(self.c_exploratory)),
            ("mean c, recovery segment", fmt(self.c_recovery)),
            ("frames kept / budget", f"{self.frames} / {budget}"), ("env steps executed", self.env_steps),
            ("time (s)", ", ".join(f"{k} {v:.1f}" for k, v in sorted(self.seconds.items()))),
        ]
        width = max(len(str(name)) for name, _ in rows)
        return "\n".join(f"  {name:<{width}}  {value}" for name, value in rows)


def work_dir(root: Path) -> Path:
    return root.parent / f".{root.name}.work"


def augment(cfg: AugmentConfig, ctx: AugmentContext | None = None) -> AugmentSummary:
    ctx = ctx or cfg.validate()
    root = cfg.output.path
    if dataset_io.is_dataset(root) and cfg.resume and not cfg.overwrite:
        previous = dataset_io.read_sidecar(root, SIDECAR)
        if previous is None or previous["config"] != cfg.record():
            raise ValueError(f"--resume: {root} was written with other settings; use the same flags or "
                             "--overwrite=true.")
        logging.info("%s is complete for these settings: nothing to do.", root)
        return AugmentSummary(**previous["summary"])
    journal = RolloutJournal(work_dir(root))
    if cfg.overwrite:
        journal.remove()
    journal.open(cfg.record())
    finished = set(journal.finished())
    if finished:
        logging.info("Continuing an interrupted run: %d source rollouts already on record in %s.",
                     len(finished), journal.dir)
    budget = cfg.frame_budget(ctx.meta.total_frames)
    explorer = Explorer(cfg, ctx)
    log_trigger_mode(explorer.trigger_cfg, cfg.env.type)
    records = []
    frames = 0
    start = time.perf_counter()
    with tqdm(total=budget, desc=f"augment ({cfg.strategy})", unit="frame") as bar:
        for i in range(cfg.n_episodes):
            if budget is not None and frames >= budget:
                break
            if i in finished:
                record = journal.record(i)
            else:
                record, episodes = explorer.rollout(i)
                journal.write(i, record, episodes)
            records.append(record)
            new = sum(e["length"] for e in record["episodes"])
            frames += new
            bar.update(new)
            bar.set_postfix(rollouts=i + 1, triggers=sum(r["triggers"] for r in records),
                            candidates=sum(r["candidates"] for r in records),
                            kept=sum(len(r["episodes"]) for r in records))
    summary = _summarise(cfg, records, budget, root)
    if summary.kept == 0:
        raise RuntimeError(
            f"No recovery episode was kept in {len(records)} rollouts ({summary.triggers} triggers): check the "
            "trigger cues (--trigger.*), or relax validity (--require_success=false). Nothing was written."
        )
    _write_dataset(cfg, ctx, journal, records, summary)
    journal.remove()
    logging.info("augment took %.1f s", time.perf_counter() - start)
    return summary


def _summarise(cfg: AugmentConfig, records: list[dict], budget: int | None, root: Path) -> AugmentSummary:
    episodes = [e for r in records for e in r["episodes"]]
    seconds = Timers()
    for r in records:
        seconds.add(r["seconds"])

    def mean_of(key):
        values = [e[key] for e in episodes if e.get(key) is not None]
        return float(np.mean(values)) if values else None

    return AugmentSummary(
        root=str(root), strategy=cfg.strategy, rollouts=len(records),
        rollout_success=float(np.mean([r["rollout_success"] for r in records])) if records else 0.0,
        triggers=sum(r["triggers"] for r in records), candidates=sum(r["candidates"] for r in records),
        kept=len(episodes), rejected_invalid=sum(r["rejected_invalid"] for r in records),
        rejected_short=sum(r.get("rejected_short", 0) for r in records),
        c_exploratory=mean_of("c_exploratory"), c_recovery=mean_of("c_recovery"),
        frames=sum(e["length"] for e in episodes), budget=budget,
        env_steps=sum(r["env_steps"] for r in records), seconds=dict(seconds.seconds),
    )


def _write_dataset(cfg, ctx, journal: RolloutJournal, records: list[dict], summary: AugmentSummary) -> None:
    """Build the recovery dataset from the journal in staging; move it into place when final."""
    root = cfg.output.path
    stage = dataset_io.prepare_staging(root)
    features = {k: v for k, v in ctx.meta.features.items() if k not in DEFAULT_FEATURES}
    dataset = LeRobotDataset.create(cfg.output.repo_id, fps=ctx.meta.fps, features=features, root=stage,
                                    robot_type=ctx.meta.robot_type, use_videos=bool(ctx.meta.video_keys))
    provenance = []
    for i, record in enumerate(records):  # record i is source rollout i
        for episode, prov in zip(journal.episodes(i), record["episodes"], strict=True):
            for t in range(prov["length"]):
                dataset.add_frame({**{k: v[t] for k, v in episode.items()}, "task": ctx.task})
            dataset.save_episode()
            provenance.append({"episode_index": len(provenance), "rollout": i, **prov})
    dataset.finalize()
    dataset_io.write_sidecar(stage, SIDECAR, {
        "config": cfg.record(), "summary": asdict(summary), "episodes": provenance,
        "source": {"repo_id": cfg.dataset.repo_id, "root": str(cfg.dataset.path), "frames": ctx.meta.total_frames},
    })
    dataset_io.commit_staged(stage, root)


@parser.wrap()
def augment_main(cfg: AugmentConfig) -> AugmentSummary:
    ctx = validate_or_exit(cfg)
    try:
        summary = augment(cfg, ctx)
    except (RuntimeError, ValueError) as err:  # nothing kept, or an interrupted run with other settings
        logging.error(str(err))
        sys.exit(1)
    print(f"augment: {summary.kept} recovery episodes, {summary.frames} frames -> {summary.root}")
    print(summary.table())
    if cfg.mix.ratio is not None:
        from .mix import MixConfig, mix

        print(mix(MixConfig(demos=cfg.dataset, recovery=cfg.output, output=cfg.mix_ref, ratio=cfg.mix.ratio,
                            overwrite=cfg.overwrite)))
    return summary
