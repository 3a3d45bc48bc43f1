"""`lerobot-resample experiment --config_path=<file>.yaml`: the paper's ablation, end to end.

Per task and training seed, every stage a real CLI call (`collect`, `lerobot-train`,
`train-critic`, `augment`, `mix`, `eval`), cached and resumable (see `stages.py`):

    demos -> base policy -> eval(base)
          -> critic -> augment (resample | naive | random) -> mix at ONE added-frame budget
          -> fine-tune each from the base checkpoint, same steps, and a demos-only refine control
          -> eval every condition on the same fixed seeds

then `<name>.json` / `<name>.md` in `report_dir` (success with 95 % Wilson intervals, MMD, per-stage time and
memory) and the plots (`experiment_plots.py`). Equal budgets: every strategy's mix holds the same
number of recovery frames, the smallest any strategy reached (capped at the `ratio` budget).
"""

import json
import logging
import re
import sys
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path

from lerobot.configs import parser
from tqdm import tqdm

from .evaluate import EVAL_SEED
from .stages import Stage, StageFailed, StageRunner

STRATEGIES = ("naive", "random", "resample")
CONDITIONS = ("base", "refine", *STRATEGIES)
CHECKPOINT = Path("checkpoints/last/pretrained_model")

SMALL_DIFFUSION = [
    "--policy.type=diffusion", "--policy.down_dims=[64,128,256]", "--policy.horizon=16",
    "--policy.n_action_steps=8", "--policy.noise_scheduler_type=DDIM", "--policy.num_inference_steps=10",
]


@dataclass
class Variant:
    """A RESample setting tried beside the main one: condition `resample_<name>`, fine-tuned at the
    main conditions' frame budget, to see which of METHOD.md's knobs (K, H_e, alpha, trigger, ...)
    moves success."""

    # Extra `augment` flags, after `augment_args` (a repeated flag: the last one counts).
    augment_args: list[str] = field(default_factory=list)
    # Extra `train-critic` flags, after `critic_args`; any gives the variant its own critic.
    critic_args: list[str] = field(default_factory=list)


@dataclass
class ExperimentConfig:
    name: str = "metaworld_quick"
    # Stage outputs live here, shared by experiments: one that asks for a stage another already ran
    # with the same settings reuses it. Results are <name>.json / <name>.md, plots plots/<name>/.
    output_dir: str = "outputs/experiments"
    # Where <name>.json, <name>.md and plots/<name>/ go; defaults to output_dir. Point it into the
    # repository (docs/results) to regenerate the committed figures.
    report_dir: str | None = None
    env_type: str = "metaworld_state"
    tasks: list[str] = field(default_factory=lambda: ["pick-place-v3"])
    seeds: list[int] = field(default_factory=lambda: [0])
    conditions: list[str] = field(default_factory=lambda: list(CONDITIONS))
    episode_length: int = 500
    demos: int = 50
    demo_noise_std: float = 0.1
    # Base policy: `lerobot-train` flags for its type and size, and its training length.
    base_policy: list[str] = field(default_factory=lambda: list(SMALL_DIFFUSION))
    base_steps: int = 3000
    batch_size: int = 32
    critic_steps: int = 10000
    # Demo episodes the critic report holds out (the critic trains on the rest).
    critic_holdout_episodes: int = 5
    critic_args: list[str] = field(default_factory=lambda: ["--critic.optimizer_lr=1e-3", "--batch_size=256"])
    # Source rollouts per strategy, and extra `augment` flags (K, H_e, trigger, ...) for all strategies.
    augment_episodes: int = 30
    augment_args: list[str] = field(default_factory=list)
    # Frames each strategy's `augment` may collect, as a recovery share (`--target_ratio`); the
    # mixes take subsets. One value for all experiments lets them share the augment stages.
    augment_budget: float = 0.4
    # Recovery share of the fine-tuning data, the same for every strategy.
    ratio: float = 0.2
    # Extra RESample mixes for the success-vs-ratio plot (0 is the refine control, `ratio` the main one),
    # from the recovery data of `ratio_sweep_from`: `resample`, or a variant with more source
    # rollouts when the main run has too few frames for the larger shares.
    ratio_sweep: list[float] = field(default_factory=list)
    ratio_sweep_from: str = "resample"
    # RESample variants by name (lower-case letters, digits, `_`), each its own condition.
    variants: dict[str, Variant] = field(default_factory=dict)
    finetune_steps: int = 1000
    eval_episodes: int = 50
    eval_seed: int = EVAL_SEED
    # A second critic trained on the RESample mix, for the before/after coverage map.
    critic_after: bool = True

    @property
    def root(self) -> Path:
        return Path(self.output_dir)

    @property
    def report_root(self) -> Path:
        return Path(self.report_dir or self.output_dir)

    def validate(self) -> None:
        unknown = [c for c in self.conditions if c not in CONDITIONS]
        if unknown or "base" not in self.conditions:
            raise ValueError(f"--conditions must include 'base' and be among {list(CONDITIONS)}, got {self.conditions}.")
        bad = [n for n in self.variants if not re.fullmatch(r"[a-z0-9_]+", n)]
        if bad:
            raise ValueError(f"--variants names must be lower-case letters, digits and '_' (they name "
                             f"directories and repo ids), got {bad}.")
        if self.variants and "resample" not in self.conditions:
            raise ValueError("--variants are RESample variants: add 'resample' to --conditions.")
        if self.ratio_sweep_from not in ("resample", *self.variant_conditions):
            raise ValueError(f"--ratio_sweep_from must be 'resample' or a variant's condition "
                             f"{self.variant_conditions}, got {self.ratio_sweep_from!r}.")
        if not self.tasks or not self.seeds:
            raise ValueError("--tasks and --seeds need at least one entry each.")
        if self.env_type == "metaworld_state":
            from .envs.metaworld_state import validate_metaworld_task

            for task in self.tasks:
                validate_metaworld_task(task, flag="--tasks")
        for flag, ratio in [("--ratio", self.ratio), *(("--ratio_sweep", r) for r in self.ratio_sweep)]:
            if not 0 < ratio <= self.augment_budget < 1:
                raise ValueError(f"{flag} values are recovery frame shares in (0, --augment_budget="
                                 f"{self.augment_budget}] (and the budget below 1), got {ratio}.")
        for flag in ("demos", "base_steps", "critic_steps", "augment_episodes", "finetune_steps", "eval_episodes"):
            if getattr(self, flag) < 1:
                raise ValueError(f"--{flag} must be >= 1, got {getattr(self, flag)}.")
        if self.eval_seed < 1_000_000:
            raise ValueError(f"--eval_seed={self.eval_seed} overlaps the demo (0, ...) or augment (100000 + ...) "
                             "seeds: use 1000000 or more.")

    @property
    def strategies(self) -> list[str]:
        return [s for s in STRATEGIES if s in self.conditions]

    def variant(self, condition: str) -> Variant | None:
        """The variant a condition name stands for (None for the main strategies)."""
        if condition.startswith("resample_"):
            return self.variants[condition.removeprefix("resample_")]
        return None

    @property
    def variant_conditions(self) -> list[str]:
        return [variant_condition(name) for name in self.variants]


class Plan:
    """Paths and stage definitions of one experiment; every stage is one command line."""

    def __init__(self, cfg: ExperimentConfig):
        self.cfg = cfg
        self.root = cfg.root.resolve()

    def env_flags(self, task: str) -> list[str]:
        return [f"--env.type={self.cfg.env_type}", f"--env.task={task}",
                f"--env.episode_length={self.cfg.episode_length}"]

    @staticmethod
    def repo(task: str, what: str) -> str:
        return f"local/{task.replace('-', '_')}_{what}"

    def demos(self, task: str) -> Path:
        return self.root / task / "demos"

    def run_dir(self, task: str, seed: int) -> Path:
        return self.root / task / f"seed{seed}"

    def checkpoint(self, task: str, seed: int, condition: str) -> Path:
        name = "base" if condition == "base" else f"finetune_{condition}"
        return self.run_dir(task, seed) / name / CHECKPOINT

    def eval_dir(self, task: str, seed: int, condition: str) -> Path:
        return self.run_dir(task, seed) / "eval" / condition

    def recovery(self, task: str, seed: int, strategy: str) -> Path:
        return self.run_dir(task, seed) / f"recovery_{strategy}"

    def mix(self, task: str, seed: int, condition: str) -> Path:
        return self.run_dir(task, seed) / f"mix_{condition}"

    def critic(self, task: str, seed: int, after: bool = False, condition: str = "resample") -> Path:
        """The critic `condition` branches with: the demo critic, unless the variant has its own."""
        if after:
            return self.run_dir(task, seed) / "critic_after"
        variant = self.cfg.variant(condition)
        own = variant is not None and variant.critic_args
        return self.run_dir(task, seed) / (f"critic_{condition}" if own else "critic")

    # ---- stages ------------------------------------------------------------------------

    def collect_stage(self, task: str) -> Stage:
        cfg = self.cfg
        return Stage(f"{task}/demos", [
            "lerobot-resample", "collect", *self.env_flags(task), f"--dataset.repo_id={self.repo(task, 'demos')}",
            f"--dataset.root={self.demos(task)}", f"--dataset.num_episodes={cfg.demos}",
            f"--noise_std={cfg.demo_noise_std}", "--seed=0", "--resume=true",
        ], [self.demos(task)], resumable=True)

    def train_stage(self, name: str, out: Path, dataset_repo: str, dataset_root: Path, policy: list[str],
                    steps: int, seed: int, inputs: list[str]) -> Stage:
        return Stage(name, [
            "lerobot-train", f"--dataset.repo_id={dataset_repo}", f"--dataset.root={dataset_root}", *policy,
            "--policy.device=cpu", "--policy.push_to_hub=false", f"--batch_size={self.cfg.batch_size}",
            f"--steps={steps}", f"--save_freq={steps}", f"--log_freq={max(1, steps // 10)}", f"--seed={seed}",
            "--num_workers=0", "--wandb.enable=false", "--env_eval_freq=0", f"--output_dir={out}",
        ], [out], inputs)

    def base_stage(self, task: str, seed: int) -> Stage:
        out = self.run_dir(task, seed) / "base"
        return self.train_stage(f"{task}/seed{seed}/base", out, self.repo(task, "demos"), self.demos(task),
                                self.cfg.base_policy, self.cfg.base_steps, seed, [f"{task}/demos"])

    def eval_stage(self, task: str, seed: int, condition: str, training_stage: str) -> Stage:
        out = self.eval_dir(task, seed, condition)
        return Stage(f"{task}/seed{seed}/eval_{condition}", [
            "lerobot-resample", "eval", f"--policy.path={self.checkpoint(task, seed, condition)}",
            *self.env_flags(task), f"--n_episodes={self.cfg.eval_episodes}", f"--seed={self.cfg.eval_seed}",
            f"--output_dir={out}",
        ], [out], [training_stage])

    def critic_stage(self, task: str, seed: int, after: bool = False, condition: str = "resample") -> Stage:
        out = self.critic(task, seed, after, condition)
        variant = self.cfg.variant(condition)
        base = self.checkpoint(task, seed, "base")
        if after:
            data_repo, data_root = self.repo(task, "mix_resample"), self.mix(task, seed, "resample")
            inputs = [f"{task}/seed{seed}/base", f"{task}/seed{seed}/mix_resample"]
        else:
            data_repo, data_root = self.repo(task, "demos"), self.demos(task)
            inputs = [f"{task}/seed{seed}/base"]
        return Stage(f"{task}/seed{seed}/{out.name}", [
            "lerobot-resample", "train-critic", f"--dataset.repo_id={data_repo}", f"--dataset.root={data_root}",
            f"--policy.path={base}", f"--output_dir={out}", f"--steps={self.cfg.critic_steps}",
            f"--seed={1000 + seed}", f"--holdout_episodes={self.cfg.critic_holdout_episodes}", f"--log_freq={max(1, self.cfg.critic_steps // 10)}",
            f"--cache_dir={self.run_dir(task, seed) / 'cache'}", *self.cfg.critic_args,
            *(variant.critic_args if variant is not None and not after else []),
        ], [out], inputs)

    def augment_stage(self, task: str, seed: int, condition: str) -> Stage:
        """`condition` is a strategy or a RESample variant (`resample_<name>`)."""
        cfg = self.cfg
        variant = cfg.variant(condition)
        strategy = "resample" if variant is not None else condition
        out = self.recovery(task, seed, condition)
        critic = self.critic(task, seed, condition=condition)
        inputs = [f"{task}/demos", f"{task}/seed{seed}/base"]
        critic_flags = []
        if strategy != "naive":
            critic_flags = [f"--critic.path={critic / CHECKPOINT}"]
            inputs.append(f"{task}/seed{seed}/{critic.name}")
        return Stage(f"{task}/seed{seed}/augment_{condition}", [
            "lerobot-resample", "augment", f"--dataset.repo_id={self.repo(task, 'demos')}",
            f"--dataset.root={self.demos(task)}", f"--policy.path={self.checkpoint(task, seed, 'base')}",
            *critic_flags, *self.env_flags(task), f"--output.repo_id={self.repo(task, 'recovery_' + condition)}",
            f"--output.root={out}", f"--strategy={strategy}", f"--n_episodes={cfg.augment_episodes}",
            f"--target_ratio={cfg.augment_budget}", f"--seed={100_000 + 10_000 * seed}", "--resume=true", *cfg.augment_args,
            *(variant.augment_args if variant is not None else []),
        ], [out], inputs, resumable=True)

    def mix_stage(self, task: str, seed: int, condition: str, strategy: str, ratio: float) -> Stage:
        out = self.mix(task, seed, condition)
        return Stage(f"{task}/seed{seed}/mix_{condition}", [
            "lerobot-resample", "mix", f"--demos.repo_id={self.repo(task, 'demos')}",
            f"--demos.root={self.demos(task)}", f"--recovery.repo_id={self.repo(task, 'recovery_' + strategy)}",
            f"--recovery.root={self.recovery(task, seed, strategy)}",
            f"--output.repo_id={self.repo(task, 'mix_' + condition)}", f"--output.root={out}",
            f"--ratio={ratio:.6f}",
        ], [out], [f"{task}/seed{seed}/augment_{strategy}"])

    def finetune_stage(self, task: str, seed: int, condition: str) -> Stage:
        """From the base checkpoint, same steps for every condition; `refine` trains on the demos."""
        if condition == "refine":
            repo, root, data_stage = self.repo(task, "demos"), self.demos(task), f"{task}/demos"
        else:
            repo, root = self.repo(task, "mix_" + condition), self.mix(task, seed, condition)
            data_stage = f"{task}/seed{seed}/mix_{condition}"
        out = self.run_dir(task, seed) / f"finetune_{condition}"
        return self.train_stage(f"{task}/seed{seed}/finetune_{condition}", out, repo, root,
                                [f"--policy.path={self.checkpoint(task, seed, 'base')}"], self.cfg.finetune_steps,
                                seed, [f"{task}/seed{seed}/base", data_stage])


def ratio_condition(ratio: float) -> str:
    return f"resample@{ratio:g}"


def variant_condition(name: str) -> str:
    return f"resample_{name}"


def _total_frames(root: Path) -> int:
    return json.loads((root / "meta" / "info.json").read_text())["total_frames"]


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
        from .experiment_report import write_results

        cfg, plan = self.cfg, self.plan
        plan.root.mkdir(parents=True, exist_ok=True)
        cfg.report_root.mkdir(parents=True, exist_ok=True)
        (cfg.report_root / f"{cfg.name}.config.json").write_text(json.dumps(asdict(cfg), indent=2))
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
        if not (self.attempt(plan.collect_stage(task)) and self.attempt(plan.base_stage(task, seed))):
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
        demo_frames = _total_frames(plan.demos(task))
        frames = {s: _total_frames(plan.recovery(task, seed, s)) for s in augmented}
        ratio = equal_budget_ratio(demo_frames, frames, cfg.ratio)
        for strategy in augmented:
            self.finetune_and_eval(task, seed, strategy, strategy, ratio)
        if cfg.critic_after and "resample" in augmented and self.runner.marker(f"{prefix}/mix_resample"):
            self.attempt(plan.critic_stage(task, seed, after=True))
        if "resample" not in augmented:
            return
        recovered = {"resample"}
        for condition in cfg.variant_conditions:
            if plan.critic(task, seed, condition=condition).name != "critic":
                if not self.attempt(plan.critic_stage(task, seed, condition=condition)):
                    continue
            if self.attempt(plan.augment_stage(task, seed, condition)):
                recovered.add(condition)
                # The main conditions' budget: a variant that kept fewer frames mixes all it has.
                self.finetune_and_eval(task, seed, condition, condition, ratio)
        if cfg.ratio_sweep_from in recovered:
            for r in cfg.ratio_sweep:
                self.finetune_and_eval(task, seed, ratio_condition(r), cfg.ratio_sweep_from, r)

    def finetune_and_eval(self, task: str, seed: int, condition: str, recovery: str, ratio: float) -> None:
        plan = self.plan
        if (self.attempt(plan.mix_stage(task, seed, condition, recovery, ratio))
                and self.attempt(plan.finetune_stage(task, seed, condition))):
            self.attempt(plan.eval_stage(task, seed, condition, f"{task}/seed{seed}/finetune_{condition}"))


def where_things_are(cfg: ExperimentConfig, plan: Plan) -> str:
    lines = []
    for task in cfg.tasks:
        lines.append(f"{task} demos: {plan.demos(task)}")
        for seed in cfg.seeds:
            run = plan.run_dir(task, seed)
            lines += [f"  seed {seed}: base policy {plan.checkpoint(task, seed, 'base')}",
                      f"          critic {plan.critic(task, seed) / CHECKPOINT}",
                      f"          recovery datasets {run}/recovery_<strategy>, mixes {run}/mix_<condition>",
                      f"          fine-tuned policies {run}/finetune_<condition>/{CHECKPOINT}, evaluations {run}/eval"]
    return "\n".join(lines)


@parser.wrap()
def experiment_main(cfg: ExperimentConfig) -> dict:
    from .cli import validate_or_exit
    from .experiment_plots import make_plots

    validate_or_exit(cfg)
    results = Experiment(cfg).run()
    plots = make_plots(cfg, Plan(cfg))
    root = cfg.report_root
    print((root / f"{cfg.name}.md").read_text())
    print(f"results: {root / (cfg.name + '.json')}, {root / (cfg.name + '.md')}")
    print(f"plots:   {', '.join(str(p) for p in plots) or 'none'}")
    print(where_things_are(cfg, Plan(cfg)))
    if results["failures"]:
        print(f"{len(results['failures'])} stage(s) failed; see {root / 'logs'}", file=sys.stderr)
        sys.exit(1)
    return results
