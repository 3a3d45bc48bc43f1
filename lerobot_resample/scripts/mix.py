"""`lerobot-resample mix`: demos + recovery episodes at a frame ratio, as ONE LeRobotDataset.

    lerobot-resample mix --demos.repo_id=local/pick_place --demos.root=DEMOS \
        --recovery.repo_id=local/recovery --recovery.root=REC \
        --output.repo_id=local/pick_place_mix --output.root=MIX --ratio=0.2

`ratio` is the fraction of the mix's frames that come from recovery episodes; they are taken
best-scored first (min(J_dev, J_rec) from augment's provenance) by `datasets.mixing`, in staging,
and the mix is moved into place when final. With `--push_to_hub=true
--repo_id=user/name` it is uploaded by LeRobot's `push_to_hub` with a dataset card recording
its provenance; `--dry_run=true` writes the card and lists exactly what would be uploaded.
"""

import logging
from dataclasses import asdict, dataclass, field
from pathlib import Path

from lerobot.configs import parser
from lerobot.datasets import LeRobotDataset, LeRobotDatasetMetadata

from ..datasets import outputs
from ..datasets.mixing import check_compatible, mix_datasets, parts_root, select_recovery_episodes
from ..datasets.outputs import AUGMENT_SIDECAR, MIX_SIDECAR, DatasetRef
from ..utils.inputs import check_dataset_files
from ..utils.locks import OutputLock
from .common import refuse_or_exit, validate_or_exit

CARD = "README.md"
# Mirrors LeRobotDataset.push_to_hub, which skips the image cache folder.
UPLOAD_IGNORED = ("images/",)


@dataclass
class MixConfig:
    demos: DatasetRef = field(default_factory=DatasetRef)
    recovery: DatasetRef = field(default_factory=DatasetRef)
    output: DatasetRef = field(default_factory=lambda: DatasetRef("local/mix"))
    ratio: float = 0.2
    overwrite: bool = False
    push_to_hub: bool = False
    # Hub dataset id for --push_to_hub, e.g. user/pick_place_resample.
    repo_id: str | None = None
    private: bool = False
    # With --push_to_hub: write the card and list the upload, send nothing.
    dry_run: bool = False

    def validate(self) -> None:
        if not 0 <= self.ratio < 1:
            raise ValueError(f"--ratio is a fraction of frames in [0, 1), got {self.ratio}.")
        if self.push_to_hub and not self.repo_id:
            raise ValueError("--push_to_hub=true needs --repo_id=<user>/<name> (the Hub dataset to create).")
        if self.push_to_hub and "/" not in self.repo_id:
            raise ValueError(f"--repo_id must look like <user>/<name>, got {self.repo_id!r}.")
        metas = {}
        for flag, ref in (("--demos", self.demos), ("--recovery", self.recovery)):
            if not ref.repo_id or not outputs.is_dataset(ref.path):
                raise ValueError(
                    f"{flag}.root={ref.path} holds no LeRobotDataset (set {flag}.repo_id and {flag}.root)."
                )
            check_dataset_files(ref.path, f"{flag}.root")
            metas[flag] = LeRobotDatasetMetadata(ref.repo_id, root=ref.path)
        check_compatible(metas["--demos"], metas["--recovery"])
        outputs.check_apart(
            "--output.root",
            self.output.path,
            {"--demos.root": self.demos.path, "--recovery.root": self.recovery.path},
        )
        self.check_output()

    def check_output(self) -> None:
        """What the output folder holds (again under the output's lock), and room for the mix."""
        outputs.check_output_root(
            self.output.path, resume=False, overwrite=self.overwrite, flag="--output.root"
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


@dataclass
class MixSummary:
    root: str
    demo_frames: int
    recovery_frames: int
    recovery_episodes: int
    available_episodes: int
    target_ratio: float
    achieved_ratio: float

    def __str__(self) -> str:
        note = (
            ""
            if self.recovery_episodes < self.available_episodes or self.achieved_ratio >= self.target_ratio
            else " (all recovery episodes used; fewer frames than the ratio asks for)"
        )
        return (
            f"mix: {self.demo_frames} demo + {self.recovery_frames} recovery frames "
            f"({self.recovery_episodes} of {self.available_episodes} episodes): recovery share "
            f"{self.achieved_ratio:.3f}, target {self.target_ratio:.3f}{note} -> {self.root}"
        )


def mix(cfg: MixConfig) -> MixSummary:
    """Write demos + the best-scored recovery episodes at `cfg.ratio` as one dataset.

    Args:
        cfg: the settings; validated here before anything is read or written.

    Returns:
        The frame counts and the recovery share reached (also in `meta/resample_mix.json`).

    Raises:
        ValueError: bad settings (naming the flag), another run is writing the output, or the
            disk filled up (the partial mix is removed).
    """
    cfg.validate()
    with OutputLock(cfg.output.path, "--output.root"):
        cfg.check_output()  # another run may have written it since
        return _mix(cfg)


def _mix(cfg: MixConfig) -> MixSummary:
    demos = LeRobotDatasetMetadata(cfg.demos.repo_id, root=cfg.demos.path)
    recovery = LeRobotDataset(cfg.recovery.repo_id, root=cfg.recovery.path)
    augment_record = outputs.read_sidecar(cfg.recovery.path, AUGMENT_SIDECAR) or {}
    provenance = augment_record.get("episodes")
    lengths = [int(n) for n in recovery.meta.episodes["length"]]
    scores = [p.get("score") for p in provenance] if provenance else [None] * len(lengths)
    chosen = select_recovery_episodes(lengths, scores, demos.total_frames, cfg.ratio)

    root = cfg.output.path
    stage = outputs.prepare_staging(root)
    with outputs.removed_if_disk_fills(root, "--output.root", stage, parts_root(stage)):
        mix_datasets((cfg.demos.repo_id, cfg.demos.path), recovery, chosen, cfg.output.repo_id, stage)

    recovery_frames = sum(lengths[i] for i in chosen)
    summary = MixSummary(
        root=str(root),
        demo_frames=demos.total_frames,
        recovery_frames=recovery_frames,
        recovery_episodes=len(chosen),
        available_episodes=len(lengths),
        target_ratio=cfg.ratio,
        achieved_ratio=recovery_frames / (recovery_frames + demos.total_frames),
    )
    record = {
        "summary": asdict(summary),
        "demos": asdict(cfg.demos),
        "recovery": asdict(cfg.recovery),
        "recovery_episodes": [
            {
                "source_episode": i,
                "mix_episode": demos.total_episodes + j,
                **(provenance[i] if provenance else {}),
            }
            for j, i in enumerate(chosen)
        ],
        "augment": augment_record.get("config"),
    }
    outputs.write_sidecar(stage, MIX_SIDECAR, record)
    (stage / CARD).write_text(dataset_card_text(record))
    outputs.commit_staged(stage, root)
    if cfg.push_to_hub:
        push(cfg, root, record)
    return summary


def dataset_card_text(record: dict) -> str:
    """The card's description: where the mix came from, in numbers."""
    s, aug = record["summary"], record.get("augment") or {}
    lines = [
        "Demonstrations mixed with recovery episodes found by RESample exploratory sampling "
        "(lerobot-resample).",
        "",
        f"- demonstrations: `{record['demos']['repo_id']}`, {s['demo_frames']} frames",
        f"- recovery episodes: {s['recovery_episodes']} of {s['available_episodes']} from "
        f"`{record['recovery']['repo_id']}`, {s['recovery_frames']} frames",
        f"- recovery frame ratio: {s['achieved_ratio']:.3f} (target {s['target_ratio']:.3f})",
    ]
    if aug:
        lines += [
            f"- base policy: `{aug.get('policy_path')}`",
            f"- coverage critic: `{aug.get('critic_path')}`",
            f"- strategy: {aug.get('strategy')}, K={aug.get('num_candidates')}, H_e={aug.get('exploratory_steps')}, "
            f"H={aug.get('horizon')}, score={aug.get('score')}, exploratory frames "
            f"{aug.get('exploratory_frames', 'keep')}",
            f"- env: {aug.get('env', {}).get('type')} / {aug.get('env', {}).get('task')}, source rollout seeds "
            f"from {aug.get('seed')}",
        ]
    lines += ["", f"Per-episode provenance is in `meta/{MIX_SIDECAR}`."]
    return "\n".join(lines) + "\n"


def upload_listing(root: Path) -> list[tuple[str, int]]:
    """The files `LeRobotDataset.push_to_hub` uploads from `root`: (relative path, bytes)."""
    files = []
    for path in sorted(root.rglob("*")):
        rel = path.relative_to(root).as_posix()
        if path.is_file() and not any(rel.startswith(p) for p in UPLOAD_IGNORED):
            files.append((rel, path.stat().st_size))
    return files


def push(cfg: MixConfig, root: Path, record: dict) -> None:
    listing = upload_listing(root)
    if cfg.dry_run:
        print(
            f"dry run: would create dataset repo {cfg.repo_id} (private={cfg.private}) and upload "
            f"{len(listing)} files, {sum(n for _, n in listing)} bytes, with the card {root / CARD}:"
        )
        for rel, size in listing:
            print(f"  {rel}  {size}")
        return
    dataset = LeRobotDataset(cfg.repo_id, root=root)
    logging.info("Uploading %d files to https://huggingface.co/datasets/%s", len(listing), cfg.repo_id)
    dataset.push_to_hub(
        private=cfg.private, tags=["RESample", "recovery"], dataset_description=dataset_card_text(record)
    )


@parser.wrap()
def mix_main(cfg: MixConfig) -> MixSummary:
    validate_or_exit(cfg)
    summary = refuse_or_exit(mix, cfg)
    print(summary)
    return summary
