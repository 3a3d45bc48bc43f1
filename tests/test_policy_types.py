"""The policy-type table (`policies/support.py`): a row for every type LeRobot ships, and a type that
cannot run refused by each command that rolls a policy out, before any work."""

import json

import pytest
from lerobot.configs.policies import PreTrainedConfig

from lerobot_resample.errors import Refusal
from lerobot_resample.policies.support import INSTEAD, POLICY_SUPPORT, check_rollout_support
from lerobot_resample.utils.inputs import CRITIC_TYPE

from .conftest import run_cli

REFUSED = sorted(t for t, s in POLICY_SUPPORT.items() if not s.runs)


def test_the_table_has_a_row_for_every_policy_type_lerobot_registers():
    import lerobot.policies  # noqa: F401 (registers every type LeRobot ships)

    assert set(POLICY_SUPPORT) == set(PreTrainedConfig.get_known_choices()) - {CRITIC_TYPE}
    assert {"diffusion", "act", "tdmpc", "vqbet", "smolvla"} == {
        t for t, s in POLICY_SUPPORT.items() if s.runs
    }


def checkpoint_of_type(folder, policy_type):
    folder.mkdir(parents=True)
    (folder / "config.json").write_text(json.dumps({"type": policy_type}))
    return folder


@pytest.mark.parametrize("policy_type", REFUSED)
def test_a_type_that_cannot_run_is_refused_from_its_config_type_alone(tmp_path, policy_type):
    path = checkpoint_of_type(tmp_path / policy_type, policy_type)
    with pytest.raises(Refusal, match=f"--policy.path={path} is a {policy_type} policy: .*; {INSTEAD}"):
        check_rollout_support(path, "--policy.path")


def test_a_type_that_runs_and_a_missing_config_pass_on_to_the_checkpoint_checks(tmp_path):
    check_rollout_support(
        checkpoint_of_type(tmp_path / "d", "diffusion"), "--policy.path"
    )  # negative control
    check_rollout_support(tmp_path / "nothing", "--policy.path")  # check_checkpoint refuses it


@pytest.mark.parametrize("command", ["augment", "train-critic", "eval"])
def test_each_rollout_command_refuses_pi0_before_any_work(demo_dataset, tmp_path, command):
    cfg, _ = demo_dataset
    policy = checkpoint_of_type(tmp_path / "pi0", "pi0")
    dataset = [f"--dataset.repo_id={cfg.dataset.repo_id}", f"--dataset.root={cfg.dataset.root}"]
    flags = {
        "augment": [
            *dataset,
            "--output.repo_id=local/out",
            f"--output.root={tmp_path / 'out'}",
            "--strategy=naive",
        ],
        "train-critic": [*dataset, f"--output_dir={tmp_path / 'out'}"],
        "eval": [
            "--env.type=metaworld_state",
            "--env.task=pick-place-v3",
            f"--output_dir={tmp_path / 'out'}",
        ],
    }[command]
    result = run_cli("lerobot-resample", command, f"--policy.path={policy}", *flags)
    assert result.returncode == 2 and "Traceback" not in result.stderr, result.stderr[-2000:]
    assert "is a pi0 policy" in result.stderr and "google/paligemma-3b-pt-224" in result.stderr
    assert not (tmp_path / "out").exists()
