"""`augment` and `eval` on a real local Ray instance with 2 workers: the in-process result, byte for
byte, whatever the workers do (one killed mid-rollout, the driver killed, a worker that raises).

Float results depend on torch's thread count (a reduction split over 2 threads rounds otherwise
than over 1), so the in-process references run with one thread, as each worker does
(`--ray.torch_threads=1`), in this process (`one_torch_thread`)."""

import contextlib
import json
import os
import signal
import subprocess
import sys
import time

import numpy as np
import psutil
import pytest
import torch

from lerobot_resample.configs.experiment import ExperimentConfig
from lerobot_resample.datasets.outputs import AUGMENT_SIDECAR
from lerobot_resample.distributed.config import RAY_PIP, RayConfig
from lerobot_resample.distributed.pool import WorkerFailed
from lerobot_resample.envs import MetaworldStateEnvConfig
from lerobot_resample.evaluation.rollouts import INFO, load_rollouts
from lerobot_resample.experiment.plan import Plan
from lerobot_resample.pipeline.augment import augment, load_context, work_dir

from .conftest import VENV_BIN, run_cli
from .test_augment import _config, augment_args

# Five source rollouts at most, of which the frame budget keeps a prefix (it is hit part-way).
ROLLOUTS = ["--n_episodes=5", "--max_frames=250"]
RAY2 = ["--ray.num_workers=2"]

# Not a speed check: a run that takes this long has hung (a slow machine only waits longer for
# the events the tests wait on, which end each wait).
HANG_GUARD_S = 1800


@contextlib.contextmanager
def one_torch_thread():
    """The in-process references' torch threads: the workers' one."""
    before = torch.get_num_threads()
    torch.set_num_threads(1)
    try:
        yield
    finally:
        torch.set_num_threads(before)


def data_files(root):
    return {p.relative_to(root): p.read_bytes() for p in sorted((root / "data").rglob("*.parquet"))}


def provenance(root):
    return json.loads((root / "meta" / AUGMENT_SIDECAR).read_text())["episodes"]


def assert_same_dataset(got, want):
    assert data_files(got) == data_files(want) and data_files(want)
    assert provenance(got) == provenance(want)


@pytest.fixture(scope="module")
def in_process(demo_dataset, tiny_diffusion, tiny_critic, tmp_path_factory):
    """The reference: `augment` in one process (no Ray), stopped by its frame budget."""
    cfg, _ = demo_dataset
    critic = tiny_critic[0] / "checkpoints" / "last" / "pretrained_model"
    out = tmp_path_factory.mktemp("ray") / "in_process"
    args = augment_args(cfg, tiny_diffusion, critic, out, *ROLLOUTS)
    with one_torch_thread():
        result = run_cli("lerobot-resample", *args, timeout=HANG_GUARD_S)
    assert result.returncode == 0, result.stderr[-3000:]
    summary = json.loads((out / "meta" / AUGMENT_SIDECAR).read_text())["summary"]
    assert 2 <= summary["rollouts"] < 5  # the budget, not --n_episodes, ended the run
    return out, critic


# No frame budget: every rollout is needed, so the one a killed worker was running must be rerun.
ALL_ROLLOUTS = ["--n_episodes=3"]


@pytest.fixture(scope="module")
def in_process_unbudgeted(demo_dataset, tiny_diffusion, in_process, tmp_path_factory):
    """The reference for a run that needs all its rollouts: `augment` in one process, no budget."""
    cfg, _ = demo_dataset
    out = tmp_path_factory.mktemp("ray") / "in_process_all"
    with one_torch_thread():
        result = run_cli(
            "lerobot-resample",
            *augment_args(cfg, tiny_diffusion, in_process[1], out, *ALL_ROLLOUTS),
            timeout=HANG_GUARD_S,
        )
    assert result.returncode == 0, result.stderr[-3000:]
    return out


def ray_augment_args(demo_dataset, tiny_diffusion, in_process, out, *extra):
    cfg, _ = demo_dataset
    return augment_args(cfg, tiny_diffusion, in_process[1], out, *ROLLOUTS, *RAY2, *extra)


def test_ray_augment_writes_the_in_process_data_byte_for_byte(
    demo_dataset, tiny_diffusion, in_process, tmp_path
):
    out = tmp_path / "ray"
    result = run_cli(
        "lerobot-resample",
        *ray_augment_args(demo_dataset, tiny_diffusion, in_process, out),
        process=True,
        timeout=HANG_GUARD_S,
    )
    assert result.returncode == 0, result.stderr[-3000:]
    assert_same_dataset(out, in_process[0])


def _pool_workers_running():
    """Pids of Ray worker processes in the middle of a `PoolWorker.run` call (a rollout)."""
    pids = []
    for proc in psutil.process_iter(["pid", "cmdline"]):
        if " ".join(proc.info["cmdline"] or []).startswith("ray::PoolWorker.run"):
            pids.append(proc.info["pid"])
    return pids


def _popen(args):
    return subprocess.Popen(
        [str(VENV_BIN / "lerobot-resample"), *args],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
        text=True,
        env={**os.environ, "HF_HUB_OFFLINE": "1"},
    )


def _wait_for(condition, what, proc=None):
    """Poll until `condition` holds; a run `proc` that ends first fails the test (what it waited for
    never happened), so no wait depends on how fast the machine is."""
    deadline = time.monotonic() + HANG_GUARD_S
    while not (found := condition()):
        assert proc is None or proc.poll() is None, f"the run ended before {what}"
        assert time.monotonic() < deadline, f"hung: no {what} in {HANG_GUARD_S} s"
        time.sleep(0.05)
    return found


def test_a_worker_killed_mid_rollout_has_it_rerun_and_loses_or_duplicates_nothing(
    demo_dataset, tiny_diffusion, in_process, in_process_unbudgeted, tmp_path
):
    """Without a frame budget, so that the killed worker's rollout is one the run needs (with one,
    the driver may already hold the rollouts it needs and drop the one the kill hit)."""
    cfg, _ = demo_dataset
    out = tmp_path / "ray_killed"
    proc = _popen(augment_args(cfg, tiny_diffusion, in_process[1], out, *ALL_ROLLOUTS, *RAY2))
    _wait_for(lambda: list(work_dir(out).glob("rollout_*.npz")), "a first finished rollout", proc)
    victim = _wait_for(_pool_workers_running, "a worker in a rollout", proc)[0]
    os.kill(victim, signal.SIGKILL)
    _, stderr = proc.communicate(timeout=HANG_GUARD_S)
    assert proc.returncode == 0, stderr[-3000:]
    assert f"Ray worker (pid {victim}) died during source rollout" in stderr
    assert_same_dataset(out, in_process_unbudgeted)


def test_kill_9_of_the_ray_driver_then_rerun_continues_from_the_journal(
    demo_dataset, tiny_diffusion, in_process, tmp_path
):
    out = tmp_path / "ray_resumed"
    args = ray_augment_args(demo_dataset, tiny_diffusion, in_process, out)
    proc = _popen(args)
    _wait_for(lambda: list(work_dir(out).glob("rollout_*.npz")), "a first finished rollout", proc)
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    assert not out.exists()  # nothing that looks like a finished dataset
    # The driver's local Ray instance goes with it: no worker is left running rollouts.
    _wait_for(lambda: not _pool_workers_running(), "exit of the orphaned workers")

    result = run_cli("lerobot-resample", *args, process=True, timeout=HANG_GUARD_S)
    assert result.returncode == 0, result.stderr[-3000:]
    assert "Continuing an interrupted run" in result.stderr
    assert_same_dataset(out, in_process[0])


def test_a_worker_that_raises_stops_the_run_with_its_error(
    demo_dataset, tiny_diffusion, in_process, tmp_path
):
    """A bad policy file on the workers' side: the driver loaded it, the workers cannot."""
    cfg, _ = demo_dataset
    policy = tmp_path / "policy"
    policy.symlink_to(tiny_diffusion, target_is_directory=True)
    env = MetaworldStateEnvConfig(task="pick-place-v3", episode_length=60)
    aug = _config(cfg, policy, in_process[1], tmp_path / "out", env)
    aug.n_episodes, aug.ray = 3, RayConfig(num_workers=2)
    ctx = load_context(aug, aug.validate())
    policy.unlink()
    policy.mkdir()
    (policy / "config.json").write_text("{not json")
    with pytest.raises(WorkerFailed, match="A Ray worker could not set up: ") as err:
        augment(aug, ctx)
    assert "config.json" in str(err.value) or "JSON" in str(err.value)
    # Not a refusal: a bug keeps its traceback, the worker's own among it (Ray's error, chained).
    assert err.value.__cause__ is not None and "PoolWorker.setup" in str(err.value.__cause__)
    assert not (tmp_path / "out").exists()


def test_ray_eval_gives_the_in_process_outcomes_and_rollouts(tiny_diffusion, tmp_path):
    flags = [
        f"--policy.path={tiny_diffusion}",
        "--env.type=metaworld_state",
        "--env.task=pick-place-v3",
        "--env.episode_length=30",
        "--eval.n_episodes=5",  # batches of 2, 2 and 1
        "--eval.batch_size=2",
    ]
    runs = {}
    for name, extra, threads in [("here", [], one_torch_thread()), ("ray", RAY2, contextlib.nullcontext())]:
        with threads:
            result = run_cli(
                "lerobot-resample",
                "eval",
                *flags,
                *extra,
                f"--output_dir={tmp_path / name}",
                timeout=HANG_GUARD_S,
            )
        assert result.returncode == 0, result.stderr[-3000:]
        runs[name] = (json.loads((tmp_path / name / INFO).read_text()), load_rollouts(tmp_path / name))
    (info, rollouts), (ray_info, ray_rollouts) = runs["here"], runs["ray"]
    assert ray_info["per_episode"] == info["per_episode"] and len(info["per_episode"]) == 5
    assert ray_rollouts.keys() == rollouts.keys()
    for key in rollouts:
        np.testing.assert_array_equal(ray_rollouts[key], rollouts[key])


# Refusals, before any work and without starting Ray.


@pytest.mark.parametrize(
    "flags, message",
    [
        (["--ray.num_workers=-1"], "--ray.num_workers must be >= 0"),
        (["--ray.num_workers=1", "--ray.torch_threads=0"], "--ray.torch_threads must be >= 1"),
        (["--ray.address=auto"], "--ray.address needs --ray.num_workers >= 1"),
        (["--ray.num_workers=2", "--ray.address=127.0.0.1:1"], "--ray.address=127.0.0.1:1: nothing answers"),
        (["--ray.num_workers=2", "--ray.address=headnode"], "is not `<host>:<port>`"),
    ],
)
def test_bad_ray_settings_are_refused_naming_the_flag(flags, message, tmp_path):
    result = run_cli(
        "lerobot-resample",
        "eval",
        f"--policy.path={tmp_path / 'no_policy'}",
        *flags,
        f"--output_dir={tmp_path / 'eval'}",
        timeout=HANG_GUARD_S,
    )
    assert result.returncode == 2 and message in result.stderr, result.stderr[-2000:]
    assert not (tmp_path / "eval").exists()


def test_workers_without_ray_installed_are_refused_with_the_pip_line(monkeypatch):
    RayConfig(num_workers=2).validate()  # installed here: accepted
    monkeypatch.setitem(sys.modules, "ray", None)  # as if it were not installed
    with pytest.raises(ValueError, match="needs Ray, which is not installed") as err:
        RayConfig(num_workers=2).validate()
    assert RAY_PIP in str(err.value)
    RayConfig(num_workers=0).validate()  # the in-process path never needs it


def test_the_experiment_passes_ray_to_augment_and_eval_without_changing_their_stage_keys(tmp_path):
    plans = {}
    for n in (0, 2):
        cfg = ExperimentConfig(name="ray", output_dir=str(tmp_path), ray=RayConfig(num_workers=n))
        cfg.validate()
        plans[n] = Plan(cfg)
    stages = {
        n: [
            plan.augment_stage("pick-place-v3", 0, "resample"),
            plan.eval_stage("pick-place-v3", 0, "resample", "pick-place-v3/seed0/finetune_resample"),
        ]
        for n, plan in plans.items()
    }
    for local, ray in zip(stages[0], stages[2], strict=True):
        assert local.argv == ray.argv and local.run_flags == []  # the same stage keys
        assert ray.run_flags == ["--ray.num_workers=2", "--ray.torch_threads=1"]


def test_the_in_process_path_never_imports_ray():
    code = (
        "import sys\n"
        "import lerobot_resample.scripts.cli, lerobot_resample.scripts.augment, lerobot_resample.scripts.evaluate\n"
        "import lerobot_resample.experiment.runner\n"
        "assert 'ray' not in sys.modules, 'ray was imported'\n"
    )
    result = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert result.returncode == 0, result.stderr[-2000:]


@pytest.mark.skipif(torch.cuda.is_available(), reason="the refusal needs a machine without a GPU")
def test_more_gpus_than_the_cluster_has_are_refused_before_any_episode(tiny_diffusion, tmp_path):
    result = run_cli(
        "lerobot-resample",
        "eval",
        f"--policy.path={tiny_diffusion}",
        "--env.type=metaworld_state",
        "--env.task=pick-place-v3",
        "--ray.num_workers=1",
        "--ray.gpus_per_worker=1",
        f"--output_dir={tmp_path / 'eval'}",
        process=True,  # it asks a real Ray cluster
        timeout=HANG_GUARD_S,
    )
    assert result.returncode == 2, result.stderr[-2000:]
    assert "--ray.gpus_per_worker=1 needs 1 GPUs; the Ray cluster has 0" in result.stderr
    assert not (tmp_path / "eval").exists()
