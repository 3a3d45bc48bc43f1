"""Every flag of every command against generated bad values: each is refused before any work, as our
own `Refusal` naming the flag, and nothing is written.

The flags are read from the commands' config dataclasses (nested ones included), so a new flag joins
the table by itself; one for which no generated value is wrong must be listed in `ANY_VALUE_IS_FINE`
with the reason. Per type: ints get -1; floats NaN, inf and -1 (where a negative value means
nothing); enum-like strings an unknown value; repo ids and names path escapes; output folders an
input. A config's nested dataclasses are rebuilt with the bad value, so checks in `__post_init__`
count as well as those in `validate()`. In process, fast tier: no model is loaded (the
`--policy.path` check comes after every flag check, and the baseline configs stop there).
"""

from __future__ import annotations

import copy
import dataclasses
import math
import re
import typing
from pathlib import Path

import pytest
import torch
from lerobot.configs import PreTrainedConfig
from lerobot.envs.configs import EnvConfig

from lerobot_resample.configs.augment import AugmentConfig, MixOptions
from lerobot_resample.configs.collect import CollectConfig, CollectDatasetConfig
from lerobot_resample.configs.evaluate import EvalConfig
from lerobot_resample.configs.experiment import ExperimentConfig, Variant
from lerobot_resample.configs.mix import MixConfig
from lerobot_resample.configs.train_critic import TrainCriticConfig
from lerobot_resample.configs.triggers import TriggersConfig
from lerobot_resample.datasets.outputs import DatasetRef, OutputRef
from lerobot_resample.envs import MetaworldStateEnvConfig
from lerobot_resample.errors import Refusal

from .test_robustness import tree_digest

ESCAPES = ["../../../x", "/tmp/x", "a/../../b", "a/b/c", "", "a b/c"]
# Folders a command reads; every other folder flag is an output.
INPUT_ROOTS = {
    "dataset.root@augment",
    "dataset.root@train-critic",
    "dataset.root@triggers",
    "demos.root",
    "recovery.root",
    "demos_dataset.root",
    "base_checkpoint",
}
NAME_ESCAPES = ["../x", "a/b", "/abs", "", ".."]
# Strings that must be one of a fixed set.
ENUMS = {
    "strategy",
    "score",
    "selection",
    "exploratory_frames",
    "relabel",
    "recovery_driver",
    "dagger_labeller",
    "random_mode",
    "source",
    "device",
    "order",
    "count",
    "stats",
    "finetune_stats",
    "env_type",
    "critic.terminal_value",
    "critic.bootstrap",
    "trigger.observation_key",
    "env.task",
    "env.video_camera",
}
# Flags where "" means "the default".
EMPTY_MEANS_DEFAULT = {"mix.repo_id", "mix.root", "demos_dataset.repo_id"}
# Floats for which a negative value is meaningful.
NEGATIVE_OK = {"trigger.threshold", "trigger.gripper_engaged_below", "trigger.gripper_engaged_above"}
# Flags with no wrong value of their type, or checked where this test cannot reach them, and why.
ANY_VALUE_IS_FINE = {
    # Switches: both values are valid.
    **dict.fromkeys(
        [
            "require_success",
            "resume",
            "overwrite",
            "trigger.gripper_cue",
            "trigger.contact_cue",
            "trigger.calibrate",
            "output.push_to_hub",
            "output.private",
            "dry_run",
            "any_critic_base",
            "dataset.video",
            "demos_per_seed",
            "fair_mixes",
            "critic_after",
            "critic.push_to_hub",
            "env.fast_render",
        ],
        "a switch",
    ),
    # Free text: any folder, address or flag list is a valid value of its own.
    "ray.address": "any Ray address; an unreachable one fails at ray.init, after validate",
    "task": "a task string; one the dataset does not hold is refused after the --policy.path check "
    "(tests/test_coverage_critic.py)",
    "trigger.contact_bodies": "body names, checked when the env is built (branching.contact)",
    "base_policy": "lerobot-train flags, checked by lerobot-train in its stage",
    "critic_args": "train-critic flags, checked by that command in its stage",
    "augment_args": "augment flags, checked by that command in its stage",
    "finetune_args": "lerobot-train flags, checked by lerobot-train in its stage",
    "critic.sample_cache": "set by train-critic itself",
    "critic.base_policy": "set by train-critic itself (the base policy checkpoint's fingerprint)",
    "critic.normalization_mapping": "LeRobot's NormalizationMode names, which draccus parses",
}
# LeRobot's own fields of the critic's and the env's configs: LeRobot parses and checks them.
LEROBOT_FIELDS = {f.name for base in (PreTrainedConfig, EnvConfig) for f in dataclasses.fields(base)}


def leaves(cfg, prefix: str = "") -> list[tuple[str, type]]:
    """(dotted flag, type) of every leaf field of ours (not LeRobot's own fields of the critic's and the
    env's configs; not the checkpoint paths, which `check_checkpoint` refuses, tested elsewhere)."""
    out = []
    hints = typing.get_type_hints(type(cfg))
    own = not isinstance(cfg, PreTrainedConfig | EnvConfig)
    for f in dataclasses.fields(cfg):
        value = getattr(cfg, f.name)
        if dataclasses.is_dataclass(value):
            out += leaves(value, f"{prefix}{f.name}.")
        elif (own or f.name not in LEROBOT_FIELDS) and not f.name.endswith("_path"):
            out.append((prefix + f.name, hints[f.name]))
    return out


# Lists, by flag: values a list of that flag must not hold.
BAD_LISTS = {
    "tasks": [[n] for n in NAME_ESCAPES],
    "seeds": [[0, 0], [-1]],
    "conditions": [["bogus"], ["refine"]],
    "ratio_sweep": [[math.nan], [2.0]],
    "ratio_sweep_from": [["bogus"]],
    "replicated_conditions": [["bogus"], ["base"]],
    "env.cameras": [["bogus"]],
    "trigger.ee_indices": [[99], [-1, 0, 1]],
    "critic.hidden_dims": [(), (256, 0)],
    "variants": [{"../x": Variant()}, {"Upper": Variant()}],
    "recovery_tasks": [[-1], [3]],  # the baseline's recovery episodes name no task (experiment: no task ids)
    "task_ids": [[-1], [0, 0], [0]],  # the experiment's env (Meta-World) has one task per env
    "eval_task_ids": [[-1], [0]],
    # Env flags the env type's own config refuses: a value it cannot parse, a field it has not.
    "env_args": [["--env.task=x"], ["bogus"], ["--env.fps=abc"], ["--env.camera=x"]],
}
# Every folder flag also gets a symbolic link that loops and one that points nowhere.
LINKS = ["<loop>", "<dangling>"]


# Output repo ids our own path rules allow but the Hub refuses (what an output may be pushed as).
HUB_REJECTED = ["user/name-", "user/a--b", "user/" + "a" * 300]


def bad_values(flag: str, kind: type, command: str) -> list:
    """The generated bad values of one flag, by its name and type."""
    leaf = flag.split(".")[-1]
    base = typing.get_args(kind) or (kind,)
    if flag in ENUMS:
        return ["bogus", *(["cuda"] if leaf == "device" and not torch.cuda.is_available() else [])]
    if leaf == "repo_id":
        return ESCAPES + (HUB_REJECTED if flag in ("output.repo_id", "mix.repo_id") else [])
    if flag == "name":
        return NAME_ESCAPES
    if flag in BAD_LISTS:
        return BAD_LISTS[flag]
    if flag in INPUT_ROOTS or f"{flag}@{command}" in INPUT_ROOTS:
        return ["<nowhere>", "", *LINKS]
    if leaf in ("root", "output_dir", "cache_dir", "report_dir"):
        return ["<input>", "", *LINKS]
    if int in base and bool not in base:
        return [-1]
    if float in base:
        return [math.nan, math.inf] + ([] if flag in NEGATIVE_OK else [-1.0])
    return []


def with_value(cfg, flag: str, value):
    """A copy of `cfg` with `flag` set, each dataclass on the way rebuilt (so `__post_init__` runs)."""
    head, _, rest = flag.partition(".")
    if not rest:
        return dataclasses.replace(cfg, **{head: value}) if _rebuild(cfg) else _set(cfg, head, value)
    inner = with_value(getattr(cfg, head), rest, value)
    return _set(cfg, head, inner)


def _rebuild(cfg) -> bool:
    # Configs with path flags (PathFlags) keep their instance, the fields set on it; nested ones rebuild.
    return not hasattr(cfg, "PATH_FLAGS")


def _set(cfg, name, value):
    out = copy.copy(cfg)
    setattr(out, name, value)
    return out


@pytest.fixture(scope="module")
def commands(demo_dataset, tmp_path_factory):
    """Each command's config, valid up to its --policy.path check (or wholly valid), writing under `out`."""
    demos_cfg, _ = demo_dataset
    tmp = tmp_path_factory.mktemp("fuzz")
    out = tmp / "out"
    demos = DatasetRef(demos_cfg.dataset.repo_id, str(demos_cfg.root))
    env = MetaworldStateEnvConfig(task="pick-place-v3")
    no_policy = str(tmp / "no_policy")
    configs = {
        "augment": AugmentConfig(
            dataset=demos,
            env=env,
            output=OutputRef("local/out", str(out)),
            mix=MixOptions(ratio=0.2, root=str(tmp / "out_mix")),
            policy_path=no_policy,
        ),
        "mix": MixConfig(demos=demos, recovery=demos, output=OutputRef("local/mix", str(out))),
        "collect": CollectConfig(
            env=MetaworldStateEnvConfig(task="reach-v3"),
            dataset=CollectDatasetConfig(repo_id="local/x", root=str(out), num_episodes=1),
        ),
        "train-critic": TrainCriticConfig(
            dataset=demos, output_dir=str(out), cache_dir=str(tmp / "cache"), base_policy_path=no_policy
        ),
        "eval": EvalConfig(env=env, output_dir=str(out), policy_path=no_policy),
        "triggers": TriggersConfig(dataset=demos, env=env),
        "experiment": ExperimentConfig(
            output_dir=str(out), report_dir=str(out / "report"), ratio_sweep=[0.1]
        ),
    }
    # What "<input>" stands for: an input of the command an output must stay apart from.
    # (`experiment` reads no folder: it makes its own data.)
    inputs = dict.fromkeys(configs, demos_cfg.root) | {"eval": no_policy, "experiment": None}
    links = tmp / "links"
    links.mkdir()
    (links / "loop_a").symlink_to(links / "loop_b")
    (links / "loop_b").symlink_to(links / "loop_a")
    (links / "dangling").symlink_to(tmp / "gone")
    return configs, inputs, out, Path(demos_cfg.root)


COMMANDS = ["augment", "mix", "collect", "train-critic", "eval", "triggers", "experiment"]
# Each baseline passes every flag check: it is valid, or stops at the missing policy (negative control).
STOPS_AT = {"augment": "--policy.path", "train-critic": "--policy.path", "eval": "--policy.path"}


@pytest.mark.parametrize("command", COMMANDS)
def test_every_flag_refuses_its_bad_values_naming_the_flag_and_writing_nothing(commands, command):
    configs, inputs, out, demos_root = commands
    cfg = configs[command]
    before = tree_digest(demos_root)
    # Negative control: the baseline itself gets past every flag check.
    if command in STOPS_AT:
        with pytest.raises(Refusal, match=re.escape(STOPS_AT[command])):
            cfg.validate()
    else:
        cfg.validate()
    cases, unrefused = 0, []
    for flag, kind in leaves(cfg):
        key = flag if flag in ANY_VALUE_IS_FINE else f"{flag}@{command}"
        values = [] if key in ANY_VALUE_IS_FINE else bad_values(flag, kind, command)
        if not values:
            if key not in ANY_VALUE_IS_FINE:
                unrefused.append(f"--{flag}: no bad value generated and not in ANY_VALUE_IS_FINE")
            continue
        for value in values:
            if value == "<input>" and inputs[command] is None:
                continue
            placeholders = {
                "<input>": str(inputs[command]),
                "<nowhere>": str(out.parent / "nowhere"),
                "<loop>": str(out.parent / "links" / "loop_a" / "x"),
                "<dangling>": str(out.parent / "links" / "dangling"),
            }
            value = placeholders.get(value, value) if isinstance(value, str) else value
            if value == "" and flag in EMPTY_MEANS_DEFAULT:
                continue
            cases += 1
            try:
                with_value(cfg, flag, value).validate()
            except Refusal as err:
                leaf = flag.split(".")[-1]
                if not re.search(rf"(--|\.){re.escape(leaf)}\b", str(err)):
                    unrefused.append(f"--{flag}={value!r}: refused without naming it: {err}")
            else:
                unrefused.append(f"--{flag}={value!r}: accepted")
            assert not out.exists() or not any(out.iterdir()), f"--{flag}={value!r} wrote into {out}"
    assert tree_digest(demos_root) == before
    print(f"{command}: {cases} bad values refused")
    assert not unrefused, f"{command}: {len(unrefused)} of {cases} cases\n" + "\n".join(unrefused)
