"""The Python API: the commands' work as functions at the package's top, and the docs' example run."""

import subprocess
import sys
from pathlib import Path

import lerobot_resample as r
from lerobot_resample.utils.paths import parsing_command_line

EXAMPLE = Path(__file__).resolve().parents[1] / "examples" / "python" / "api_tour.py"


def test_the_commands_work_is_importable_from_the_package_top():
    from lerobot_resample.pipeline.augment import augment
    from lerobot_resample.pipeline.mix import mix

    assert r.augment is augment and r.mix is mix
    assert {"train_critic", "evaluate", "collect", "AugmentConfig", "DatasetRef", "InteractionConfig"} <= set(
        r.__all__
    )
    for name in r.__all__:
        assert getattr(r, name) is not None


def test_a_python_callers_path_is_kept_whatever_the_programs_command_line(monkeypatch):
    monkeypatch.setattr(sys, "argv", ["my_program.py", "--policy.path=/somewhere/else"])
    assert r.MixConfig(policy_path="/my/policy").policy_path == "/my/policy"
    assert r.AugmentConfig(policy_path="/my/policy", critic_path="/my/critic").critic_path == "/my/critic"
    # Negative control: under the command line's parse, the flag is what counts.
    with parsing_command_line():
        assert r.MixConfig(policy_path="/my/policy").policy_path == "/somewhere/else"


def test_the_docs_python_example_runs(untrained_diffusion, tmp_path):
    out = tmp_path / "tour"
    result = subprocess.run(
        [sys.executable, str(EXAMPLE), "--policy", str(untrained_diffusion), "--out", str(out)],
        capture_output=True,
        text=True,
        timeout=600,
        cwd=tmp_path,
        env={**__import__("os").environ, "HF_HUB_OFFLINE": "1"},
    )
    assert result.returncode == 0, result.stderr[-3000:]
    assert "stats of the policy" in result.stdout and "augment: 2 episodes" in result.stdout
    assert "eval: " in result.stdout
    for folder in ("demos", "more", "mix", "rollouts", "eval"):
        assert (out / folder).is_dir()
