"""Results of an experiment: success with Wilson intervals, MMD, stage cost; JSON and markdown.

Both measures standardise every dimension by its spread over demos and base-policy rollouts
pooled: by the demos alone, a dimension the demos barely move (the object's orientation while it
is carried upright) turns a knocked-over object into hundreds of stds and drowns the rest.

How far the recovery data reaches off the demonstrations: `recovery_demo_distance`, the median
distance of a mix's recovery frames to the nearest demo frame (observation only), beside two
references per run: demo frames to the nearest frame of *another* demo, and the base policy's
rollouts to the nearest demo frame.

MMD (the paper's eq. 1, which it never reports) is measured two ways, on standardised
(state, environment state, action) samples under one RBF kernel per run (median heuristic on
demos vs base-policy rollouts, so values within a run compare):
- `mmd_policy`: demos vs the condition's own evaluation rollouts (does the policy stay nearer
  the demonstrated distribution?);
- `mmd_data`: the condition's training data vs the base policy's rollouts (does the augmented
  data cover what the policy actually visits better than the demos alone? the paper's argument).
"""

import functools
import json
import math
from dataclasses import asdict
from pathlib import Path

import numpy as np
from lerobot.datasets import LeRobotDataset
from lerobot.envs.configs import EnvConfig
from lerobot.utils.constants import ACTION, OBS_ENV_STATE, OBS_STATE

from ..algorithm.labellers import label_agreement, make_labeller, noise_distance, relabelled
from ..algorithm.scoring import SCORE_MODES, coverage_traces, selection_diagnostics
from ..configs.experiment import condition_names, variant_strategy
from ..datasets.frames import read_frame_columns
from ..datasets.outputs import AUGMENT_SIDECAR
from ..envs import make_single_env
from ..evaluation.rollouts import INFO, load_rollouts
from ..evaluation.stats import (
    covered_share,
    mcnemar_exact,
    median_bandwidth,
    mmd2_unbiased,
    nearest_distances,
    paired_outcomes,
    replicated_test,
    subsample,
    wilson_interval,
)
from ..policies.coverage_critic import CoverageCriticPolicy
from ..policies.coverage_critic.report import coverage_along_rollouts
from ..utils.files import atomic_write
from ..utils.paths import LAST_CHECKPOINT
from .pooling import replicate_differences

MMD_SAMPLES = 1500


def _dataset_frames(repo_id: str, root: Path, keys: list[str]) -> tuple[np.ndarray, np.ndarray]:
    """(frames, keys concatenated; their episode indices)."""
    columns = read_frame_columns(LeRobotDataset(repo_id, root=root), keys)
    return np.concatenate([columns[k].reshape(len(columns[k]), -1) for k in keys], axis=1), columns[
        "episode_index"
    ]


def _dataset_samples(repo_id: str, root: Path, keys: list[str]) -> np.ndarray:
    return _dataset_frames(repo_id, root, keys)[0]


def _rollout_samples(eval_dir: Path, keys: list[str]) -> np.ndarray:
    rollouts = load_rollouts(eval_dir)
    return np.concatenate([rollouts[k].reshape(len(rollouts[k]), -1) for k in keys], axis=1)


def _pooled_scale(demos: np.ndarray, base_rollouts: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    both = np.concatenate([demos, base_rollouts])
    return both.mean(0), both.std(0) + 1e-6


class MMDProbe:
    """MMD² against one run's demos, standardised over demos and base rollouts, one bandwidth for the run."""

    def __init__(self, demos: np.ndarray, base_rollouts: np.ndarray, seed: int = 0):
        self.mean, self.std = _pooled_scale(demos, base_rollouts)
        self.rng = np.random.default_rng(seed)
        self.demos = self._prep(demos)
        self.base = self._prep(base_rollouts)
        self.bandwidth = median_bandwidth(self.demos, self.base)

    def _prep(self, x: np.ndarray) -> np.ndarray:
        return subsample((x - self.mean) / self.std, MMD_SAMPLES, self.rng)

    def to_demos(self, x: np.ndarray) -> float:
        return mmd2_unbiased(self.demos, self._prep(x), self.bandwidth)

    def to_base_rollouts(self, x: np.ndarray) -> float:
        return mmd2_unbiased(self._prep(x), self.base, self.bandwidth)


class DemoDistance:
    """Distance to the nearest demo frame, standardised like `MMDProbe`; medians, as a few far
    frames would dominate a mean."""

    def __init__(self, demos: np.ndarray, episodes: np.ndarray, base_rollouts: np.ndarray):
        self.mean, self.std = _pooled_scale(demos, base_rollouts)
        self.demos, self.episodes = (demos - self.mean) / self.std, episodes

    def scaled(self, x: np.ndarray) -> np.ndarray:
        return (x - self.mean) / self.std

    def of(self, x: np.ndarray) -> float:
        return float(np.median(nearest_distances(self.scaled(x), self.demos)))

    @functools.cached_property
    def demo_spacing(self) -> float:
        """The median distance from a demo frame to the nearest frame of another demo."""
        return float(
            np.median(nearest_distances(self.demos, self.demos, exclude=(self.episodes, self.episodes)))
        )

    def covered(self, targets: np.ndarray, training: np.ndarray) -> float:
        """Share of `targets` within the demo-to-demo distance of some `training` frame."""
        return covered_share(self.scaled(targets), self.scaled(training), self.demo_spacing)


# The base's failed-rollout frames the coverage diagnostic measures, at most (evenly spaced).
FAILED_FRAMES = 2000
# What each run's results keep of its critic's held-out report (`train-critic`'s critic_report.json).
CRITIC_REPORT_FIELDS = (
    "auroc_demo_vs_noisy",
    "paired_win_demo_vs_noisy",
    "c_demo",
    "c_policy",
    "c_noisy",
    "c_random",
)


def expert_agreement_on_demos(
    env_type: str, task: str, repo_id: str, root: Path, noise_std: float, labeller: str = "expert"
) -> dict:
    """A labeller (the `dagger` control's: the scripted expert or its smoothed form) at the demos' own
    states against the demos' actions, next to what that distance is for the demonstrator itself
    (its action noise): a labeller is trusted only where the two agree. Meta-World's raw observation
    is `agent_pos` and `environment_state`, stored as `observation.state` and
    `observation.environment_state`."""
    env_cfg = EnvConfig.get_choice_class(env_type)(task=task)
    env = make_single_env(env_cfg)
    low, high = env.action_space.low, env.action_space.high
    env.close()
    columns = read_frame_columns(LeRobotDataset(repo_id, root=root), [OBS_STATE, OBS_ENV_STATE, ACTION])
    states = [
        {"agent_pos": s, "environment_state": e}
        for s, e in zip(columns[OBS_STATE], columns[OBS_ENV_STATE], strict=True)
    ]
    labels = relabelled(make_labeller(labeller, env_cfg, low, high), states)
    return {
        "labeller": labeller,
        "on_demos": label_agreement(labels, columns[ACTION]),
        "demo_noise": noise_distance(noise_std, columns[ACTION].shape[1]),
        "frames": len(states),
    }


def failed_rollout_frames(eval_dir: Path, keys: list[str]) -> np.ndarray:
    """The frames of an evaluation's failed episodes (`keys` concatenated), at most FAILED_FRAMES."""
    rollouts = load_rollouts(eval_dir)
    info = json.loads((eval_dir / INFO).read_text())
    failed = [e["episode_ix"] for e in info["per_episode"] if not e["success"]]
    rows = np.flatnonzero(np.isin(rollouts["episode_index"], failed))
    rows = (
        rows[np.unique(np.linspace(0, len(rows) - 1, min(len(rows), FAILED_FRAMES)).astype(int))]
        if len(rows)
        else rows
    )
    return np.concatenate([rollouts[k][rows].reshape(len(rows), -1) for k in keys], axis=1)


def _mix_recovery_frames(
    plan, task: str, seed: int, condition: str, keys: list[str], sidecar: dict
) -> np.ndarray:
    frames, episodes = _dataset_frames(
        plan.repo(task, "mix_" + condition), plan.mix(task, seed, condition), keys
    )
    return frames[np.isin(episodes, [e["mix_episode"] for e in sidecar["recovery_episodes"]])]


def label_disagreement(episodes: list[dict]) -> float | None:
    """How far relabelled actions are from the executed ones, per frame, over a mix's recovery
    episodes (each episode's `label_disagreement` weighted by its frames); None when none was
    relabelled."""
    relabelled = [e for e in episodes if e.get("label_disagreement") is not None]
    if not relabelled:
        return None
    frames = np.array([e["length"] for e in relabelled], dtype=float)
    return float(np.average([e["label_disagreement"] for e in relabelled], weights=frames))


def _critic_along_rollouts(critic_path: Path, eval_dir: Path) -> dict:
    """c of the base policy's own chunks along its evaluation rollouts (5 bins, start to end),
    succeeded and failed apart, by the critic RESample branched with."""
    critic = CoverageCriticPolicy.from_pretrained(str(critic_path))
    critic.eval()
    info = json.loads((eval_dir / INFO).read_text())
    succeeded = {e["episode_ix"]: bool(e["success"]) for e in info["per_episode"]}
    return coverage_along_rollouts(critic, load_rollouts(eval_dir), succeeded)


def _stage_costs(runner, task: str, seed: int) -> dict:
    """Wall time, peak memory and CPU seconds of every finished stage of a run, and of the task's demos."""
    markers = sorted(runner.markers.glob(f"{task}__seed{seed}__*.json"))
    costs = {}
    for marker in [json.loads(p.read_text()) for p in markers] + [runner.marker(f"{task}/demos")]:
        if marker:
            name = marker["name"].split("/")[-1]
            costs[name] = {k: marker[k] for k in ("seconds", "max_rss_mb", "cpu_s") if k in marker}
    return costs


def _evaluation_entry(info: dict) -> dict:
    # Each evaluation episode, so that conditions pair by (training seed, evaluation seed); with its
    # first observation's digest (evaluations since it was recorded), which pairs check, and its task
    # in a multi-task evaluation.
    episodes = [
        {
            "seed": e["seed"],
            "success": bool(e["success"]),
            **{key: e[key] for key in ("start", "task_id") if key in e},
        }
        for e in info["per_episode"]
    ]
    return {"episodes": episodes, **_success_fields(episodes), "recovery_frames": 0, "recovery_share": 0.0}


def _success_fields(episodes: list[dict]) -> dict:
    successes = sum(e["success"] for e in episodes)
    return {
        "successes": successes,
        "n_episodes": len(episodes),
        "success": successes / len(episodes),
        "wilson_95": list(wilson_interval(successes, len(episodes))),
    }


def _replicates(plan, task: str, seed: int, condition: str, count: int) -> list[dict]:
    """Each evaluated fine-tune replicate of a condition (the first is the condition's own entry),
    with its `lerobot-train --seed`."""
    replicates = []
    for replicate in range(count):
        info = plan.eval_dir(task, seed, condition, replicate) / INFO
        if info.is_file():
            episodes = _evaluation_entry(json.loads(info.read_text()))["episodes"]
            replicates.append(
                {
                    "replicate": replicate,
                    "finetune_seed": plan.finetune_seed(seed, replicate),
                    "episodes": episodes,
                    **_success_fields(episodes),
                }
            )
    return replicates


def split_by_task(run: dict, task_ids: list[int]) -> list[dict]:
    """A multi-task run as one run per evaluated task (`<suite>_task<id>`, `suite` naming the suite),
    each condition with that task's episodes alone, so that a run's episodes pair by (training seed,
    evaluation seed) as a single-task run's do."""
    runs = []
    for task_id in task_ids:
        conditions = {}
        for name, entry in run["conditions"].items():
            episodes = [e for e in entry["episodes"] if e.get("task_id") == task_id]
            if episodes:  # an evaluation of other tasks (a config changed since) has none
                conditions[name] = {**entry, "episodes": episodes, **_success_fields(episodes)}
                if "replicates" in entry:
                    conditions[name]["replicates"] = [
                        {**r, "episodes": eps, **_success_fields(eps)}
                        for r in entry["replicates"]
                        if (eps := [e for e in r["episodes"] if e.get("task_id") == task_id])
                    ]
        runs.append(
            {**run, "task": f"{run['task']}_task{task_id}", "suite": run["task"], "conditions": conditions}
        )
    return runs


def run_results(cfg, plan, runner, task: str, seed: int) -> dict:
    keys = None
    out = {"task": task, "seed": seed, "conditions": {}, "stages": _stage_costs(runner, task, seed)}
    base_eval = plan.eval_dir(task, seed, "base")
    probe = None
    if (base_eval / INFO).is_file() and not cfg.task_ids:  # distances of one task's data only
        keys = [k for k in load_rollouts(base_eval) if k != "episode_index"]
        demos = _dataset_samples(plan.demos_repo(task), plan.demos(task, seed), keys)
        probe = MMDProbe(demos, _rollout_samples(base_eval, keys))
        obs_keys = [k for k in keys if k.startswith("observation.")]
        base_obs = _rollout_samples(base_eval, obs_keys)
        demo_frames, demo_episodes = _dataset_frames(plan.demos_repo(task), plan.demos(task, seed), obs_keys)
        distance = DemoDistance(demo_frames, demo_episodes, base_obs)
        out["demo_distance"] = {
            "demos_to_other_demos": distance.demo_spacing,
            "base_rollouts": distance.of(base_obs),
        }
        failed = failed_rollout_frames(base_eval, obs_keys)
        critic = plan.critic(task, seed) / LAST_CHECKPOINT
        if critic.is_dir():
            out["critic_along_base_rollouts"] = _critic_along_rollouts(critic, base_eval)
    report = plan.critic(task, seed) / "critic_report.json"
    if report.is_file():  # held out: AUROC demo vs noisy, and c of random actions vs the policy's own
        out["critic_report"] = {k: json.loads(report.read_text()).get(k) for k in CRITIC_REPORT_FIELDS}
    for condition in condition_names(cfg):
        eval_dir = plan.eval_dir(task, seed, condition)
        if not (eval_dir / INFO).is_file():
            continue
        entry = _evaluation_entry(json.loads((eval_dir / INFO).read_text()))
        if cfg.replicates(condition) > 1:
            entry["replicates"] = _replicates(plan, task, seed, condition, cfg.replicates(condition))
        selection = _selection_by_mode(plan.recovery(task, seed, condition))
        if selection:
            entry["selection"] = selection
        mix_sidecar = plan.mix(task, seed, condition) / "meta" / "resample_mix.json"
        if mix_sidecar.is_file():
            mix_info = json.loads(mix_sidecar.read_text())
            entry["recovery_frames"] = mix_info["summary"]["recovery_frames"]
            entry["recovery_share"] = mix_info["summary"]["achieved_ratio"]
            # With fair mixes (or any mix given --policy.path): the frames that start training windows.
            for key in ("recovery_trainable_frames", "demo_trainable_frames", "achieved_trainable_ratio"):
                if mix_info["summary"].get(key) is not None:
                    entry[key.replace("achieved_trainable_ratio", "recovery_trainable_share")] = mix_info[
                        "summary"
                    ][key]
            disagreement = label_disagreement(mix_info["recovery_episodes"])
            if disagreement is not None:
                entry["label_disagreement"] = disagreement
            entry["recovery_episodes"] = mix_info["summary"]["recovery_episodes"]
            if probe is not None:
                entry["recovery_demo_distance"] = distance.of(
                    _mix_recovery_frames(plan, task, seed, condition, obs_keys, mix_info)
                )
        if probe is not None and len(failed):
            # How much of the base's failed-rollout states the condition's training data lies near.
            training = (
                _dataset_frames(
                    plan.repo(task, "mix_" + condition), plan.mix(task, seed, condition), obs_keys
                )[0]
                if mix_sidecar.is_file()
                else demo_frames
            )
            entry["failure_coverage"] = distance.covered(failed, training)
        if probe is not None:
            entry["mmd_policy"] = probe.to_demos(_rollout_samples(eval_dir, keys))
            if mix_sidecar.is_file():
                mix_data = _dataset_samples(
                    plan.repo(task, "mix_" + condition), plan.mix(task, seed, condition), keys
                )
                entry["mmd_data"] = probe.to_base_rollouts(mix_data)
            else:
                entry["mmd_data"] = probe.to_base_rollouts(demos)
        if condition == "dagger":
            entry["expert_agreement"] = expert_agreement_on_demos(
                cfg.env_type,
                task,
                plan.demos_repo(task),
                plan.demos(task, seed),
                cfg.demo_noise_std,
                cfg.dagger_labeller,
            )
        out["conditions"][condition] = entry
    check_paired_starts(out["conditions"])
    return out


def check_paired_starts(conditions: dict) -> None:
    """Every condition's episode of one evaluation seed started from the same state (the digests of
    their first observations agree), so pairing them by seed is sound.

    Raises:
        RuntimeError: an evaluation seed started from different states in two conditions.
    """
    starts: dict[tuple, tuple[str, str]] = {}
    evaluations = [(condition, entry["episodes"]) for condition, entry in conditions.items()]
    evaluations += [
        (f"{condition} replicate {r['replicate']}", r["episodes"])
        for condition, entry in conditions.items()
        for r in entry.get("replicates", [])
    ]
    for condition, episodes in evaluations:
        for episode in episodes:
            if "start" not in episode:
                continue
            first = starts.setdefault(
                (episode.get("task_id"), episode["seed"]), (condition, episode["start"])
            )
            if first[1] != episode["start"]:
                task = f" of task {episode['task_id']}" if "task_id" in episode else ""
                raise RuntimeError(
                    f"evaluation seed {episode['seed']}{task} started from different states in {first[0]} and "
                    f"{condition}: their episodes cannot be paired; the env does not start an episode "
                    "from its reset seed alone."
                )


def _selection_by_mode(recovery_root: Path) -> dict | None:
    """Every scoring mode's selection diagnostics on the triggers a RESample run recorded, so the
    modes compare on the same candidates."""
    sidecar = recovery_root / "meta" / AUGMENT_SIDECAR
    if not sidecar.is_file():
        return None
    record = json.loads(sidecar.read_text())
    if record["config"]["strategy"] != "resample" or not record.get("scored_triggers"):
        return None
    traces = coverage_traces(record["scored_triggers"])
    h_e = record["config"]["exploratory_steps"]
    return {mode: selection_diagnostics(traces, h_e, mode) for mode in SCORE_MODES}


def pooled(runs: list[dict], condition: str) -> dict | None:
    """Successes summed over training seeds (and fine-tune replicates, where there are), with the
    Wilson interval of the pooled rate."""
    entries = [r["conditions"][condition] for r in runs if condition in r["conditions"]]
    if not entries:
        return None
    evaluations = [r for e in entries for r in e.get("replicates") or [e]]
    k, n = sum(e["successes"] for e in evaluations), sum(e["n_episodes"] for e in evaluations)
    lo, hi = wilson_interval(k, n)
    return {
        "successes": k,
        "n_episodes": n,
        "success": k / n,
        "wilson_95": [lo, hi],
        "seeds": len(entries),
        "per_seed": [e["success"] for e in entries],
    }


def episode_outcomes(runs: list[dict], condition: str) -> dict:
    """{(training seed, task id, evaluation seed): success} of a condition over a task's runs (or a
    suite's: the task id is None for a single-task env)."""
    return {
        (run["seed"], e.get("task_id"), e["seed"]): e["success"]
        for run in runs
        for e in run["conditions"].get(condition, {}).get("episodes", [])
    }


def replicated_comparison(runs: list[dict], a: str, b: str) -> dict | None:
    """`a` against `b` over their fine-tune replicates (`replicate_differences`, `replicated_test`)."""
    return replicated_test(*replicate_differences(runs, a, b))


def claims(table: dict, variants: list[str] = (), runs: list[dict] = ()) -> dict:
    """The ablation's claims, and each variant against its strategy's main setting, on pooled point
    estimates; `separated`: the 95 % intervals do not overlap. With the runs' per-episode outcomes,
    each claim also gets McNemar's exact test on the episodes paired by (training seed, evaluation
    seed): `wins` / `losses` are the discordant pairs, `p_mcnemar` the two-sided p-value (of the
    first fine-tune replicate); with replicates on both sides, `replicated` (`replicated_comparison`)."""

    def compare(a, b):
        if a not in table or b not in table:
            return None
        x, y = table[a], table[b]
        verdict = {
            "holds": x["success"] > y["success"],
            "separated": x["wilson_95"][0] > y["wilson_95"][1],
            "difference": x["success"] - y["success"],
        }
        wins, losses, shared = paired_outcomes(episode_outcomes(runs, a), episode_outcomes(runs, b))
        if shared:
            verdict |= {
                "pairs": shared,
                "wins": wins,
                "losses": losses,
                "p_mcnemar": mcnemar_exact(wins, losses),
            }
        replicated = replicated_comparison(runs, a, b)
        if replicated is not None:
            verdict["replicated"] = replicated
        return verdict

    return {
        f"{a} > {b}": compare(a, b)
        for a, b in [
            ("resample", "random"),
            ("resample", "naive"),
            ("resample", "refine"),
            ("naive", "refine"),
            ("random", "refine"),
            ("refine", "base"),
            # The positive controls: can added data help at all in this protocol?
            ("more_demos", "refine"),
            ("dagger", "refine"),
            *variant_claims(variants),
        ]
    }


def variant_claims(variants: list[str]) -> list[tuple[str, str]]:
    """Each variant `<strategy>_<name>` against its strategy's main setting and against refine, and
    `resample_<name>` against the other strategies' `<name>` variants (e.g. resample_expert against
    naive_expert: does the coverage guidance add to DAgger?)."""
    split = [(variant_strategy(v), v.split("_", 1)[1]) for v in variants]
    pairs = [(v, strategy) for v, (strategy, _) in zip(variants, split, strict=True)]
    pairs += [(v, "refine") for v in variants]
    pairs += [
        (f"resample_{name}", v)
        for v, (strategy, name) in zip(variants, split, strict=True)
        if strategy != "resample" and f"resample_{name}" in variants
    ]
    return pairs


def claim_text(verdict: dict) -> str:
    """`yes` only where the difference is outside the noise (with fine-tune replicates the sign-flip
    p < 0.05, else the paired p < 0.05, or with no pairs the 95 % intervals apart); a higher point
    estimate inside the noise says so."""
    significant = verdict["p_mcnemar"] < 0.05 if "p_mcnemar" in verdict else verdict["separated"]
    if "replicated" in verdict:  # the fine-tunes' spread is the error term
        significant = verdict["replicated"]["p_sign_flip"] < 0.05
    word = "no" if not verdict["holds"] else "yes" if significant else "not shown, inside the noise"
    text = f"{word} ({100 * verdict['difference']:+.0f} points"
    text += ", separated" if verdict["separated"] else ""
    if "p_mcnemar" in verdict:
        text += f"; paired {verdict['wins']}/{verdict['losses']} of {verdict['pairs']}, p = {verdict['p_mcnemar']:.3g}"
    text += ")"
    replicated = verdict.get("replicated")
    if replicated:
        low, high = replicated["t_95"]
        text += (
            f"; over {replicated['units']} fine-tune replicates {100 * replicated['mean_difference']:+.1f} "
            f"points [{100 * low:+.1f}, {100 * high:+.1f}], sign-flip p = {replicated['p_sign_flip']:.3g} "
            f"(all replicates paired {replicated['wins']}/{replicated['losses']}, p = {replicated['p_mcnemar']:.3g})"
        )
    return text


def _budget_sentence(cfg) -> str:
    if cfg.fair_mixes:
        return (
            "Every mix (variants included) holds the same number of trainable recovery frames (frames the "
            "fine-tuned policy can start a training window at): the fewest any kept, at most "
            f"{cfg.ratio:.0%} of the trainable fine-tuning frames, taken in rollout order. Recovery frames "
            "below: stored (trainable, trainable share)."
        )
    return (
        "Every strategy's mix holds the same number of recovery frames: the fewest any strategy kept, at "
        f"most {cfg.ratio:.0%} of the fine-tuning frames (the share reached is in the runs' JSON)."
    )


def _replicates_sentence(cfg) -> str:
    if cfg.finetune_replicates == 1:
        return ""
    which = (
        ", ".join(cfg.replicated_conditions) if cfg.replicated_conditions else "every fine-tuned condition"
    )
    return f" and fine-tune replicate ({cfg.finetune_replicates} of {which})"


def _success_cell(entry: dict) -> str:
    """The first fine-tune's successes, and every replicate's where there are more."""
    cell = f"{entry['successes']}/{entry['n_episodes']}"
    if len(entry.get("replicates") or []) > 1:
        cell += " (replicates " + ", ".join(str(r["successes"]) for r in entry["replicates"]) + ")"
    return cell


def _recovery_cell(entry: dict) -> str:
    if entry.get("recovery_trainable_frames") is None:
        return str(entry["recovery_frames"])
    return (
        f"{entry['recovery_frames']} ({entry['recovery_trainable_frames']}, "
        f"{entry['recovery_trainable_share']:.1%})"
    )


def markdown(cfg, results: dict) -> str:
    names = condition_names(cfg)
    tasks = list(results["tasks"])
    lines = [
        f"# {cfg.name}",
        "",
        f"Success rate, % [95 % Wilson interval], {cfg.eval_episodes} evaluation episodes per seed"
        f"{_replicates_sentence(cfg)}"
        f"{' and task (a suite: pooled over its tasks)' if cfg.task_ids else ''} "
        f"(seeds {cfg.seeds}, pooled). {_budget_sentence(cfg)}",
        "",
        "| condition | " + " | ".join(tasks) + " |",
        "|---|" + "---|" * len(tasks),
    ]
    for name in names:
        cells = []
        for task in tasks:
            p = results["tasks"][task]["pooled"].get(name)
            cells.append(
                "n/a"
                if p is None
                else f"{100 * p['success']:.0f} [{100 * p['wilson_95'][0]:.0f}, {100 * p['wilson_95'][1]:.0f}]"
            )
        lines.append(f"| {name} | " + " | ".join(cells) + " |")
    lines += [
        "",
        "Per run: recovery frames in the mix, their median distance to the nearest demo frame "
        "(`to demos`, observation only), MMD² demos vs the policy's rollouts (`mmd_policy`), "
        "training data vs base rollouts (`mmd_data`); for relabelled recovery data, the labels' mean "
        "distance from the executed actions (`label Δ`, action units: the correction it carries).",
        "",
        "| task | seed | condition | success | recovery frames | to demos | label Δ | mmd_policy | mmd_data |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for run in results["runs"]:
        for name, e in run["conditions"].items():
            lines.append(
                f"| {run['task']} | {run['seed']} | {name} | {_success_cell(e)} | "
                f"{_recovery_cell(e)} | {_fmt(e.get('recovery_demo_distance'), 2)} | "
                f"{_fmt(e.get('label_disagreement'), 3)} | {_fmt(e.get('mmd_policy'))} | {_fmt(e.get('mmd_data'))} |"
            )
    for run in results["runs"]:
        if "demo_distance" in run:
            d = run["demo_distance"]
            lines.append(
                f"\n{run['task']} seed {run['seed']}, references for `to demos`: demo frames to another demo "
                f"{d['demos_to_other_demos']:.2f}, base-policy rollouts {d['base_rollouts']:.2f}."
            )
        along = run.get("critic_along_base_rollouts")
        if along:
            bins = {k: " ".join(f"{c:.3f}" for c in v) if v else "none" for k, v in along.items()}
            lines.append(
                f"\n{run['task']} seed {run['seed']}, critic's c of the base policy's own chunks along its "
                f"evaluation rollouts (5 bins, start to end): succeeded {bins['succeeded']}; failed {bins['failed']}."
            )
    lines += [
        "",
        "Claims (pooled point estimates; *separated* = 95 % intervals do not overlap; paired: McNemar's "
        "exact test on episodes paired by training and evaluation seed, wins/losses = discordant pairs):",
        "",
    ]
    for task in tasks:
        for claim, verdict in results["tasks"][task]["claims"].items():
            if verdict is not None:
                lines.append(f"- {task}: {claim}: {claim_text(verdict)}")
    lines += ["", "Stage cost (wall s / peak MiB):", ""]
    costs = {(run.get("suite", run["task"]), run["seed"]): run["stages"] for run in results["runs"]}
    for (task, seed), stages in costs.items():
        cost = ", ".join(f"{k} {v['seconds']:.0f}/{v['max_rss_mb']:.0f}" for k, v in sorted(stages.items()))
        lines.append(f"- {task} seed {seed}: {cost}")
    if results["failures"]:
        lines += ["", "Failed stages:", ""] + [
            f"- {name}: {msg.splitlines()[0]}" for name, msg in results["failures"].items()
        ]
    return "\n".join(lines) + "\n"


def _fmt(x, digits: int = 4) -> str:
    return "n/a" if x is None or (isinstance(x, float) and math.isnan(x)) else f"{x:.{digits}f}"


def write_results(cfg, plan, runner, failures: dict, seconds: float) -> dict:
    """Collect success, MMD, distances and stage cost of every run into `<name>.json` and `.md`.

    Args:
        cfg: the experiment's `ExperimentConfig`.
        plan: its `Plan`.
        runner: the `StageRunner` whose markers hold each stage's time and memory.
        failures: stage name -> error, for the stages that failed.
        seconds: wall time of this invocation.

    Returns:
        The results dict written to `<name>.json`.
    """
    runs = []
    for task in cfg.tasks:
        for seed in cfg.seeds:
            run = run_results(cfg, plan, runner, task, seed)
            runs += split_by_task(run, cfg.eval_task_ids or cfg.task_ids) if cfg.task_ids else [run]
    # A table per task; with task ids, per task of the suite and for the suite, pooled over its tasks.
    groups = {name: [r for r in runs if r["task"] == name] for name in dict.fromkeys(r["task"] for r in runs)}
    if cfg.task_ids:
        groups |= {suite: [r for r in runs if r["suite"] == suite] for suite in cfg.tasks}
    tasks = {}
    for name, task_runs in groups.items():
        table = {c: p for c in condition_names(cfg) if (p := pooled(task_runs, c)) is not None}
        base = table.get("base")
        tasks[name] = {
            "pooled": table,
            "claims": claims(table, cfg.variant_conditions, task_runs),
            "base_in_band": None if base is None else 0.2 <= base["success"] <= 0.8,
        }
    results = {
        "name": cfg.name,
        "config": json.loads(json.dumps(asdict(cfg))),  # this invocation's, whatever a concurrent one wrote
        "tasks": tasks,
        "runs": runs,
        "failures": failures,
        "wall_s_this_invocation": seconds,
    }
    atomic_write(cfg.report_root / f"{cfg.name}.json", json.dumps(results, indent=2))
    atomic_write(cfg.report_root / f"{cfg.name}.md", markdown(cfg, results))
    return results
