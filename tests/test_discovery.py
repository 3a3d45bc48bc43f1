import subprocess
import sys
import textwrap


def test_lerobot_discovers_plugin_types_without_flags():
    """What lerobot-train/lerobot-eval do at start-up, and nothing else, must register our types."""
    code = textwrap.dedent(
        """
        import sys
        from lerobot.envs.configs import EnvConfig
        from lerobot.utils.import_utils import register_third_party_plugins
        assert "lerobot_resample" not in sys.modules
        register_third_party_plugins()
        assert "lerobot_resample" in sys.modules
        cls = EnvConfig.get_choice_class("metaworld_state")
        print(cls.__module__, cls.__name__)
        """
    )
    result = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300)
    assert result.returncode == 0, result.stderr
    assert "lerobot_resample.envs.metaworld_state MetaworldStateEnvConfig" in result.stdout


def test_distribution_name_carries_a_lerobot_plugin_prefix():
    from importlib.metadata import distribution

    name = distribution("lerobot_policy_resample").metadata["Name"]
    assert name == "lerobot_policy_resample"  # imported verbatim by LeRobot: no hyphens
