"""Input files checked before any work, each refusal naming the flag, the file and the fix.

A truncated `model.safetensors`, a cut-off `meta/info.json`, a damaged parquet file or a missing
`meta/stats.json` otherwise surface minutes into a run (after the rollouts, or after the sample
cache and the training) as a traceback that names no file, and a coverage critic given where a
policy is expected fails deep inside LeRobot, and a NaN action passes into a mix or a critic's
training without a word. These checks read the size a safetensors header promises, the JSON files,
each parquet file's footer and, in one pass, the float columns of the frames (for NaN and inf).
The torch device a run asks for is checked here too: a missing GPU otherwise shows up as a
traceback at model load.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
from lerobot.configs.policies import PreTrainedConfig
from lerobot.utils.device_utils import is_torch_device_available
from safetensors import safe_open

from ..errors import Refusal
from .names import check_resolvable

CRITIC_TYPE = "coverage_critic"


def check_checkpoint(
    path: str | Path | None, flag: str, *, critic: bool = False, overrides: list[str] | None = None
) -> PreTrainedConfig:
    """A saved policy (or, with `critic`, a coverage critic) whose files are whole.

    `overrides` (`["--device=cuda"]`, from `--policy.device=cuda`) change the config as read.

    Returns:
        Its config, as `PreTrainedConfig.from_pretrained` reads it.

    Raises:
        Refusal: no checkpoint there, a damaged file, or the other kind of model.
    """
    kind = "coverage critic" if critic else "policy"
    if path:
        check_resolvable(path, flag)
    if not path or not Path(path, "config.json").is_file():
        raise Refusal(f"{flag}={path} is not a {kind} checkpoint (no config.json).")
    root = Path(path)
    _read_json(root / "config.json", flag, path, "save or copy the checkpoint again")
    for weights in sorted(root.glob("*.safetensors")) or [root / "model.safetensors"]:
        check_safetensors(weights, flag, path)
    cfg = PreTrainedConfig.from_pretrained(root, cli_overrides=list(overrides or []))
    check_processor_files(root, cfg, flag, path)
    check_policy_limits(cfg, flag)
    if critic and cfg.type != CRITIC_TYPE:
        raise Refusal(f"{flag}={path} is a {cfg.type!r} policy, not a {CRITIC_TYPE}.")
    if not critic and cfg.type == CRITIC_TYPE:
        raise Refusal(
            f"{flag}={path} is a coverage critic, not a policy (`augment` takes a critic as --critic.path "
            "and the base policy it was trained against as --policy.path)."
        )
    return cfg


def check_policy_limits(cfg: PreTrainedConfig, flag: str) -> None:
    """The policy's step counts (as its checkpoint has them, or `--policy.<field>` overrides) within
    what it can run: an action queue of at least one step and no longer than the chunk it predicts,
    at least one denoising step and at most the steps it was trained with. LeRobot's configs do not
    check these, and the policy fails (or silently replans every step) deep in its first rollout."""
    prefix = "--policy." if flag == "--policy.path" else f"{flag.removesuffix('.path')}."
    n_action = getattr(cfg, "n_action_steps", None)
    if n_action is not None:
        predicted = getattr(cfg, "chunk_size", None)
        if predicted is None and getattr(cfg, "horizon", None) is not None:
            predicted = cfg.horizon - getattr(cfg, "n_obs_steps", 1) + 1  # diffusion: the steps after now
        if n_action < 1 or (predicted is not None and n_action > predicted):
            bound = f"[1, {predicted}] (the steps of the chunk it predicts)" if predicted else ">= 1"
            raise Refusal(f"{prefix}n_action_steps={n_action} must be in {bound}.")
    steps = getattr(cfg, "num_inference_steps", None)
    if steps is not None:
        trained = getattr(cfg, "num_train_timesteps", None)
        if steps < 1 or (trained is not None and steps > trained):
            bound = f"[1, {trained}] (its training's diffusion steps)" if trained else ">= 1"
            raise Refusal(f"{prefix}num_inference_steps={steps} must be in {bound}.")


# The processor pipelines LeRobot's `make_pre_post_processors` loads from a checkpoint.
PROCESSOR_FILES = ("policy_preprocessor.json", "policy_postprocessor.json")
# Steps whose safetensors state holds per-feature statistics (`<feature>.<stat>`).
STATS_STEPS = ("normalizer_processor", "unnormalizer_processor")


def check_processor_files(root: Path, cfg: PreTrainedConfig, flag: str, given: str | Path) -> None:
    """The checkpoint's processor files, read as data before LeRobot builds anything of them.

    LeRobot's processor loader imports and calls whatever class path a step names (`{"class":
    "os.system", "config": {"command": ...}}` runs a command), so the trust boundary is here: every
    step must be one of LeRobot's registered steps (by `registry_name`, which LeRobot looks up
    in its registry instead of importing), its config a mapping, its state file a whole safetensors
    file of the checkpoint itself. (The stats' shapes: `check_processor_stats`, before loading.)

    Raises:
        Refusal: a missing or unreadable processor file, a step outside the registry, or a state
            file outside the checkpoint or damaged, naming the file and step.
    """
    from lerobot.policies import factory  # noqa: F401  (imports every policy's processor steps)
    from lerobot.processor.pipeline import ProcessorStepRegistry

    registered = set(ProcessorStepRegistry.list())
    fix = "use the checkpoint lerobot-train saved, with its own processor files"
    for name in PROCESSOR_FILES:
        file = root / name
        if not file.is_file():
            raise Refusal(
                f"{flag}={given}: {name} is missing (LeRobot loads the policy's processors from it); {fix}."
            )
        pipeline = _read_json(file, flag, given, fix)
        steps = pipeline.get("steps") if isinstance(pipeline, dict) else None
        if not isinstance(steps, list) or not all(isinstance(step, dict) for step in steps):
            raise Refusal(f"{flag}={given}: {name} holds no list of processor steps; {fix}.")
        for i, step in enumerate(steps):
            where = f"{flag}={given}: {name} step {i}"
            registry_name = step.get("registry_name")
            if registry_name not in registered:
                named = (
                    f"registry name {registry_name!r}" if registry_name else f"class {step.get('class')!r}"
                )
                raise Refusal(
                    f"{where} names the {named}, not one of LeRobot's registered processor steps (a class "
                    f"path is imported and called when the checkpoint loads): refused; {fix}."
                )
            if not isinstance(step.get("config", {}), dict):
                raise Refusal(f"{where} ({registry_name}): its config is not a mapping; {fix}.")
            state = step.get("state_file")
            if state is None:
                continue
            if not isinstance(state, str) or Path(state).name != state or not state.endswith(".safetensors"):
                raise Refusal(
                    f"{where} ({registry_name}): state file {state!r} is not a file of the checkpoint; {fix}."
                )
            check_safetensors(root / state, flag, given)


def check_processor_stats(root: Path, cfg: PreTrainedConfig, flag: str) -> None:
    """The stats of the checkpoint's normaliser steps have the config's feature widths (images
    aside), checked just before LeRobot builds the processors: after the checks of the config
    against the data and the env, whose messages say more about a model trained on other data."""
    fix = "use the checkpoint lerobot-train saved, with its own processor files"
    for name in PROCESSOR_FILES:
        for i, step in enumerate(json.loads((root / name).read_text())["steps"]):
            if step.get("registry_name") in STATS_STEPS and step.get("state_file"):
                where = f"{flag}={root}: {name} step {i} ({step['registry_name']})"
                _check_stats_shapes(root / step["state_file"], cfg, where, fix)


def _check_stats_shapes(state: Path, cfg: PreTrainedConfig, where: str, fix: str) -> None:
    """Each non-image feature's stats in a normaliser state have the config's feature width."""
    features = {**cfg.input_features, **cfg.output_features}
    with safe_open(str(state), "np") as f:
        shapes = {key: tuple(f.get_slice(key).get_shape()) for key in f.keys()}  # noqa: SIM118
    wrong = []
    for key, shape in shapes.items():
        feature, stat = key.rsplit(".", 1) if "." in key else (key, "")
        spec = features.get(feature)
        if spec is None or stat == "count" or spec.type.name == "VISUAL":
            continue
        if shape[-1:] != tuple(spec.shape)[-1:]:
            wrong.append(f"{key} {shape} vs {feature} {tuple(spec.shape)}")
    if wrong:
        raise Refusal(
            f"{where}: stats of other shapes than config.json's features ({'; '.join(wrong[:3])}); {fix}."
        )


def check_device(device: str, flag: str) -> None:
    """A torch device this machine has (cpu, cuda[:N], mps, xpu)."""
    try:
        available = is_torch_device_available(device)
    except ValueError:
        raise Refusal(f"{flag}={device!r} is not a torch device: use cpu, cuda, mps or xpu.") from None
    if not available:
        raise Refusal(f"{flag}={device}: this machine has no {device} device; use {flag}=cpu.")


def requested_device(path_overrides: list[str]) -> str | None:
    """The device a `--policy.device=X` flag asks for (`--device=X` among a path flag's overrides),
    checked: LeRobot's config falls back to the CPU with a warning where the device is missing, so
    `--policy.device=cuda` on a machine without CUDA would run on the CPU and exit 0.

    Raises:
        Refusal: a device this machine does not have, naming --policy.device.
    """
    given = [o.split("=", 1)[1] for o in path_overrides if o.startswith("--device=")]
    if given:
        check_device(given[-1], "--policy.device")
    return given[-1] if given else None


def check_safetensors(file: Path, flag: str, given: str | Path) -> None:
    """The file is as long as its header says: 8 bytes of header length, the JSON header, then
    the tensors up to the largest end offset it lists."""
    fix = "the checkpoint is incomplete or damaged: save or copy it again"
    if not file.is_file():
        raise Refusal(f"{flag}={given}: {file.name} is missing; {fix}.")
    size = file.stat().st_size
    with file.open("rb") as f:
        length = int.from_bytes(f.read(8), "little")
        try:
            header = json.loads(f.read(length)) if 8 + length <= size else None
        except (json.JSONDecodeError, UnicodeDecodeError):
            header = None
    if not isinstance(header, dict):
        raise Refusal(f"{flag}={given}: {file.name} has no readable safetensors header; {fix}.")
    end = max((t["data_offsets"][1] for k, t in header.items() if k != "__metadata__"), default=0)
    if 8 + length + end != size:
        raise Refusal(
            f"{flag}={given}: {file.name} is {size} bytes, its header describes {8 + length + end}; {fix}."
        )


def check_dataset_files(root: Path, flag: str) -> None:
    """A LeRobotDataset whose metadata parses, with statistics, and whose parquet files are whole.

    Args:
        root: the dataset folder.
        flag: its flag, e.g. `--dataset.root`.
    """
    fix = "the dataset is damaged: write or download it again"
    info = _read_json(root / "meta" / "info.json", flag, root, fix)
    if not isinstance(info, dict) or "features" not in info:
        raise Refusal(f"{flag}={root}: meta/info.json lists no features; {fix}.")
    if not info.get("total_episodes"):
        raise Refusal(
            f"{flag}={root} holds no episodes (meta/info.json: total_episodes=0): record some first."
        )
    if not (root / "meta" / "stats.json").is_file():
        raise Refusal(
            f"{flag}={root} has no meta/stats.json (policies and mixes need the feature statistics): "
            "recompute them with lerobot-edit-dataset's recompute_stats operation."
        )
    check_stats(_read_json(root / "meta" / "stats.json", flag, root, fix), info["features"], flag, root)
    rows = {}
    for file in sorted((root / "data").rglob("*.parquet")) + sorted((root / "meta").rglob("*.parquet")):
        try:
            rows[file] = pq.read_metadata(file).num_rows
        except Exception as err:  # pyarrow raises several types for a damaged footer
            raise Refusal(
                f"{flag}={root}: {file.relative_to(root)} is not a readable parquet file ({err}); {fix}."
            ) from None
    for total, folder in (("total_frames", "data"), ("total_episodes", "meta/episodes")):
        counted = sum(n for file, n in rows.items() if file.is_relative_to(root / folder))
        if info.get(total) != counted:
            raise Refusal(
                f"{flag}={root}: meta/info.json says {total}={info.get(total)}, the files under {folder}/ "
                f"hold {counted}; {fix}."
            )
    check_finite_frames(root, info["features"], flag)


def check_finite_frames(root: Path, features: dict[str, dict], flag: str) -> None:
    """Every float feature of every frame is finite: a NaN action or state would otherwise pass
    into a mix, a critic's training or a fine-tune without a word. Names the first bad frame."""
    floats = [k for k, f in features.items() if f.get("dtype") in ("float16", "float32", "float64")]
    for file in sorted((root / "data").rglob("*.parquet")):
        columns = [k for k in floats if k in pq.read_schema(file).names]
        table = pq.read_table(file, columns=[*columns, "episode_index", "frame_index"])
        for key in columns:
            values = _flat_rows(table.column(key).combine_chunks())
            bad = np.flatnonzero(~np.isfinite(values).all(axis=1))
            if bad.size:
                row = int(bad[0])
                raise Refusal(
                    f"{flag}={root}: {key} holds non-finite values in {bad.size} frames, the first in episode "
                    f"{table.column('episode_index')[row].as_py()} frame {table.column('frame_index')[row].as_py()} "
                    f"({file.relative_to(root)}): fix or drop those episodes (lerobot-edit-dataset)."
                )


def _flat_rows(column: pa.Array) -> np.ndarray:
    """A (list of lists of ...) float column as one row of numbers per frame."""
    rows = len(column)
    while (
        pa.types.is_list(column.type)
        or pa.types.is_fixed_size_list(column.type)
        or pa.types.is_large_list(column.type)
    ):
        column = column.flatten()
    return column.to_numpy(zero_copy_only=False).astype(np.float64).reshape(rows, -1)


def check_stats(stats, features: dict[str, dict], flag: str, root: Path) -> None:
    """Statistics (mean, std, min, max) for every numeric feature: policies normalise with them."""
    numeric = [k for k, f in features.items() if f.get("dtype") in ("float16", "float32", "float64")]
    lacking = [
        k
        for k in numeric
        if not isinstance(stats, dict) or not {"mean", "std", "min", "max"} <= set(stats.get(k) or {})
    ]
    if lacking:
        raise Refusal(
            f"{flag}={root}: meta/stats.json has no mean/std/min/max for {lacking}: recompute them with "
            "lerobot-edit-dataset's recompute_stats operation."
        )


def _read_json(file: Path, flag: str, given: str | Path, fix: str):
    try:
        return json.loads(file.read_text())
    except (json.JSONDecodeError, UnicodeDecodeError) as err:
        raise Refusal(f"{flag}={given}: {file.name} is not valid JSON ({err}); {fix}.") from None
