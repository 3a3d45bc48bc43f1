"""What a careful user's bad inputs and faults do, run for real against the commands: a second
writer on one output, an output that is an input, names too long for the file system, repeated
path flags. Each is refused before any work, exit 2, with no traceback, or survived."""

import hashlib
import json
import os
import re
import shutil
import signal
import subprocess
import sys
import time
from contextlib import contextmanager
from pathlib import Path

import pyarrow as pa
import pyarrow.parquet as pq
import pytest
from lerobot.datasets import LeRobotDataset

from lerobot_resample.configs.collect import CollectConfig, CollectDatasetConfig
from lerobot_resample.configs.evaluate import EvalConfig, EvalEpisodes
from lerobot_resample.configs.train_critic import TrainCriticConfig
from lerobot_resample.datasets.outputs import AUGMENT_SIDECAR, DatasetRef, OutputRef, staging_root
from lerobot_resample.envs import MetaworldStateEnvConfig
from lerobot_resample.errors import NothingKept, Refusal
from lerobot_resample.pipeline.collect import collect
from lerobot_resample.pipeline.evaluate import evaluate
from lerobot_resample.pipeline.train_critic import train_critic
from lerobot_resample.policies.coverage_critic import CoverageCriticConfig
from lerobot_resample.scripts.common import refuse_or_exit
from lerobot_resample.utils.locks import OutputLock, lock_path

from .conftest import VENV_BIN, collect_demos, edited_checkpoint, run_cli
from .test_augment import augment_args

COLLECT = ["lerobot-resample", "collect", "--env.type=metaworld_state", "--env.task=reach-v3"]


def tree_digest(root: Path) -> str:
    """Every file's relative path and bytes under `root`, hashed: equal digests, identical trees."""
    digest = hashlib.sha256()
    for path in sorted(p for p in root.rglob("*") if p.is_file()):
        digest.update(path.relative_to(root).as_posix().encode() + path.read_bytes())
    return digest.hexdigest()


def wait_for_lock(root: Path, pid: int, timeout: float = 120) -> None:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if lock_path(root).is_file() and lock_path(root).read_text().strip() == str(pid):
            return
        time.sleep(0.2)
    raise AssertionError(f"pid {pid} never took the lock of {root}")


@contextmanager
def lock_held_elsewhere(root: Path):
    """Another live process holding the output lock of `root` (killed, with SIGKILL, at the end)."""
    code = (
        f"from lerobot_resample.utils.locks import OutputLock; OutputLock({str(root)!r}, 'x'); "
        "print('held', flush=True); import time; time.sleep(600)"
    )
    holder = subprocess.Popen([sys.executable, "-c", code], stdout=subprocess.PIPE, text=True)
    try:
        assert holder.stdout.readline().strip() == "held"
        yield holder
    finally:
        holder.kill()
        holder.wait()


def test_a_second_writer_is_refused_naming_the_holder_and_a_killed_holders_lock_is_taken_over(tmp_path):
    root = tmp_path / "demos"
    flags = ["--dataset.repo_id=local/reach", f"--dataset.root={root}"]
    first = subprocess.Popen(
        [str(VENV_BIN / COLLECT[0]), *COLLECT[1:], *flags, "--dataset.num_episodes=500"],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
        env={**os.environ, "HF_HUB_OFFLINE": "1"},
    )
    try:
        wait_for_lock(root, first.pid)
        second = run_cli(*COLLECT, *flags, "--dataset.num_episodes=1")
        assert second.returncode == 2 and "Traceback" not in second.stderr
        assert f"is being written by another run (pid {first.pid})" in second.stderr
        assert first.poll() is None  # the first writer carries on
    finally:
        first.send_signal(signal.SIGKILL)
        first.wait()
    assert not root.exists()  # the killed run never finished a dataset
    third = run_cli(*COLLECT, *flags, "--dataset.num_episodes=2")
    assert third.returncode == 0, third.stderr
    assert LeRobotDataset("local/reach", root=root).meta.total_episodes == 2
    assert not lock_path(root).exists()  # a run that ends removes its lock file


def test_the_lock_in_one_process_refuses_another_and_is_free_once_released(tmp_path):
    root = tmp_path / "out"
    with (
        lock_held_elsewhere(root) as holder,
        pytest.raises(
            ValueError, match=rf"--output.root={root} is being written by another run \(pid {holder.pid}\)"
        ),
    ):
        OutputLock(root, "--output.root")
    with OutputLock(root, "--output.root") as lock:  # the dead holder's lock is free
        assert lock.path.read_text().strip() == str(os.getpid())
    assert not lock.path.exists()


def test_an_output_that_is_holds_or_sits_in_an_input_is_refused_whatever_overwrite_says(
    demo_dataset, tmp_path
):
    cfg, _ = demo_dataset
    demos = cfg.root
    before = tree_digest(demos)
    recovery, _ = collect_demos(tmp_path / "recovery", "pick-place-v3", "local/pick_place_more", 1)
    mix = [
        "lerobot-resample",
        "mix",
        "--demos.repo_id=local/pick_place",
        f"--demos.root={demos}",
        "--recovery.repo_id=local/pick_place_more",
        f"--recovery.root={recovery.root}",
        "--output.repo_id=local/mixed",
        "--ratio=0.2",
        "--overwrite=true",
    ]
    for output, relation in [(demos, "is"), (demos / "mixed", "is inside"), (demos.parent, "holds")]:
        result = run_cli(*mix, f"--output.root={output}")
        assert result.returncode == 2 and "Traceback" not in result.stderr, result.stderr
        assert f"--output.root={output} {relation} the input --demos.root={demos}" in result.stderr
        assert "whatever --overwrite says" in result.stderr and "--overwrite=true" not in result.stderr
    augment = run_cli(
        "lerobot-resample",
        "augment",
        "--env.type=metaworld_state",
        "--env.task=pick-place-v3",
        "--dataset.repo_id=local/pick_place",
        f"--dataset.root={demos}",
        "--output.repo_id=local/recovery",
        f"--output.root={demos}",
        f"--policy.path={tmp_path / 'no_policy_yet'}",
        "--strategy=naive",
        "--overwrite=true",
    )
    assert augment.returncode == 2 and "Traceback" not in augment.stderr, augment.stderr
    assert f"--output.root={demos} is the input --dataset.root={demos}" in augment.stderr
    assert tree_digest(demos) == before  # the demos are untouched


def test_an_output_inside_a_dataset_is_refused_a_default_root_under_hf_lerobot_home_too(
    demo_dataset, tmp_path
):
    """`collect` has no input dataset, yet a default root under an `HF_LEROBOT_HOME` that points into
    one would write among its files; a given root inside any dataset is refused the same way."""
    cfg, _ = demo_dataset
    demos = cfg.root
    before = tree_digest(demos)
    collect = ["lerobot-resample", "collect", "--env.type=metaworld_state", "--env.task=pick-place-v3"]
    collect += ["--dataset.num_episodes=1", "--dataset.repo_id=local/more"]
    home = demos / "meta"
    defaulted = run_cli(*collect, env={"HF_LEROBOT_HOME": str(home)})
    assert defaulted.returncode == 2 and "Traceback" not in defaulted.stderr, defaulted.stderr
    assert f"(under HF_LEROBOT_HOME={home}, the default root) is inside the LeRobotDataset {demos}" in (
        defaulted.stderr
    )
    given = run_cli(*collect, f"--dataset.root={demos / 'data' / 'more'}")
    assert given.returncode == 2 and f"is inside the LeRobotDataset {demos}" in given.stderr, given.stderr
    assert tree_digest(demos) == before
    # Negative control: the same home beside the dataset collects.
    beside = run_cli(*collect, env={"HF_LEROBOT_HOME": str(tmp_path / "home")})
    assert beside.returncode == 0, beside.stderr
    assert (tmp_path / "home" / "local" / "more" / "meta" / "info.json").is_file()


def test_an_output_name_too_long_for_its_staging_folder_is_refused(tmp_path):
    root = tmp_path / ("d" * 250)
    result = run_cli(
        *COLLECT, "--dataset.repo_id=local/long", f"--dataset.root={root}", "--dataset.num_episodes=1"
    )
    assert result.returncode == 2 and "Traceback" not in result.stderr, result.stderr
    assert "is 250 bytes" in result.stderr and "at most 246 bytes" in result.stderr
    assert not any(tmp_path.iterdir())
    ok = tmp_path / ("d" * 246)  # the longest name that works
    assert (
        run_cli(
            *COLLECT, "--dataset.repo_id=local/long", f"--dataset.root={ok}", "--dataset.num_episodes=1"
        ).returncode
        == 0
    )
    assert LeRobotDataset("local/long", root=ok).meta.total_episodes == 1


def test_a_repeated_policy_path_keeps_its_last_value_like_every_other_flag(tmp_path):
    result = run_cli(
        "lerobot-resample",
        "eval",
        f"--policy.path={tmp_path / 'first'}",
        f"--policy.path={tmp_path / 'second'}",
        f"--output_dir={tmp_path / 'eval'}",
    )
    assert result.returncode == 2 and "Traceback" not in result.stderr, result.stderr
    assert f"--policy.path={tmp_path / 'second'} is not a policy checkpoint" in result.stderr
    assert str(tmp_path / "first") not in result.stderr


@pytest.mark.parametrize("command", ["eval", "augment"])
def test_a_policy_type_beside_a_policy_path_is_refused_naming_both(tmp_path, command):
    flags = [f"--policy.path={tmp_path / 'policy'}", f"--output_dir={tmp_path / 'eval'}"]
    if command == "augment":
        flags = [flags[0], "--dataset.repo_id=local/demos", f"--output.root={tmp_path / 'out'}"]
    result = run_cli("lerobot-resample", command, *flags, "--policy.type=act")
    assert result.returncode == 2 and "Traceback" not in result.stderr, result.stderr
    assert len([line for line in result.stderr.splitlines() if "ERROR" in line]) == 1, result.stderr
    assert f"--policy.type=act with --policy.path={tmp_path / 'policy'}" in result.stderr
    assert "Drop --policy.type" in result.stderr
    # Negative control: without --policy.type the same command goes on to its next check.
    without = run_cli("lerobot-resample", command, *flags)
    assert without.returncode == 2 and "--policy.type" not in without.stderr, without.stderr


def test_eval_into_a_file_is_refused_before_any_episode(tmp_path):
    target = tmp_path / "results.json"
    target.write_text("{}")
    result = run_cli("lerobot-resample", "eval", f"--policy.path={tmp_path}", f"--output_dir={target}")
    assert result.returncode == 2 and "Traceback" not in result.stderr, result.stderr
    assert f"--output_dir={target} is a file: choose a folder." in result.stderr
    assert target.read_text() == "{}"


def damaged_copies(demos: Path, tmp_path: Path) -> dict[str, tuple[Path, str]]:
    """Copies of a good dataset, each damaged one way, with the refusal each must get."""
    cases = {}
    for name, damage, message in [
        ("info", lambda d: truncate(d / "meta" / "info.json"), "info.json is not valid JSON"),
        ("stats", lambda d: (d / "meta" / "stats.json").unlink(), "has no meta/stats.json"),
        (
            "parquet",
            lambda d: truncate(next((d / "data").rglob("*.parquet"))),
            "data/chunk-000/file-000.parquet is not a readable parquet file",
        ),
        ("nan", nan_action, "action holds non-finite values in 1 frames, the first in episode 2 frame 5"),
        ("empty", empty_dataset, "holds no episodes (meta/info.json: total_episodes=0)"),
        (
            "totals",
            lambda d: edit_info(d, total_frames=7),
            "meta/info.json says total_frames=7, the files under data/",
        ),
        (
            "no_stats",
            lambda d: (d / "meta" / "stats.json").write_text("{}"),
            "meta/stats.json has no mean/std/min/max",
        ),
    ]:
        copy = tmp_path / f"damaged_{name}"
        shutil.copytree(demos, copy)
        damage(copy)
        cases[name] = (copy, message)
    return cases


def nan_action(dataset: Path, episode: int = 2, frame: int = 5) -> None:
    """One NaN in the action of one frame, the file otherwise as LeRobot wrote it."""
    file = next((dataset / "data").rglob("*.parquet"))
    table = pq.read_table(file)
    rows = zip(
        table.column("episode_index").to_pylist(), table.column("frame_index").to_pylist(), strict=True
    )
    row = list(rows).index((episode, frame))
    actions = table.column("action").to_pylist()
    actions[row][0] = float("nan")
    column = pa.array(actions, type=table.schema.field("action").type)
    pq.write_table(table.set_column(table.schema.get_field_index("action"), "action", column), file)


def empty_dataset(dataset: Path) -> None:
    """A dataset as LeRobot leaves one created but never given an episode: metadata, no frames."""
    shutil.rmtree(dataset / "data")
    shutil.rmtree(dataset / "meta" / "episodes")
    edit_info(dataset, total_episodes=0, total_frames=0)


def edit_info(dataset: Path, **fields) -> None:
    info = json.loads((dataset / "meta" / "info.json").read_text())
    (dataset / "meta" / "info.json").write_text(json.dumps({**info, **fields}))


def truncate(file: Path) -> None:
    file.write_bytes(file.read_bytes()[: file.stat().st_size // 2])


def test_damaged_datasets_are_refused_naming_the_file_before_any_work(demo_dataset, tmp_path):
    cfg, _ = demo_dataset
    for copy, message in damaged_copies(cfg.root, tmp_path).values():
        out = tmp_path / f"mix_{copy.name}"
        mixed = run_cli(
            "lerobot-resample",
            "mix",
            "--demos.repo_id=local/pick_place",
            f"--demos.root={copy}",
            "--recovery.repo_id=local/pick_place",
            f"--recovery.root={cfg.root}",
            "--output.repo_id=local/mixed",
            f"--output.root={out}",
        )
        assert mixed.returncode == 2 and "Traceback" not in mixed.stderr, mixed.stderr
        assert f"--demos.root={copy}" in mixed.stderr and message in mixed.stderr and not out.exists()
        augmented = run_cli(  # refused before the (missing) policy is even looked at
            "lerobot-resample",
            "augment",
            "--env.type=metaworld_state",
            "--env.task=pick-place-v3",
            "--dataset.repo_id=local/pick_place",
            f"--dataset.root={copy}",
            "--output.repo_id=local/recovery",
            f"--output.root={tmp_path / 'recovery'}",
            f"--policy.path={tmp_path / 'no_policy'}",
            "--strategy=naive",
        )
        assert augmented.returncode == 2 and message in augmented.stderr, augmented.stderr
        triggers = run_cli(  # LeRobot's own loader would reach for the Hub, offline, for what is missing
            "lerobot-resample",
            "triggers",
            "--env.type=metaworld_state",
            "--env.task=pick-place-v3",
            "--dataset.repo_id=local/pick_place",
            f"--dataset.root={copy}",
        )
        assert triggers.returncode == 2 and "Traceback" not in triggers.stderr, triggers.stderr
        assert f"--dataset.root={copy}" in triggers.stderr and message in triggers.stderr
        critic = TrainCriticConfig(
            dataset=DatasetRef("local/pick_place", str(copy)),
            base_policy_path=str(tmp_path / "no_policy"),
            output_dir=str(tmp_path / "critic"),
        )
        with pytest.raises(Refusal, match=re.escape(message)):
            critic.validate()


def test_inputs_of_another_task_are_refused_naming_both_sides(demo_dataset, tmp_path):
    cfg, _ = demo_dataset
    reach, _ = collect_demos(tmp_path / "reach", "reach-v3", "local/reach", 1)
    mixed = run_cli(
        "lerobot-resample",
        "mix",
        "--demos.repo_id=local/pick_place",
        f"--demos.root={cfg.root}",
        "--recovery.repo_id=local/reach",
        f"--recovery.root={reach.root}",
        "--output.repo_id=local/mixed",
        f"--output.root={tmp_path / 'mixed'}",
    )
    assert mixed.returncode == 2 and "Traceback" not in mixed.stderr, mixed.stderr
    assert (
        "--recovery's tasks ['Reach a goal position'" in mixed.stderr
        or "--recovery's tasks [" in mixed.stderr
    )
    assert "are not among the demos'" in mixed.stderr and not (tmp_path / "mixed").exists()
    augmented = run_cli(
        "lerobot-resample",
        "augment",
        "--env.type=metaworld_state",
        "--env.task=reach-v3",
        "--dataset.repo_id=local/pick_place",
        f"--dataset.root={cfg.root}",
        "--output.repo_id=local/recovery",
        f"--output.root={tmp_path / 'recovery'}",
        f"--policy.path={tmp_path / 'no_policy'}",
        "--strategy=naive",
    )
    assert augmented.returncode == 2 and "Traceback" not in augmented.stderr, augmented.stderr
    assert "was collected with --env.task=pick-place-v3, not --env.task=reach-v3" in augmented.stderr


def test_demos_of_another_task_without_our_sidecar_are_refused_by_their_task_string(
    demo_dataset, untrained_diffusion, tmp_path
):
    """A plain LeRobot dataset (no `collect` record): its task strings tell the task apart."""
    cfg, _ = demo_dataset
    plain = tmp_path / "plain"
    shutil.copytree(cfg.root, plain)
    (plain / "meta" / "resample_collect.json").unlink()
    args = [
        "augment",
        "--env.type=metaworld_state",
        "--env.episode_length=60",
        "--dataset.repo_id=local/pick_place",
        f"--dataset.root={plain}",
        f"--policy.path={untrained_diffusion}",
        "--strategy=naive",
        "--n_episodes=1",
        "--require_success=false",
        "--output.repo_id=local/recovery",
    ]
    reach = run_cli("lerobot-resample", *args, "--env.task=reach-v3", f"--output.root={tmp_path / 'reach'}")
    assert reach.returncode == 2 and "Traceback" not in reach.stderr, reach.stderr[-3000:]
    assert "The env's task 'Reach a goal position' is not among the demos' tasks" in reach.stderr
    assert not (tmp_path / "reach").exists()
    same = run_cli(
        "lerobot-resample", *args, "--env.task=pick-place-v3", f"--output.root={tmp_path / 'same'}"
    )
    assert same.returncode == 0, same.stderr[-3000:]  # negative control: the demos' own task


def test_a_critic_remembers_its_base_policy_and_is_refused_beside_another(
    demo_dataset, tiny_diffusion, tiny_critic, untrained_diffusion, tmp_path
):
    from lerobot_resample.configs.augment import AugmentConfig
    from lerobot_resample.policies.coverage_critic.sample_cache import policy_fingerprint

    cfg, _ = demo_dataset
    critic = tiny_critic[0] / "checkpoints" / "last" / "pretrained_model"
    assert json.loads((critic / "config.json").read_text())["base_policy"] == policy_fingerprint(
        tiny_diffusion
    )

    def augment_cfg(policy, **flags):
        return AugmentConfig(
            dataset=DatasetRef(cfg.dataset.repo_id, str(cfg.root)),
            env=MetaworldStateEnvConfig(task="pick-place-v3", episode_length=60),
            output=OutputRef("local/recovery", str(tmp_path / "recovery")),
            policy_path=str(policy),
            critic_path=str(critic),
            **flags,
        )

    with pytest.raises(Refusal, match="was trained against another base policy than --policy.path="):
        augment_cfg(untrained_diffusion).validate()
    augment_cfg(untrained_diffusion, any_critic_base=True).validate()  # the override
    augment_cfg(tiny_diffusion).validate()  # negative control: its own base policy


def test_damaged_checkpoints_and_the_wrong_kind_of_model_are_refused_naming_the_file(
    tiny_diffusion, tiny_critic, tmp_path
):
    critic = tiny_critic[0] / "checkpoints" / "last" / "pretrained_model"
    weights = tmp_path / "weights"
    shutil.copytree(tiny_diffusion, weights)
    truncate(weights / "model.safetensors")
    config = tmp_path / "config"
    shutil.copytree(tiny_diffusion, config)
    truncate(config / "config.json")
    swapped = tmp_path / "swapped"  # whole files, but another model's weights beside the config
    shutil.copytree(tiny_diffusion, swapped)
    shutil.copy(critic / "model.safetensors", swapped / "model.safetensors")
    reshaped = edited_checkpoint(
        tiny_diffusion,
        tmp_path / "reshaped",
        lambda c: c["input_features"]["observation.state"].update(shape=[8]),
    )
    for policy, message in [
        (weights, "model.safetensors is "),
        (config, "config.json is not valid JSON"),
        (swapped, "model.safetensors is not the weights of the diffusion model its config.json describes"),
        (
            reshaped,
            "feature shapes are not those --env.type=metaworld_state gives (observation.state: policy [8]",
        ),
        (critic, "is a coverage critic, not a policy (`augment` takes a critic as --critic.path"),
    ]:
        result = run_cli(
            "lerobot-resample",
            "eval",
            f"--policy.path={policy}",
            f"--output_dir={tmp_path / 'eval'}",
            "--env.type=metaworld_state",
            "--env.task=pick-place-v3",
            "--eval.n_episodes=1",
        )
        assert result.returncode == 2 and "Traceback" not in result.stderr, result.stderr
        assert f"--policy.path={policy}" in result.stderr and message in result.stderr
    assert (
        "its header describes"
        in run_cli(
            "lerobot-resample", "eval", f"--policy.path={weights}", f"--output_dir={tmp_path / 'eval'}"
        ).stderr
    )
    assert not (tmp_path / "eval").exists()


def _edited_processor(src: Path, dst: Path, name: str, edit) -> Path:
    """A copy of checkpoint `src` whose processor file `name` went through `edit(pipeline_dict)`."""
    shutil.copytree(src, dst)
    pipeline = json.loads((dst / name).read_text())
    edit(pipeline)
    (dst / name).write_text(json.dumps(pipeline))
    return dst


def test_a_checkpoint_runs_no_code_of_its_processor_files_and_their_damage_is_refused(
    untrained_diffusion, demo_dataset, tmp_path
):
    cfg, _ = demo_dataset
    marker = tmp_path / "ran"
    pre, post = "policy_preprocessor.json", "policy_postprocessor.json"
    shell = {"class": "os.system", "config": {"command": f"touch {marker}"}}
    hostile = {
        "a class path": (
            pre,
            lambda p: p["steps"].insert(0, shell),
            f"{pre} step 0 names the class 'os.system'",
        ),
        "an unknown name": (
            post,
            lambda p: p["steps"].append({"registry_name": "no_such_step"}),
            "registry name 'no_such_step', not one of LeRobot's registered processor steps",
        ),
        "a state file outside": (
            pre,
            lambda p: next(s for s in p["steps"] if "state_file" in s).update(
                state_file="../../x.safetensors"
            ),
            "is not a file of the checkpoint",
        ),
        "no steps": (post, lambda p: p.update(steps="none"), f"{post} holds no list of processor steps"),
    }
    out = tmp_path / "eval"
    for case, (name, edit, message) in hostile.items():
        policy = _edited_processor(untrained_diffusion, tmp_path / case.replace(" ", "_"), name, edit)
        for command in (
            ["eval", f"--policy.path={policy}", f"--output_dir={out}", "--eval.n_episodes=1"],
            [
                "train-critic",
                f"--dataset.repo_id={cfg.dataset.repo_id}",
                f"--dataset.root={cfg.root}",
                f"--policy.path={policy}",
                f"--output_dir={out}",
            ],
        ):
            result = run_cli("lerobot-resample", *command)
            assert result.returncode == 2 and "Traceback" not in result.stderr, (case, result.stderr)
            assert message in result.stderr.strip().splitlines()[-1], (case, result.stderr)
            assert f"--policy.path={policy}" in result.stderr
        assert not marker.exists() and not out.exists()
    missing = tmp_path / "missing"
    shutil.copytree(untrained_diffusion, missing)
    (missing / post).unlink()
    result = run_cli("lerobot-resample", "eval", f"--policy.path={missing}", f"--output_dir={out}")
    assert result.returncode == 2 and f"{post} is missing" in result.stderr, result.stderr
    # Negative control: the untouched checkpoint evaluates, and runs nothing either.
    result = run_cli(
        "lerobot-resample",
        "eval",
        f"--policy.path={untrained_diffusion}",
        f"--output_dir={out}",
        "--eval.n_episodes=1",
        "--env.type=metaworld_state",
        "--env.task=pick-place-v3",
        "--env.episode_length=20",
    )
    assert result.returncode == 0, result.stderr[-3000:]
    assert not marker.exists()


@pytest.mark.parametrize("strategy", ["resample", "random"])
def test_the_same_augment_twice_writes_byte_identical_data(
    strategy, demo_dataset, tiny_diffusion, tiny_critic, tmp_path
):
    cfg, _ = demo_dataset
    critic = tiny_critic[0] / "checkpoints" / "last" / "pretrained_model"
    outs = [tmp_path / "first", tmp_path / "second"]
    for out in outs:
        args = augment_args(cfg, tiny_diffusion, critic, out, "--n_episodes=2", f"--strategy={strategy}")
        result = run_cli("lerobot-resample", *args)
        assert result.returncode == 0, result.stderr[-3000:]
    files = sorted(p.relative_to(outs[0]) for p in outs[0].rglob("*.parquet"))
    assert any(f.parts[0] == "data" for f in files)
    for rel in files:
        assert (outs[0] / rel).read_bytes() == (outs[1] / rel).read_bytes(), rel
    first, second = (json.loads((out / "meta" / AUGMENT_SIDECAR).read_text()) for out in outs)
    assert first["episodes"] == second["episodes"] and first["episodes"]


@pytest.fixture
def small_disk(tmp_path):
    """A real 8 MiB file system (tmpfs), for runs that do not fit."""
    disk = tmp_path / "disk"
    disk.mkdir()
    mounted = subprocess.run(
        ["mount", "-t", "tmpfs", "-o", "size=8m", "tmpfs", str(disk)], capture_output=True
    )
    if mounted.returncode != 0:
        pytest.skip(f"cannot mount a small tmpfs here: {mounted.stderr.decode().strip()}")
    yield disk
    subprocess.run(["umount", str(disk)], check=True)


def test_a_run_that_cannot_fit_is_refused_before_any_work(small_disk):
    root = small_disk / "demos"
    args = ["--dataset.repo_id=local/big", f"--dataset.root={root}", "--dataset.num_episodes=2000"]
    result = run_cli(*COLLECT, *args)
    assert result.returncode == 2 and "Traceback" not in result.stderr, result.stderr
    assert re.search(
        r"MiB free there, and this run needs about \d+\.\d MiB \(1000000 frames at most", result.stderr
    )
    assert not any(small_disk.iterdir())


def test_a_full_disk_is_refused_at_the_lock_and_leaves_no_lock_behind(small_disk):
    filler = small_disk / "filler"
    with filler.open("wb", buffering=0) as f, pytest.raises(OSError):
        while True:
            f.write(b"\0" * 2**16)
    out = small_disk / "eval"
    with pytest.raises(Refusal, match=re.escape(f"--output_dir={out}: cannot record this run's lock in")):
        OutputLock(out, "--output_dir")
    assert sorted(p.name for p in small_disk.iterdir()) == ["filler"]
    filler.unlink()
    with OutputLock(out, "--output_dir"):  # with room again, the same lock is taken
        assert lock_path(out).is_file()


def test_a_disk_that_fills_up_mid_run_leaves_no_partial_copy_and_a_rerun_succeeds(small_disk, monkeypatch):
    """The disk fills (for real: a file takes all of it) right after the first episode is saved, so
    the next write runs out of room at the same point on every machine, however fast it is."""
    root = small_disk / "demos"
    cfg = CollectConfig(
        env=MetaworldStateEnvConfig(task="reach-v3"),
        dataset=CollectDatasetConfig(repo_id="local/reach", root=str(root), num_episodes=5),
    )
    save_episode = LeRobotDataset.save_episode
    saved = []

    def save_then_fill_the_disk(self, *args, **kwargs):
        result = save_episode(self, *args, **kwargs)
        if not saved:
            assert staging_root(root).exists() and not root.exists()  # mid-run: only the staging copy
            fill(small_disk)
        saved.append(self.meta.total_episodes)
        return result

    monkeypatch.setattr(LeRobotDataset, "save_episode", save_then_fill_the_disk)
    with pytest.raises(ValueError, match="the disk filled up while writing it; its partial copy was removed"):
        collect(cfg)
    assert saved  # the disk filled after an episode was saved, not before the run started
    assert not staging_root(root).exists() and not root.exists() and not lock_path(root).exists()
    (small_disk / "filler").unlink()
    monkeypatch.setattr(LeRobotDataset, "save_episode", save_episode)
    assert collect(cfg).kept == 5
    assert LeRobotDataset("local/reach", root=root).meta.total_episodes == 5


def fill(disk: Path, leave: int = 0) -> Path:
    """Fill the file system at `disk` with one file, then give back `leave` bytes of it."""
    filler = disk / "filler"
    with filler.open("wb", buffering=0) as f:
        try:
            while True:
                f.write(bytes(1 << 16))
        except OSError:
            pass
    os.truncate(filler, max(0, filler.stat().st_size - leave))
    return filler


def files_in(root: Path) -> list[str]:
    return sorted(p.relative_to(root).as_posix() for p in root.rglob("*") if p.is_file())


def test_an_eval_or_critic_that_cannot_fit_is_refused_before_any_work(
    small_disk, demo_dataset, untrained_diffusion
):
    cfg, _ = demo_dataset
    fits = re.compile(r"MiB free there, and this run needs about \d+\.\d MiB")
    env = MetaworldStateEnvConfig(task="pick-place-v3")

    def evaluation(n_episodes):
        out = small_disk / "eval"
        return EvalConfig(
            env=env,
            eval=EvalEpisodes(n_episodes=n_episodes),
            output_dir=str(out),
            policy_path=str(untrained_diffusion),
        )

    def critic(cache_dir, **critic):
        return TrainCriticConfig(
            dataset=DatasetRef(cfg.dataset.repo_id, str(cfg.root)),
            critic=CoverageCriticConfig(**critic),
            output_dir=str(small_disk / "critic"),
            cache_dir=str(cache_dir),
            base_policy_path=str(untrained_diffusion),
        )

    with pytest.raises(
        Refusal,
        match=f"--output_dir={small_disk / 'eval'}: .*{fits.pattern} \\(the rollouts of 20000 episodes",
    ):
        evaluation(20000).validate()
    with pytest.raises(
        Refusal, match=f"--output_dir={small_disk / 'critic'}: .*{fits.pattern} \\(a critic of"
    ):
        critic(small_disk.parent / "cache", hidden_dims=(2048, 2048)).validate()
    with pytest.raises(
        Refusal, match=f"--cache_dir={small_disk / 'cache'}: .*{fits.pattern} \\(\\d+ frames of 20000"
    ):
        critic(small_disk / "cache", n_policy_samples=20000).validate()
    assert files_in(small_disk) == []
    evaluation(4).validate()  # negative controls: the same runs at their usual sizes fit
    critic(small_disk / "cache").validate()


def test_an_eval_whose_disk_fills_up_while_writing_leaves_nothing_and_a_rerun_succeeds(
    small_disk, untrained_diffusion
):
    out = small_disk / "eval"
    cfg = EvalConfig(
        env=MetaworldStateEnvConfig(task="pick-place-v3", episode_length=60),
        eval=EvalEpisodes(n_episodes=4, batch_size=2),
        output_dir=str(out),
        policy_path=str(untrained_diffusion),
    )
    policy_cfg = cfg.validate()
    filler = fill(small_disk, leave=8192)  # room for the lock, not for the rollouts
    with pytest.raises(Refusal, match=f"--output_dir={out}: the disk filled up while writing it"):
        evaluate(cfg, policy_cfg)
    assert files_in(small_disk) == ["filler"]  # no rollouts, no temporary file, no lock
    filler.unlink()
    assert evaluate(cfg, cfg.validate())["overall"]["n_episodes"] == 4
    assert files_in(small_disk) == ["eval/eval_info.json", "eval/rollouts.npz", "eval/success_per_seed.png"]


def test_a_critic_whose_disk_fills_up_while_training_leaves_nothing_and_a_rerun_succeeds(
    small_disk, demo_dataset, untrained_diffusion
):
    cfg, _ = demo_dataset
    out = small_disk / "critic"
    critic_cfg = TrainCriticConfig(
        dataset=DatasetRef(cfg.dataset.repo_id, str(cfg.root)),
        critic=CoverageCriticConfig(n_policy_samples=2),
        output_dir=str(out),
        cache_dir=str(small_disk.parent / "cache"),
        base_policy_path=str(untrained_diffusion),
        steps=4,
        batch_size=16,
        holdout_episodes=2,
    )
    meta = critic_cfg.validate()
    filler = fill(small_disk, leave=8192)
    with pytest.raises(Refusal, match=f"--output_dir={out}: the disk filled up while writing it"):
        train_critic(critic_cfg, meta)
    assert files_in(small_disk) == ["filler"] and not out.exists()
    filler.unlink()
    checkpoint, report = train_critic(critic_cfg, critic_cfg.validate())
    assert (checkpoint / "model.safetensors").is_file() and report.finite


def test_a_missing_or_broken_config_file_is_refused_without_a_traceback(tmp_path):
    broken = tmp_path / "broken.yaml"
    broken.write_text("tasks: [pick-place-v3\n")
    for path, message in [(tmp_path / "missing.yaml", "no such file"), (broken, "is not valid YAML or JSON")]:
        result = run_cli("lerobot-resample", "experiment", f"--config_path={path}")
        assert result.returncode == 2 and "Traceback" not in result.stderr, result.stderr
        assert f"--config_path={path}" in result.stderr and message in result.stderr


def test_a_second_experiment_on_one_seed_is_refused_before_any_stage(tmp_path):
    out = tmp_path / "experiments"
    config = tmp_path / "exp.yaml"
    config.write_text(
        f"name: locked\noutput_dir: {out}\nreport_dir: {tmp_path / 'report'}\nconditions: [base]\n"
        "seeds: [0, 1]\n"
    )
    run = out / "pick-place-v3" / "seed1"
    with lock_held_elsewhere(run) as holder:
        result = run_cli("lerobot-resample", "experiment", f"--config_path={config}")
    assert result.returncode == 2 and "Traceback" not in result.stderr, result.stderr
    assert f"--output_dir={run} is being written by another run (pid {holder.pid})" in result.stderr
    assert not (out / "stages").exists() and not (tmp_path / "report").exists()
    assert not lock_path(out / "pick-place-v3" / "seed0").exists()  # the one it had taken, released


@pytest.fixture
def immutable_dir(tmp_path):
    """A folder nobody may write in, root included (`chattr +i`)."""
    folder = tmp_path / "immutable"
    folder.mkdir()
    made = subprocess.run(["chattr", "+i", str(folder)], capture_output=True)
    if made.returncode != 0:
        pytest.skip(f"cannot make a folder immutable here: {made.stderr.decode().strip()}")
    yield folder
    subprocess.run(["chattr", "-i", str(folder)], check=True)


def test_an_unwritable_output_is_refused_before_any_episode_or_training(
    demo_dataset, tiny_diffusion, immutable_dir
):
    cfg, _ = demo_dataset
    commands = {
        "eval": ["eval", f"--policy.path={tiny_diffusion}", f"--output_dir={immutable_dir / 'eval'}"],
        "train-critic": [
            "train-critic",
            f"--dataset.repo_id={cfg.dataset.repo_id}",
            f"--dataset.root={cfg.root}",
            f"--policy.path={tiny_diffusion}",
            f"--output_dir={immutable_dir / 'critic'}",
            f"--cache_dir={immutable_dir.parent / 'cache'}",
        ],
    }
    for name, args in commands.items():
        result = run_cli("lerobot-resample", *args)
        assert result.returncode == 2 and "Traceback" not in result.stderr, (name, result.stderr)
        assert f"cannot write in {immutable_dir} (Operation not permitted)" in result.stderr, name
    assert not (immutable_dir.parent / "cache").exists()  # refused before the sample cache


def test_augment_refuses_a_second_writer_and_a_damaged_critic(
    demo_dataset, tiny_diffusion, tiny_critic, tmp_path
):
    cfg, _ = demo_dataset
    critic = tiny_critic[0] / "checkpoints" / "last" / "pretrained_model"
    out = tmp_path / "recovery"
    with lock_held_elsewhere(out) as holder:
        busy = run_cli("lerobot-resample", *augment_args(cfg, tiny_diffusion, critic, out, "--n_episodes=1"))
    assert busy.returncode == 2 and "Traceback" not in busy.stderr, busy.stderr
    assert f"--output.root={out} is being written by another run (pid {holder.pid})" in busy.stderr
    assert not out.exists()
    damaged = tmp_path / "critic"
    shutil.copytree(critic, damaged)
    truncate(damaged / "model.safetensors")
    result = run_cli("lerobot-resample", *augment_args(cfg, tiny_diffusion, damaged, out, "--n_episodes=1"))
    assert result.returncode == 2 and "Traceback" not in result.stderr, result.stderr
    assert f"--critic.path={damaged}: model.safetensors is " in result.stderr and not out.exists()


def test_mix_refuses_a_second_writer(demo_dataset, tmp_path):
    cfg, _ = demo_dataset
    out = tmp_path / "mixed"
    args = [
        f"--demos.repo_id={cfg.dataset.repo_id}",
        f"--demos.root={cfg.root}",
        f"--recovery.repo_id={cfg.dataset.repo_id}",
        f"--recovery.root={cfg.root}",
        "--output.repo_id=local/mixed",
        f"--output.root={out}",
    ]
    with lock_held_elsewhere(out) as holder:
        result = run_cli("lerobot-resample", "mix", *args)
    assert result.returncode == 2 and "Traceback" not in result.stderr, result.stderr
    assert f"--output.root={out} is being written by another run (pid {holder.pid})" in result.stderr
    assert not out.exists()
    assert run_cli("lerobot-resample", "mix", *args).returncode == 0  # free once the holder is gone


def test_a_lock_file_planted_as_a_symlink_is_refused_and_its_target_left_whole(demo_dataset, tmp_path):
    cfg, _ = demo_dataset
    out = tmp_path / "mixed"
    target = tmp_path / "precious.txt"
    target.write_text("keep me\n")
    args = [
        f"--demos.repo_id={cfg.dataset.repo_id}",
        f"--demos.root={cfg.root}",
        f"--recovery.repo_id={cfg.dataset.repo_id}",
        f"--recovery.root={cfg.root}",
        "--output.repo_id=local/mixed",
        f"--output.root={out}",
    ]
    lock = tmp_path / ".mixed.lock"
    lock.symlink_to(target)
    result = run_cli("lerobot-resample", "mix", *args)
    assert result.returncode == 2 and "Traceback" not in result.stderr, result.stderr
    assert f"its lock file {lock} is a symbolic link" in result.stderr
    assert target.read_text() == "keep me\n" and not out.exists() and lock.is_symlink()
    lock.unlink()  # negative control: the same command with no planted link writes the mix
    assert run_cli("lerobot-resample", "mix", *args).returncode == 0 and target.read_text() == "keep me\n"


def test_only_our_refusals_exit_2_and_every_other_error_keeps_its_traceback():
    def refuse():
        raise Refusal("--flag=x is wrong: use y.")

    def nothing_kept():
        raise NothingKept("No recovery episode was kept.")

    def third_party():
        return int("not a number")  # a ValueError that is not ours: a bug, not bad input

    for step, code in ((refuse, 2), (nothing_kept, 1)):
        with pytest.raises(SystemExit) as ended:
            refuse_or_exit(step)
        assert ended.value.code == code
    with pytest.raises(ValueError, match="invalid literal") as raised:
        refuse_or_exit(third_party)
    assert not isinstance(raised.value, Refusal)


INJECTED_BUG = """
import lerobot_resample.algorithm.policy_runner as runner

def predict_for(self, histories, noise=None):
    raise RuntimeError("injected bug in a rollout")

runner.PolicyRunner.predict_for = predict_for
"""


def test_a_bug_in_a_rollout_exits_1_with_its_traceback_and_writes_no_dataset(
    demo_dataset, untrained_diffusion, tmp_path
):
    """The policy call of every rollout raises (a `sitecustomize` in the command's own process): that
    is a bug, not bad input, so `augment` ends with its traceback and exit 1, not a one-line refusal."""
    cfg, _ = demo_dataset
    (tmp_path / "inject").mkdir()
    (tmp_path / "inject" / "sitecustomize.py").write_text(INJECTED_BUG)
    out = tmp_path / "recovery"
    args = augment_args(cfg, untrained_diffusion, "", out, "--strategy=naive", "--n_episodes=1")
    args = [a for a in args if not a.startswith("--critic.path")]
    path = os.pathsep.join(filter(None, [str(tmp_path / "inject"), os.environ.get("PYTHONPATH")]))
    result = run_cli("lerobot-resample", *args, "--require_success=false", env={"PYTHONPATH": path})
    assert result.returncode == 1, result.stderr[-3000:]
    assert "Traceback" in result.stderr and "RuntimeError: injected bug in a rollout" in result.stderr
    assert not (out / "meta" / "info.json").exists()
    # Negative control: without the bug the same command runs to the end.
    args = [a.replace(str(out), str(tmp_path / "again")) for a in args]
    done = run_cli("lerobot-resample", *args, "--require_success=false")
    assert done.returncode == 0, done.stderr[-3000:]
    assert (tmp_path / "again" / "meta" / "info.json").is_file()


def test_outputs_inside_a_checkpoint_are_refused_before_anything_is_written(tmp_path):
    checkpoint = tmp_path / "checkpoint"
    checkpoint.mkdir()
    (checkpoint / "config.json").write_text("{}")
    before = tree_digest(checkpoint)
    for output in (checkpoint, checkpoint / "eval"):
        result = run_cli("lerobot-resample", "eval", f"--policy.path={checkpoint}", f"--output_dir={output}")
        assert result.returncode == 2 and "Traceback" not in result.stderr, result.stderr
        assert f"the input --policy.path={checkpoint}" in result.stderr
    assert tree_digest(checkpoint) == before


@pytest.mark.parametrize(
    "command, settings, message",
    [
        ("eval", {"seed": -1}, "--seed must be >= 0"),
        ("collect", {"seed": -1}, "--seed must be >= 0"),
        ("collect", {"noise_std": float("nan")}, "--noise_std must be finite"),
        ("train-critic", {"steps": -1}, "--steps must be >= 1"),
        ("train-critic", {"log_freq": 0}, "--log_freq must be >= 1"),
        ("train-critic", {"report_noise_std": -1.0}, "--report_noise_std must be a finite std > 0"),
        ("train-critic", {"seed": -5}, "--seed must be >= 0"),
    ],
)
def test_out_of_range_numbers_are_refused_naming_the_flag(demo_dataset, tmp_path, command, settings, message):
    demos, _ = demo_dataset
    out = tmp_path / "out"
    if command == "eval":
        cfg = EvalConfig(policy_path=str(tmp_path / "policy"), output_dir=str(out), **settings)
    elif command == "collect":
        dataset = CollectDatasetConfig(repo_id="local/x", root=str(out), num_episodes=1)
        cfg = CollectConfig(env=MetaworldStateEnvConfig(task="reach-v3"), dataset=dataset, **settings)
    else:
        dataset = DatasetRef(demos.dataset.repo_id, str(demos.root))
        cfg = TrainCriticConfig(dataset=dataset, output_dir=str(out), **settings)
    with pytest.raises(Refusal, match=re.escape(message)):
        cfg.validate()
    assert not out.exists()


def test_a_flag_draccus_cannot_place_is_one_line_exit_2_naming_the_fix(tmp_path):
    result = run_cli(
        "lerobot-resample",
        "eval",
        "--env.task=pick-place-v3",
        f"--policy.path={tmp_path}",
        f"--output_dir={tmp_path / 'e'}",
    )
    assert result.returncode == 2 and "Traceback" not in result.stderr, result.stderr
    assert "needs --<name>.type first, e.g. --env.type=metaworld_state" in result.stderr
    assert not (tmp_path / "e").exists()


def test_a_value_of_the_wrong_type_is_lerobots_one_line_error_naming_the_flag(tmp_path):
    """draccus refuses it while parsing, inside LeRobot's `parser.wrap`, which prints one line and
    exits 1 (as `lerobot-train` does): no traceback, nothing written."""
    out = tmp_path / "critic"
    result = run_cli("lerobot-resample", "train-critic", "--steps=many", f"--output_dir={out}")
    assert result.returncode == 1 and "Traceback" not in result.stderr, result.stderr
    assert "error: `steps`: Couldn't parse 'many' into an int" in result.stderr
    assert not out.exists()


def test_a_symlinked_output_is_refused_before_any_work_and_the_link_kept(demo_dataset, tmp_path):
    from lerobot_resample.configs.mix import MixConfig
    from lerobot_resample.datasets.outputs import OutputRef

    cfg, _ = demo_dataset
    target = tmp_path / "target"
    target.mkdir()
    link = tmp_path / "link"
    link.symlink_to(target)
    demos = DatasetRef(cfg.dataset.repo_id, str(cfg.root))
    mix = MixConfig(demos=demos, recovery=demos, output=OutputRef("local/mix", str(link)))
    with pytest.raises(Refusal, match=re.escape(f"--output.root={link} is a symbolic link (to {target})")):
        mix.validate()
    assert link.is_symlink() and not any(target.iterdir())


def test_a_shipped_experiment_config_is_found_by_name_from_any_directory(tmp_path):
    result = run_cli(
        "lerobot-resample", "experiment", "--config_path=quick", "--tasks=[no-such-v3]", cwd=tmp_path
    )
    assert result.returncode == 2 and "no such file" not in result.stderr, result.stderr
    assert "no-such-v3" in result.stderr  # the shipped file was read; its task list was overridden
    (tmp_path / "quick").write_text("- not a mapping\n")  # a file of that name here wins
    result = run_cli("lerobot-resample", "experiment", "--config_path", "quick", cwd=tmp_path)
    assert result.returncode == 2 and "holds no settings" in result.stderr, result.stderr
    result = run_cli("lerobot-resample", "experiment", "--config_path=quik", cwd=tmp_path)
    assert result.returncode == 2 and "no such file (the package ships ablation," in result.stderr


@pytest.mark.skipif(
    __import__("torch").cuda.is_available(), reason="the refusal is for a machine without CUDA"
)
def test_policy_device_cuda_without_cuda_is_refused_not_run_on_the_cpu(
    demo_dataset, untrained_diffusion, tmp_path
):
    cfg, _ = demo_dataset
    env = ["--env.type=metaworld_state", "--env.task=pick-place-v3", "--env.episode_length=20"]
    policy = [f"--policy.path={untrained_diffusion}", "--policy.device=cuda"]
    for command in (
        ["eval", *policy, *env, "--eval.n_episodes=1", f"--output_dir={tmp_path / 'eval'}"],
        [
            "augment",
            f"--dataset.repo_id={cfg.dataset.repo_id}",
            f"--dataset.root={cfg.root}",
            *policy,
            *env,
            "--strategy=naive",
            "--output.repo_id=local/out",
            f"--output.root={tmp_path / 'out'}",
        ],
    ):
        result = run_cli("lerobot-resample", *command)
        assert result.returncode == 2 and "Traceback" not in result.stderr, result.stderr
        assert "--policy.device=cuda: this machine has no cuda device" in result.stderr
    assert not (tmp_path / "eval").exists() and not (tmp_path / "out").exists()
    # Negative control: the CPU, spelt the same way, runs.
    result = run_cli(
        "lerobot-resample",
        "eval",
        f"--policy.path={untrained_diffusion}",
        "--policy.device=cpu",
        *env,
        "--eval.n_episodes=1",
        f"--output_dir={tmp_path / 'eval'}",
    )
    assert result.returncode == 0, result.stderr[-3000:]


@pytest.mark.parametrize(
    "flag, message",
    [
        ("--policy.n_action_steps=0", "--policy.n_action_steps=0 must be in [1, 15]"),
        ("--policy.n_action_steps=100", "--policy.n_action_steps=100 must be in [1, 15]"),
        ("--policy.num_inference_steps=0", "--policy.num_inference_steps=0 must be in [1, 100]"),
    ],
)
def test_policy_step_counts_beyond_what_the_policy_runs_are_refused(
    untrained_diffusion, tmp_path, flag, message
):
    env = ["--env.type=metaworld_state", "--env.task=pick-place-v3", "--env.episode_length=10"]
    args = ["eval", f"--policy.path={untrained_diffusion}", *env, "--eval.n_episodes=1"]
    result = run_cli("lerobot-resample", *args, flag, f"--output_dir={tmp_path / 'eval'}")
    assert result.returncode == 2 and "Traceback" not in result.stderr, result.stderr
    assert message in result.stderr and not (tmp_path / "eval").exists()
    # Negative control: the largest action queue the policy has runs.
    ok = run_cli("lerobot-resample", *args, "--policy.n_action_steps=15", f"--output_dir={tmp_path / 'ok'}")
    assert ok.returncode == 0, ok.stderr[-3000:]


def test_mix_refuses_recovery_data_whose_features_share_names_but_not_shapes(demo_dataset, tmp_path):
    cfg, _ = demo_dataset
    other = tmp_path / "other"
    shutil.copytree(cfg.root, other)
    info = json.loads((other / "meta" / "info.json").read_text())
    info["features"]["observation.environment_state"]["shape"] = [18]
    (other / "meta" / "info.json").write_text(json.dumps(info))
    args = [
        f"--demos.repo_id={cfg.dataset.repo_id}",
        f"--demos.root={cfg.root}",
        f"--recovery.repo_id={cfg.dataset.repo_id}",
        f"--recovery.root={other}",
        "--output.repo_id=local/mixed",
        f"--output.root={tmp_path / 'mixed'}",
    ]
    result = run_cli("lerobot-resample", "mix", *args)
    assert result.returncode == 2 and "Traceback" not in result.stderr, result.stderr
    assert "observation.environment_state float32[35] vs float32[18]" in result.stderr
    assert sorted(p.name for p in tmp_path.iterdir()) == ["other"]  # no mix, no .partial.parts


def test_train_critic_refuses_a_cache_dir_that_is_a_file(demo_dataset, untrained_diffusion, tmp_path):
    cfg, _ = demo_dataset
    cache = tmp_path / "cache"
    cache.write_text("a file\n")
    result = run_cli(
        "lerobot-resample",
        "train-critic",
        f"--dataset.repo_id={cfg.dataset.repo_id}",
        f"--dataset.root={cfg.root}",
        f"--policy.path={untrained_diffusion}",
        f"--output_dir={tmp_path / 'critic'}",
        f"--cache_dir={cache}",
    )
    assert result.returncode == 2 and "Traceback" not in result.stderr, result.stderr
    assert f"--cache_dir={cache} is a file" in result.stderr
    assert cache.read_text() == "a file\n" and not (tmp_path / "critic").exists()


def test_a_candidate_count_that_cannot_fit_in_memory_is_refused_before_any_rollout(
    demo_dataset, untrained_diffusion, tmp_path
):
    cfg, _ = demo_dataset
    args = [
        "augment",
        f"--dataset.repo_id={cfg.dataset.repo_id}",
        f"--dataset.root={cfg.root}",
        f"--policy.path={untrained_diffusion}",
        "--strategy=random",
        "--output.repo_id=local/out",
        f"--output.root={tmp_path / 'out'}",
        "--env.type=metaworld_state",
        "--env.task=pick-place-v3",
        "--num_candidates=100000000",
        "--validity_checks=1",
    ]
    result = run_cli("lerobot-resample", *args)
    assert result.returncode == 2 and "Traceback" not in result.stderr, result.stderr
    assert "--num_candidates=100000000 x --horizon=32 needs about" in result.stderr
    assert "use --num_candidates=" in result.stderr and not (tmp_path / "out").exists()
    # Negative control: the default K on the same demos passes the memory check.
    from lerobot.datasets import LeRobotDatasetMetadata

    from lerobot_resample.configs.augment import AugmentConfig

    meta = LeRobotDatasetMetadata(cfg.dataset.repo_id, root=cfg.root)
    AugmentConfig(strategy="random")._check_candidate_memory(meta)
    with pytest.raises(Refusal, match="--num_candidates=100000000"):
        AugmentConfig(strategy="random", num_candidates=100_000_000)._check_candidate_memory(meta)


def test_a_path_flag_through_a_symlink_loop_or_to_nothing_is_refused_naming_it(
    demo_dataset, untrained_diffusion, tmp_path
):
    cfg, _ = demo_dataset
    loop, dangling = tmp_path / "loop", tmp_path / "dangling"
    (tmp_path / "other").symlink_to(loop)
    loop.symlink_to(tmp_path / "other")
    dangling.symlink_to(tmp_path / "nothing_here")
    demos = [f"--dataset.repo_id={cfg.dataset.repo_id}", f"--dataset.root={cfg.root}"]
    env = ["--env.type=metaworld_state", "--env.task=pick-place-v3"]
    commands = {
        "mix": [
            f"--demos.repo_id={cfg.dataset.repo_id}",
            f"--demos.root={cfg.root}",
            f"--recovery.repo_id={cfg.dataset.repo_id}",
            f"--recovery.root={cfg.root}",
            "--output.repo_id=local/o",
            f"--output.root={tmp_path / 'out'}",
        ],
        "eval": [f"--policy.path={untrained_diffusion}", *env, f"--output_dir={tmp_path / 'out'}"],
        "augment": [
            *demos,
            f"--policy.path={untrained_diffusion}",
            *env,
            "--strategy=naive",
            "--output.repo_id=local/o",
            f"--output.root={tmp_path / 'out'}",
        ],
        "train-critic": [
            *demos,
            f"--policy.path={untrained_diffusion}",
            f"--output_dir={tmp_path / 'out'}",
            f"--cache_dir={tmp_path / 'cache'}",
        ],
        "collect": [*env, "--dataset.repo_id=local/o", f"--dataset.root={tmp_path / 'out'}"],
    }
    cases = 0
    for command, args in commands.items():
        for i, arg in enumerate(args):
            flag, _, value = arg.partition("=")
            if not value.startswith("/"):
                continue
            for bad in (loop, dangling):
                cases += 1
                result = run_cli("lerobot-resample", command, *args[:i], f"{flag}={bad}", *args[i + 1 :])
                assert result.returncode == 2 and "Traceback" not in result.stderr, (
                    command,
                    flag,
                    result.stderr,
                )
                assert f"{flag}={bad}" in result.stderr and "symbolic link" in result.stderr, (command, flag)
    assert cases >= 20 and not (tmp_path / "out").exists() and not (tmp_path / "cache").exists()
