"""What `--help` and the messages tell a user: every flag of every command has a help line, the usage
line names the command, and every flag a command's messages suggest is one that command accepts."""

import ast
import dataclasses
import importlib
import inspect
import re
import shutil
import typing
from pathlib import Path

import pytest
from draccus.wrappers.docstring import get_attribute_docstring, get_preferred_help_text
from lerobot.configs.policies import PreTrainedConfig
from lerobot.envs.configs import EnvConfig

import lerobot_resample
from lerobot_resample.scripts.cli import COMMANDS

from .conftest import run_cli
from .test_package_shape import module_names

PACKAGE = Path(lerobot_resample.__file__).parent
OUR_MODULES = ("lerobot_resample", "lerobot_policy_resample")
MODULES = module_names()
FLAG = re.compile(r"(?<![\w-])--([a-z_][a-z0-9_]*(?:\.[a-z_][a-z0-9_]*)*)")


def config_class(command: str) -> type:
    module, entry, _ = COMMANDS[command]
    main = inspect.unwrap(getattr(importlib.import_module(module), entry))
    return typing.get_type_hints(main)["cfg"]


def is_ours(cls) -> bool:
    return isinstance(cls, type) and cls.__module__.startswith(OUR_MODULES)


def field_types(cls: type) -> dict[str, object]:
    hints = typing.get_type_hints(cls)
    return {f.name: hints[f.name] for f in dataclasses.fields(cls)}


def choice_classes(base: type) -> list[type]:
    """The registered choices (env types, policy types) this package defines."""
    return [c for c in base.get_known_choices().values() if is_ours(c)]


def own_flags(cls: type, prefix: str = "") -> list[tuple[type, str, str]]:
    """(defining class, field, flag) for every field this package declares, nested configs included;
    a choice field (an env or policy config) walks the choices this package registers."""
    rows = []
    for name, kind in field_types(cls).items():
        owner = next(c for c in cls.__mro__ if name in getattr(c, "__annotations__", {}))
        if is_ours(owner):
            rows.append((owner, name, f"{prefix}{name}"))
        for choice_base in (EnvConfig, PreTrainedConfig):
            if isinstance(kind, type) and issubclass(kind, choice_base):
                for choice in choice_classes(choice_base):
                    rows += own_flags(choice, f"{prefix}{name}.")
                break
        else:
            if dataclasses.is_dataclass(kind) and is_ours(kind):
                rows += own_flags(kind, f"{prefix}{name}.")
    return rows


def accepted_flags(command: str) -> tuple[set[str], tuple[str, ...]]:
    """The flags `command` takes, and the prefixes under which any flag is taken (env and policy
    configs are LeRobot's choice types: `--env.<anything its type has>`)."""
    cls = config_class(command)
    flags, prefixes = {"config_path", "help"}, []

    def walk(c: type, prefix: str) -> None:
        for name, kind in field_types(c).items():
            flags.add(prefix + name)
            if isinstance(kind, type) and issubclass(kind, (EnvConfig, PreTrainedConfig)):
                prefixes.append(f"{prefix}{name}.")
            elif dataclasses.is_dataclass(kind):
                walk(kind, f"{prefix}{name}.")

    walk(cls, "")
    for path_flag in getattr(cls, "PATH_FLAGS", {}):
        flags.add(f"{path_flag}.path")
        prefixes.append(f"{path_flag}.")
    return flags, tuple(prefixes)


def message_strings(path: Path) -> list[str]:
    """The string constants of a module (f-strings' literal parts joined), docstrings and the elements
    of list literals excluded."""
    tree = ast.parse(path.read_text())
    docstrings = {
        id(node.body[0].value)
        for node in ast.walk(tree)
        if isinstance(node, ast.Module | ast.ClassDef | ast.FunctionDef)
        and node.body
        and isinstance(node.body[0], ast.Expr)
    }
    # Elements of a list literal are argument lists of other commands (the experiment's stage flags).
    argument_lists = {id(e) for node in ast.walk(tree) if isinstance(node, ast.List) for e in node.elts}
    strings = []
    for node in ast.walk(tree):
        if id(node) in argument_lists:
            continue
        if isinstance(node, ast.JoinedStr):
            strings.append("".join(v.value for v in node.values if isinstance(v, ast.Constant)))
        elif isinstance(node, ast.Constant) and isinstance(node.value, str) and id(node) not in docstrings:
            strings.append(node.value)
    return strings


def command_modules(command: str) -> list[Path]:
    """The modules that speak for `command` alone: its script, its config module and its pipeline
    module. (The shared refusal helpers take the flags they name as arguments;
    `test_mix_on_an_existing_output...` checks one of them end to end.)"""
    script = COMMANDS[command][0]
    own = [script, *(script.replace(".scripts.", f".{folder}.") for folder in ("configs", "pipeline"))]
    return [MODULES[m] for m in own if m in MODULES]


OTHER_TOOLS = re.compile(r"lerobot-(train|eval|record|edit-dataset)|lerobot-resample [a-z-]+")


@pytest.mark.parametrize("command", list(COMMANDS))
def test_every_flag_has_help_text(command):
    missing = [
        f"--{flag} ({owner.__name__}.{name})"
        for owner, name, flag in own_flags(config_class(command))
        if not get_preferred_help_text(get_attribute_docstring(owner, name))
    ]
    assert missing == [], f"flags of `{command}` without a help line (add a comment above the field)"


@pytest.mark.parametrize("command", list(COMMANDS))
def test_hints_name_flags_the_command_accepts(command):
    flags, prefixes = accepted_flags(command)
    foreign = sorted(
        {
            f"--{flag}"
            for path in command_modules(command)
            for text in message_strings(path)
            if not OTHER_TOOLS.search(text)
            for flag in FLAG.findall(text)
            if flag not in flags and not flag.startswith(prefixes)
        }
    )
    assert foreign == [], f"`{command}`'s messages name flags it does not accept"


def test_hint_check_finds_a_foreign_flag_negative_control():
    flags, prefixes = accepted_flags("mix")
    text = "--output.root already holds a dataset: pass --resume=true or --overwrite=true."
    found = [f for f in FLAG.findall(text) if f not in flags and not f.startswith(prefixes)]
    assert found == ["resume"]


def test_help_check_finds_a_field_without_comment_negative_control():
    @dataclasses.dataclass
    class Bare:
        documented: int = 0  # says what it does
        bare: int = 0

    assert get_preferred_help_text(get_attribute_docstring(Bare, "documented"))
    assert not get_preferred_help_text(get_attribute_docstring(Bare, "bare"))


def test_usage_line_names_the_command():
    out = run_cli("lerobot-resample", "mix", "--help").stdout
    assert out.startswith("usage: lerobot-resample mix ")
    assert re.search(r"--ratio float\s+Fraction of the mix's frames", out)


def test_mix_on_an_existing_output_suggests_only_flags_mix_takes(demo_dataset, tmp_path):
    """`mix` has no `--resume`: the refusal of an existing output must not suggest one."""
    cfg, _ = demo_dataset
    demos_root, demos_repo = cfg.dataset.root, cfg.dataset.repo_id
    existing = tmp_path / "existing"
    shutil.copytree(demos_root, existing)
    out = run_cli(
        "lerobot-resample",
        "mix",
        f"--demos.repo_id={demos_repo}",
        f"--demos.root={demos_root}",
        f"--recovery.repo_id={demos_repo}",
        f"--recovery.root={demos_root}",
        "--output.repo_id=local/existing",
        f"--output.root={existing}",
    )
    assert out.returncode == 2
    flags, prefixes = accepted_flags("mix")
    named = FLAG.findall(out.stderr)
    assert named and all(f in flags or f.startswith(prefixes) for f in named), out.stderr


WHAT_IS_IMPORTED = (
    "import sys, runpy\n"
    "sys.argv = ['lerobot-resample', *sys.argv[1:]]\n"
    "try:\n"
    "    runpy.run_module('lerobot_resample.scripts.cli', run_name='__main__')\n"
    "except SystemExit:\n"
    "    pass\n"
    "print('IMPORTED', 'torch' in sys.modules, 'lerobot' in sys.modules)\n"
)


@pytest.mark.parametrize("args", [["--help"], [], ["no-such-command"]], ids=["help", "no-args", "unknown"])
def test_the_top_level_usage_imports_neither_torch_nor_lerobot(args):
    """`lerobot-resample --help` answers without LeRobot's start-up: it lists the commands; only a
    command's own flags need its config (the negative control below imports them)."""
    result = run_cli("python", "-c", WHAT_IS_IMPORTED, *args)
    assert "IMPORTED False False" in result.stdout, result.stderr[-2000:]
    assert "usage: lerobot-resample" in result.stdout + result.stderr


def test_registering_the_lerobot_types_makes_the_plugin_types_choices():
    """In a fresh interpreter: `import lerobot_resample` registers nothing, then
    `register_lerobot_types()` (what LeRobot's plugin discovery, the CLI and the API call) makes
    `metaworld_state` an env type and `coverage_critic` a policy type. The same probe sees torch and
    LeRobot once they are imported (the negative control of the usage test above)."""
    script = (
        "import sys\n"
        "import lerobot_resample\n"
        "print('BARE', 'torch' in sys.modules, 'lerobot' in sys.modules)\n"
        "from lerobot.configs.policies import PreTrainedConfig\n"
        "from lerobot.envs.configs import EnvConfig\n"
        "known = lambda: ('metaworld_state' in EnvConfig.get_known_choices(),"
        " 'coverage_critic' in PreTrainedConfig.get_known_choices())\n"
        "print('BEFORE', *known(), 'torch' in sys.modules, 'lerobot' in sys.modules)\n"
        "lerobot_resample.register_lerobot_types()\n"
        "print('AFTER', *known())\n"
    )
    result = run_cli("python", "-c", script)
    assert "BARE False False" in result.stdout, result.stderr[-2000:]
    assert "BEFORE False False True True" in result.stdout and "AFTER True True" in result.stdout, (
        result.stderr[-2000:]
    )
