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


def test_the_wheel_ships_the_experiment_configs_the_docs_run_by_name_its_license_and_types(tmp_path):
    """`--config_path=quick` must work from a pip install, not only from a checkout."""
    import zipfile
    from pathlib import Path

    from lerobot_resample.configs.experiment import shipped_config_names

    root = Path(__file__).resolve().parent.parent
    files = subprocess.run(
        ["git", "ls-files", "-co", "--exclude-standard"], cwd=root, capture_output=True, text=True, check=True
    ).stdout.split()
    source = tmp_path / "source"  # the build writes build/ and *.egg-info beside the sources
    for name in files:
        if (root / name).is_file():
            (source / name).parent.mkdir(parents=True, exist_ok=True)
            (source / name).write_bytes((root / name).read_bytes())
    subprocess.run(
        [
            sys.executable,
            "-m",
            "pip",
            "wheel",
            str(source),
            "--no-deps",
            "--no-build-isolation",
            "-q",
            "-w",
            str(tmp_path / "wheel"),
        ],
        check=True,
        capture_output=True,
        timeout=300,
    )
    (wheel,) = (tmp_path / "wheel").glob("*.whl")
    shipped = {Path(n).stem for n in zipfile.ZipFile(wheel).namelist() if n.endswith(".yaml")}
    assert shipped == set(shipped_config_names()) >= {"quick", "ablation", "protocol_push10k"}
    names = zipfile.ZipFile(wheel).namelist()
    assert "lerobot_resample/py.typed" in names
    assert any(n.endswith(".dist-info/licenses/LICENSE") for n in names)
