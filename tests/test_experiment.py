"""`eval` and `experiment` end to end on real Meta-World with real (tiny) LeRobot policies."""

import json
import os
import signal
import subprocess
import time
from pathlib import Path

import draccus
import numpy as np
import pytest
import yaml
from lerobot.configs.policies import PreTrainedConfig
from lerobot.datasets import LeRobotDataset, LeRobotDatasetMetadata

from lerobot_resample.algorithm.labellers import noise_distance
from lerobot_resample.configs.evaluate import EvalConfig, EvalEpisodes
from lerobot_resample.configs.experiment import SHIPPED_CONFIGS, ExperimentConfig, Variant, env_flag_problem
from lerobot_resample.datasets.outputs import DatasetRef
from lerobot_resample.datasets.provenance import episode_origins
from lerobot_resample.evaluation.rollouts import INFO, STRIP, load_rollouts
from lerobot_resample.experiment.plan import Plan
from lerobot_resample.experiment.report import (
    check_paired_starts,
    expert_agreement_on_demos,
    label_disagreement,
    variant_claims,
)
from lerobot_resample.policies.normalizer_stats import normalized_features, normalizer_stats

from .conftest import SMALL_DIFFUSION, VENV_BIN, run_cli
from .test_pictures import assert_picture
from .test_robustness import lock_held_elsewhere

EXAMPLES = SHIPPED_CONFIGS

EVAL = [
    "--env.type=metaworld_state",
    "--env.task=pick-place-v3",
    "--env.episode_length=30",
    "--eval.n_episodes=2",
]


def test_eval_is_reproducible_on_fixed_seeds_and_records_the_visited_state_actions(tiny_diffusion, tmp_path):
    runs = []
    for name in ("a", "b"):
        out = tmp_path / name
        result = run_cli(
            "lerobot-resample", "eval", f"--policy.path={tiny_diffusion}", *EVAL, f"--output_dir={out}"
        )
        assert result.returncode == 0, result.stderr[-3000:]
        assert "95 % Wilson" in result.stdout
        runs.append((json.loads((out / INFO).read_text()), load_rollouts(out)))
    (info, rollouts), (info_b, rollouts_b) = runs
    assert_picture(tmp_path / "a" / STRIP)  # one cell per episode, in seed order
    assert [e["seed"] for e in info["per_episode"]] == [1_000_000, 1_000_001]
    assert info["per_episode"] == info_b["per_episode"]
    steps = sum(e["steps"] for e in info["per_episode"])
    assert rollouts["action"].shape == (steps, 4) and rollouts["observation.state"].shape == (steps, 4)
    assert rollouts["observation.environment_state"].shape == (steps, 35)
    np.testing.assert_array_equal(rollouts["action"], rollouts_b["action"])
    lo, hi = info["overall"]["wilson_95"]

    # Both episodes in one batch: the same episodes (per-episode diffusion noise), up to the float
    # rounding of a batched forward pass.
    batched = tmp_path / "batched"
    result = run_cli(
        "lerobot-resample",
        "eval",
        f"--policy.path={tiny_diffusion}",
        *EVAL,
        "--eval.batch_size=2",
        f"--output_dir={batched}",
    )
    assert result.returncode == 0, result.stderr[-3000:]
    for got, want in zip(
        json.loads((batched / INFO).read_text())["per_episode"], info["per_episode"], strict=True
    ):
        assert {k: got[k] for k in ("seed", "success", "steps")} == {
            k: want[k] for k in ("seed", "success", "steps")
        }
        assert got["sum_reward"] == pytest.approx(want["sum_reward"], rel=1e-5)
    batched_rollouts = load_rollouts(batched)
    np.testing.assert_array_equal(batched_rollouts["episode_index"], rollouts["episode_index"])
    np.testing.assert_allclose(batched_rollouts["action"], rollouts["action"], atol=1e-4)
    # Negative control: another episode's noise gives other actions.
    assert not np.allclose(batched_rollouts["action"][:30], rollouts["action"][30:60], atol=1e-4)
    assert 0 <= lo <= info["overall"]["pc_success"] / 100 <= hi <= 1

    again = run_cli(
        "lerobot-resample", "eval", f"--policy.path={tiny_diffusion}", *EVAL, f"--output_dir={tmp_path / 'a'}"
    )
    assert again.returncode == 2 and "--overwrite=true" in again.stderr
    # LeRobot's `--policy.<field>` overrides reach the checkpoint's config (here the device).
    old = tmp_path / "one_episode"
    result = run_cli(
        "lerobot-resample",
        "eval",
        f"--policy.path={tiny_diffusion}",
        *EVAL[:-1],
        "--eval.n_episodes=1",
        "--policy.device=cpu",
        f"--output_dir={old}",
    )
    assert result.returncode == 0, result.stderr[-3000:]
    old_info = json.loads((old / INFO).read_text())
    assert old_info["per_episode"] == info["per_episode"][:1]
    # lerobot-eval's layout: per_task / per_group / overall.
    assert old_info["per_task"][0]["metrics"]["successes"] == [info["per_episode"][0]["success"]]
    assert old_info["per_group"]["metaworld_state"]["n_episodes"] == old_info["overall"]["n_episodes"] == 1
    missing = run_cli(
        "lerobot-resample",
        "eval",
        f"--policy.path={tmp_path / 'nope'}",
        *EVAL,
        f"--output_dir={tmp_path / 'c'}",
    )
    assert missing.returncode == 2 and "--policy.path" in missing.stderr


MICRO = f"""
name: micro
output_dir: {{root}}
tasks: [pick-place-v3]
seeds: [0]
conditions: [base, refine, naive, random, resample, more_demos, dagger]
episode_length: 60
demos: 4
base_policy: {json.dumps([f for f in SMALL_DIFFUSION if not f.startswith(("--policy.device", "--policy.push"))])}
base_steps: 6
batch_size: 8
critic_steps: 10
critic_args: ["--batch_size=32", "--critic.n_policy_samples=2"]
critic_holdout_episodes: 1
augment_episodes: 2
augment_args: ["--num_candidates=3", "--validity_checks=3", "--exploratory_steps=4", "--horizon=8",
               "--require_success=false", "--trigger.threshold=-1", "--trigger.cooldown=20",
               "--trigger.max_triggers_per_episode=2", "--exploratory_frames=keep"]
augment_budget: 0.4
ratio: 0.2
ratio_sweep: [0.3]
ratio_sweep_from: [naive]
variants:
  k2alpha0:
    augment_args: ["--num_candidates=2", "--validity_checks=2"]
    critic_args: ["--critic.alpha=0"]
finetune_steps: 2
finetune_args: ["--policy.optimizer_lr=5e-5"]
finetune_replicates: 2
replicated_conditions: [refine, more_demos]
eval_episodes: 2
jobs: 2  # the side-by-side path (stages that need nothing of each other at once)
"""


@pytest.fixture(scope="module")
def micro_experiment(tmp_path_factory):
    root = tmp_path_factory.mktemp("experiment")
    config = root / "micro.yaml"
    config.write_text(MICRO.format(root=root / "out"))
    result = run_cli("lerobot-resample", "experiment", f"--config_path={config}", timeout=1200)
    assert result.returncode == 0, result.stdout[-3000:] + result.stderr[-3000:]
    return root / "out", config, result


def micro_run(out: Path) -> tuple[dict, dict]:
    """The micro experiment's results JSON and its one (task, seed) run."""
    results = json.loads((out / "micro.json").read_text())
    (run,) = results["runs"]
    return results, run


def micro_argv(out: Path, stage: str) -> list[str]:
    """The command line a micro-experiment stage ran."""
    return json.loads((out / "stages" / f"pick-place-v3__seed0__{stage}.json").read_text())["argv"]


def test_experiment_runs_every_condition_on_the_shared_evaluation_seeds(micro_experiment):
    out, _, _ = micro_experiment
    _, run = micro_run(out)
    assert set(run["conditions"]) == {
        "base",
        "refine",
        "naive",
        "random",
        "resample",
        "naive@0.3",
        "resample_k2alpha0",
        "more_demos",
        "dagger",
    }
    for name, entry in run["conditions"].items():
        assert (
            entry["n_episodes"] == 2 and np.isfinite(entry["mmd_policy"]) and np.isfinite(entry["mmd_data"])
        )
        assert (entry["recovery_frames"] > 0) == (name not in ("base", "refine"))
        # Every condition lists its episodes on the shared evaluation seeds, for paired tests.
        assert [e["seed"] for e in entry["episodes"]] == [1_000_000, 1_000_001]
        assert sum(e["success"] for e in entry["episodes"]) == entry["successes"]
    # ... and each seed started from one state in every condition, another for the other seed.
    starts = {tuple(e["start"] for e in entry["episodes"]) for entry in run["conditions"].values()}
    assert len(starts) == 1 and len(set(*starts)) == 2


def test_a_report_refuses_to_pair_episodes_of_one_seed_that_started_from_different_states():
    def entry(*starts):
        return {"episodes": [{"seed": 7 + i, "success": True, "start": s} for i, s in enumerate(starts)]}

    check_paired_starts({"base": entry("aa", "bb"), "refine": entry("aa", "bb")})
    check_paired_starts({"base": entry("aa"), "old": {"episodes": [{"seed": 7, "success": False}]}})
    with pytest.raises(
        RuntimeError, match="evaluation seed 8 started from different states in base and refine"
    ):
        check_paired_starts({"base": entry("aa", "bb"), "refine": entry("aa", "cc")})


def test_resample_reports_every_selection_mode_and_the_paired_claims(micro_experiment):
    out, _, _ = micro_experiment
    results, run = micro_run(out)
    modes = run["conditions"]["resample"]["selection"]
    assert set(modes) == {"affine", "zscore", "rank", "log", "raw"}
    assert all(m["triggers"] == modes["affine"]["triggers"] > 0 for m in modes.values())
    assert "selection" not in run["conditions"]["naive"]
    paired = results["tasks"]["pick-place-v3"]["claims"]["resample > naive"]
    assert paired["pairs"] == 2 and 0 <= paired["p_mcnemar"] <= 1


def test_the_critic_along_the_base_rollouts_and_the_data_mmd_are_reported(micro_experiment):
    out, _, _ = micro_experiment
    _, run = micro_run(out)
    # The critic's c along the base policy's evaluation rollouts, by outcome (5 progress bins).
    along = run["critic_along_base_rollouts"]
    for outcome in ("succeeded", "failed"):
        has = any(e["success"] == (outcome == "succeeded") for e in run["conditions"]["base"]["episodes"])
        assert (along[outcome] is not None) == has and (not has or len(along[outcome]) == 5)
    # The demos-only conditions train on the demos: their data MMD is the same number.
    assert run["conditions"]["base"]["mmd_data"] == run["conditions"]["refine"]["mmd_data"]


def test_every_stage_records_its_cost_and_every_strategy_gets_the_same_frame_budget(micro_experiment):
    out, _, _ = micro_experiment
    _, run = micro_run(out)
    for stage in (
        "demos",
        "base",
        "critic",
        "critic_after",
        "augment_resample",
        "mix_naive",
        "finetune_refine",
        "eval_resample",
    ):
        assert run["stages"][stage]["seconds"] > 0 and run["stages"][stage]["max_rss_mb"] > 100
    # Every strategy got the same frame budget.
    ratios = {
        s: next(a for a in micro_argv(out, f"mix_{s}") if a.startswith("--ratio="))
        for s in ("naive", "random", "resample")
    }
    assert len(set(ratios.values())) == 1


def test_variants_and_sweep_points_run_with_their_own_flags_data_and_critic(micro_experiment):
    out, _, _ = micro_experiment
    ratios = {
        s: next(a for a in micro_argv(out, f"mix_{s}") if a.startswith("--ratio="))
        for s in ("naive", "resample")
    }
    assert micro_argv(out, "augment_resample_k2alpha0")[-2:] == ["--num_candidates=2", "--validity_checks=2"]
    # Every fine-tune, the demos-only control included, gets the same extra training flags.
    assert all(
        "--policy.optimizer_lr=5e-5" in micro_argv(out, f"finetune_{c}")
        for c in ("refine", "naive", "resample_k2alpha0")
    )
    assert "--policy.optimizer_lr=5e-5" not in micro_argv(out, "base")
    k2 = json.loads(
        (
            out / "pick-place-v3" / "seed0" / "recovery_resample_k2alpha0" / "meta" / "resample_augment.json"
        ).read_text()
    )
    assert k2["config"]["num_candidates"] == 2  # the variant's flag wins over augment_args'
    # A sweep point mixes its own source's recovery data: here a baseline's (dose control).
    assert any(a.endswith("/recovery_naive") for a in micro_argv(out, "mix_naive@0.3"))
    assert micro_argv(out, "mix_naive@0.3")[-1] == "--ratio=0.300000"
    assert "--critic.alpha=0" in micro_argv(
        out, "critic_resample_k2alpha0"
    ) and "--critic.alpha=0" not in micro_argv(out, "critic")
    critic_of = {
        s: next(a for a in micro_argv(out, f"augment_{s}") if a.startswith("--critic.path="))
        for s in ("resample", "resample_k2alpha0")
    }
    assert (
        "/critic/" in critic_of["resample"] and "/critic_resample_k2alpha0/" in critic_of["resample_k2alpha0"]
    )
    assert micro_argv(out, "mix_resample_k2alpha0")[-1] == ratios["resample"]


def test_the_positive_controls_add_expert_data_at_the_strategies_budget_with_the_bases_stats(
    micro_experiment,
):
    out, _, _ = micro_experiment
    run_dir = out / "pick-place-v3" / "seed0"
    ratio = next(a for a in micro_argv(out, "mix_naive") if a.startswith("--ratio="))
    base = run_dir / "base" / "checkpoints" / "last" / "pretrained_model"
    features = normalized_features(PreTrainedConfig.from_pretrained(base))
    base_stats = normalizer_stats(base, "base")
    for control in ("more_demos", "dagger"):
        argv = micro_argv(out, f"mix_{control}")
        assert ratio in argv and "--stats=policy" in argv  # the strategies' budget, the base's stats
        mixed = LeRobotDatasetMetadata(f"local/pick_place_v3_mix_{control}", root=run_dir / f"mix_{control}")
        for key in features:
            for stat in ("min", "max"):
                np.testing.assert_array_equal(mixed.stats[key][stat], base_stats[key][stat])
        origins = episode_origins(LeRobotDataset(mixed.repo_id, root=mixed.root))
        added = origins[origins.episode_index >= 4]  # after the 4 demos
        assert len(added) >= 1
        if control == "more_demos":
            # Scripted demos from seeds no other stage resets at (the demos' own start at 0).
            assert set(added.strategy) == {"demo"} and added.rollout_seed.min() >= 500
            assert "--seed=500" in micro_argv(out, "collect_more_demos")
        else:
            assert set(added.strategy) == {"naive"} and added.rollout_seed.min() >= 100_000
            assert {"--relabel=expert", "--require_success=false"} <= set(micro_argv(out, "augment_dagger"))


def test_every_condition_reports_how_much_of_the_bases_failures_its_data_covers(micro_experiment):
    out, _, _ = micro_experiment
    _, run = micro_run(out)
    assert set(run["critic_report"]) >= {"auroc_demo_vs_noisy", "c_policy", "c_random"}
    for name, entry in run["conditions"].items():
        assert 0.0 <= entry["failure_coverage"] <= 1.0, name
        assert ("recovery_episodes" in entry) == (name not in ("base", "refine")), name
    # base and refine train on the demos alone: the same coverage.
    assert run["conditions"]["base"]["failure_coverage"] == run["conditions"]["refine"]["failure_coverage"]
    agreement = run["conditions"]["dagger"]["expert_agreement"]
    assert agreement["frames"] > 0 and agreement["demo_noise"] == pytest.approx(noise_distance(0.1, 4))


def test_the_scripted_expert_agrees_with_the_demos_it_made_within_their_noise(demo_dataset):
    cfg, _ = demo_dataset
    agreement = expert_agreement_on_demos(
        "metaworld_state", "pick-place-v3", cfg.dataset.repo_id, cfg.root, noise_std=0.1
    )
    # Clipping to the action space shortens some of the noise: at most the noise's mean length.
    assert 0.5 * agreement["demo_noise"] < agreement["on_demos"] <= 1.05 * agreement["demo_noise"]
    # Negative control: another task's expert at the same states disagrees far beyond the noise.
    other = expert_agreement_on_demos("metaworld_state", "push-v3", cfg.dataset.repo_id, cfg.root, 0.1)
    assert other["on_demos"] > 2 * agreement["demo_noise"]


def test_the_smoothed_expert_keeps_the_demos_labels_and_blends_across_a_threshold(demo_dataset):
    """`expert_smooth` at the demos' own states stays near the demonstrator (within about its noise),
    and along a line of hand positions through a state where the raw expert's labels jump (a
    distance test flipping; the negative control), its labels move in small steps; the same state
    gets the same label from two instances."""
    from lerobot_resample.algorithm.labellers import make_labeller
    from lerobot_resample.envs import MetaworldStateEnvConfig

    cfg, _ = demo_dataset
    smooth = expert_agreement_on_demos(
        "metaworld_state", "pick-place-v3", cfg.dataset.repo_id, cfg.root, 0.1, labeller="expert_smooth"
    )
    assert smooth["labeller"] == "expert_smooth" and smooth["on_demos"] <= 1.5 * smooth["demo_noise"]

    env_cfg = MetaworldStateEnvConfig(task="pick-place-v3")
    low, high = -np.ones(4), np.ones(4)
    expert, smoothed = (make_labeller(n, env_cfg, low, high) for n in ("expert", "expert_smooth"))
    frame = LeRobotDataset(cfg.dataset.repo_id, root=cfg.root)[0]
    obs = {
        "agent_pos": frame["observation.state"].numpy(),
        "environment_state": frame["observation.environment_state"].numpy(),
    }
    puck = obs["environment_state"][:3]

    def along(labeller):  # hand positions from 6 cm to 0 cm above and beside the puck, 1 mm apart
        labels = []
        for t in np.linspace(0.06, 0.0, 61):
            agent_pos = obs["agent_pos"].astype(np.float64)
            agent_pos[:3] = puck + np.array([t, 0.0, t])
            labels.append(labeller.label({**obs, "agent_pos": agent_pos}))
        return np.linalg.norm(np.diff(np.stack(labels), axis=0), axis=1)

    raw_steps, smooth_steps = along(expert), along(smoothed)
    assert raw_steps.max() > 0.5  # the threshold machine jumps somewhere on the line
    assert smooth_steps.max() < 0.5 * raw_steps.max()
    again = make_labeller("expert_smooth", env_cfg, low, high)
    assert np.array_equal(smoothed.label(obs), again.label(obs))


def test_the_dagger_labeller_reaches_the_augment_and_the_default_keeps_the_stage_key(tmp_path):
    default = ExperimentConfig(name="d", output_dir=str(tmp_path), conditions=["base", "dagger"])
    argv = Plan(default).augment_stage("pick-place-v3", 0, "dagger").argv
    assert argv[-3:] == ["--strategy=naive", "--relabel=expert", "--require_success=false"]
    smooth = ExperimentConfig(
        name="d", output_dir=str(tmp_path), conditions=["base", "dagger"], dagger_labeller="expert_smooth"
    )
    smooth.validate()
    assert "--relabel=expert_smooth" in Plan(smooth).augment_stage("pick-place-v3", 0, "dagger").argv
    bad = ExperimentConfig(
        name="d", output_dir=str(tmp_path), conditions=["base", "dagger"], dagger_labeller="policy"
    )
    with pytest.raises(ValueError, match="--dagger_labeller=policy would keep the executed actions"):
        bad.validate()


def test_the_report_table_and_plots_are_written(micro_experiment):
    out, _, result = micro_experiment
    assert "resample_k2alpha0 > resample" in (out / "micro.md").read_text()
    table = (out / "micro.md").read_text()
    assert "| resample |" in table and "resample > naive" in table
    assert "| condition | pick-place-v3 |" in result.stdout
    for plot in ("coverage_separation", "branch_coverage", "coverage_map", "ratio_sweep", "success"):
        assert (out / "plots" / "micro" / f"{plot}_pick-place-v3_seed0.png").stat().st_size > 5000


def test_experiment_rerun_skips_every_finished_stage(micro_experiment):
    out, config, _ = micro_experiment
    before = {p.name: json.loads(p.read_text())["finished_at"] for p in (out / "stages").glob("*.json")}
    result = run_cli("lerobot-resample", "experiment", f"--config_path={config}")
    assert result.returncode == 0, result.stderr[-3000:]
    after = {p.name: json.loads(p.read_text())["finished_at"] for p in (out / "stages").glob("*.json")}
    assert after == before and len(before) >= 20
    assert result.stderr.count("up to date, skipped") == len(before)


def test_fine_tune_replicates_run_evaluate_and_give_the_replicated_claim(micro_experiment):
    """`finetune_replicates: 2` of refine and more_demos: each trains twice (seeds 0 and 100) and each
    fine-tune is evaluated; the results list both replicates, pool them, and the control's claim
    against refine is tested over the replicates. The other conditions keep one fine-tune."""
    out, _, _ = micro_experiment
    stages = out / "stages"
    for condition in ("refine", "more_demos"):
        for name, seed in ((f"finetune_{condition}", 0), (f"finetune_{condition}_r1", 100)):
            argv = json.loads((stages / f"pick-place-v3__seed0__{name}.json").read_text())["argv"]
            assert f"--seed={seed}" in argv
        assert (stages / f"pick-place-v3__seed0__eval_{condition}_r1.json").is_file()
    assert not (stages / "pick-place-v3__seed0__finetune_resample_r1.json").exists()
    results, run = micro_run(out)
    for condition in ("refine", "more_demos"):
        entry = run["conditions"][condition]
        assert [(r["replicate"], r["finetune_seed"], r["n_episodes"]) for r in entry["replicates"]] == [
            (0, 0, 2),
            (1, 100, 2),
        ]
        assert entry["replicates"][0]["episodes"] == entry["episodes"]
        assert results["tasks"]["pick-place-v3"]["pooled"][condition]["n_episodes"] == 4
    for condition in ("base", "resample"):  # one base; resample is not among the replicated
        assert "replicates" not in run["conditions"][condition]
        assert results["tasks"]["pick-place-v3"]["pooled"][condition]["n_episodes"] == 2
    claim = results["tasks"]["pick-place-v3"]["claims"]["more_demos > refine"]
    assert claim["replicated"]["units"] == 2 and claim["replicated"]["pairs"] == 4
    assert "replicated" not in results["tasks"]["pick-place-v3"]["claims"]["resample > refine"]
    assert "fine-tune replicates" in (out / "micro.md").read_text()


def test_another_seed_runs_beside_a_running_one_sharing_its_demos(micro_experiment):
    """`--seeds=[1]` beside a run of seed 0 (its lock held by another process): not refused, the
    shared demos stage is skipped, seed 1 gets its own stages. Seed 0 itself is refused."""
    out, config, _ = micro_experiment
    settings = yaml.safe_load(config.read_text())
    for resample_only in ("variants", "ratio_sweep", "ratio_sweep_from", "replicated_conditions"):
        settings.pop(resample_only)
    settings.update(name="micro_base", conditions=["base"], report_dir=str(out.parent / "base_only"))
    base_only = out.parent / "base_only.yaml"
    base_only.write_text(yaml.safe_dump(settings))
    with lock_held_elsewhere(out / "pick-place-v3" / "seed0"):
        beside = run_cli("lerobot-resample", "experiment", f"--config_path={base_only}", "--seeds=[1]")
        same = run_cli("lerobot-resample", "experiment", f"--config_path={base_only}", "--seeds=[0]")
    assert beside.returncode == 0, beside.stderr[-3000:]
    assert "stage pick-place-v3/demos: up to date, skipped" in beside.stderr
    assert (out / "stages" / "pick-place-v3__seed1__eval_base.json").is_file()
    assert same.returncode == 2 and "is being written by another run" in same.stderr


def test_experiment_cli_refuses_bad_settings_before_any_work(tmp_path):
    config = tmp_path / "bad.yaml"
    config.write_text(f"name: bad\noutput_dir: {tmp_path / 'out'}\ntasks: [pick-place-v9]\n")
    result = run_cli("lerobot-resample", "experiment", f"--config_path={config}")
    assert result.returncode == 2 and "pick-place-v9" in result.stderr and not (tmp_path / "out").exists()


def test_eval_refuses_a_batch_size_below_one(tmp_path):
    cfg = EvalConfig(
        policy_path=str(tmp_path), output_dir=str(tmp_path / "out"), eval=EvalEpisodes(batch_size=0)
    )
    with pytest.raises(ValueError, match="--eval.batch_size must be >= 1"):
        cfg.validate()


@pytest.mark.parametrize(
    "settings, message",
    [
        ({"ratio": 0.5, "augment_budget": 0.4}, "--augment_budget"),
        ({"eval_batch_size": 0}, "--eval_batch_size must be >= 1"),
        ({"finetune_replicates": 0}, "--finetune_replicates must be >= 1"),
        (
            {"replicated_conditions": ["base"]},
            r"--replicated_conditions must be fine-tuned conditions.*\['base'\]",
        ),
        ({"replicated_conditions": ["dagger"]}, r"--replicated_conditions .*got \['dagger'\]"),
        ({"variants": {"K-16": Variant()}}, "--variants.*K-16"),
        ({"ratio_sweep": [0.1], "ratio_sweep_from": ["resample_long"]}, "--ratio_sweep_from.*resample_long"),
        (
            {"conditions": ["base", "refine", "resample"], "variants": {"naive_expert": Variant()}},
            "--variants.naive_expert varies naive: add it to --conditions",
        ),
        ({"demos_per_seed": True, "seeds": [0, 100]}, "--seeds must lie in \\[0, 99\\]"),
        ({"demos_per_seed": True, "demos": 600}, "--demos=600 with --demos_per_seed=true"),
        ({"env_type": "libero", "tasks": ["libero_spatial"]}, "no scripted expert.*--demos_dataset.repo_id"),
        (
            {"demos_dataset": DatasetRef("local/d", "nowhere")},
            "--demos_dataset.root=nowhere holds no LeRobotDataset",
        ),
        ({"base_checkpoint": "nowhere"}, "--base_checkpoint=nowhere"),
        ({"task_ids": [0, 1]}, "--task_ids: --env_type=metaworld_state has one task per env"),
        ({"task_ids": [0, 0]}, "--task_ids must be distinct"),
        ({"recovery_tasks": [1]}, "--recovery_tasks and --eval_task_ids choose among --task_ids"),
        ({"env_args": ["--env.task=x"]}, r"--env_args holds env flags of the stages.*got \[.--env.task=x.\]"),
        ({"env_args": ["--policy.device=cpu"]}, r"--env_args holds.*got \[.--policy.device=cpu.\]"),
        # Parsed with the env type's own config before any stage, not in the first stage that builds it.
        ({"env_args": ["--env.fps=abc"]}, r"--env_args \['--env.fps=abc'\] for --tasks pick-place-v3: `fps`"),
        ({"env_args": ["--env.camera=x"]}, r"--env.camera is not a field of --env_type=metaworld_state"),
    ],
)
def test_experiment_refuses_bad_settings(tmp_path, settings, message):
    cfg = ExperimentConfig(name="bad", output_dir=str(tmp_path / "out"), **settings)
    with pytest.raises(ValueError, match=message):
        cfg.validate()
    assert not (tmp_path / "out").exists()


@pytest.mark.parametrize(
    "flag, fix",
    [
        ("--env.type=libero", "--env_type=<type>"),
        ("--env.task=reach-v3", "--tasks="),
        ("--env.episode_length=100", "--env_args='[--env.episode_length=100]'"),
    ],
)
def test_lerobot_env_flags_given_to_the_experiment_are_refused_with_its_spelling(tmp_path, flag, fix):
    """The experiment plans an env per task, so `--env.<field>` (LeRobot's spelling) is refused in one
    line that names the experiment's flag, before any stage; negative control: without it, the
    config parses and would run."""
    out = tmp_path / "out"
    args = ["experiment", "--config_path=quick", f"--output_dir={out}"]
    result = run_cli("lerobot-resample", *args, flag)
    assert result.returncode == 2 and fix in result.stderr, result.stderr[-2000:]
    errors = [line for line in result.stderr.splitlines() if "ERROR" in line]
    assert len(errors) == 1 and flag.split("=")[0] in errors[0] and "Traceback" not in result.stderr
    assert not out.exists()
    assert env_flag_problem(["--config_path=quick", f"--output_dir={out}"]) is None


def test_a_suite_config_refuses_sources_outside_its_tasks_and_a_critic_after_the_mix(tmp_path, demo_dataset):
    """The task-id settings of a multi-task env (LIBERO), checked against the env type's own config."""
    dataset_cfg = demo_dataset[0].dataset
    suite = {
        "env_type": "libero",
        "tasks": ["libero_spatial"],
        "task_ids": [0, 1],
        "demos_dataset": DatasetRef(dataset_cfg.repo_id, str(dataset_cfg.root)),
    }
    ExperimentConfig(name="ok", output_dir=str(tmp_path / "out"), critic_after=False, **suite).validate()
    inside = ExperimentConfig(
        name="bad", output_dir=str(Path(dataset_cfg.root) / "out"), critic_after=False, **suite
    )
    with pytest.raises(ValueError, match="--output_dir=.* is inside the input --demos_dataset.root"):
        inside.validate()  # stages would write into the recorded demos
    for settings, message in [
        ({"recovery_tasks": [2]}, r"--recovery_tasks \[2\] are not among --task_ids=\[0, 1\]"),
        ({"critic_after": True}, "--critic_after=true trains one critic on the mix"),
        (
            {"eval_task_ids": [10]},
            r"--eval_task_ids: --env.task_ids=\[0, 1, 10\]: libero_spatial has tasks 0..9",
        ),
        ({"demos_per_seed": True}, "--demos_per_seed=true collects each seed's demos"),
        (
            {"report_dir": str(Path(dataset_cfg.root) / "report")},
            "--report_dir=.* is inside the input --demos_dataset.root",
        ),
    ]:
        cfg = ExperimentConfig(
            name="bad", output_dir=str(tmp_path / "out"), **{"critic_after": False, **suite, **settings}
        )
        with pytest.raises(ValueError, match=message):
            cfg.validate()
    assert not (tmp_path / "out").exists()


def test_variants_of_each_strategy_name_their_condition_and_run_that_strategy(tmp_path):
    expert = Variant(augment_args=["--relabel=expert"])
    cfg = ExperimentConfig(
        name="labels",
        output_dir=str(tmp_path / "out"),
        variants={"expert": expert, "naive_expert": expert, "random_expert": expert},
    )
    cfg.validate()
    assert cfg.variant_conditions == ["resample_expert", "naive_expert", "random_expert"]
    plan = Plan(cfg)
    for condition, strategy in [
        ("resample_expert", "resample"),
        ("naive_expert", "naive"),
        ("random_expert", "random"),
    ]:
        argv = plan.augment_stage("pick-place-v3", 0, condition).argv
        assert f"--strategy={strategy}" in argv and argv[-1] == "--relabel=expert"
        assert any(a.startswith("--critic.path=") for a in argv) == (strategy != "naive")
    # Each variant against its own strategy and refine; resample_expert against the DAgger-style ones.
    pairs = variant_claims(cfg.variant_conditions)
    assert ("naive_expert", "naive") in pairs and ("resample_expert", "naive_expert") in pairs
    assert ("resample_expert", "random_expert") in pairs and ("random_expert", "refine") in pairs


def test_a_variant_without_critic_args_branches_with_the_demo_critic_and_its_sweep_mixes_its_data(tmp_path):
    cfg = ExperimentConfig(
        name="plan",
        output_dir=str(tmp_path / "out"),
        variants={"k2": Variant(augment_args=["--num_candidates=2"])},
        ratio_sweep=[0.3],
        ratio_sweep_from=["resample_k2"],
    )
    cfg.validate()
    plan = Plan(cfg)
    critic_of = {
        c: next(a for a in plan.augment_stage("pick-place-v3", 0, c).argv if a.startswith("--critic.path="))
        for c in ("resample", "resample_k2")
    }
    assert critic_of["resample_k2"] == critic_of["resample"] and "/critic/" in critic_of["resample"]
    mix = plan.mix_stage("pick-place-v3", 0, "resample_k2@0.3", "resample_k2", 0.3)
    assert any(a.endswith("/recovery_resample_k2") for a in mix.argv) and mix.argv[-1] == "--ratio=0.300000"
    # Its recovery data, and the base whose normaliser stats it carries (finetune_stats: base).
    assert mix.inputs == ["pick-place-v3/seed0/augment_resample_k2", "pick-place-v3/seed0/base"]
    assert "--stats=policy" in mix.argv


def test_label_disagreement_weights_each_relabelled_episode_by_its_frames():
    episodes = [
        {"length": 30, "label_disagreement": 0.5},
        {"length": 10, "label_disagreement": 0.1},
        {"length": 99},  # policy-labelled: no disagreement to count
    ]
    assert label_disagreement(episodes) == pytest.approx((30 * 0.5 + 10 * 0.1) / 40)
    assert label_disagreement([{"length": 5}]) is None  # nothing relabelled: no value, not 0


def _actions(root):
    import pandas as pd

    frames = pd.concat([pd.read_parquet(p) for p in sorted((root / "data").rglob("*.parquet"))])
    return np.stack(frames["action"].to_numpy()), np.stack(frames["observation.environment_state"].to_numpy())


def test_demos_per_seed_give_each_training_seed_demos_of_its_own(tmp_path):
    shared = Plan(ExperimentConfig(name="shared", output_dir=str(tmp_path / "shared"), seeds=[2, 3]))
    # Off: one demo set for every seed, collected from seed 0 as before (earlier runs' stage keys).
    assert shared.collect_stage("pick-place-v3", 2).argv == shared.collect_stage("pick-place-v3", 3).argv
    assert "--seed=0" in shared.collect_stage("pick-place-v3", 2).argv
    cfg = ExperimentConfig(
        name="own",
        output_dir=str(tmp_path / "own"),
        seeds=[2, 3],
        demos=2,
        demos_per_seed=True,
        critic_holdout_episodes=1,
    )
    cfg.validate()
    plan = Plan(cfg)
    stages = {seed: plan.collect_stage("pick-place-v3", seed) for seed in (2, 3)}
    assert [stages[s].name for s in (2, 3)] == ["pick-place-v3/seed2/demos", "pick-place-v3/seed3/demos"]
    assert "--seed=2000" in stages[2].argv and "--seed=3000" in stages[3].argv
    # Every stage that reads demos reads its own seed's.
    own = str(plan.demos("pick-place-v3", 3))
    assert own.endswith("seed3/demos")
    for stage in (
        plan.base_stage("pick-place-v3", 3),
        plan.critic_stage("pick-place-v3", 3),
        plan.augment_stage("pick-place-v3", 3, "resample"),
        plan.mix_stage("pick-place-v3", 3, "resample", "resample", 0.2),
        plan.finetune_stage("pick-place-v3", 3, "refine"),
    ):
        assert any(a.endswith(f"={own}") for a in stage.argv), stage.name
    assert plan.base_stage("pick-place-v3", 3).inputs == ["pick-place-v3/seed3/demos"]
    # Collected for real, the two seeds' demos are different episodes.
    for seed in (2, 3):
        result = run_cli(*stages[seed].argv)
        assert result.returncode == 0, result.stderr[-3000:]
    (a2, s2), (a3, s3) = (_actions(plan.demos("pick-place-v3", seed)) for seed in (2, 3))
    assert not np.allclose(s2[0], s3[0]) and not np.array_equal(a2[: len(a3)], a3[: len(a2)])


def test_fair_mixes_take_rollout_order_and_count_the_fine_tuned_policys_trainable_frames(tmp_path):
    plain = Plan(ExperimentConfig(name="plain", output_dir=str(tmp_path / "plain")))
    assert plain.mix_stage("pick-place-v3", 0, "random", "random", 0.2).argv[-1] == "--ratio=0.200000"
    fair = Plan(ExperimentConfig(name="fair", output_dir=str(tmp_path / "fair"), fair_mixes=True))
    argv = fair.mix_stage("pick-place-v3", 0, "random", "random", 0.2).argv
    base = fair.checkpoint("pick-place-v3", 0, "base")
    assert argv[-3:] == ["--order=rollout", "--count=trainable", f"--policy.path={base}"]


@pytest.mark.parametrize("path", sorted(EXAMPLES.glob("*.yaml")), ids=lambda p: p.stem)
def test_every_example_experiment_config_parses_and_validates(path, demo_dataset, untrained_diffusion):
    cfg = draccus.parse(ExperimentConfig, config_path=str(path), args=[])
    if cfg.recorded_demos:  # LIBERO's: its demos are downloaded, not shipped; any dataset stands in
        cfg.demos_dataset = DatasetRef(cfg.demos_dataset.repo_id, str(demo_dataset[0].dataset.root))
    if cfg.base_checkpoint is not None:  # a screen's second schedule: the first's base, trained by it
        cfg.base_checkpoint = str(untrained_diffusion)
    cfg.validate()
    assert cfg.name == path.stem  # results land under the name of the file that made them


def test_the_preregistered_confirmation_differs_from_the_headline_only_where_it_says():
    headline, confirm = (
        draccus.parse(ExperimentConfig, config_path=str(EXAMPLES / f"{name}.yaml"), args=[])
        for name in ("protocol_push10k", "confirm_push10k")
    )
    differs = {k for k, v in vars(confirm).items() if vars(headline)[k] != v}
    assert differs == {"name", "output_dir", "seeds", "demos_per_seed", "variants", "fair_mixes", "eval_seed"}
    assert confirm.seeds == [2, 3] and confirm.eval_seed == 2_000_000
    assert confirm.variants["nocritic"].augment_args == ["--selection=random"]


def test_the_preregistered_headroom_protocol_is_the_confirmation_on_another_task_and_seeds():
    confirm, headroom = (
        draccus.parse(ExperimentConfig, config_path=str(EXAMPLES / f"{name}.yaml"), args=[])
        for name in ("confirm_push10k", "headroom_pick_place_wall")
    )
    differs = {k for k, v in vars(headroom).items() if vars(confirm)[k] != v}
    assert differs == {"name", "output_dir", "tasks", "seeds", "eval_seed"}
    assert headroom.tasks == ["pick-place-wall-v3"] and headroom.seeds == [1, 2]
    assert headroom.eval_seed == 4_000_000  # the screen chose the task on seeds from 3 000 000


def test_the_replicated_extension_is_the_preregistered_run_plus_replicates_on_its_own_stages():
    """The extension reads the pre-registered run's stages: same settings and output folder, so every
    first fine-tune and evaluation is the same command (and stage key); only the replicates are new."""
    run, extension = (
        draccus.parse(ExperimentConfig, config_path=str(EXAMPLES / f"{name}.yaml"), args=[])
        for name in ("prereg_pick_place_wall_d25", "prereg_pick_place_wall_d25_replicates")
    )
    differs = {k for k, v in vars(extension).items() if vars(run)[k] != v}
    assert differs == {"name", "finetune_replicates", "replicated_conditions"}
    assert extension.finetune_replicates == 4 and extension.replicated_conditions == [
        "refine",
        "resample",
        "more_demos",
    ]
    assert [extension.replicates(c) for c in ("base", "refine", "naive", "more_demos", "dagger")] == [
        1,
        4,
        1,
        4,
        1,
    ]
    task = "pick-place-wall-v3"
    first, second = Plan(run), Plan(extension)
    for seed in run.seeds:
        for condition in ("refine", "resample", "naive", "more_demos"):
            stages = [
                (p.finetune_stage(task, seed, condition), p.eval_stage(task, seed, condition, []))
                for p in (first, second)
            ]
            assert [(s.name, s.argv) for s in stages[0]] == [(s.name, s.argv) for s in stages[1]]


def test_every_repo_id_the_plan_writes_is_one_the_commands_accept(tmp_path):
    from lerobot_resample.configs.experiment import condition_names
    from lerobot_resample.utils.names import check_repo_id

    cfg = ExperimentConfig(
        output_dir=str(tmp_path),
        ratio_sweep=[0.1, 0.3],
        ratio_sweep_from=["naive", "resample"],
        variants={"prev": Variant(), "naive_expert": Variant()},
    )
    cfg.validate()
    names = condition_names(cfg)
    assert "naive@0.3" in names and "resample_prev" in names  # the sweep's '@' and a variant
    for what in ["demos", *(f"{kind}_{c}" for c in names for kind in ("recovery", "mix"))]:
        check_repo_id(Plan.repo("pick-place-v3", what), "--repo_id")


def test_device_reaches_every_stage_off_the_cpu_and_no_stage_key_on_it(tmp_path):
    """`device: cuda` puts the trainings, the critic, augment and eval on the GPU; on the CPU (the
    default) the stage commands are the ones earlier runs keyed."""
    task = "pick-place-v3"
    stages = {}
    for device in ("cpu", "cuda"):
        plan = Plan(ExperimentConfig(output_dir=str(tmp_path / device), device=device))
        stages[device] = [
            plan.base_stage(task, 0),
            plan.critic_stage(task, 0),
            plan.augment_stage(task, 0, "resample"),
            plan.eval_stage(task, 0, "base", []),
            plan.finetune_stage(task, 0, "refine"),
        ]
    device_flags = [[a for a in s.argv if a.split("=")[0].endswith("device")] for s in stages["cuda"]]
    assert device_flags == [
        ["--policy.device=cuda"],
        ["--device=cuda"],
        ["--device=cuda"],
        ["--policy.device=cuda"],
        ["--policy.device=cuda"],
    ]
    assert [[a for a in s.argv if a.split("=")[0].endswith("device")] for s in stages["cpu"]] == [
        ["--policy.device=cpu"],
        [],
        [],
        [],
        ["--policy.device=cpu"],
    ]


def test_a_critic_stage_saves_along_the_way_and_resumes_without_its_key_moving(tmp_path):
    """The critic checkpoints every `checkpoint_every` steps and a cut-off one continues with
    `train-critic --resume=true` (test_coverage_critic.py: bitwise the uninterrupted critic); how
    often it saves is a run flag, so the stage's key is the one earlier runs had."""
    task = "pick-place-v3"
    often = Plan(ExperimentConfig(output_dir=str(tmp_path), critic_steps=10_000, checkpoint_every=1000))
    rarely = Plan(ExperimentConfig(output_dir=str(tmp_path), critic_steps=10_000, checkpoint_every=20_000))
    critic, other = often.critic_stage(task, 0), rarely.critic_stage(task, 0)
    assert critic.run_flags == ["--save_freq=1000"] and other.run_flags == ["--save_freq=10000"]
    assert critic.argv == other.argv and not any(a.startswith("--save_freq") for a in critic.argv)
    assert critic.resumable and critic.resume_argv == [*critic.argv, "--resume=true"]
    out = Path(critic.outputs[0])
    assert critic.resume_from == out / "checkpoints" / "last" / "pretrained_model" / "train_config.json"
    assert critic.checkpoints == out / "checkpoints"


def test_a_fine_tune_replicate_trains_with_its_own_seed_and_the_first_keeps_the_stage_keys(tmp_path):
    """Replicate r of a condition: the same data and base, `--seed=<training seed> + 100 r`, its own
    output and evaluation; replicate 0 is the stage that a config without replicates runs."""
    task = "pick-place-v3"
    single = Plan(ExperimentConfig(output_dir=str(tmp_path)))
    plan = Plan(ExperimentConfig(output_dir=str(tmp_path), finetune_replicates=3))
    for condition in ("refine", "resample"):
        first = plan.finetune_stage(task, 4, condition, 0)
        assert (first.name, first.argv) == (
            single.finetune_stage(task, 4, condition).name,
            single.finetune_stage(task, 4, condition).argv,
        )
        second = plan.finetune_stage(task, 4, condition, 2)
        assert second.name == f"{task}/seed4/finetune_{condition}_r2" and "--seed=204" in second.argv
        assert "--seed=4" in first.argv and second.outputs != first.outputs
        # Negative control: nothing else of the command differs (same data, base, steps).
        assert [a for a in second.argv if not a.startswith(("--seed", "--output_dir"))] == [
            a for a in first.argv if not a.startswith(("--seed", "--output_dir"))
        ]
        evaluation = plan.eval_stage(task, 4, condition, [second.name], 2)
        assert evaluation.name == f"{task}/seed4/eval_{condition}_r2" and evaluation.inputs == [second.name]
        assert f"--policy.path={plan.checkpoint(task, 4, condition, 2)}" in evaluation.argv
        assert plan.checkpoint(task, 4, condition, 2).is_relative_to(second.outputs[0])
        assert (
            plan.eval_stage(task, 4, condition, [], 0).argv == single.eval_stage(task, 4, condition, []).argv
        )


def test_a_given_base_checkpoint_replaces_the_base_stage_and_its_inputs(tmp_path):
    """With `base_checkpoint` no stage reads a base stage: the critic then waits for the demos it
    trains on, and every stage that uses the base policy names the given checkpoint."""
    task, given = "pick-place-v3", tmp_path / "trained" / "pretrained_model"
    plan = Plan(ExperimentConfig(output_dir=str(tmp_path / "out"), base_checkpoint=str(given)))
    critic, augment = plan.critic_stage(task, 0), plan.augment_stage(task, 0, "resample")
    refine, evaluation = plan.finetune_stage(task, 0, "refine"), plan.eval_stage(task, 0, "base", [])
    assert critic.inputs == [f"{task}/demos"] and augment.inputs == [f"{task}/demos", f"{task}/seed0/critic"]
    assert refine.inputs == [f"{task}/demos"] and evaluation.inputs == []
    for stage in (critic, augment, refine, evaluation):
        assert f"--policy.path={given}" in stage.argv, stage.name
    trained = Plan(ExperimentConfig(output_dir=str(tmp_path / "out")))  # negative control: a base stage
    assert trained.critic_stage(task, 0).inputs == [f"{task}/seed0/base"]


RESUMABLE = f"""
name: resumable
output_dir: {{root}}
tasks: [reach-v3]
seeds: [0]
conditions: [base]
episode_length: 60
demos: 2
base_policy: {json.dumps([f for f in SMALL_DIFFUSION if not f.startswith(("--policy.device", "--policy.push"))])}
base_steps: 60
checkpoint_every: 10
batch_size: 8
critic_holdout_episodes: 1
eval_episodes: 1
"""


@pytest.mark.slow
@pytest.mark.xfail(
    strict=False,
    reason="failed once in a clean clone's suite, passed every other run (the rerun trained afresh "
    "instead of resuming). One way there is now handled, a kill between LeRobot's unlink and relink "
    "of checkpoints/last (test_stages.py); whether it was that one is not known (docs/experiments.md)",
)
def test_a_base_stage_killed_mid_training_resumes_from_its_last_checkpoint(tmp_path):
    config = tmp_path / "resumable.yaml"
    out = tmp_path / "out"
    config.write_text(RESUMABLE.format(root=out))
    base = out / "reach-v3" / "seed0" / "base"
    argv = [str(VENV_BIN / "lerobot-resample"), "experiment", f"--config_path={config}"]
    env = {**os.environ, "HF_HUB_OFFLINE": "1", "OMP_NUM_THREADS": "1"}
    proc = subprocess.Popen(
        argv, env=env, start_new_session=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL
    )
    deadline = time.monotonic() + 600
    while not (base / "checkpoints" / "000020" / "pretrained_model" / "train_config.json").is_file():
        assert proc.poll() is None and time.monotonic() < deadline, (
            "the base never reached its 2nd checkpoint"
        )
        time.sleep(0.2)
    os.killpg(proc.pid, signal.SIGKILL)  # the experiment, its launchers and the training
    proc.wait()
    first = (base / "checkpoints" / "000010" / "pretrained_model" / "model.safetensors").stat().st_mtime_ns
    assert not (base / "checkpoints" / "000060").exists()

    # What the rerun will find, for the message if it trains afresh (the one failure seen so far).
    found = {
        "checkpoints": sorted(p.name for p in (base / "checkpoints").iterdir()),
        "last": os.readlink(base / "checkpoints" / "last")
        if (base / "checkpoints" / "last").is_symlink()
        else None,
        "started": (out / "stages" / "reach-v3__seed0__base.started").is_file(),
    }
    result = run_cli("lerobot-resample", "experiment", f"--config_path={config}")
    assert result.returncode == 0, result.stderr[-3000:]
    marker = json.loads((out / "stages" / "reach-v3__seed0__base.json").read_text())
    assert marker.get("resumed") is True and marker["resume_argv"][-1] == "--resume=true", (
        f"not resumed; after the kill: {found}; experiment log: {result.stderr[-2000:]}"
    )
    assert (base / "checkpoints" / "000060" / "pretrained_model" / "model.safetensors").is_file()
    # The checkpoints before the kill are the first run's, not retrained.
    assert (
        base / "checkpoints" / "000010" / "pretrained_model" / "model.safetensors"
    ).stat().st_mtime_ns == first
    log = (out / "logs" / "reach-v3__seed0__base.log").read_text()
    assert log.count("lerobot-train") >= 2 and "--resume=true" in log
    assert (out / "reach-v3" / "seed0" / "eval" / "base" / INFO).is_file()  # the experiment finished
    # Negative control: a stage that was never interrupted says nothing of a resume.
    assert "resumed" not in json.loads((out / "stages" / "reach-v3__seed0__eval_base.json").read_text())
