"""`mix`'s settings: the demos, the recovery episodes, the ratio and how it is counted, the output and its upload."""

from dataclasses import dataclass, field
from typing import ClassVar

from lerobot.datasets import LeRobotDatasetMetadata

from ..datasets import outputs
from ..datasets.mixing import FRAME_COUNTS, MIX_ORDERS, STATS_SOURCES, check_compatible, check_stats_fit
from ..datasets.outputs import AUGMENT_SIDECAR, DatasetRef, OutputRef
from ..errors import Refusal
from ..policies.normalizer_stats import policy_stats_for
from ..utils.inputs import check_checkpoint, check_dataset_files
from ..utils.paths import PathFlags


@dataclass
class MixConfig(PathFlags):
    # The demonstrations, taken whole.
    demos: DatasetRef = field(default_factory=DatasetRef)
    # The recovery episodes `augment` wrote; the best-scored are taken first.
    recovery: DatasetRef = field(default_factory=DatasetRef)
    # The mix: --output.repo_id / --output.root, and its upload (--output.push_to_hub, --output.private).
    output: OutputRef = field(default_factory=lambda: OutputRef("local/mix"))
    # Fraction of the mix's frames that come from recovery episodes, in [0, 1).
    ratio: float = 0.2
    # The order recovery episodes are taken in: `score` (augment's, best first), `rollout` (the order
    # their source rollouts ran: the same critic-independent order for every strategy) or `tasks`
    # (a multi-task augment's episodes, every task's share of the recovery frames kept even, each
    # task's in rollout order).
    order: str = "score"
    # What --ratio counts: stored `frames`, or `trainable` frames (where the fine-tuned policy's
    # lerobot-train can start a training window; needs --policy.path).
    count: str = "frames"
    # Take recovery episodes of these task ids only (`augment --env.task_ids` with several tasks):
    # recovery from a source subset of a suite, for a fine-tune evaluated on the others (the paper's
    # cross-task experiment). None: every task's.
    recovery_tasks: list[int] | None = None
    # Filled from --policy.path: the policy that will be fine-tuned on the mix (its config is read).
    policy_path: str | None = None
    # The mix's `meta/stats.json` for the features --policy.path normalises: `policy` (that policy's
    # own normaliser stats, so `lerobot-train --policy.path` fine-tunes from exactly the base: it
    # replaces a pretrained policy's stats with the dataset's) or `dataset` (demos + recovery, as
    # LeRobot computes them). Unset: `policy` with --policy.path, else `dataset`.
    stats: str | None = None
    # Replace a dataset that --output.root already holds.
    overwrite: bool = False
    # With --output.push_to_hub: write the card, list every file and tag a push creates, send nothing.
    dry_run: bool = False

    PATH_FLAGS: ClassVar[dict[str, str]] = {"policy": "policy_path"}

    def validate(self) -> None:
        if not 0 <= self.ratio < 1:
            raise Refusal(f"--ratio is a fraction of frames in [0, 1), got {self.ratio}.")
        if self.order not in MIX_ORDERS:
            raise Refusal(f"--order must be one of {MIX_ORDERS}, got {self.order!r}.")
        if self.count not in FRAME_COUNTS:
            raise Refusal(f"--count must be one of {FRAME_COUNTS}, got {self.count!r}.")
        if self.count == "trainable" and not self.policy_path:
            raise Refusal(
                "--count=trainable reads the fine-tuned policy's training window: give --policy.path "
                "(the checkpoint lerobot-train will fine-tune on the mix), or use --count=frames."
            )
        if self.stats not in (None, *STATS_SOURCES):
            raise Refusal(f"--stats must be one of {STATS_SOURCES}, got {self.stats!r}.")
        if self.stats == "policy" and not self.policy_path:
            raise Refusal(
                "--stats=policy writes the fine-tuned policy's normaliser stats into the mix: give "
                "--policy.path (the checkpoint lerobot-train will fine-tune on the mix), or use --stats=dataset."
            )
        if self.policy_path:
            policy_cfg = check_checkpoint(self.policy_path, "--policy.path")
        self.output.check_push()
        self.output.check("output")
        metas = {}
        for flag, ref in (("--demos", self.demos), ("--recovery", self.recovery)):
            ref.check(flag.removeprefix("--"))
            if not outputs.is_dataset(ref.path):
                raise Refusal(
                    f"{flag}.root={ref.path} holds no LeRobotDataset (set {flag}.repo_id and {flag}.root)."
                )
            check_dataset_files(ref.path, f"{flag}.root")
            metas[flag] = LeRobotDatasetMetadata(ref.repo_id, root=ref.path)
        check_compatible(metas["--demos"], metas["--recovery"])
        if self.stats_source == "policy":
            stats = policy_stats_for(self.policy_path, policy_cfg, "--policy.path")
            check_stats_fit(stats, metas["--demos"].features, "--policy.path")
        if self.recovery_tasks is not None or self.order == "tasks":
            self._check_recovery_tasks()
        outputs.check_apart(
            "--output.root",
            self.output.path,
            {
                "--demos.root": self.demos.path,
                "--recovery.root": self.recovery.path,
                "--policy.path": self.policy_path,
            },
        )
        self.check_output()

    @property
    def stats_source(self) -> str:
        """Where the mix's stats of the policy's features come from: `policy` or `dataset`."""
        return self.stats or ("policy" if self.policy_path else "dataset")

    def _check_recovery_tasks(self) -> None:
        """--recovery_tasks and --order=tasks need recovery episodes that name their task; some of
        them of the --recovery_tasks."""
        record = outputs.read_sidecar(self.recovery.path, AUGMENT_SIDECAR) or {}
        have = sorted({e["task_id"] for e in record.get("episodes", []) if "task_id" in e})
        flag = (
            f"--recovery_tasks={self.recovery_tasks}" if self.recovery_tasks is not None else "--order=tasks"
        )
        if not have:
            raise Refusal(
                f"{flag}: the episodes at --recovery.root={self.recovery.path} name no task id "
                "(`lerobot-resample augment` over several tasks names them); drop it."
            )
        if self.recovery_tasks is not None and not set(self.recovery_tasks) & set(have):
            raise Refusal(
                f"--recovery_tasks={self.recovery_tasks}: the recovery episodes are of task ids {have} only."
            )

    def check_output(self) -> None:
        """What the output folder holds (again under the output's lock), and room for the mix."""
        outputs.check_output_root(
            self.output.path, resume=None, overwrite=self.overwrite, flag="--output.root"
        )
        inputs = sum(
            f.stat().st_size
            for ref in (self.demos, self.recovery)
            for f in ref.path.rglob("*")
            if f.is_file()
        )
        outputs.check_free_space(
            self.output.path,
            2 * inputs,
            "--output.root",
            "twice the inputs: the chosen recovery subset, then the mix",
        )
