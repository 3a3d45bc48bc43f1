"""What `--config_path` names, checked before draccus reads it: a YAML or JSON file of settings, or
(for `experiment`) the name of a config the package ships. draccus would fail on a missing or
malformed file with a traceback after every import; here it is one line naming the flag."""

from pathlib import Path

import yaml
from lerobot.configs import parser

from .experiment import shipped_config, shipped_config_names


def with_shipped_config(args: list[str]) -> list[str]:
    """`--config_path=quick` (no such file here) means the experiment config the package ships."""
    path = parser.parse_arg("config_path", args)
    shipped = shipped_config(path) if path is not None and not Path(path).exists() else None
    if shipped is None:
        return args
    args = list(args)
    for index, arg in enumerate(args):
        if arg == f"--config_path={path}":
            args[index] = f"--config_path={shipped}"
        elif arg == "--config_path" and index + 1 < len(args) and args[index + 1] == path:
            args[index + 1] = str(shipped)
    return args


def config_file_problem(args: list[str]) -> str | None:
    """What is wrong with the `--config_path` file, if one is given (draccus would raise a
    traceback after the imports)."""
    path = parser.parse_arg("config_path", args)
    if path is None:
        return None
    if not Path(path).is_file():
        return f"--config_path={path}: no such file (the package ships {', '.join(shipped_config_names())})."
    try:
        content = yaml.safe_load(Path(path).read_text())
    except (yaml.YAMLError, UnicodeDecodeError) as err:
        return f"--config_path={path} is not valid YAML or JSON: {err}"
    if not isinstance(content, dict):
        return f"--config_path={path} holds no settings (a YAML or JSON mapping of flag names to values)."
    return None
