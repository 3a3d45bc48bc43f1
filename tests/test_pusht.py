"""PushT (gym_pusht, pymunk) branching: exact through a rebuilt space, pixels included."""

import re
from dataclasses import dataclass

import pytest
from lerobot.envs.configs import EnvConfig, LiberoEnv, PushtEnv

from lerobot_resample.branching import register_branching_backend
from lerobot_resample.branching.exactness import check_env
from lerobot_resample.branching.pusht import BODY_FIELDS, PushTBackend, _layers
from lerobot_resample.configs.check_env import CheckEnvConfig
from lerobot_resample.envs import SIMULATOR_PACKAGES

from .conftest import run_cli


def test_check_env_on_pusht_pixels_is_bitwise_and_the_render_matches():
    result = run_cli(
        "lerobot-resample",
        "check-env",
        "--env.type=pusht",
        "--env.obs_type=pixels_agent_pos",
        "--env.observation_height=96",
        "--env.observation_width=96",
        "--n_branch_points=5",
    )
    assert result.returncode == 0, result.stderr[-3000:]
    # Observations include the 96x96 render: every replayed frame equals the original pixel for pixel.
    assert "bitwise identical" in result.stdout and "max |obs diff| 0" in result.stdout


@EnvConfig.register_subclass("test_pusht_live_space")
@dataclass
class LiveSpacePushtConfig(PushtEnv):
    @property
    def package_name(self) -> str:
        return "gym_pusht"


@register_branching_backend("test_pusht_live_space")
class LiveSpaceBackend(PushTBackend):
    """Negative control: writes the bodies back into the live space instead of a rebuilt one,
    so the space's contact cache from wherever the env went in between stays."""

    def restore(self, env, state):
        layers = _layers(env)
        for name, values in state.bodies.items():
            body = getattr(layers[-1], name)
            for field, value in zip(BODY_FIELDS, values, strict=True):
                setattr(body, field, value)
        for layer, attributes in zip(layers, state.attributes, strict=True):
            vars(layer).update(attributes)


def test_check_env_catches_a_restore_into_the_live_pymunk_space():
    report = check_env(
        CheckEnvConfig(env=LiveSpacePushtConfig(obs_type="environment_state_agent_pos"), n_branch_points=10)
    )
    assert not report.exact and report.max_abs_obs_diff > 1.0


def test_missing_simulator_package_names_the_extra_to_install(monkeypatch):
    # Every simulator is installed with the test extra: point LIBERO's entry at a module that is not.
    monkeypatch.setitem(SIMULATOR_PACKAGES, "libero", ("libero_not_installed", "libero-offline"))
    with pytest.raises(
        ValueError, match=re.escape("--env.type=libero needs the `libero_not_installed` package")
    ) as refused:
        CheckEnvConfig(env=LiberoEnv()).validate()
    assert "pip install 'lerobot_policy_resample[libero-offline]'" in str(refused.value)
