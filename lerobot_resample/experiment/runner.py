"""The paper's ablation, end to end, as cached stages (`lerobot-resample experiment`).

Per task and training seed, every stage a real CLI call (`collect`, `lerobot-train`,
`train-critic`, `augment`, `mix`, `eval`), cached and resumable (see `stages.py`):

    demos -> base policy -> eval(base)
          -> critic -> augment (resample | naive | random) -> mix at ONE added-frame budget
          -> fine-tune each from the base checkpoint, same steps, and a demos-only refine control
          -> eval every condition on the same fixed seeds

then `<name>.json` / `<name>.md` in `report_dir` (success with 95 % Wilson intervals, MMD, per-stage time and
memory) and the plots (`plots.py`). Equal budgets: every strategy's mix holds the same
number of recovery frames, the smallest any strategy reached (capped at the `ratio` budget); with
`fair_mixes`, the same number of trainable frames, taken in rollout order. With `jobs` > 1 the
stages that need nothing of each other run side by side (threads that each wait for one of `jobs`
slots, each stage its own process); every stage's output is the same as one at a time.
"""

import json
import logging
import os
import threading
import time
from concurrent.futures import Future, ThreadPoolExecutor
from dataclasses import asdict
from pathlib import Path

from lerobot.datasets import LeRobotDatasetMetadata
from tqdm import tqdm

from ..configs.experiment import ExperimentConfig, ratio_condition, variant_strategy
from ..datasets.mixing import dropped_last_frames, trainable_frames
from ..datasets.outputs import AUGMENT_SIDECAR
from ..utils.files import atomic_write
from ..utils.inputs import check_checkpoint
from ..utils.paths import LAST_CHECKPOINT
from .plan import Plan
from .report import write_results
from .stages import Stage, StageFailed, StageRunner


def _episode_lengths(repo_id: str, root: Path) -> list[int]:
    return [int(n) for n in LeRobotDatasetMetadata(repo_id, root=root).episodes["length"]]


def _recovery_lengths(repo_id: str, root: Path, tasks: list[int]) -> list[int]:
    """The lengths of the recovery episodes a mix may take: all, or those of the source `tasks`
    (the task each episode ran in is in augment's record)."""
    if not tasks:
        return _episode_lengths(repo_id, root)
    episodes = json.loads((root / "meta" / AUGMENT_SIDECAR).read_text())["episodes"]
    return [int(e["length"]) for e in episodes if e.get("task_id") in tasks]


# Threads for the chains of one training seed that wait for a stage slot (`jobs` caps the stages).
SIDE_THREADS = 16


def equal_budget_ratio(demo_frames: int, recovery_frames: dict[str, int], ratio: float) -> float:
    """The mix ratio that gives every strategy the same recovery frames: the fewest any strategy
    has, capped at what `ratio` asks for."""
    target = ratio / (1 - ratio) * demo_frames
    common = min([target, *recovery_frames.values()])
    return common / (demo_frames + common)


class Experiment:
    def __init__(self, cfg: ExperimentConfig):
        self.cfg = cfg
        self.plan = Plan(cfg)
        threads = max(1, (os.cpu_count() or 1) // cfg.jobs) if cfg.jobs > 1 else None
        self.runner = StageRunner(self.plan.root, threads)
        self.failures: dict[str, str] = {}
        # At most `jobs` stages run at once; the threads that wait for a slot hold none.
        self.slots = threading.BoundedSemaphore(cfg.jobs)

    def run(self) -> dict:
        """Run every (task, seed) through its stages, skipping the current ones.

        Returns:
            The results, as written to `<report_dir>/<name>.json` (with `<name>.md`).
        """
        cfg, plan = self.cfg, self.plan
        plan.root.mkdir(parents=True, exist_ok=True)
        cfg.report_root.mkdir(parents=True, exist_ok=True)
        # Atomic: experiments on other tasks or seeds of this config may write it at the same time.
        atomic_write(cfg.report_root / f"{cfg.name}.config.json", json.dumps(asdict(cfg), indent=2))
        start = time.perf_counter()
        runs = [(task, seed) for task in cfg.tasks for seed in cfg.seeds]
        try:
            for task, seed in tqdm(runs, desc=f"experiment {cfg.name}", unit="run"):
                self.run_one(task, seed)
        finally:
            self.runner.close()
        results = write_results(cfg, plan, self.runner, self.failures, time.perf_counter() - start)
        return results

    def attempt(self, stage: Stage) -> bool:
        """Run a stage; a failure is recorded for the results and ends only its condition."""
        try:
            with self.slots:
                self.runner.run(stage)
            return True
        except StageFailed as err:
            logging.error(str(err))
            self.failures[stage.name] = str(err)
            return False

    def run_one(self, task: str, seed: int) -> None:
        """The stages of one (task, training seed), each as soon as its inputs are there: chains
        that need nothing of each other go to `side` threads (with `jobs` 1 they still run one at a
        time, in slot order)."""
        cfg, plan = self.cfg, self.plan
        if not cfg.recorded_demos and not self.attempt(plan.collect_stage(task, seed)):
            return
        if cfg.base_checkpoint is None and not self.attempt(plan.base_stage(task, seed)):
            return
        with ThreadPoolExecutor(max_workers=SIDE_THREADS) as side:
            # The recovery conditions first: their critic and augments, the longest chain, then take
            # the first free slot rather than wait behind the base's evaluation and refine's fine-tune.
            recovery = side.submit(self.recovery_conditions, task, seed, side)
            chains = [
                side.submit(self.attempt, plan.eval_stage(task, seed, "base", plan.base_inputs(task, seed)))
            ]
            if "refine" in cfg.conditions:
                chains.append(side.submit(self.finetune_and_eval, task, seed, "refine"))
            chains += recovery.result()
            for chain in chains:
                chain.result()  # re-raises what is not a stage failure
        prefix = f"{task}/seed{seed}"
        if cfg.critic_after and "resample" in cfg.strategies and self.runner.marker(f"{prefix}/mix_resample"):
            self.attempt(plan.critic_stage(task, seed, after=True))

    def recovery_conditions(self, task: str, seed: int, side: ThreadPoolExecutor) -> list[Future]:
        """Critic, each strategy's (and variant's) augment side by side, the controls' data beside
        them, then each condition's mix, fine-tune and evaluation chain submitted to `side`."""
        cfg = self.cfg
        controls = {
            c: side.submit(self.attempt, self.control_data_stage(task, seed, c)) for c in cfg.controls
        }
        chains, ratio = self.strategy_conditions(task, seed, side)
        for control, data in controls.items():
            chains.append(side.submit(self.control_chain, task, seed, control, data, ratio))
        return chains

    def control_data_stage(self, task: str, seed: int, control: str) -> Stage:
        if control == "more_demos":
            return self.plan.more_demos_stage(task, seed)
        return self.plan.augment_stage(task, seed, control)

    def control_chain(self, task: str, seed: int, control: str, data: Future, ratio: float) -> None:
        """A positive control, once its data is there: mixed at the strategies' shared budget."""
        if data.result():
            self.finetune_and_eval(task, seed, control, control, ratio)

    def strategy_conditions(
        self, task: str, seed: int, side: ThreadPoolExecutor
    ) -> tuple[list[Future], float]:
        """The strategies' (and variants') chains, and the mix ratio they share (`ratio` without any)."""
        cfg, plan = self.cfg, self.plan
        strategies = cfg.strategies
        if not strategies:
            return [], cfg.ratio
        needs_critic = any(s != "naive" for s in strategies)
        if needs_critic and not all(self.attempt(stage) for stage in plan.critic_stages(task, seed)):
            strategies = [s for s in strategies if s == "naive"]
        ran = side.map(lambda s: self.attempt(plan.augment_stage(task, seed, s)), strategies)
        augmented = [s for s, ok in zip(strategies, list(ran), strict=True) if ok]
        if not augmented:
            return [], cfg.ratio
        ran = side.map(lambda c: self.augment_variant(task, seed, c, augmented), cfg.variant_conditions)
        variants = [c for c, ok in zip(cfg.variant_conditions, list(ran), strict=True) if ok]
        # With fair mixes the variants' recovery data share the budget too (a variant is then compared
        # at equal trainable frames); otherwise a variant that kept fewer frames mixes all it has.
        ratio = self.shared_ratio(task, seed, augmented + (variants if cfg.fair_mixes else []))
        chains = [side.submit(self.finetune_and_eval, task, seed, c, c, ratio) for c in augmented + variants]
        recovered = {*augmented, *variants}
        for source in [s for s in cfg.ratio_sweep_from if s in recovered]:
            for r in cfg.ratio_sweep:
                chains.append(
                    side.submit(self.finetune_and_eval, task, seed, ratio_condition(source, r), source, r)
                )
        return chains, ratio

    def augment_variant(self, task: str, seed: int, condition: str, augmented: list[str]) -> bool:
        """Augment a variant's recovery data (training its own critic first if it has one)."""
        plan = self.plan
        if variant_strategy(condition) not in augmented:
            return False
        own_critic = plan.critic(task, seed, condition=condition).name != "critic"
        if own_critic and not all(
            self.attempt(s) for s in plan.critic_stages(task, seed, condition=condition)
        ):
            return False
        return self.attempt(plan.augment_stage(task, seed, condition))

    def shared_ratio(self, task: str, seed: int, strategies: list[str]) -> float:
        """The `mix --ratio` that gives every strategy the same recovery budget (`equal_budget_ratio`),
        in stored frames, or with `fair_mixes` in the fine-tuned policy's trainable frames."""
        plan = self.plan
        drop = 0
        if self.cfg.fair_mixes:
            base = plan.checkpoint(task, seed, "base")
            drop = dropped_last_frames(check_checkpoint(base, "the base checkpoint"))
        demos = sum(trainable_frames(_episode_lengths(plan.demos_repo(task), plan.demos(task, seed)), drop))
        recovery = {
            s: sum(
                trainable_frames(
                    _recovery_lengths(
                        plan.repo(task, "recovery_" + s),
                        plan.recovery(task, seed, s),
                        self.cfg.recovery_tasks,
                    ),
                    drop,
                )
            )
            for s in strategies
        }
        return equal_budget_ratio(demos, recovery, self.cfg.ratio)

    def finetune_and_eval(
        self, task: str, seed: int, condition: str, recovery: str | None = None, ratio: float | None = None
    ) -> None:
        """Mix (unless the condition trains on the demos alone, `refine`), then fine-tune and evaluate
        each replicate (a failed one ends only itself)."""
        plan = self.plan
        if recovery is not None and not self.attempt(plan.mix_stage(task, seed, condition, recovery, ratio)):
            return
        for replicate in range(self.cfg.replicates(condition)):
            finetune = plan.finetune_stage(task, seed, condition, replicate)
            if self.attempt(finetune):
                self.attempt(plan.eval_stage(task, seed, condition, [finetune.name], replicate))


def where_things_are(cfg: ExperimentConfig, plan: Plan) -> str:
    lines = []
    for task in cfg.tasks:
        for seed in cfg.seeds:
            lines.append(f"{task} seed {seed} demos: {plan.demos(task, seed)}")
            run = plan.run_dir(task, seed)
            lines += [
                f"  seed {seed}: base policy {plan.checkpoint(task, seed, 'base')}",
                f"          critic {plan.critic(task, seed) / LAST_CHECKPOINT}",
                f"          recovery datasets {run}/recovery_<strategy>, mixes {run}/mix_<condition>",
                f"          fine-tuned policies {run}/finetune_<condition>/{LAST_CHECKPOINT}, evaluations {run}/eval",
            ]
    return "\n".join(lines)
