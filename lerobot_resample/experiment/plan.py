"""Where an experiment's stages put their outputs, and each stage as one command line.

Every stage is a real CLI call (`collect`, `lerobot-train`, `train-critic`, `augment`, `mix`,
`eval`), so a stage can be rerun by hand from its log's first line.
"""

from pathlib import Path

from lerobot.utils.constants import CHECKPOINTS_DIR

from ..configs.experiment import (
    AUGMENT_SEED,
    DEMO_SEED_STRIDE,
    FINETUNE_SEED_STRIDE,
    MORE_DEMOS_SEED_OFFSET,
    ExperimentConfig,
    variant_strategy,
)
from ..envs import task_instruction
from ..utils.paths import LAST_CHECKPOINT
from .stages import Stage

# The training config lerobot-train saves with each checkpoint, which `--resume=true` reads.
LAST_TRAIN_CONFIG = LAST_CHECKPOINT / "train_config.json"


def dagger_args(labeller: str) -> list[str]:
    """The `dagger` control's augment: the base's plain rollouts, failures kept, every frame labelled
    by `labeller` (the scripted expert, or its smoothed form) at its state."""
    return ["--strategy=naive", f"--relabel={labeller}", "--require_success=false"]


def replicate_suffix(replicate: int) -> str:
    """What names fine-tune replicate `replicate` of a condition: nothing for the first, which keeps the
    stage names and keys of runs made with one fine-tune per condition."""
    return f"_r{replicate}" if replicate else ""


class Plan:
    """Paths and stage definitions of one experiment; every stage is one command line."""

    def __init__(self, cfg: ExperimentConfig):
        self.cfg = cfg
        self.root = cfg.root.resolve()

    def env_flags(self, task: str, task_ids: list[int] | None = None) -> list[str]:
        """The env of every stage; `task_ids` (default: the config's) for a multi-task env."""
        task_ids = task_ids or self.cfg.task_ids
        return [
            f"--env.type={self.cfg.env_type}",
            f"--env.task={task}",
            *([f"--env.task_ids={list_flag(task_ids)}"] if task_ids else []),
            f"--env.episode_length={self.cfg.episode_length}",
            *self.cfg.env_args,
        ]

    @staticmethod
    def repo(task: str, what: str) -> str:
        """A repo id of LeRobot's and the Hub's characters (a sweep's `mix_resample@0.3` -> `..._at_0.3`)."""
        return f"local/{task.replace('-', '_')}_{what.replace('@', '_at_')}"

    def demos(self, task: str, seed: int) -> Path:
        """The demos of training seed `seed`: recorded ones, its own with `demos_per_seed`, else the task's."""
        if self.cfg.recorded_demos:
            return self.cfg.demos_dataset.path.absolute()
        return (self.run_dir(task, seed) if self.cfg.demos_per_seed else self.root / task) / "demos"

    def demos_repo(self, task: str) -> str:
        return self.cfg.demos_dataset.repo_id if self.cfg.recorded_demos else self.repo(task, "demos")

    def demo_inputs(self, task: str, seed: int) -> list[str]:
        """The stage the demos come from (none for recorded demos)."""
        return [] if self.cfg.recorded_demos else [self.demos_stage_name(task, seed)]

    def base_inputs(self, task: str, seed: int) -> list[str]:
        """The stage the base policy comes from (none for a given `base_checkpoint`)."""
        return [] if self.cfg.base_checkpoint is not None else [f"{task}/seed{seed}/base"]

    def demos_stage_name(self, task: str, seed: int) -> str:
        return f"{task}/seed{seed}/demos" if self.cfg.demos_per_seed else f"{task}/demos"

    def demo_seed(self, seed: int) -> int:
        """`collect --seed` of training seed `seed`'s demos."""
        return DEMO_SEED_STRIDE * seed if self.cfg.demos_per_seed else 0

    def run_dir(self, task: str, seed: int) -> Path:
        return self.root / task / f"seed{seed}"

    def checkpoint(self, task: str, seed: int, condition: str, replicate: int = 0) -> Path:
        if condition == "base" and self.cfg.base_checkpoint is not None:
            return Path(self.cfg.base_checkpoint).absolute()
        name = "base" if condition == "base" else f"finetune_{condition}{replicate_suffix(replicate)}"
        return self.run_dir(task, seed) / name / LAST_CHECKPOINT

    def eval_dir(self, task: str, seed: int, condition: str, replicate: int = 0) -> Path:
        return self.run_dir(task, seed) / "eval" / f"{condition}{replicate_suffix(replicate)}"

    def finetune_seed(self, seed: int, replicate: int) -> int:
        """`lerobot-train --seed` of a fine-tune replicate (the training seed's own for the first)."""
        return seed + FINETUNE_SEED_STRIDE * replicate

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

    def device_flags(self, flag: str) -> list[str]:
        """`flag=<device>` off the CPU (none on it, which keeps the stage keys of earlier runs)."""
        return [] if self.cfg.device == "cpu" else [f"{flag}={self.cfg.device}"]

    # ---- stages ------------------------------------------------------------------------

    def collect_stage(self, task: str, seed: int) -> Stage:
        return self._collect(
            task,
            self.demos_stage_name(task, seed),
            self.repo(task, "demos"),
            self.demos(task, seed),
            self.cfg.demos,
            self.demo_seed(seed),
        )

    def more_demos_stage(self, task: str, seed: int) -> Stage:
        """The `more_demos` control's data: scripted demos like the training seed's own, from seeds
        MORE_DEMOS_SEED_OFFSET past theirs (no other stage resets there)."""
        return self._collect(
            task,
            f"{task}/seed{seed}/collect_more_demos",
            self.repo(task, "recovery_more_demos"),
            self.recovery(task, seed, "more_demos"),
            self.cfg.more_demos_episodes,
            self.demo_seed(seed) + MORE_DEMOS_SEED_OFFSET,
        )

    def _collect(self, task: str, name: str, repo: str, root: Path, episodes: int, first_seed: int) -> Stage:
        return Stage(
            name,
            [
                "lerobot-resample",
                "collect",
                *self.env_flags(task),
                f"--dataset.repo_id={repo}",
                f"--dataset.root={root}",
                f"--dataset.num_episodes={episodes}",
                f"--noise_std={self.cfg.demo_noise_std}",
                f"--seed={first_seed}",
                "--resume=true",
            ],
            [root],
            resumable=True,
        )

    def train_stage(
        self,
        name: str,
        out: Path,
        dataset_repo: str,
        dataset_root: Path,
        policy: list[str],
        steps: int,
        seed: int,
        inputs: list[str],
    ) -> Stage:
        return Stage(
            name,
            [
                "lerobot-train",
                f"--dataset.repo_id={dataset_repo}",
                f"--dataset.root={dataset_root}",
                *policy,
                f"--policy.device={self.cfg.device}",
                "--policy.push_to_hub=false",
                f"--batch_size={self.cfg.batch_size}",
                f"--steps={steps}",
                f"--save_freq={min(steps, self.cfg.checkpoint_every)}",
                f"--log_freq={max(1, steps // 10)}",
                f"--seed={seed}",
                "--num_workers=0",
                "--wandb.enable=false",
                "--env_eval_freq=0",
                f"--output_dir={out}",
            ],
            [out],
            inputs,
            resumable=True,
            # An interrupted training continues from its last checkpoint, through LeRobot's own resume.
            resume_argv=["lerobot-train", f"--config_path={out / LAST_TRAIN_CONFIG}", "--resume=true"],
            resume_from=out / LAST_TRAIN_CONFIG,
            checkpoints=out / CHECKPOINTS_DIR,
        )

    def base_stage(self, task: str, seed: int) -> Stage:
        out = self.run_dir(task, seed) / "base"
        return self.train_stage(
            f"{task}/seed{seed}/base",
            out,
            self.demos_repo(task),
            self.demos(task, seed),
            self.cfg.base_policy,
            self.cfg.base_steps,
            seed,
            self.demo_inputs(task, seed),
        )

    def eval_stage(
        self, task: str, seed: int, condition: str, training_stages: list[str], replicate: int = 0
    ) -> Stage:
        out = self.eval_dir(task, seed, condition, replicate)
        return Stage(
            f"{task}/seed{seed}/eval_{condition}{replicate_suffix(replicate)}",
            [
                "lerobot-resample",
                "eval",
                f"--policy.path={self.checkpoint(task, seed, condition, replicate)}",
                *self.env_flags(task, self.cfg.eval_task_ids),
                f"--eval.n_episodes={self.cfg.eval_episodes}",
                f"--seed={self.cfg.eval_seed}",
                *self.device_flags("--policy.device"),
                *([f"--eval.batch_size={self.cfg.eval_batch_size}"] if self.cfg.eval_batch_size > 1 else []),
                f"--output_dir={out}",
            ],
            [out],
            training_stages,
            run_flags=self.cfg.ray.flags(),
        )

    def critic_stages(
        self, task: str, seed: int, after: bool = False, condition: str = "resample"
    ) -> list[Stage]:
        """The critic `condition` branches with: one stage, or with `task_ids` one per task (each
        `train-critic --task=<the task's instruction>` into `<critic>/task_<id>`, where `augment
        --critic.path=<critic>` finds it)."""
        if not self.cfg.task_ids:
            return [self.critic_stage(task, seed, after, condition)]
        return [self.critic_stage(task, seed, after, condition, task_id) for task_id in self.cfg.task_ids]

    def critic_stage(
        self,
        task: str,
        seed: int,
        after: bool = False,
        condition: str = "resample",
        task_id: int | None = None,
    ) -> Stage:
        out = self.critic(task, seed, after, condition)
        name = f"{task}/seed{seed}/{out.name}"
        task_flags = []
        if task_id is not None:
            out, name = out / f"task_{task_id}", f"{name}_task{task_id}"
            task_flags = [f"--task={task_instruction(self.cfg.env_type, task, task_id)}"]
        variant = self.cfg.variant(condition)
        base = self.checkpoint(task, seed, "base")
        if after:
            data_repo, data_root = self.repo(task, "mix_resample"), self.mix(task, seed, "resample")
            inputs = [*self.base_inputs(task, seed), f"{task}/seed{seed}/mix_resample"]
        else:
            data_repo, data_root = self.demos_repo(task), self.demos(task, seed)
            # The base stage's key carries the demos'; with a given base, the demos stage's own.
            inputs = self.base_inputs(task, seed) or self.demo_inputs(task, seed)
        argv = [
            "lerobot-resample",
            "train-critic",
            f"--dataset.repo_id={data_repo}",
            f"--dataset.root={data_root}",
            f"--policy.path={base}",
            f"--output_dir={out}",
            f"--steps={self.cfg.critic_steps}",
            f"--seed={1000 + seed}",
            f"--holdout_episodes={self.cfg.critic_holdout_episodes}",
            f"--log_freq={max(1, self.cfg.critic_steps // 10)}",
            f"--cache_dir={self.run_dir(task, seed) / 'cache'}",
            *task_flags,
            *self.device_flags("--device"),
            *self.cfg.critic_args,
            *(variant.critic_args if variant is not None and not after else []),
        ]
        return Stage(
            name,
            argv,
            [out],
            inputs,
            resumable=True,
            resume_argv=[*argv, "--resume=true"],
            resume_from=out / LAST_TRAIN_CONFIG,
            checkpoints=out / CHECKPOINTS_DIR,
            # Checkpoints along the way, so that a cut-off critic continues from its last through
            # LeRobot's resume; saving changes no number, so the flag is not part of the key.
            run_flags=[f"--save_freq={min(self.cfg.critic_steps, self.cfg.checkpoint_every)}"],
        )

    def augment_stage(self, task: str, seed: int, condition: str) -> Stage:
        """`condition` is a strategy or a variant of one (`<strategy>_<name>`)."""
        cfg = self.cfg
        variant = cfg.variant(condition)
        strategy = variant_strategy(condition) if variant is not None else condition
        dagger = condition == "dagger"
        if dagger:
            strategy = "naive"
        out = self.recovery(task, seed, condition)
        critic = self.critic(task, seed, condition=condition)
        inputs = [*self.demo_inputs(task, seed), *self.base_inputs(task, seed)]
        critic_flags = []
        if strategy != "naive":  # one critic, or the folder of the tasks' critics
            critic_flags = [f"--critic.path={critic if cfg.task_ids else critic / LAST_CHECKPOINT}"]
            inputs += [stage.name for stage in self.critic_stages(task, seed, condition=condition)]
        return Stage(
            f"{task}/seed{seed}/augment_{condition}",
            [
                "lerobot-resample",
                "augment",
                f"--dataset.repo_id={self.demos_repo(task)}",
                f"--dataset.root={self.demos(task, seed)}",
                f"--policy.path={self.checkpoint(task, seed, 'base')}",
                *critic_flags,
                *self.env_flags(task),
                f"--output.repo_id={self.repo(task, 'recovery_' + condition)}",
                f"--output.root={out}",
                *self.device_flags("--device"),
                *([f"--strategy={strategy}"] if not dagger else []),
                f"--n_episodes={cfg.augment_episodes}",
                f"--target_ratio={cfg.augment_budget}",
                f"--seed={AUGMENT_SEED + 10_000 * seed}",
                "--resume=true",
                *cfg.augment_args,
                *(variant.augment_args if variant is not None else []),
                *(dagger_args(cfg.dagger_labeller) if dagger else []),
            ],
            [out],
            inputs,
            resumable=True,
            run_flags=self.cfg.ray.flags(),
        )

    def mix_stage(self, task: str, seed: int, condition: str, strategy: str, ratio: float) -> Stage:
        """`strategy` names the recovery data: a strategy, a variant or a control."""
        out = self.mix(task, seed, condition)
        data_stage = (
            self.more_demos_stage(task, seed).name
            if strategy == "more_demos"
            else f"{task}/seed{seed}/augment_{strategy}"
        )
        return Stage(
            f"{task}/seed{seed}/mix_{condition}",
            [
                "lerobot-resample",
                "mix",
                f"--demos.repo_id={self.demos_repo(task)}",
                f"--demos.root={self.demos(task, seed)}",
                f"--recovery.repo_id={self.repo(task, 'recovery_' + strategy)}",
                f"--recovery.root={self.recovery(task, seed, strategy)}",
                f"--output.repo_id={self.repo(task, 'mix_' + condition)}",
                f"--output.root={out}",
                *self.stats_flags(task, seed),
                f"--ratio={ratio:.6f}",
                *self.fair_mix_flags(task, seed),
                *(
                    [f"--recovery_tasks={list_flag(self.cfg.recovery_tasks)}"]
                    if self.cfg.recovery_tasks
                    else []
                ),
            ],
            [out],
            # The base whose config (fair mixes) or stats (--stats=policy) the mix reads.
            [data_stage, *(self.base_inputs(task, seed) if self.names_base_in_mix else [])],
        )

    @property
    def names_base_in_mix(self) -> bool:
        return self.cfg.fair_mixes or self.cfg.finetune_stats == "base"

    def stats_flags(self, task: str, seed: int) -> list[str]:
        """`finetune_stats`: the base's normaliser stats in the mix (`--stats=policy`, which reads
        them from `--policy.path`), or the mix's own; nothing where that is mix's default already
        (no --policy.path), which keeps the stage keys of earlier runs."""
        if self.cfg.finetune_stats == "dataset":
            return ["--stats=dataset"] if self.cfg.fair_mixes else []
        given = self.cfg.fair_mixes  # fair_mix_flags give the base as --policy.path
        return [
            "--stats=policy",
            *([] if given else [f"--policy.path={self.checkpoint(task, seed, 'base')}"]),
        ]

    def fair_mix_flags(self, task: str, seed: int) -> list[str]:
        """With `fair_mixes`: rollout order, and the ratio in frames the fine-tuned policy (the base's
        config: the fine-tunes start from it) can start a training window at."""
        if not self.cfg.fair_mixes:
            return []
        return [
            "--order=rollout",
            "--count=trainable",
            f"--policy.path={self.checkpoint(task, seed, 'base')}",
        ]

    def finetune_stage(self, task: str, seed: int, condition: str, replicate: int = 0) -> Stage:
        """From the base checkpoint, same steps for every condition; `refine` trains on the demos.
        Replicate r of a condition trains on its data again with another seed (`finetune_seed`)."""
        if condition == "refine":
            repo, root = self.demos_repo(task), self.demos(task, seed)
            data_stages = self.demo_inputs(task, seed)
        else:
            repo, root = self.repo(task, "mix_" + condition), self.mix(task, seed, condition)
            data_stages = [f"{task}/seed{seed}/mix_{condition}"]
        name = f"finetune_{condition}{replicate_suffix(replicate)}"
        return self.train_stage(
            f"{task}/seed{seed}/{name}",
            self.run_dir(task, seed) / name,
            repo,
            root,
            [f"--policy.path={self.checkpoint(task, seed, 'base')}", *self.cfg.finetune_args],
            self.cfg.finetune_steps,
            self.finetune_seed(seed, replicate),
            [*self.base_inputs(task, seed), *data_stages],
        )


def list_flag(ids: list[int]) -> str:
    """A list of ids as one shell word that draccus parses: `[0,1,2]`."""
    return "[" + ",".join(str(i) for i in ids) + "]"
