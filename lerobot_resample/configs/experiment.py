"""The experiment's settings: tasks, seeds, conditions and every stage's size, from a YAML file.

The conditions are the paper's ablation (Table III): the base policy, a demos-only `refine`
control with the same fine-tuning steps, and the three strategies at one added-frame budget;
plus variants of a strategy (`<strategy>_<name>`: `resample_prev`, `naive_expert`, ...) and points of
a ratio sweep (`resample@<share>`).
"""

import math
import re
from dataclasses import dataclass, field, fields
from pathlib import Path

import draccus
from lerobot.envs.configs import EnvConfig

from ..algorithm.labellers import POLICY as POLICY_LABELS, check_labeller, labeller_names
from ..datasets import outputs
from ..datasets.outputs import DatasetRef
from ..distributed.config import RayConfig
from ..envs import require_simulator
from ..envs.experts import has_scripted_expert
from ..errors import Refusal
from ..evaluation.rollouts import EVAL_SEED
from ..utils.inputs import check_checkpoint, check_dataset_files, check_device
from ..utils.names import check_folder, check_name

STRATEGIES = ("naive", "random", "resample")
# Positive controls, conditions that must beat `refine` if added data can help at all in the
# protocol: `more_demos` (more scripted-expert demos, from seeds no other stage uses) and `dagger`
# (the base's own rollouts, failures included, every state labelled by the scripted expert), each
# mixed at the strategies' trainable-frame budget.
CONTROLS = ("more_demos", "dagger")
# `more_demos` collects from the training seed's demo seed + this offset (below the next seed's).
MORE_DEMOS_SEED_OFFSET = 500
# With `demos_per_seed`, training seed s collects its demos from seed DEMO_SEED_STRIDE * s on.
DEMO_SEED_STRIDE = 1000
# Source rollouts of training seed s's `augment` reset from AUGMENT_SEED + 10 000 * s on.
AUGMENT_SEED = 100_000
# The paper's ablation (the default conditions), and every condition a config may list.
ABLATION = ("base", "refine", *STRATEGIES)
CONDITIONS = (*ABLATION, *CONTROLS)
# Whose normaliser stats a fine-tune on a mix starts from (`finetune_stats`).
FINETUNE_STATS = ("base", "dataset")
# Fine-tune replicate r of training seed s trains with `--seed=s + FINETUNE_SEED_STRIDE * r`.
FINETUNE_SEED_STRIDE = 100

# The env flags every stage's command gets from the plan itself.
PLAN_ENV_FLAGS = ["--env.type", "--env.task", "--env.task_ids", "--env.episode_length"]
# An `env_args` entry: `--env.<field>=<value>` (the dashes spelled -{2}: a pattern, not a flag of ours).
ENV_ARG = re.compile(r"-{2}env\.[a-z_.]+=.*")

# The experiment configs the package ships (`--config_path=quick` names one of them).
SHIPPED_CONFIGS = Path(__file__).resolve().parent / "experiments"

SMALL_DIFFUSION = [
    "--policy.type=diffusion",
    "--policy.down_dims=[64,128,256]",
    "--policy.horizon=16",
    "--policy.n_action_steps=8",
    "--policy.noise_scheduler_type=DDIM",
    "--policy.num_inference_steps=10",
]


def env_flag_problem(args: list[str]) -> str | None:
    """LeRobot's `--env.<field>` given to the experiment, which plans an env per task from
    `--env_type`, `--tasks` and `--env_args` (draccus would answer with the whole usage)."""
    for arg in args:
        flag = arg.split("=", 1)[0]
        env_field = flag.removeprefix("-" * 2 + "env.")  # the dashes spelled out: a prefix, not a flag
        if env_field == flag:
            continue
        fixes = {"type": "--env_type=<type>", "task": "--tasks='[<task>, ...]'"}
        fix = fixes.get(env_field, f"--env_args='[{arg}]'")
        return (
            f"{flag}: the experiment makes each stage's env from --env_type, --tasks and --env_args; "
            f"pass {fix} instead."
        )
    return None


@dataclass
class Variant:
    """A setting of a strategy tried beside its main run, fine-tuned at the main conditions' frame
    budget, to see which knob (K, H_e, alpha, trigger, the labeller, ...) moves success. A variant
    named `naive_<x>` or `random_<x>` varies that strategy and is its own condition name; any other
    name varies RESample, as condition `resample_<name>`."""

    # Extra `augment` flags, after `augment_args` (a repeated flag: the last one counts).
    augment_args: list[str] = field(default_factory=list)
    # Extra `train-critic` flags, after `critic_args`; any gives the variant its own critic.
    critic_args: list[str] = field(default_factory=list)


@dataclass
class ExperimentConfig:
    # Names the results: <report_dir>/<name>.json and .md, plots/<name>/.
    name: str = "metaworld_quick"
    # Stage outputs live here, shared by experiments: one that asks for a stage another already ran
    # with the same settings reuses it. Results are <name>.json / <name>.md, plots plots/<name>/.
    output_dir: str = "outputs/experiments"
    # Where <name>.json, <name>.md and plots/<name>/ go; defaults to output_dir. Point it into the
    # repository (docs/results) to regenerate the committed figures.
    report_dir: str | None = None
    # The env type every stage runs in.
    env_type: str = "metaworld_state"
    # Tasks, each a run per seed.
    tasks: list[str] = field(default_factory=lambda: ["pick-place-v3"])
    # Training seeds (base policy, critic, augment and fine-tunes each get their own).
    seeds: list[int] = field(default_factory=lambda: [0])
    # Among base, refine, naive, random, resample and the controls more_demos, dagger; base is required.
    conditions: list[str] = field(default_factory=lambda: list(ABLATION))
    # Time limit of every episode, in env steps.
    episode_length: int = 500
    # Extra `--env.<field>=<value>` flags of every stage that builds the env (collect, augment, eval),
    # e.g. a LIBERO camera size: ["--env.observation_height=256", "--env.observation_width=256"].
    env_args: list[str] = field(default_factory=list)
    # The tasks of a multi-task env (LIBERO's `--env.task_ids`; `tasks` then names the suite):
    # `augment` spreads its source rollouts over them round-robin, each task with its own critic
    # (`train-critic --task=<its instruction>`), and every condition is evaluated on each.
    task_ids: list[int] = field(default_factory=list)
    # Cross-task recovery data (the paper's Fig. 3): the mixes take only these tasks' recovery
    # episodes (`mix --recovery_tasks`). Empty: every task's.
    recovery_tasks: list[int] = field(default_factory=list)
    # The tasks every condition is evaluated on; empty: `task_ids` (for Fig. 3: the suite's tasks not
    # in `recovery_tasks`).
    eval_task_ids: list[int] = field(default_factory=list)
    # Scripted-expert demonstrations per task.
    demos: int = 50
    # Demos recorded already (`--demos_dataset.repo_id`, `--demos_dataset.root`: LeRobot's published
    # LIBERO data, your own recordings), which every training seed reads as is (the stage cache does
    # not notice a change made to it in place), for env types without a scripted expert (LIBERO);
    # no repo id: `collect` `demos` episodes with Meta-World's experts.
    demos_dataset: DatasetRef = field(default_factory=DatasetRef)
    # Std of the noise on the expert's actions (collect --noise_std).
    demo_noise_std: float = 0.1
    # The `dagger` control's labeller: `expert` (Meta-World's scripted threshold machine) or
    # `expert_smooth` (its mean over a fixed cloud of hand positions, continuous across thresholds).
    dagger_labeller: str = "expert"
    # Each training seed collects its own demos, from seeds DEMO_SEED_STRIDE * seed on, so a seed
    # replicates demos, base, critic, augment and fine-tunes. Off: one demo set per task (collect
    # seeds from 0), which keeps the stage keys of earlier runs. On in every new config.
    demos_per_seed: bool = False
    # Base policy: `lerobot-train` flags for its type and size, and its training length.
    base_policy: list[str] = field(default_factory=lambda: list(SMALL_DIFFUSION))
    # Training steps of the base policy.
    base_steps: int = 3000
    # A trained base policy (a `pretrained_model` folder, e.g. a suite policy trained on a GPU) that
    # every training seed starts from, instead of training one per seed (`base_policy`, `base_steps`).
    base_checkpoint: str | None = None
    # Batch size of the base policy and the fine-tunes.
    batch_size: int = 32
    # Every training stage (base, fine-tunes, critics) saves a checkpoint every this many steps, so that
    # one interrupted (a cut-off, kill -9) resumes from its last through LeRobot's `--resume=true`.
    checkpoint_every: int = 1000
    # Training steps of the coverage critic.
    critic_steps: int = 10000
    # Demo episodes the critic report holds out (the critic trains on the rest).
    critic_holdout_episodes: int = 5
    # Extra `train-critic` flags.
    critic_args: list[str] = field(default_factory=lambda: ["--critic.optimizer_lr=1e-3", "--batch_size=256"])
    # Source rollouts per strategy, and extra `augment` flags (K, H_e, trigger, ...) for all strategies.
    augment_episodes: int = 30
    # Extra `augment` flags for all strategies (K, H_e, trigger, score, ...).
    augment_args: list[str] = field(default_factory=list)
    # Frames each strategy's `augment` may collect, as a recovery share (`--target_ratio`); the
    # mixes take subsets. One value for all experiments lets them share the augment stages.
    augment_budget: float = 0.4
    # Recovery share of the fine-tuning data, the same for every strategy.
    ratio: float = 0.2
    # Fair mixes: every strategy's recovery episodes enter its mix in rollout order (no critic orders
    # them), and the shared budget counts trainable frames (those the fine-tuned policy's lerobot-train
    # can start a training window at) instead of stored frames. Off keeps the stage keys of earlier
    # runs (best critic score first, stored frames). On in every new config.
    fair_mixes: bool = False
    # Extra mixes for the success-vs-ratio plot (0 is the refine control, `ratio` the main one), each
    # condition `<source>@<share>`, from the recovery data of every `ratio_sweep_from` entry: a strategy
    # (naive and random next to resample tell "any added data hurts" from "this data hurts"), or a
    # variant with more source rollouts when the main run has too few frames for the larger shares.
    ratio_sweep: list[float] = field(default_factory=list)
    # The recovery data each ratio_sweep point is mixed from (see above).
    ratio_sweep_from: list[str] = field(default_factory=lambda: ["resample"])
    # RESample variants by name (lower-case letters, digits, `_`), each its own condition.
    variants: dict[str, Variant] = field(default_factory=dict)
    # Training steps of every fine-tune, refine included.
    finetune_steps: int = 1000
    # Fine-tunes per condition and training seed, on the same data from the same base (replicate r
    # with `--seed=<training seed> + FINETUNE_SEED_STRIDE * r`), each evaluated on the shared seeds.
    # One fine-tune's seed moves its success as much as a small data effect does, so the replicates'
    # spread is the error term of the replicated comparisons (`report.py`). 1 keeps the stage keys
    # of earlier runs.
    finetune_replicates: int = 1
    # The conditions that get the replicates (each replicate costs a fine-tune and an evaluation);
    # empty: every fine-tuned condition. The others keep one fine-tune.
    replicated_conditions: list[str] = field(default_factory=list)
    # Extra `lerobot-train` flags of every fine-tune, `refine` included (`--policy.path` restarts the
    # optimizer and its warmup and schedule, which can set back a converged base policy: e.g.
    # `--policy.optimizer_lr=1e-5`). Empty keeps the stage keys of earlier runs.
    finetune_args: list[str] = field(default_factory=list)
    # Whose normaliser stats every fine-tune on a mix keeps: `base` (the base policy's own, written
    # into the mix by `mix --stats=policy`; `refine` trains on the demos they came from) or
    # `dataset` (the mix's own, which LeRobot's fine-tune otherwise loads: every run made before
    # this field, whose stage keys it keeps where the mix had no --policy.path).
    finetune_stats: str = "base"
    # Evaluation episodes per condition, on shared seeds.
    eval_episodes: int = 50
    # Evaluation episodes run in lockstep (`eval --batch_size`); 1 keeps the stage keys of runs
    # made before batched evaluation existed.
    eval_batch_size: int = 1
    # Seed of the first evaluation episode (>= 1000000, apart from demo and augment seeds).
    eval_seed: int = EVAL_SEED
    # A second critic trained on the RESample mix, for the before/after coverage map.
    critic_after: bool = True
    # Torch device of every stage's policy and critic (cpu, cuda, mps); the default keeps the stage
    # keys of runs made before it existed.
    device: str = "cpu"
    # Stages of one training seed that do not need each other's outputs run side by side, at most
    # this many at once (the base's evaluation beside the critic, each strategy's augment, mix,
    # fine-tune and evaluation beside the others'), each with (CPU cores / jobs) torch threads.
    # The outputs are the same as one at a time; not part of the stage keys.
    jobs: int = 1
    # Where the augment and eval stages run their rollouts (`--ray.*` of those commands); not part
    # of the stage keys, since the results do not depend on it.
    ray: RayConfig = field(default_factory=RayConfig)

    @property
    def root(self) -> Path:
        return Path(self.output_dir)

    @property
    def report_root(self) -> Path:
        return Path(self.report_dir or self.output_dir)

    def validate(self) -> None:
        self.ray.validate()
        unknown = [c for c in self.conditions if c not in CONDITIONS]
        if unknown or "base" not in self.conditions:
            raise Refusal(
                f"--conditions must include 'base' and be among {list(CONDITIONS)}, got {self.conditions}."
            )
        if self.finetune_stats not in FINETUNE_STATS:
            raise Refusal(f"--finetune_stats must be one of {FINETUNE_STATS}, got {self.finetune_stats!r}.")
        controls = [c for c in self.conditions if c in CONTROLS]
        if controls and not has_scripted_expert(self.env_type):
            raise Refusal(
                f"--conditions {controls} need a scripted expert, which --env_type={self.env_type} has not: "
                "drop them."
            )
        if "more_demos" in self.conditions and self.demos > MORE_DEMOS_SEED_OFFSET // 2:
            raise Refusal(
                f"--demos={self.demos} with the more_demos control: at most {MORE_DEMOS_SEED_OFFSET // 2} "
                f"(its demos are collected from {MORE_DEMOS_SEED_OFFSET} seeds past the demos' first)."
            )
        bad = [n for n in self.variants if not re.fullmatch(r"[a-z0-9_]+", n)]
        if bad:
            raise Refusal(
                f"--variants names must be lower-case letters, digits and '_' (they name "
                f"directories and repo ids), got {bad}."
            )
        for name in self.variants:
            if variant_strategy(name) not in self.strategies:
                raise Refusal(
                    f"--variants.{name} varies {variant_strategy(name)}: add it to --conditions "
                    f"({self.strategies})."
                )
        sources = [*self.strategies, *self.variant_conditions]
        unknown = [source for source in self.ratio_sweep_from if source not in sources]
        if self.ratio_sweep and unknown:
            raise Refusal(
                f"--ratio_sweep_from entries must be strategies in --conditions or variants' conditions "
                f"{sources}, got {unknown}."
            )
        fine_tuned = [c for c in condition_names(self) if c != "base"]
        unknown = [c for c in self.replicated_conditions if c not in fine_tuned]
        if unknown:
            raise Refusal(
                f"--replicated_conditions must be fine-tuned conditions of this config {fine_tuned}, got {unknown}."
            )
        if not self.tasks or not self.seeds:
            raise Refusal("--tasks and --seeds need at least one entry each.")
        self._validate_names()
        if min(self.seeds) < 0 or len(set(self.seeds)) != len(self.seeds):
            raise Refusal(f"--seeds must be distinct and >= 0 (each names its own runs), got {self.seeds}.")
        if not 0 <= self.critic_holdout_episodes < self.demos:
            raise Refusal(
                f"--critic_holdout_episodes must be in [0, --demos={self.demos}), got {self.critic_holdout_episodes}."
            )
        if self.dagger_labeller == POLICY_LABELS:
            raise Refusal(
                f"--dagger_labeller={POLICY_LABELS} would keep the executed actions: dagger needs a labeller "
                "(expert or expert_smooth)."
            )
        if self.dagger_labeller not in labeller_names():
            labellers = [n for n in labeller_names() if n != POLICY_LABELS]
            raise Refusal(f"--dagger_labeller must be one of {labellers}, got {self.dagger_labeller!r}.")
        if "dagger" in self.conditions:
            check_labeller(self.dagger_labeller, self.env_type, "--dagger_labeller")
        if not (math.isfinite(self.demo_noise_std) and self.demo_noise_std >= 0):
            raise Refusal(f"--demo_noise_std must be finite and >= 0, got {self.demo_noise_std}.")
        if self.env_type == "metaworld_state":
            from ..envs.metaworld_state import validate_metaworld_task

            for task in self.tasks:
                validate_metaworld_task(task, flag="--tasks")
        for flag, ratio in [("--ratio", self.ratio), *(("--ratio_sweep", r) for r in self.ratio_sweep)]:
            if not 0 < ratio <= self.augment_budget < 1:
                raise Refusal(
                    f"{flag} values are recovery frame shares in (0, --augment_budget="
                    f"{self.augment_budget}] (and the budget below 1), got {ratio}."
                )
        for flag in (
            "demos",
            "base_steps",
            "critic_steps",
            "augment_episodes",
            "finetune_steps",
            "finetune_replicates",
            "eval_episodes",
            "eval_batch_size",
            "jobs",
            "batch_size",
            "episode_length",
            "checkpoint_every",
        ):
            if getattr(self, flag) < 1:
                raise Refusal(f"--{flag} must be >= 1, got {getattr(self, flag)}.")
        if self.demos_per_seed:
            last = max(self.seeds) * DEMO_SEED_STRIDE + DEMO_SEED_STRIDE
            if min(self.seeds) < 0 or last > AUGMENT_SEED:
                raise Refusal(
                    f"--demos_per_seed=true collects seed s's demos from seeds {DEMO_SEED_STRIDE}*s on: --seeds "
                    f"must lie in [0, {AUGMENT_SEED // DEMO_SEED_STRIDE - 1}] (apart from the augment seeds), "
                    f"got {self.seeds}."
                )
            if self.demos > DEMO_SEED_STRIDE // 2:
                raise Refusal(
                    f"--demos={self.demos} with --demos_per_seed=true: at most {DEMO_SEED_STRIDE // 2} "
                    f"(each seed's demo seeds, failed attempts included, stay below the next seed's)."
                )
        check_device(self.device, "--device")
        self._validate_recorded_inputs()
        self._validate_tasks()
        if self.eval_seed < 1_000_000:
            raise Refusal(
                f"--eval_seed={self.eval_seed} overlaps the demo (0, ...) or augment (100000 + ...) "
                "seeds: use 1000000 or more."
            )

    def _validate_recorded_inputs(self) -> None:
        """Recorded demos and a trained base policy, when given, are whole; an env without a
        scripted expert needs recorded demos."""
        if not self.recorded_demos:
            if self.demos_dataset.root is not None:
                raise Refusal(
                    f"--demos_dataset.root={self.demos_dataset.root} without --demos_dataset.repo_id: pass "
                    "both for recorded demos, or neither to collect them."
                )
            if not has_scripted_expert(self.env_type):
                raise Refusal(
                    f"--env_type={self.env_type} has no scripted expert to collect demos with: record them "
                    "and pass --demos_dataset.repo_id=<repo id> --demos_dataset.root=<folder>."
                )
        else:
            if self.demos_per_seed:
                raise Refusal(
                    "--demos_per_seed=true collects each seed's demos, but --demos_dataset gives them "
                    "recorded: pass --demos_per_seed=false."
                )
            self.demos_dataset.check("demos_dataset")
            root = self.demos_dataset.path
            if not outputs.is_dataset(root):
                raise Refusal(f"--demos_dataset.root={root} holds no LeRobotDataset (no meta/info.json).")
            check_dataset_files(root, "--demos_dataset.root")
        if self.base_checkpoint is not None:
            check_checkpoint(self.base_checkpoint, "--base_checkpoint")
        inputs = {
            "--demos_dataset.root": self.demos_dataset.path if self.recorded_demos else None,
            "--base_checkpoint": self.base_checkpoint,
        }
        for flag, folder in (("--output_dir", self.output_dir), ("--report_dir", self.report_dir)):
            if folder is not None:
                outputs.check_apart(flag, Path(folder), inputs)

    def _validate_tasks(self) -> None:
        """Task ids only for an env type that has them, each list distinct and in the suite (its
        simulator installed), the sources among the run's tasks (the evaluation tasks may be any)."""
        for flag in ("task_ids", "recovery_tasks", "eval_task_ids"):
            ids = getattr(self, flag)
            if len(set(ids)) != len(ids) or any(i < 0 for i in ids):
                raise Refusal(f"--{flag} must be distinct task ids >= 0, got {ids}.")
        bad_env = [a for a in self.env_args if not ENV_ARG.fullmatch(a)]
        fixed = [a for a in self.env_args if a.split("=")[0] in PLAN_ENV_FLAGS]
        if bad_env or fixed:
            raise Refusal(
                f"--env_args holds env flags of the stages (`lerobot-resample augment`, `eval`, `collect`), "
                f"each <flag>=<value>, none of {PLAN_ENV_FLAGS} (--env_type, --tasks, --task_ids and "
                f"--episode_length set those), got {bad_env + fixed}."
            )
        for task in self.tasks:
            self._parse_env_args(task)
        if not self.task_ids:
            if self.recovery_tasks or self.eval_task_ids:
                raise Refusal("--recovery_tasks and --eval_task_ids choose among --task_ids: set --task_ids.")
            return
        env_class = EnvConfig.get_choice_class(self.env_type)
        if "task_ids" not in {f.name for f in fields(env_class)}:
            raise Refusal(
                f"--task_ids: --env_type={self.env_type} has one task per env; list the tasks in --tasks."
            )
        for task in self.tasks:
            try:
                require_simulator(
                    env_class(task=task, task_ids=sorted({*self.task_ids, *self.eval_task_ids}))
                )
            except Refusal as err:
                raise Refusal(f"--tasks, --task_ids, --eval_task_ids: {err}") from None
        outside = [i for i in self.recovery_tasks if i not in self.task_ids]
        if outside:
            raise Refusal(f"--recovery_tasks {outside} are not among --task_ids={self.task_ids}.")
        if self.critic_after:
            raise Refusal(
                "--critic_after=true trains one critic on the mix; with --task_ids pass --critic_after=false."
            )

    def _parse_env_args(self, task: str) -> None:
        """`env_args` as the stages' env config will parse them, before any stage: a bad value
        would otherwise fail only in the first stage that builds the env (an eval, hours in)."""
        env_class = EnvConfig.get_choice_class(self.env_type)
        known = {f.name for f in fields(env_class)}
        for arg in self.env_args:
            name = arg.split("=", 1)[0].split(".")[1]  # ENV_ARG: <dashes>env.<field>[.<sub>]=<value>
            if name not in known:
                raise Refusal(
                    f"--env_args: {arg.split('=', 1)[0]} is not a field of --env_type={self.env_type} "
                    f"(its fields: {sorted(known - {'task', 'task_ids', 'episode_length', 'type'})})."
                )
        args = ["--task", task, *(f"--{arg.split('.', 1)[1]}" for arg in self.env_args)]
        try:
            draccus.parse(config_class=env_class, args=args)
        except draccus.utils.DraccusException as err:
            cause = err.__cause__ if isinstance(err.__cause__, Refusal) else err
            raise Refusal(f"--env_args {self.env_args} for --tasks {task}: {cause}") from None

    def _validate_names(self) -> None:
        """What becomes a path: the report's name, the run folders' task names, a known env type."""
        check_name(self.name, "--name")
        for task in self.tasks:
            check_name(task, "--tasks")
        for flag, folder in (("--output_dir", self.output_dir), ("--report_dir", self.report_dir)):
            if folder is not None:
                check_folder(folder, flag)
        if self.env_type not in EnvConfig.get_known_choices():
            raise Refusal(
                f"--env_type={self.env_type!r} is not a LeRobot env type: use one of "
                f"{sorted(EnvConfig.get_known_choices())}."
            )

    @property
    def recorded_demos(self) -> bool:
        """The demos are `demos_dataset`, not `collect`ed."""
        return bool(self.demos_dataset.repo_id)

    def replicates(self, condition: str) -> int:
        """The fine-tunes `condition` gets per training seed (`finetune_replicates`, or 1 for the
        base and a condition outside `replicated_conditions`)."""
        if condition == "base" or (
            self.replicated_conditions and condition not in self.replicated_conditions
        ):
            return 1
        return self.finetune_replicates

    @property
    def strategies(self) -> list[str]:
        return [s for s in STRATEGIES if s in self.conditions]

    @property
    def controls(self) -> list[str]:
        return [c for c in CONTROLS if c in self.conditions]

    @property
    def more_demos_episodes(self) -> int:
        """Episodes the `more_demos` control collects: enough for the augment budget's share."""
        return math.ceil(self.demos * self.augment_budget / (1 - self.augment_budget)) + 1

    def variant(self, condition: str) -> Variant | None:
        """The variant a condition name stands for (None for the main strategies)."""
        by_condition = {variant_condition(name): v for name, v in self.variants.items()}
        return by_condition.get(condition)

    @property
    def variant_conditions(self) -> list[str]:
        return [variant_condition(name) for name in self.variants]


def ratio_condition(source: str, ratio: float) -> str:
    return f"{source}@{ratio:g}"


def variant_strategy(name: str) -> str:
    """The strategy a variant (or its condition) varies: the name's `naive_` / `random_` prefix."""
    prefix = name.split("_", 1)[0]
    return prefix if prefix in ("naive", "random") else "resample"


def variant_condition(name: str) -> str:
    return name if variant_strategy(name) != "resample" else f"resample_{name}"


def condition_names(cfg) -> list[str]:
    names = list(cfg.conditions) + cfg.variant_conditions
    names += [ratio_condition(source, r) for source in cfg.ratio_sweep_from for r in cfg.ratio_sweep]
    return names


def shipped_config(name: str) -> Path | None:
    """The shipped experiment config `name` names (`quick`, `protocol_push10k`, ...), if it names one."""
    path = SHIPPED_CONFIGS / f"{name}.yaml"
    return path if "/" not in name and path.is_file() else None


def shipped_config_names() -> list[str]:
    return sorted(p.stem for p in SHIPPED_CONFIGS.glob("*.yaml"))
