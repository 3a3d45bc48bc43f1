"""The `augment` command's work: the context (dataset, policy, critic, env, trigger), the source
rollouts journalled as they finish (here or on Ray), and the kept recovery episodes written as a
LeRobotDataset in staging, then moved into place."""

import logging
import shutil
import time
from collections.abc import Iterator
from contextlib import closing
from dataclasses import asdict, dataclass, replace
from pathlib import Path

import numpy as np
from lerobot.configs.policies import PreTrainedConfig
from lerobot.datasets import LeRobotDataset, LeRobotDatasetMetadata
from lerobot.utils.constants import ACTION, DEFAULT_FEATURES
from tqdm import tqdm

from ..algorithm.exploration import AugmentContext, Explorer
from ..algorithm.noise import DeterministicNoise
from ..algorithm.policy_runner import PolicyRunner
from ..algorithm.scoring import coverage_traces, selection_diagnostics
from ..algorithm.sources import failure_sources, probe_seeds
from ..algorithm.triggers import InteractionConfig, log_trigger_mode
from ..branching import get_branching_backend
from ..calibration.trigger_points import dataset_triggers, trigger_contact, wants_calibration
from ..configs.augment import AugmentConfig
from ..datasets import outputs
from ..datasets.hub import CARD, dataset_card, push, recovery_card_text
from ..datasets.journal import RolloutJournal
from ..datasets.mixing import with_origin_column
from ..datasets.outputs import AUGMENT_PICTURE, AUGMENT_SIDECAR, AUGMENT_TABLE
from ..datasets.provenance import PROVENANCE, recovery_origin
from ..distributed.pool import RayPool
from ..envs import make_single_env
from ..errors import NothingKept, Refusal
from ..evaluation.pictures import draw_branches
from ..policies.loading import load_base_policy
from ..utils.locks import OutputLock
from ..utils.timing import Timers


def load_context(
    cfg: AugmentConfig,
    meta: LeRobotDatasetMetadata | None = None,
    trigger: InteractionConfig | None = None,
    task_id: int | None = None,
    like: AugmentContext | None = None,
) -> AugmentContext:
    """Build the env and load the policy and critic of a validated config, for one of its tasks.

    Args:
        cfg: the settings; `cfg.validate()` has passed.
        meta: the demos' metadata, as `validate()` returned it (read again when None).
        trigger: the trigger settings another `load_context` resolved for `cfg` (a Ray worker gets
            the driver's); resolved, and calibrated on the demos if asked, when None.
        task_id: which of --env.task_ids (the first when None): its env, task string and critic.
        like: the context of another task of the same run, whose demos' metadata and base policy
            (with its processors) this one shares instead of loading them again: a run over the
            ten tasks of a suite holds one copy of the suite's policy.

    Returns:
        The loaded context.

    Raises:
        Refusal: the env cannot provide what the settings need (no `is_success` signal while
            validity requires success, or an env task the dataset does not hold).
    """
    if like is not None:
        meta = like.meta
    meta = meta or LeRobotDatasetMetadata(cfg.dataset.repo_id, root=cfg.dataset.path)
    task_id = cfg.task_ids[0] if task_id is None else task_id
    env_cfg = cfg.task_env(task_id)
    env = make_single_env(env_cfg)
    _, info = env.reset(seed=cfg.seed)
    if cfg.require_success and "is_success" not in info:
        raise Refusal(
            f"--env.type={cfg.env.type} reports no `is_success` in its info, and validity requires task "
            "success: pass --require_success=false (keep branches that stay valid to the time limit)."
        )
    backend = get_branching_backend(cfg.env.type) if cfg.strategy != "naive" else None
    calibrated = trigger is not None
    trigger = trigger or cfg.trigger.resolved(cfg.env.type)
    contact = trigger_contact(trigger, env, cfg.env.type) if backend is not None else None
    if backend is not None and not calibrated and wants_calibration(trigger, cfg.dataset.path, cfg.env):
        trigger, _, _ = dataset_triggers(
            trigger, env_cfg, env, contact, cfg.dataset.repo_id, cfg.dataset.path, calibrate=True
        )
    critic = _load_critic(cfg.critic_path_for(task_id), cfg.device) if cfg.uses_critic else None
    if like is None:
        policy_cfg = PreTrainedConfig.from_pretrained(cfg.policy_path)
        _, policy, pre, post = load_base_policy(Path(cfg.policy_path), meta, cfg.device)
    else:
        policy_cfg, policy, pre, post = like.runner.cfg, like.runner.policy, like.runner.pre, like.runner.post
    task = _task_string(env, meta)
    runner = PolicyRunner(policy_cfg, policy, pre, post, env_cfg, task)
    action_std = np.asarray(meta.stats[ACTION]["std"], np.float32)
    spread = DeterministicNoise(cfg.deterministic_noise_std, action_std, policy_cfg.type)
    return AugmentContext(meta, env, backend, runner, critic, task, trigger, spread, contact)


def _load_critic(path: str, device: str):
    from ..policies.coverage_critic import CoverageCriticPolicy

    critic = CoverageCriticPolicy.from_pretrained(path)
    critic.to(device)
    return critic


def _task_string(env, meta: LeRobotDatasetMetadata) -> str:
    task = getattr(env.unwrapped, "task_description", None) or getattr(env.unwrapped, "task", None)
    tasks = list(meta.tasks.index)
    if task in tasks:
        return task
    raise Refusal(
        f"The env's task {task!r} is not among the demos' tasks {tasks}: the demos are of another task. "
        "Set --env.task to the demos' task, or give the demos of this one (--dataset.root)."
    )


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
    # The shortest episode kept, in stored frames (`--min_episode_frames` or the policy's minimum).
    min_episode_frames: int | None = None
    # How this run's scoring chose at its scored triggers (`algorithm.scoring.selection_diagnostics`).
    selection: dict | None = None

    def table(self) -> str:
        def fmt(x):
            return "n/a" if x is None else f"{x:.3f}"

        budget = "none" if self.budget is None else str(self.budget)
        rows = [
            ("strategy", self.strategy),
            ("source rollouts", self.rollouts),
            ("rollout success", f"{self.rollout_success:.0%}"),
            ("triggers", self.triggers),
            ("candidates", self.candidates),
            ("kept episodes", self.kept),
            ("rejected by validity", self.rejected_invalid),
            (f"rejected as too short (< {self.min_episode_frames} frames)", self.rejected_short),
            ("mean c, exploratory segment", fmt(self.c_exploratory)),
            ("mean c, recovery segment", fmt(self.c_recovery)),
            ("top candidate not argmax recovery / deviation", _selection_text(self.selection)),
            ("frames kept / budget", f"{self.frames} / {budget}"),
            ("env steps executed", self.env_steps),
            ("time (s)", ", ".join(f"{k} {v:.1f}" for k, v in sorted(self.seconds.items()))),
        ]
        width = max(len(str(name)) for name, _ in rows)
        return "\n".join(f"  {name:<{width}}  {value}" for name, value in rows)


def work_dir(root: Path) -> Path:
    return root.parent / f".{root.name}.work"


def augment(cfg: AugmentConfig, ctx: AugmentContext | None = None) -> AugmentSummary:
    """Run the source rollouts and write the recovery dataset at `--output.root`.

    Args:
        cfg: the settings.
        ctx: what `load_context` loaded for them; validated and loaded here when None.

    Returns:
        The run's counts, times and coverage means (also stored in the dataset's sidecar).

    Raises:
        RuntimeError: no episode was kept (nothing is written).
        Refusal: `--resume` on an output written with other settings, another run is writing
            the output, or the disk filled up (the staging folder is removed, the journal kept).
    """
    if ctx is None:
        ctx = load_context(cfg, cfg.validate())
    root = cfg.output.path
    with OutputLock(root, "--output.root"):
        # Checked again under the lock: another run may have finished this output since.
        outputs.check_output_root(root, resume=cfg.resume, overwrite=cfg.overwrite, flag="--output.root")
        if outputs.is_dataset(root) and cfg.resume and not cfg.overwrite:
            summary = _completed_run(cfg, root)
        else:
            with outputs.removed_if_disk_fills(root, "--output.root", outputs.staging_root(root)):
                summary = _augment(cfg, ctx, root)  # finished rollouts stay in the journal for a rerun
        if cfg.output.push_to_hub:
            description = recovery_card_text(outputs.read_sidecar(root, AUGMENT_SIDECAR))
            push(root, cfg.output.repo_id, cfg.output.private, description, cfg.dry_run)
        return summary


def _augment(cfg: AugmentConfig, ctx: AugmentContext, root: Path) -> AugmentSummary:
    start = time.perf_counter()
    journal = _open_journal(cfg, root, recovery_features(ctx.meta.features))  # verified before any rollout
    sources = _source_seeds(cfg, ctx)
    budget = cfg.frame_budget(ctx.meta.total_frames)
    records = _run_rollouts(cfg, ctx, journal, budget, sources)
    summary = _summarise(cfg, records, budget, root, cfg.episode_min_frames(ctx.runner.cfg))
    if summary.kept == 0:
        # A run that keeps nothing leaves nothing either: its journal would make the next try (another
        # policy, other settings) look like this run interrupted.
        journal.remove()
        relax = (
            "or relax validity (--require_success=false; actions must stay within the env's action space)"
            if cfg.require_success
            else "or use a policy whose branches stay within the env's action space"
        )
        raise NothingKept(
            f"No recovery episode was kept in {len(records)} rollouts ({summary.triggers} triggers, "
            f"{summary.candidates} candidates; {summary.rejected_invalid} branches rejected by validity, "
            f"{summary.rejected_short} as too short): check the trigger cues (--trigger.*), {relax}. "
            "Nothing was written."
        )
    _write_dataset(cfg, ctx, journal, records, summary, sources)
    journal.remove()
    logging.info("augment took %.1f s", time.perf_counter() - start)
    return summary


def _completed_run(cfg: AugmentConfig, root: Path) -> AugmentSummary:
    """The summary of a finished output written with the same settings (`--resume=true`)."""
    previous = outputs.read_sidecar(root, AUGMENT_SIDECAR)
    if previous is None or previous["config"] != cfg.record():
        raise Refusal(
            f"--resume: {root} was written with other settings; use the same flags or --overwrite=true."
        )
    logging.info("%s is complete for these settings: nothing to do.", root)
    return AugmentSummary(**{**previous["summary"], "root": str(root)})


def _open_journal(cfg: AugmentConfig, root: Path, features: dict[str, dict]) -> RolloutJournal:
    journal = RolloutJournal(work_dir(root))
    if cfg.overwrite:
        journal.remove()
    journal.open(cfg.record())
    journal.verify(features)
    finished = journal.finished()
    if finished:
        logging.info(
            "Continuing an interrupted run: %d source rollouts already on record in %s.",
            len(finished),
            journal.dir,
        )
    return journal


def _source_seeds(cfg: AugmentConfig, ctx: AugmentContext) -> tuple[int, ...] | None:
    """With `--source=failures`, the seeds of the source rollouts: where the base's probe failed
    (`algorithm/sources.py`); else None (rollout i resets with seed + i)."""
    if cfg.source == "all":
        return None
    probe = Explorer(replace(cfg.exploration(ctx.runner.cfg), strategy="naive"), ctx)
    outcomes = []
    seeds = probe_seeds(cfg.seed, cfg.n_probes)
    for i in tqdm(range(len(seeds)), desc="probe (the base's own rollouts)", unit="rollout"):
        record, _ = probe.rollout(i)
        outcomes.append((record["seed"], record["rollout_success"]))
    sources = failure_sources(outcomes, cfg.n_episodes)
    logging.info(
        "--source=failures: the base failed from %d of %d probed initial states; %d source rollouts "
        "start from them.",
        sum(not ok for _, ok in outcomes),
        len(outcomes),
        len(sources),
    )
    if not sources:
        raise NothingKept(
            f"--source=failures: the base succeeded from all {len(outcomes)} probed initial states "
            f"(seeds {seeds[0]}..{seeds[-1]}): raise --probe_episodes, or use --source=all. Nothing was written."
        )
    return sources


def _n_rollouts(cfg: AugmentConfig, sources: tuple[int, ...] | None) -> int:
    """Source rollouts the run may make: `--n_episodes`, or as many as the targeted seeds."""
    return cfg.n_episodes if sources is None else len(sources)


def _run_rollouts(
    cfg: AugmentConfig,
    ctx: AugmentContext,
    journal: RolloutJournal,
    budget: int | None,
    sources: tuple[int, ...] | None = None,
) -> list:
    """Source rollouts 0, 1, ... until `--n_episodes` (or the seeds in `sources`) or the frame
    budget; returns their records in order."""
    log_trigger_mode(ctx.trigger, cfg.env.type)
    records, frames = [], 0
    rollouts = _rollout_records(cfg, ctx, journal, sources)
    n_rollouts = _n_rollouts(cfg, sources)
    # One tick per source rollout (each finished one shows, whether or not it kept frames); the
    # frames kept against the budget, which may end the run before the last rollout, beside it.
    with closing(rollouts), tqdm(total=n_rollouts, desc=f"augment ({cfg.strategy})", unit="rollout") as bar:
        for _ in range(n_rollouts):
            if budget is not None and frames >= budget:
                break
            record = next(rollouts)
            records.append(record)
            frames += sum(e["length"] for e in record["episodes"])
            bar.update(1)
            bar.set_postfix(
                frames=frames if budget is None else f"{frames}/{budget}",
                triggers=sum(r["triggers"] for r in records),
                candidates=sum(r["candidates"] for r in records),
                kept=sum(len(r["episodes"]) for r in records),
            )
    return records


def _rollout_records(
    cfg: AugmentConfig, ctx: AugmentContext, journal: RolloutJournal, sources: tuple[int, ...] | None
) -> Iterator[dict]:
    """The record of source rollout 0, 1, ...: read back from the journal if it is on record, else
    run (here, or on the Ray workers, which run ahead of what is asked for) and journaled."""
    finished = set(journal.finished())
    if not cfg.ray.enabled:
        explorer = TaskExplorers(cfg, ctx.trigger, {cfg.task_ids[0]: ctx}, sources)
        for i in range(_n_rollouts(cfg, sources)):
            if i in finished:
                yield journal.record(i)
            else:
                record, episodes = explorer.rollout(i)
                journal.write(i, record, episodes)
                yield record
        return
    todo = [i for i in range(cfg.n_episodes) if i not in finished]
    with RayPool(cfg.ray, rollout_worker, (cfg, ctx.trigger), "rollout", "source rollout") as pool:
        results = pool.imap(todo, on_result=lambda i, result: journal.write(i, *result))
        for i in range(cfg.n_episodes):
            yield journal.record(i) if i in finished else next(results)[1][0]


class TaskExplorers:
    """The exploration loop (Alg. 1) of each task of the run, each built at its task's first
    rollout: source rollout i runs in task `cfg.task_of_rollout(i)` (round-robin over
    --env.task_ids), with that task's env, task string and critic (the base policy is loaded once
    and shared), and its kept episodes name the task in their provenance. A run of one task has
    one."""

    def __init__(
        self,
        cfg: AugmentConfig,
        trigger: InteractionConfig,
        contexts: dict | None = None,
        source_seeds: tuple[int, ...] | None = None,
    ):
        self.cfg, self.trigger, self.source_seeds = cfg, trigger, source_seeds
        self.contexts: dict[int | None, AugmentContext] = dict(contexts or {})
        self.explorers: dict[int | None, Explorer] = {}

    def context(self, task_id: int | None) -> AugmentContext:
        """Task `task_id`'s context, loaded on first use around the other tasks' base policy."""
        if task_id not in self.contexts:
            like = next(iter(self.contexts.values()), None)
            self.contexts[task_id] = load_context(self.cfg, trigger=self.trigger, task_id=task_id, like=like)
        return self.contexts[task_id]

    def rollout(self, index: int) -> tuple[dict, list]:
        task_id = self.cfg.task_of_rollout(index)
        if task_id not in self.explorers:
            ctx = self.context(task_id)
            self.explorers[task_id] = Explorer(self.cfg.exploration(ctx.runner.cfg, self.source_seeds), ctx)
        record, episodes = self.explorers[task_id].rollout(index)
        for provenance in record["episodes"]:
            provenance["task"] = self.contexts[task_id].task
            if task_id is not None:
                provenance["task_id"] = task_id
        return record, episodes


def rollout_worker(cfg: AugmentConfig, trigger: InteractionConfig) -> TaskExplorers:
    """What a Ray worker runs source rollouts with: the env, policy and critic of each task,
    loaded on it (the first task's at set-up, so that a worker that cannot load them fails there),
    and the driver's trigger settings (calibrated once, on the driver)."""
    first = cfg.task_ids[0]
    return TaskExplorers(cfg, trigger, {first: load_context(cfg, trigger=trigger, task_id=first)})


def _selection_text(selection: dict | None) -> str:
    if not selection or not selection["triggers"]:
        return "n/a"
    return (
        f"{selection['not_argmax_recovery']:.0%} / {selection['not_argmax_deviation']:.0%} "
        f"of {selection['triggers']} scored triggers"
    )


def _summarise(
    cfg: AugmentConfig, records: list[dict], budget: int | None, root: Path, min_frames: int
) -> AugmentSummary:
    episodes = [e for r in records for e in r["episodes"]]
    seconds = Timers()
    for r in records:
        seconds.add(r["seconds"])

    def mean_of(key):
        values = [e[key] for e in episodes if e.get(key) is not None]
        return float(np.mean(values)) if values else None

    return AugmentSummary(
        root=str(root),
        strategy=cfg.strategy,
        rollouts=len(records),
        rollout_success=float(np.mean([r["rollout_success"] for r in records])) if records else 0.0,
        triggers=sum(r["triggers"] for r in records),
        candidates=sum(r["candidates"] for r in records),
        kept=len(episodes),
        rejected_invalid=sum(r["rejected_invalid"] for r in records),
        rejected_short=sum(r.get("rejected_short", 0) for r in records),
        min_episode_frames=min_frames,
        c_exploratory=mean_of("c_exploratory"),
        c_recovery=mean_of("c_recovery"),
        frames=sum(e["length"] for e in episodes),
        budget=budget,
        env_steps=sum(r["env_steps"] for r in records),
        seconds=dict(seconds.seconds),
        selection=selection_diagnostics(
            coverage_traces([t for r in records for t in r.get("scored_triggers", [])]),
            cfg.exploratory_steps,
            cfg.score,
        )
        if cfg.strategy == "resample"
        else None,
    )


def recovery_features(demo_features: dict[str, dict]) -> dict[str, dict]:
    """The recovery dataset's features: the demos' columns, so the two can be mixed (outcome columns
    the demos lack are left out). A mix given as demos carries the origin column; the recovery data's
    origin is its sidecar."""
    return {k: v for k, v in demo_features.items() if k not in (*DEFAULT_FEATURES, PROVENANCE)}


def _write_dataset(
    cfg,
    ctx,
    journal: RolloutJournal,
    records: list[dict],
    summary: AugmentSummary,
    sources: tuple[int, ...] | None = None,
) -> None:
    """Build the recovery dataset from the journal in staging; move it into place when final."""
    root = cfg.output.path
    stage = outputs.prepare_staging(root)
    features = recovery_features(ctx.meta.features)
    plain = journal.dir / "without_origins"  # the frames, before LeRobot's add_features adds the column
    shutil.rmtree(plain, ignore_errors=True)
    dataset = LeRobotDataset.create(
        cfg.output.repo_id,
        fps=ctx.meta.fps,
        features=features,
        root=plain,
        robot_type=ctx.meta.robot_type,
        use_videos=bool(ctx.meta.video_keys),
    )
    provenance = []
    for i, record in enumerate(records):  # record i is source rollout i
        for episode, prov in zip(journal.episodes(i), record["episodes"], strict=True):
            task = prov.get("task", ctx.task)  # a journal of before tasks were recorded has one task
            for t in range(prov["length"]):
                dataset.add_frame({k: v[t] for k, v in episode.items() if k in features} | {"task": task})
            dataset.save_episode()
            provenance.append({"episode_index": len(provenance), "rollout": i, **prov})
    dataset.finalize()
    # Every frame's `resample.origin`, as a mix of it will carry (the provenance lookups read it).
    frame_origins = [
        np.tile(recovery_origin(cfg.strategy, episode, episode["episode_index"]), (episode["length"], 1))
        for episode in provenance
    ]
    with_origin_column(LeRobotDataset(cfg.output.repo_id, root=plain), np.concatenate(frame_origins), stage)
    shutil.rmtree(plain)
    record = {
        "config": cfg.record(),
        # The trigger settings the rollouts used: the preset filled in, the threshold calibrated.
        "trigger": asdict(ctx.trigger),
        "summary": {k: v for k, v in asdict(summary).items() if k != "root"},
        "episodes": provenance,
        # Every scored trigger's candidates, so other scorings can be compared on them.
        "scored_triggers": [
            {"rollout": i, **t} for i, r in enumerate(records) for t in r.get("scored_triggers", [])
        ],
        # Each source rollout's seed, length and outcome (the picture draws them).
        "rollouts": [
            {"seed": r["seed"], "steps": r["rollout_steps"], "success": r["rollout_success"]} for r in records
        ],
        # With --source=failures: the seeds the source rollouts started from (where the base failed).
        "source_seeds": None if sources is None else list(sources),
        "source": {
            "repo_id": cfg.dataset.repo_id,
            "root": outputs.relative_path(cfg.dataset.path, root),
            "frames": ctx.meta.total_frames,
        },
    }
    outputs.write_sidecar(stage, AUGMENT_SIDECAR, record)
    draw_branches(record, stage / "meta" / AUGMENT_PICTURE)
    (stage / "meta" / AUGMENT_TABLE).write_text(summary.table() + "\n")
    meta = LeRobotDatasetMetadata(cfg.output.repo_id, root=stage)
    dataset_card(meta, cfg.output.repo_id, recovery_card_text(record)).save(stage / CARD)
    outputs.commit_staged(stage, root)
