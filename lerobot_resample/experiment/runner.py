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
`fair_mixes`, the same number of trainable frames, taken in rollout order.
"""

import json
import logging
import time
from dataclasses import asdict
from pathlib import Path

from lerobot.datasets import LeRobotDatasetMetadata
from tqdm import tqdm

from ..configs.experiment import ExperimentConfig, ratio_condition, variant_strategy
from ..datasets.mixing import dropped_last_frames, trainable_frames
from ..utils.files import atomic_write
from ..utils.inputs import check_checkpoint
from ..utils.paths import LAST_CHECKPOINT
from .plan import Plan
from .report import write_results
from .stages import Stage, StageFailed, StageRunner


def _episode_lengths(repo_id: str, root: Path) -> list[int]:
    return [int(n) for n in LeRobotDatasetMetadata(repo_id, root=root).episodes["length"]]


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
        self.runner = StageRunner(self.plan.root)
        self.failures: dict[str, str] = {}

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
        for task, seed in tqdm(runs, desc=f"experiment {cfg.name}", unit="run"):
            self.run_one(task, seed)
        results = write_results(cfg, plan, self.runner, self.failures, time.perf_counter() - start)
        return results

    def attempt(self, stage: Stage) -> bool:
        """Run a stage; a failure is recorded for the results and ends only its condition."""
        try:
            self.runner.run(stage)
            return True
        except StageFailed as err:
            logging.error(str(err))
            self.failures[stage.name] = str(err)
            return False

    def run_one(self, task: str, seed: int) -> None:
        cfg, plan = self.cfg, self.plan
        prefix = f"{task}/seed{seed}"
        if not (self.attempt(plan.collect_stage(task, seed)) and self.attempt(plan.base_stage(task, seed))):
            return
        self.attempt(plan.eval_stage(task, seed, "base", f"{prefix}/base"))
        if "refine" in cfg.conditions and self.attempt(plan.finetune_stage(task, seed, "refine")):
            self.attempt(plan.eval_stage(task, seed, "refine", f"{prefix}/finetune_refine"))
        strategies = cfg.strategies
        if not strategies:
            return
        needs_critic = any(s != "naive" for s in strategies)
        if needs_critic and not self.attempt(plan.critic_stage(task, seed)):
            strategies = [s for s in strategies if s == "naive"]
        augmented = [s for s in strategies if self.attempt(plan.augment_stage(task, seed, s))]
        if not augmented:
            return
        variants = [c for c in cfg.variant_conditions if self.augment_variant(task, seed, c, augmented)]
        # With fair mixes the variants' recovery data share the budget too (a variant is then compared
        # at equal trainable frames); otherwise a variant that kept fewer frames mixes all it has.
        ratio = self.shared_ratio(task, seed, augmented + (variants if cfg.fair_mixes else []))
        for strategy in augmented:
            self.finetune_and_eval(task, seed, strategy, strategy, ratio)
        if cfg.critic_after and "resample" in augmented and self.runner.marker(f"{prefix}/mix_resample"):
            self.attempt(plan.critic_stage(task, seed, after=True))
        for condition in variants:
            self.finetune_and_eval(task, seed, condition, condition, ratio)
        recovered = {*augmented, *variants}
        for source in [s for s in cfg.ratio_sweep_from if s in recovered]:
            for r in cfg.ratio_sweep:
                self.finetune_and_eval(task, seed, ratio_condition(source, r), source, r)

    def augment_variant(self, task: str, seed: int, condition: str, augmented: list[str]) -> bool:
        """Augment a variant's recovery data (training its own critic first if it has one)."""
        plan = self.plan
        if variant_strategy(condition) not in augmented:
            return False
        own_critic = plan.critic(task, seed, condition=condition).name != "critic"
        if own_critic and not self.attempt(plan.critic_stage(task, seed, condition=condition)):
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
        demos = sum(
            trainable_frames(_episode_lengths(plan.repo(task, "demos"), plan.demos(task, seed)), drop)
        )
        recovery = {
            s: sum(
                trainable_frames(
                    _episode_lengths(plan.repo(task, "recovery_" + s), plan.recovery(task, seed, s)), drop
                )
            )
            for s in strategies
        }
        return equal_budget_ratio(demos, recovery, self.cfg.ratio)

    def finetune_and_eval(self, task: str, seed: int, condition: str, recovery: str, ratio: float) -> None:
        plan = self.plan
        if self.attempt(plan.mix_stage(task, seed, condition, recovery, ratio)) and self.attempt(
            plan.finetune_stage(task, seed, condition)
        ):
            self.attempt(plan.eval_stage(task, seed, condition, f"{task}/seed{seed}/finetune_{condition}"))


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
