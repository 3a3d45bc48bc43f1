import atexit
import contextlib
import functools
import io
import json
import logging
import os
import signal
import subprocess
import sys
import tempfile
import traceback
from pathlib import Path

import numpy as np

# Nothing in the suite may reach the Hub; LeRobot reads these at import time.
os.environ.setdefault("HF_HUB_OFFLINE", "1")
os.environ.setdefault("WANDB_MODE", "disabled")
os.environ.setdefault("MUJOCO_GL", "egl")  # offscreen rendering (pixel tests); MuJoCo reads it at import

import pytest  # noqa: E402

from lerobot_resample.experiment.stages import FORKED_SCRIPTS, STAGE_SETUP, stage_env  # noqa: E402
from lerobot_resample.utils.launcher import Launchers  # noqa: E402

VENV_BIN = Path(sys.executable).parent

# Fixtures that train a real policy (or run the micro experiment): every test that uses one,
# directly or through another fixture, is in the slow tier (`-m "not slow"` skips it).
SLOW_FIXTURES = {"tiny_diffusion", "tiny_critic", "micro_experiment", "pixel_chain", "libero_chain"}


# The files that take longest (docs/testing.md), longest first. pytest-xdist hands out whole files in
# collection order (`--dist=loadfile --no-loadscope-reorder`, as scripts/test.sh runs it), the next
# one to a worker as soon as it has two tests left: started first, the long files leave the short
# ones to even out the end (longest-first list scheduling), where by default xdist orders files by
# their number of tests. Within a file the slow tests come first, so that the two a worker has left
# when it takes another file are short ones.
LONGEST_FILES = (
    "test_libero.py",
    "test_ray.py",
    "test_augment.py",
    "test_experiment.py",
    "test_robustness.py",
    "test_pixels.py",
    "test_libero_triggers.py",
)


def pytest_collection_modifyitems(items):
    for item in items:
        if SLOW_FIXTURES & set(getattr(item, "fixturenames", ())):
            item.add_marker(pytest.mark.slow)
    rank = {name: i for i, name in enumerate(LONGEST_FILES)}
    # Stable: otherwise the order of the file.
    items.sort(
        key=lambda item: (rank.get(item.path.name, len(rank)), item.get_closest_marker("slow") is None)
    )


def run_cli(
    *args: str, cwd: Path | None = None, timeout: float = 600, env: dict | None = None, process: bool = False
) -> subprocess.CompletedProcess:
    """Run a console script for real and return what a subprocess would: exit code, stdout, stderr.

    `lerobot-resample` commands run in this process (`cli.main` with `sys.argv` set, as the console
    script calls it), which saves each call LeRobot's start-up; an error that is not a refusal ends
    the call with its traceback on stderr and exit code 1, as Python would. Where the process
    boundary is the behaviour (`process=True`) or for LeRobot's console scripts (`lerobot-train`,
    `lerobot-eval`, `lerobot-edit-dataset`), it runs in a process of its own forked from a launcher that has imported
    them, as experiment stages are (`utils/launcher.py`); with an `env` added to the environment
    (read at start-up: a `sitecustomize` on `PYTHONPATH`) or another program, as a fresh subprocess."""
    if args[0] == "lerobot-resample" and not process and env is None:
        return run_in_process(*args[1:], cwd=cwd)
    argv = [str(VENV_BIN / args[0]), *args[1:]]
    if args[0] in FORKED_SCRIPTS and env is None:
        return run_forked(argv, cwd, timeout)
    return subprocess.run(
        argv,
        capture_output=True,
        text=True,
        cwd=cwd,
        timeout=timeout,
        env={**os.environ, "HF_HUB_OFFLINE": "1", "WANDB_MODE": "disabled", **(env or {})},
    )


@functools.cache
def launchers() -> Launchers:
    """This test process's stage launchers (as many as calls at once), started on first use."""
    log = Path(tempfile.mkdtemp(prefix="launchers_")) / "launchers.log"
    started = Launchers(stage_env(None), log, FORKED_SCRIPTS, STAGE_SETUP)
    atexit.register(started.close)
    return started


def run_forked(argv: list[str], cwd: Path | None, timeout: float) -> subprocess.CompletedProcess:
    with tempfile.TemporaryDirectory() as streams:
        out, err = Path(streams) / "stdout", Path(streams) / "stderr"
        code, _, _ = launchers().run(argv, out, err, cwd=cwd, timeout=timeout)
        if code == -signal.SIGKILL:
            raise subprocess.TimeoutExpired(argv, timeout)
        return subprocess.CompletedProcess(argv, code, out.read_text(), err.read_text())


def run_in_process(*args: str, cwd: Path | None = None) -> subprocess.CompletedProcess:
    """`lerobot-resample <args>` through its entry point in this process; the process state it
    changes (argv, working directory, the root logger LeRobot's `init_logging` resets) is restored."""
    from lerobot_resample.scripts import cli

    out, err = io.StringIO(), io.StringIO()
    root = logging.getLogger()
    saved = (list(sys.argv), os.getcwd(), list(root.handlers), root.level)
    code = 0
    try:
        sys.argv = ["lerobot-resample", *args]
        if cwd is not None:
            os.chdir(cwd)
        with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
            try:
                cli.main()
            except SystemExit as ended:
                if isinstance(ended.code, str):
                    print(ended.code, file=sys.stderr)
                code = ended.code if isinstance(ended.code, int) else int(ended.code is not None)
            except Exception:
                traceback.print_exc()
                code = 1
    finally:
        sys.argv, cwd_before, handlers, level = saved
        os.chdir(cwd_before)
        root.handlers[:] = handlers
        root.setLevel(level)
    return subprocess.CompletedProcess(["lerobot-resample", *args], code, out.getvalue(), err.getvalue())


def collect_demos(root: Path, task: str, repo_id: str, episodes: int):
    """Noisy scripted Meta-World demos written by `collect` (seed 0, noise 0.1): its config and summary."""
    from lerobot_resample.configs.collect import CollectConfig, CollectDatasetConfig
    from lerobot_resample.envs import MetaworldStateEnvConfig
    from lerobot_resample.pipeline.collect import collect

    cfg = CollectConfig(
        env=MetaworldStateEnvConfig(task=task),
        dataset=CollectDatasetConfig(repo_id=repo_id, root=str(root), num_episodes=episodes),
        noise_std=0.1,
        seed=0,
    )
    return cfg, collect(cfg)


@pytest.fixture(scope="session")
def demo_dataset(tmp_path_factory):
    """A real 6-episode pick-place-v3 LeRobotDataset written by `collect`."""
    return collect_demos(
        tmp_path_factory.mktemp("demos") / "pick_place", "pick-place-v3", "local/pick_place", 6
    )


# `augment` on policies trained for a few steps: small K, H_e and H, validity without success (such a
# policy rarely succeeds), and a trigger on every allowed step.
FAST_AUGMENT = [
    "--num_candidates=3",
    "--validity_checks=3",
    "--exploratory_steps=4",
    "--horizon=8",
    "--require_success=false",
    "--trigger.threshold=-1",
    "--trigger.cooldown=20",
    "--trigger.max_triggers_per_episode=2",
]

# `lerobot-train` for two steps at batch 4: an image policy that exists, not one that works.
TWO_TRAINING_STEPS = [
    "--batch_size=4",
    "--steps=2",
    "--save_freq=2",
    "--log_freq=1",
    "--num_workers=0",
    "--wandb.enable=false",
    "--env_eval_freq=0",
]

SMALL_DIFFUSION = [
    "--policy.type=diffusion",
    "--policy.down_dims=[32,64,128]",
    "--policy.horizon=16",
    "--policy.n_action_steps=8",
    "--policy.noise_scheduler_type=DDIM",
    "--policy.num_inference_steps=3",
    "--policy.device=cpu",
    "--policy.push_to_hub=false",
]


def image_policy_and_critic(root: Path, repo_id: str, demos: Path) -> tuple[Path, Path]:
    """A small image diffusion policy (`lerobot-train`, two steps, no ImageNet download) and a coverage
    critic against it (`train-critic`, four steps) on the image demos at `demos`: their checkpoints."""
    from lerobot_resample.utils.paths import LAST_CHECKPOINT

    policy = image_policy(root, repo_id, demos)
    return policy, image_critic(root, repo_id, demos, policy, root / "critic") / LAST_CHECKPOINT


def image_policy(root: Path, repo_id: str, demos: Path) -> Path:
    """A small image diffusion policy (`lerobot-train`, two steps, no ImageNet download) on `demos`."""
    from lerobot_resample.utils.paths import LAST_CHECKPOINT

    policy_dir = root / "policy"
    result = run_cli(
        "lerobot-train",
        f"--dataset.repo_id={repo_id}",
        f"--dataset.root={demos}",
        *SMALL_DIFFUSION,
        "--policy.crop_shape=[56,56]",
        "--policy.pretrained_backbone_weights=null",
        *TWO_TRAINING_STEPS,
        f"--output_dir={policy_dir}",
    )
    assert result.returncode == 0, result.stderr[-3000:]
    return policy_dir / LAST_CHECKPOINT


def image_critic(root: Path, repo_id: str, demos: Path, policy: Path, output_dir: Path, *flags: str) -> Path:
    """A coverage critic against `policy` (`train-critic`, four steps, one episode held out) on
    `demos`: its `--output_dir`."""
    result = run_cli(
        "lerobot-resample",
        "train-critic",
        f"--dataset.repo_id={repo_id}",
        f"--dataset.root={demos}",
        f"--policy.path={policy}",
        f"--output_dir={output_dir}",
        "--steps=4",
        "--batch_size=32",
        "--holdout_episodes=1",
        "--critic.n_policy_samples=2",
        f"--cache_dir={root / 'cache'}",
        *flags,
    )
    assert result.returncode == 0, result.stderr[-3000:]
    return output_dir


def lerobot_train(dataset_cfg, output_dir, *flags, steps=6):
    return run_cli(
        "lerobot-train",
        f"--dataset.repo_id={dataset_cfg.repo_id}",
        f"--dataset.root={dataset_cfg.root}",
        *flags,
        "--batch_size=8",
        f"--steps={steps}",
        f"--save_freq={steps}",
        "--log_freq=3",
        "--num_workers=0",
        "--wandb.enable=false",
        "--env_eval_freq=0",
        f"--output_dir={output_dir}",
    )


@pytest.fixture(scope="session")
def tiny_diffusion(demo_dataset, tmp_path_factory):
    """A diffusion policy trained for a few steps by lerobot-train on the demo dataset."""
    cfg, _ = demo_dataset
    out = tmp_path_factory.mktemp("diffusion") / "train"
    result = lerobot_train(cfg.dataset, out, *SMALL_DIFFUSION)
    assert result.returncode == 0, result.stderr[-3000:]
    return out / "checkpoints" / "last" / "pretrained_model"


@pytest.fixture(scope="session")
def tiny_critic(demo_dataset, tiny_diffusion, tmp_path_factory):
    """A coverage critic trained for a few steps by `train-critic` against `tiny_diffusion`."""
    cfg, _ = demo_dataset
    out = tmp_path_factory.mktemp("critic") / "critic"
    result = run_cli(
        "lerobot-resample",
        "train-critic",
        f"--dataset.repo_id={cfg.dataset.repo_id}",
        f"--dataset.root={cfg.root}",
        f"--policy.path={tiny_diffusion}",
        f"--output_dir={out}",
        "--steps=10",
        "--batch_size=32",
        "--log_freq=5",
        "--holdout_episodes=2",
        "--critic.n_policy_samples=3",
        f"--cache_dir={out.parent / 'cache'}",
    )
    assert result.returncode == 0, result.stderr[-3000:]
    return out, result


def save_untrained_policy(cfg, repo_id: str, root: Path, out: Path) -> Path:
    """A checkpoint of the policy config `cfg` laid out as lerobot-train lays it out (config, weights,
    processors with the dataset's stats) but never trained: `make_policy` + `save_pretrained`, for
    tests where a policy need only load and run, so they stay in the fast tier."""
    import torch
    from lerobot.datasets import LeRobotDatasetMetadata
    from lerobot.policies.factory import make_policy, make_pre_post_processors

    meta = LeRobotDatasetMetadata(repo_id, root=root)
    torch.manual_seed(0)
    policy = make_policy(cfg, ds_meta=meta)
    preprocessor, postprocessor = make_pre_post_processors(cfg, dataset_stats=meta.stats)
    for part in (policy, preprocessor, postprocessor):
        part.save_pretrained(out)
    return out


@pytest.fixture(scope="session")
def untrained_diffusion(demo_dataset, tmp_path_factory):
    """An untrained small diffusion checkpoint of the demo dataset's features (`save_untrained_policy`)."""
    from lerobot.policies.diffusion.configuration_diffusion import DiffusionConfig

    policy = DiffusionConfig(
        down_dims=(32, 64, 128),
        horizon=16,
        n_action_steps=8,
        noise_scheduler_type="DDIM",
        num_inference_steps=3,
        device="cpu",
        push_to_hub=False,
    )
    cfg, _ = demo_dataset
    out = tmp_path_factory.mktemp("untrained") / "policy"
    return save_untrained_policy(policy, cfg.dataset.repo_id, cfg.root, out)


def edited_checkpoint(src: Path, dst: Path, edit) -> Path:
    """A copy of a policy checkpoint whose config.json went through `edit(config_dict)`."""
    dst.mkdir()
    for f in src.iterdir():
        (dst / f.name).write_bytes(f.read_bytes())
    config = json.loads((dst / "config.json").read_text())
    edit(config)
    (dst / "config.json").write_text(json.dumps(config))
    return dst


@pytest.fixture
def cameras_render_black(monkeypatch):
    """For LIBERO tests that read no image: robosuite's camera render returns a black frame of the
    size asked for instead of drawing the scene. LIBERO renders both cameras at every step and at the
    last two settle steps of a reset, 0.11-0.25 s of CPU each under llvmpipe: most of a step. The physics,
    the contacts and the robot state are untouched (the `libero` preset's trigger points, eta traces
    and final states on all ten LIBERO-Spatial tasks equal with and without); a test using it checks
    that its images are black (`no_image_drawn`)."""
    from robosuite.utils.binding_utils import MjSim

    def black(self, width=None, height=None, *, camera_name=None, depth=False, **_):
        assert not depth, "a depth render asked of cameras_render_black"
        return np.zeros((height, width, 3), np.uint8)

    monkeypatch.setattr(MjSim, "render", black)


def no_image_drawn(obs: dict) -> bool:
    """Every camera image of a LIBERO observation is black, as `cameras_render_black` renders them."""
    return not any(image.any() for image in obs["pixels"].values())
