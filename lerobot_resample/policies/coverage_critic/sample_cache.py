"""Base-policy action samples at every dataset frame, drawn once and cached on disk.

Sampling a diffusion or flow policy inside every critic training batch is far too slow, so
`M` samples per frame are drawn in large batches up front and stored as safetensors, keyed by a
fingerprint of the dataset's files, of the policy checkpoint and of the sampling settings. The
critic looks them up by the frame's global `index` (which survives LeRobot's preprocessor).
The same file holds the demo columns the critic trains on (state keys, `action`,
`episode_index`), so training reads transitions from memory instead of through LeRobot's
per-item delta-timestamp queries. A cache whose fingerprint or contents do not match, or that
fails to load, is rebuilt.
"""

from __future__ import annotations

import hashlib
import json
import logging
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np
import torch
from lerobot.datasets import LeRobotDataset, LeRobotDatasetMetadata
from lerobot.utils.constants import ACTION
from safetensors import SafetensorError, safe_open
from safetensors.torch import load_file, save_file
from tqdm import tqdm

from ...algorithm.noise import DeterministicNoise
from ...algorithm.policy_runner import history_length, predict_chunks
from ...datasets.frames import read_frame_columns
from ...errors import Refusal
from ...utils.files import atomic_path
from ..loading import load_base_policy
from .configuration_coverage_critic import SAMPLES_KEY

# Demo columns are stored as f"{DEMO_PREFIX}{column}".
DEMO_PREFIX = "demo."


@dataclass(frozen=True)
class SampleSpec:
    n_samples: int  # M
    chunk_length: int  # L
    seed: int = 0
    # Std of Gaussian noise, in units of the dataset's action std, added when the policy is
    # deterministic so that the M samples differ.
    deterministic_noise_std: float = 0.1


def cache_bytes(meta: LeRobotDatasetMetadata, spec: SampleSpec) -> int:
    """An upper bound on the cache file's bytes: M samples of L actions per frame, and every
    numeric column of the frame, in float32 (images are not stored)."""
    action_dim = int(np.prod(meta.features[ACTION]["shape"]))
    numeric = [f for f in meta.features.values() if f["dtype"] not in ("image", "video", "string")]
    per_frame = spec.n_samples * spec.chunk_length * action_dim + sum(
        int(np.prod(f["shape"])) for f in numeric
    )
    return 4 * meta.total_frames * per_frame + 2**20


def _hash_files(paths: list[Path]) -> str:
    digest = hashlib.sha256()
    for path in sorted(paths):
        digest.update(path.name.encode())
        with path.open("rb") as f:
            for block in iter(lambda: f.read(1 << 20), b""):
                digest.update(block)
    return digest.hexdigest()


def dataset_fingerprint(root: Path) -> str:
    return _hash_files([root / "meta" / "info.json", *sorted((root / "data").rglob("*.parquet"))])


def policy_fingerprint(path: Path) -> str:
    files = [
        p for p in path.iterdir() if p.suffix in (".json", ".safetensors") and p.name != "train_config.json"
    ]
    return _hash_files(files)


def cache_key(dataset_root: Path, policy_path: Path, spec: SampleSpec) -> str:
    record = {
        "dataset": dataset_fingerprint(dataset_root),
        "policy": policy_fingerprint(policy_path),
        **asdict(spec),
    }
    return hashlib.sha256(json.dumps(record, sort_keys=True).encode()).hexdigest()


def load_policy_samples(path: str | Path) -> torch.Tensor:
    return load_file(str(path))[SAMPLES_KEY]


def load_cache(path: str | Path) -> tuple[torch.Tensor, dict[str, torch.Tensor]]:
    """The samples and the demo columns stored with them (state keys, `action`, `episode_index`)."""
    tensors = load_file(str(path))
    columns = {k[len(DEMO_PREFIX) :]: v for k, v in tensors.items() if k.startswith(DEMO_PREFIX)}
    return tensors[SAMPLES_KEY], columns


def demo_columns(dataset: LeRobotDataset) -> dict[str, torch.Tensor]:
    keys = [
        k
        for k, ft in dataset.meta.features.items()
        if k == ACTION or (k.startswith("observation.") and ft["dtype"] in ("float32", "float64"))
    ]
    columns = read_frame_columns(dataset, keys)
    if not (columns["index"] == np.arange(len(columns["index"]))).all():
        raise Refusal(
            f"{dataset.root}: frame indices are not 0..N-1; the sample cache needs a whole dataset."
        )
    return {k: torch.from_numpy(np.ascontiguousarray(columns[k])) for k in ["episode_index", *keys]}


def draw_policy_samples(
    repo_id: str,
    dataset_root: Path,
    policy_path: Path,
    spec: SampleSpec,
    batch_size: int = 256,
    device: str = "cpu",
) -> tuple[torch.Tensor, dict[str, torch.Tensor]]:
    """(frames, M, L, A) raw base-policy action chunks, one batched call per `batch_size` frames,
    and the dataset's demo columns.

    The dataset is read with the policy's own observation history (e.g. diffusion's
    `n_obs_steps=2`), so the policy sees exactly what it saw in training; each frame's
    observation is repeated M times along the batch before the policy's preprocessor.
    """
    ds_meta = LeRobotDatasetMetadata(repo_id, root=dataset_root)
    cfg, policy, pre, post = load_base_policy(policy_path, ds_meta, device)
    dataset = LeRobotDataset(repo_id, root=dataset_root, delta_timestamps=observation_window(cfg, ds_meta))
    loader = torch.utils.data.DataLoader(dataset, batch_size=batch_size, shuffle=False, num_workers=0)
    action_std = np.asarray(ds_meta.stats[ACTION]["std"], dtype=np.float32)
    samples = torch.empty(ds_meta.total_frames, spec.n_samples, spec.chunk_length, action_std.size)
    generator = torch.Generator().manual_seed(spec.seed)
    torch.manual_seed(spec.seed)
    spread = DeterministicNoise(
        spec.deterministic_noise_std,
        action_std,
        f"{policy_path} ({cfg.type})",
        flag="--deterministic_noise_std",
    )
    bar = tqdm(total=len(dataset), desc=f"base-policy samples (x{spec.n_samples})", unit="frame")
    for batch in loader:
        index = batch["index"].long()
        observation = {
            k: v.repeat_interleave(spec.n_samples, dim=0)
            for k, v in batch.items()
            if k.startswith("observation.") and not k.endswith("_is_pad")
        }
        observation["task"] = [t for t in batch["task"] for _ in range(spec.n_samples)]
        chunk = predict_chunks(cfg, policy, pre, post, observation).cpu().float()
        if chunk.shape[1] < spec.chunk_length:
            raise Refusal(
                f"--policy.path={policy_path} predicts chunks of {chunk.shape[1]} steps, fewer than "
                f"--policy.chunk_length={spec.chunk_length}."
            )
        chunk = chunk[:, : spec.chunk_length].reshape(len(index), spec.n_samples, spec.chunk_length, -1)
        chunk = spread(chunk.numpy(), 1, lambda shape: torch.randn(shape, generator=generator).numpy())
        samples[index] = torch.from_numpy(chunk)
        bar.update(len(index))
    bar.close()
    return samples, demo_columns(dataset)


def observation_window(cfg, ds_meta: LeRobotDatasetMetadata) -> dict[str, list[float]] | None:
    """The delta timestamps of the observations one prediction reads: the last `n_obs_steps` frames
    (diffusion's two), not the policy's training window (TDMPC's also holds future frames)."""
    steps = history_length(cfg)
    if steps == 1:
        return None
    offsets = [i / ds_meta.fps for i in range(1 - steps, 1)]
    return {k: offsets for k in cfg.input_features if k.startswith("observation.")}


def build_or_load_cache(
    repo_id: str,
    dataset_root: Path,
    policy_path: Path,
    spec: SampleSpec,
    cache_dir: Path,
    batch_size: int = 256,
    device: str = "cpu",
) -> Path:
    """Path of a valid cache for (dataset, policy, spec), building it if needed."""
    key = cache_key(dataset_root, policy_path, spec)
    path = cache_dir / f"policy_samples_{key[:20]}.safetensors"
    frames = LeRobotDatasetMetadata(repo_id, root=dataset_root).total_frames
    if path.exists():
        try:
            with safe_open(str(path), "pt") as f:
                stored_key = (f.metadata() or {}).get("cache_key")
                shape = tuple(f.get_slice(SAMPLES_KEY).get_shape())
                has_demo = f"{DEMO_PREFIX}{ACTION}" in f.keys()  # noqa: SIM118 (safe_open has no __contains__)
            if stored_key == key and has_demo and shape[:3] == (frames, spec.n_samples, spec.chunk_length):
                logging.info("Reusing base-policy samples %s", path)
                return path
            logging.warning("Cache %s does not match this dataset/policy/settings: rebuilding it.", path)
        except (SafetensorError, OSError) as err:  # a truncated or foreign file; a bug keeps its traceback
            logging.warning("Cache %s is unreadable (%s): rebuilding it.", path, err)
    samples, columns = draw_policy_samples(repo_id, dataset_root, policy_path, spec, batch_size, device)
    cache_dir.mkdir(parents=True, exist_ok=True)
    tensors = {SAMPLES_KEY: samples.contiguous(), **{f"{DEMO_PREFIX}{k}": v for k, v in columns.items()}}
    metadata = {
        "cache_key": key,
        **{k: str(v) for k, v in asdict(spec).items()},
        "policy_path": str(policy_path),
        "repo_id": repo_id,
    }
    with atomic_path(path) as tmp:
        save_file(tensors, str(tmp), metadata=metadata)
    return path
