"""`lerobot-resample <command> [--flags]`: one console script, LeRobot-style draccus flags.

LeRobot's `parser.wrap` parses `sys.argv[1:]`, so the command name is popped before dispatch.
"""

from __future__ import annotations

import importlib
import logging
import sys

from ..errors import Refusal

# command -> (module, wrapped entry point, one-line help)
COMMANDS = {
    "collect": (
        "lerobot_resample.scripts.collect",
        "collect_main",
        "scripted demonstrations -> LeRobotDataset",
    ),
    "check-env": (
        "lerobot_resample.scripts.check_env",
        "check_env_main",
        "verify exact snapshot/restore of an env",
    ),
    "train-critic": (
        "lerobot_resample.scripts.train_critic",
        "train_critic_main",
        "base-policy sample cache + coverage critic training + report",
    ),
    "triggers": (
        "lerobot_resample.scripts.triggers",
        "triggers_main",
        "where the trigger cues fire along a dataset's episodes (replayed in the env)",
    ),
    "augment": (
        "lerobot_resample.scripts.augment",
        "augment_main",
        "recovery episodes by exploratory sampling",
    ),
    "mix": (
        "lerobot_resample.scripts.mix",
        "mix_main",
        "demos + recovery episodes at a frame ratio -> one dataset",
    ),
    "experiment": (
        "lerobot_resample.scripts.experiment",
        "experiment_main",
        "the ablation (base/refine/naive/random/resample) from a config file, results + plots",
    ),
    "pool": (
        "lerobot_resample.scripts.pool",
        "pool_main",
        "paired comparisons pooled over several experiments' results JSONs",
    ),
    "eval": (
        "lerobot_resample.scripts.evaluate",
        "eval_main",
        "success rate on fixed seeds (Wilson CI) + visited state-actions",
    ),
}


# A nested config's own checks name its flags as `lerobot-train` spells them; under these commands
# the same config sits at another flag prefix.
NESTED_FLAG_PREFIXES = {"train-critic": ("--policy.", "--critic.")}


def _usage() -> str:
    lines = ["usage: lerobot-resample <command> [--flag=value ...]", "", "commands:"]
    lines += [f"  {name:<12} {help_}" for name, (_, _, help_) in COMMANDS.items()]
    lines += ["", "`lerobot-resample <command> --help` lists a command's flags."]
    return "\n".join(lines)


def main() -> None:
    if len(sys.argv) < 2 or sys.argv[1] in ("-h", "--help"):
        print(_usage())
        sys.exit(0 if len(sys.argv) >= 2 else 2)
    command = sys.argv.pop(1)
    # argparse names the program in the usage line after sys.argv[0].
    sys.argv[0] = f"lerobot-resample {command}"
    if command not in COMMANDS:
        print(f"lerobot-resample: unknown command {command!r}\n\n{_usage()}", file=sys.stderr)
        sys.exit(2)

    from draccus.utils import ParsingError
    from lerobot.utils.import_utils import register_third_party_plugins
    from lerobot.utils.utils import init_logging

    from ..configs.config_path import config_file_problem, with_shipped_config
    from ..datasets.fast_reads import use_fast_dataset_reads
    from ..utils.paths import parsing_command_line, type_beside_path_problem

    init_logging()
    register_third_party_plugins()
    use_fast_dataset_reads()
    if command == "experiment":
        sys.argv[1:] = with_shipped_config(sys.argv[1:])
    problem = config_file_problem(sys.argv[1:]) or type_beside_path_problem(sys.argv[1:])
    if command == "experiment":
        from ..configs.experiment import env_flag_problem

        problem = problem or env_flag_problem(sys.argv[1:])
    if problem:
        logging.error(problem)
        sys.exit(2)
    module_name, entry, _ = COMMANDS[command]
    try:
        with parsing_command_line():
            getattr(importlib.import_module(module_name), entry)()
    except ParsingError as err:
        # A config's own __post_init__ check (e.g. --env.task) reaches us wrapped by draccus; draccus's
        # own refusal of a flag has no cause. Anything else raised while parsing keeps its traceback.
        cause = _root_refusal(err)
        if cause is None and err.__cause__ is not None:
            raise
        message = str(cause) if cause is not None else _parse_problem(err)
        if command in NESTED_FLAG_PREFIXES:
            message = message.replace(*NESTED_FLAG_PREFIXES[command])
        logging.error(message)
        sys.exit(2)


def _parse_problem(err: BaseException) -> str:
    """draccus's refusal of the flags, in one line, with the fix for its most common case."""
    message = f"{err}"
    if "Expected a dict with a 'type' key" in message:
        message += (
            " (a --<name>.<field> flag of a config with types needs --<name>.type first, e.g. "
            "--env.type=metaworld_state)"
        )
    return message


def _root_refusal(err: BaseException) -> Refusal | None:
    while err.__cause__ is not None:
        err = err.__cause__
    return err if isinstance(err, Refusal) else None


if __name__ == "__main__":
    main()
