"""Pure statistics of the experiment: Wilson intervals, MMD, equal budgets, claims, pooled comparisons."""

import json
import re
from pathlib import Path

import numpy as np
import pytest

from lerobot_resample.algorithm.labellers import label_agreement, noise_distance
from lerobot_resample.datasets.mixing import stratified_split
from lerobot_resample.evaluation.stats import (
    covered_share,
    effect_fraction,
    mcnemar_exact,
    median_bandwidth,
    mmd2_unbiased,
    nearest_distances,
    sign_flip_test,
    t_interval,
    wilson_interval,
)
from lerobot_resample.experiment.report import claim_text, claims, pooled, replicated_comparison
from lerobot_resample.experiment.runner import equal_budget_ratio


def test_wilson_interval_matches_the_closed_form():
    # 30/50: p=0.6, z=1.96 -> [0.4618, 0.7239] (textbook value).
    lo, hi = wilson_interval(30, 50)
    assert lo == pytest.approx(0.4618, abs=1e-4) and hi == pytest.approx(0.7239, abs=1e-4)
    assert wilson_interval(0, 10)[0] == 0.0 and wilson_interval(0, 10)[1] == pytest.approx(0.2775, abs=1e-4)
    assert wilson_interval(10, 10)[1] == pytest.approx(1.0)
    with pytest.raises(ValueError):
        wilson_interval(0, 0)


def test_mmd_is_near_zero_for_one_distribution_and_grows_with_the_shift():
    rng = np.random.default_rng(0)
    x, y = rng.normal(size=(400, 5)), rng.normal(size=(400, 5))
    bw = median_bandwidth(x, y)
    same = mmd2_unbiased(x, y, bw)
    small = mmd2_unbiased(x, y + 0.5, bw)
    large = mmd2_unbiased(x, y + 2.0, bw)
    assert abs(same) < 0.01 < small < large
    # Unbiased: the exact kernel sums, by brute force on a tiny sample.
    a, b = x[:4], y[:3]
    k = lambda u, v: np.exp(-np.sum((u - v) ** 2) / (2 * bw * bw))  # noqa: E731
    xx = np.mean([k(a[i], a[j]) for i in range(4) for j in range(4) if i != j])
    yy = np.mean([k(b[i], b[j]) for i in range(3) for j in range(3) if i != j])
    xy = np.mean([k(u, v) for u in a for v in b])
    assert mmd2_unbiased(a, b, bw) == pytest.approx(xx + yy - 2 * xy)


def test_equal_budget_ratio_gives_every_strategy_the_fewest_frames_capped_by_the_ratio():
    # 0.2 of the mix over 800 demo frames = 200 recovery frames.
    assert equal_budget_ratio(800, {"naive": 500, "resample": 300}, 0.2) == pytest.approx(0.2)
    assert equal_budget_ratio(800, {"naive": 500, "resample": 100}, 0.2) == pytest.approx(100 / 900)


def test_pooled_sums_seeds_and_claims_compare_point_estimates_and_intervals():
    runs = [
        {
            "conditions": {
                "resample": {"successes": 40, "n_episodes": 50},
                "naive": {"successes": 10, "n_episodes": 50},
            }
        },
        {"conditions": {"resample": {"successes": 30, "n_episodes": 50}}},
    ]
    for run in runs:
        for e in run["conditions"].values():
            e["success"] = e["successes"] / e["n_episodes"]
    table = {name: pooled(runs, name) for name in ("resample", "naive")}
    assert table["resample"]["successes"] == 70 and table["resample"]["n_episodes"] == 100
    assert table["resample"]["per_seed"] == [0.8, 0.6] and table["naive"]["seeds"] == 1
    verdict = claims(table)
    assert verdict["resample > naive"]["holds"] and verdict["resample > naive"]["separated"]
    assert verdict["resample > random"] is None


def test_mcnemar_exact_matches_the_binomial_tail_by_hand():
    assert mcnemar_exact(0, 0) == 1.0
    assert mcnemar_exact(5, 5) == 1.0
    assert mcnemar_exact(6, 0) == pytest.approx(2 / 64)  # 2 * P(X <= 0), X ~ Bin(6, 1/2)
    assert mcnemar_exact(1, 9) == pytest.approx(2 * 11 / 1024) == mcnemar_exact(9, 1)
    assert mcnemar_exact(10, 10) == 1.0 and mcnemar_exact(20, 1) < 1e-4


def test_claims_pair_episodes_by_training_and_evaluation_seed():
    def run(seed, outcomes):
        return {
            "task": "t",
            "seed": seed,
            "conditions": {
                name: {"episodes": [{"seed": 1_000_000 + i, "success": s} for i, s in enumerate(flags)]}
                for name, flags in outcomes.items()
            },
        }

    # Seed 0: resample wins 3 pairs, loses 1; seed 1: wins 2. The same eval seed in another
    # training seed is another pair.
    runs = [
        run(0, {"resample": [1, 1, 1, 0, 1], "naive": [0, 0, 0, 1, 1]}),
        run(1, {"resample": [1, 1, 0], "naive": [0, 0, 0]}),
    ]
    table = {
        name: pooled([{"conditions": {name: {"successes": 1, "n_episodes": 2, "success": 0.5}}}], name)
        for name in ("resample", "naive")
    }
    table["resample"]["success"] = 0.75
    verdict = claims(table, runs=runs)["resample > naive"]
    assert (verdict["wins"], verdict["losses"], verdict["pairs"]) == (5, 1, 8)
    assert verdict["p_mcnemar"] == pytest.approx(mcnemar_exact(5, 1))
    assert "p_mcnemar" not in claims(table)["resample > naive"]  # no episodes: no paired test


def test_a_claim_reads_yes_only_outside_the_noise():
    def verdict(wins, losses, difference=0.02, separated=False):
        return {
            "holds": difference > 0,
            "separated": separated,
            "difference": difference,
            "pairs": 400,
            "wins": wins,
            "losses": losses,
            "p_mcnemar": mcnemar_exact(wins, losses),
        }

    assert claim_text(verdict(15, 5)).startswith("yes (+2 points; paired 15/5 of 400, p = 0.0414")
    assert claim_text(verdict(11, 5)).startswith("not shown, inside the noise (+2 points; paired 11/5")
    assert claim_text(verdict(5, 11, -0.02)).startswith("no (-2 points")
    unpaired = {"holds": True, "difference": 0.1}
    assert claim_text({**unpaired, "separated": True}).startswith("yes")
    assert claim_text({**unpaired, "separated": False}).startswith("not shown")


def test_nearest_distances_match_brute_force_and_skip_the_own_group():
    rng = np.random.default_rng(0)
    x, ref = rng.normal(size=(50, 3)), rng.normal(size=(70, 3))
    brute = np.sqrt(((x[:, None] - ref[None]) ** 2).sum(-1))
    np.testing.assert_allclose(nearest_distances(x, ref, block=16), brute.min(1), atol=1e-9)
    # A set against itself is at distance 0 unless its own group is excluded.
    groups = np.repeat(np.arange(5), 10)
    assert nearest_distances(x, x).max() < 1e-6
    self_d = np.sqrt(((x[:, None] - x[None]) ** 2).sum(-1))
    self_d[groups[:, None] == groups[None, :]] = np.inf
    np.testing.assert_allclose(
        nearest_distances(x, x, exclude=(groups, groups), block=7), self_d.min(1), atol=1e-9
    )


def test_pooled_comparisons_keep_each_pair_inside_its_own_file_and_drop_unshared_conditions():
    from lerobot_resample.experiment.pooling import comparisons, outcomes, pool

    results = Path(__file__).parents[1] / "docs" / "results"
    headline = json.loads((results / "protocol_push10k.json").read_text())
    alone = pool([outcomes(headline, "protocol_push10k")])
    row = next(r for r in comparisons(alone, "resample") if r["vs"] == "refine")
    assert (row["wins"], row["losses"], row["pairs"]) == (15, 5, 400)  # protocol_push10k's exploratory win
    # The same runs under another name: the same (training seed, evaluation seed) pairs must not meet
    # their twins, so every count doubles and nothing pairs across files.
    twice = pool([outcomes(headline, "a"), outcomes(headline, "b")])
    row2 = next(r for r in comparisons(twice, "resample") if r["vs"] == "refine")
    assert (row2["wins"], row2["losses"], row2["pairs"]) == (30, 10, 800)
    assert row2["p"] < row["p"]
    # A condition one file lacks is left out of the pool.
    reduced = json.loads(json.dumps(headline))
    for run in reduced["runs"]:
        del run["conditions"]["naive"]
    assert "naive" not in pool([outcomes(headline, "a"), outcomes(reduced, "b")])


def test_the_pool_command_prints_the_pooled_comparisons_and_refuses_a_condition_not_shared():
    from .conftest import run_cli

    headline = str(Path(__file__).parents[1] / "docs" / "results" / "protocol_push10k.json")
    result = run_cli("lerobot-resample", "pool", f"--results=[{headline}]", "--first=resample")
    assert result.returncode == 0, result.stderr
    assert "resample vs refine: 15 / 5 of 400 pairs" in result.stdout
    refused = run_cli("lerobot-resample", "pool", f"--results=[{headline}]", "--first=bogus")
    assert refused.returncode == 2 and "--first=bogus is not a condition of every file" in refused.stderr
    missing = run_cli("lerobot-resample", "pool", "--results=[nowhere.json]")
    assert missing.returncode == 2 and "--results: no such file nowhere.json" in missing.stderr


def test_covered_share_counts_the_targets_near_some_training_row():
    rng = np.random.default_rng(0)
    training = rng.normal(size=(200, 3))
    near = training[:50] + 0.01  # each within 0.02 of a training row
    far = training[:50] + 10.0
    assert covered_share(near, training, radius=0.1) == 1.0
    assert covered_share(far, training, radius=0.1) == 0.0  # negative control
    assert covered_share(np.concatenate([near, far]), training, radius=0.1) == 0.5
    with pytest.raises(ValueError):
        covered_share(np.zeros((0, 3)), training, radius=0.1)


def test_label_agreement_of_the_demonstrator_is_its_noise_and_a_wrong_labeller_is_far():
    rng = np.random.default_rng(1)
    expert = rng.uniform(-0.5, 0.5, size=(20_000, 4))
    demos = expert + rng.normal(0.0, 0.1, size=expert.shape)
    assert label_agreement(expert, demos) == pytest.approx(noise_distance(0.1, 4), rel=0.02)
    assert noise_distance(0.1, 1) == pytest.approx(0.1 * np.sqrt(2 / np.pi))
    assert label_agreement(np.zeros_like(demos), demos) > 3 * noise_distance(0.1, 4)  # negative control


def test_a_stratified_split_gives_every_split_its_share_of_demos_and_of_added_episodes():
    splits = stratified_split(10, 4, {"train": 0.75, "val": 0.25})
    assert sorted(splits["train"] + splits["val"]) == list(range(14))
    assert [i for i in splits["train"] if i >= 10] and [i for i in splits["val"] if i >= 10]
    assert len([i for i in splits["val"] if i < 10]) in (2, 3)
    # One added episode goes to the largest split; a split with a share keeps one demo.
    one = stratified_split(3, 1, {"train": 0.9, "val": 0.1})
    assert one == {"train": [0, 1, 3], "val": [2]}


def test_effect_fraction_is_one_for_the_control_itself_zero_for_the_reference_and_undefined_without_effect():
    rng = np.random.default_rng(0)
    keys = range(400)
    reference = {k: bool(rng.random() < 0.5) for k in keys}
    control = {k: reference[k] or bool(rng.random() < 0.3) for k in keys}  # helps: only wins
    half = {k: control[k] if k % 2 else reference[k] for k in keys}  # about half the control's wins
    itself = effect_fraction(control, reference, control)
    assert itself["fraction"] == 1 and itself["interval"] == [1, 1]
    assert effect_fraction(reference, reference, control)["fraction"] == 0
    found = effect_fraction(half, reference, control, seed=3)
    assert 0.3 < found["fraction"] < 0.7 and found["interval"][0] < found["fraction"] < found["interval"][1]
    assert found == effect_fraction(half, reference, control, seed=3)  # deterministic per seed
    assert found["pairs"] == 400 and found["control_effect"] > 0
    # Negative control: a control no better than the reference leaves the fraction undefined.
    assert effect_fraction(half, reference, reference) is None


def test_the_pool_command_prints_the_fraction_of_the_control_and_refuses_half_of_the_pair():
    from .conftest import run_cli

    headline = str(Path(__file__).parents[1] / "docs" / "results" / "protocol_push10k.json")
    args = ["lerobot-resample", "pool", f"--results=[{headline}]", "--first=resample"]
    result = run_cli(*args, "--control=naive", "--reference=refine")
    assert result.returncode == 0, result.stderr
    assert re.search(r"resample as a fraction of naive over refine: -?\d+\.\d\d \[", result.stdout)
    half = run_cli(*args, "--control=naive")
    assert half.returncode == 2 and "--control and --reference go together" in half.stderr


def test_the_sign_flip_test_counts_the_sign_patterns_as_far_from_zero_by_hand():
    # Six differences all +5 points: only the all-plus and all-minus patterns are as far, 2 / 64.
    assert sign_flip_test([0.05] * 6) == pytest.approx(2 / 64)
    # (+0.1, +0.02, +0.05, -0.01), mean 0.04: the patterns with |mean| >= 0.04 flip at most the
    # smallest two (4 patterns) or their mirror images, 8 of 16.
    assert sign_flip_test([0.1, 0.02, 0.05, -0.01]) == pytest.approx(4 / 16)
    # Negative control: differences that cancel give no evidence at all.
    assert sign_flip_test([0.05, -0.05] * 3) == 1.0
    # Beyond the exact limit the patterns are sampled, the observed one counted: never 0.
    assert 0 < sign_flip_test([0.01] * 20) < 1e-4
    low, high = t_interval([0.1, 0.02, 0.05, -0.01])
    # Mean 0.04, sample std 0.046904, t(0.975, 3) = 3.182446: half-width 3.182446 * 0.046904 / 2.
    assert (low + high) / 2 == pytest.approx(0.04) and high - low == pytest.approx(3.182446 * 0.046904, 1e-4)
    assert t_interval([0.1]) is None


def _replicated_run(seed: int, outcomes: dict[str, list[list[int]]]) -> dict:
    """A run as the report writes it, each condition with fine-tune replicates (lists of outcomes on
    evaluation seeds 0, 1, ...), the first replicate's also the condition's own."""

    def evaluation(flags: list[int]) -> dict:
        episodes = [{"seed": i, "success": bool(s)} for i, s in enumerate(flags)]
        return {
            "episodes": episodes,
            "successes": sum(flags),
            "n_episodes": len(flags),
            "success": np.mean(flags),
        }

    conditions = {}
    for name, replicates in outcomes.items():
        evaluations = [{"replicate": r, **evaluation(flags)} for r, flags in enumerate(replicates)]
        conditions[name] = {**evaluation(replicates[0]), "replicates": evaluations}
    return {"task": "t", "seed": seed, "conditions": conditions}


def test_a_replicated_comparison_takes_one_difference_per_fine_tune_replicate():
    # Two training seeds x two replicates; more_demos is 1 / 4 higher in three units and equal in one.
    runs = [
        _replicated_run(
            0, {"more_demos": [[1, 1, 0, 0], [1, 1, 1, 0]], "refine": [[1, 0, 0, 0], [1, 1, 0, 0]]}
        ),
        _replicated_run(
            1, {"more_demos": [[1, 0, 0, 0], [1, 1, 0, 0]], "refine": [[1, 0, 0, 0], [0, 1, 0, 0]]}
        ),
    ]
    found = replicated_comparison(runs, "more_demos", "refine")
    assert found["units"] == 4 and found["differences"] == [0.25, 0.25, 0.0, 0.25]
    assert found["mean_difference"] == pytest.approx(0.1875)
    assert found["p_sign_flip"] == pytest.approx(sign_flip_test([0.25, 0.25, 0.0, 0.25]))
    assert (found["wins"], found["losses"], found["pairs"]) == (3, 0, 16)
    # Negative control: a condition against itself differs by nothing in every unit.
    same = replicated_comparison(runs, "refine", "refine")
    assert same["differences"] == [0.0] * 4 and same["p_sign_flip"] == 1.0
    # One replicate per run on one side: a single unit, no replicated test.
    single = [_replicated_run(0, {"more_demos": [[1, 1]], "refine": [[0, 1], [1, 1]]})]
    assert replicated_comparison(single, "more_demos", "refine") is None


def test_pooled_counts_every_replicate_and_the_claim_decides_by_the_replicates_spread():
    runs = [
        _replicated_run(s, {"more_demos": [[1, 1, 0, 0]] * 3, "refine": [[1, 0, 0, 0]] * 3}) for s in (0, 1)
    ]
    table = {name: pooled(runs, name) for name in ("more_demos", "refine")}
    assert (table["more_demos"]["successes"], table["more_demos"]["n_episodes"]) == (12, 24)
    verdict = claims(table, runs=runs)["more_demos > refine"]
    # Six units all +25 points: sign-flip p = 2 / 64, while the first replicates alone pair 2 / 0.
    assert verdict["replicated"]["p_sign_flip"] == pytest.approx(2 / 64)
    assert (verdict["wins"], verdict["losses"]) == (2, 0) and verdict["p_mcnemar"] == 0.5
    assert claim_text(verdict).startswith("yes") and "6 fine-tune replicates" in claim_text(verdict)


def test_pool_compares_replicated_conditions_over_the_units_of_every_file_apart(tmp_path):
    from lerobot_resample.configs.pool import PoolConfig
    from lerobot_resample.scripts.pool import pooled_summary

    # Two files, both of training seed 0: their units stay apart (4 units, not 2 merged ones).
    paths = []
    for name, flags in (("a", [[1, 1, 0, 0], [1, 0, 1, 0]]), ("b", [[1, 1, 1, 0], [1, 1, 0, 0]])):
        run = _replicated_run(0, {"more_demos": flags, "refine": [[1, 0, 0, 0], [1, 0, 0, 0]]})
        paths.append(tmp_path / f"{name}.json")
        paths[-1].write_text(json.dumps({"runs": [run]}, default=float))
    text = pooled_summary(PoolConfig(results=[str(p) for p in paths], first="more_demos"))
    assert "more_demos vs refine: 3 / 0 of 8 pairs" in text  # the first replicates' McNemar line
    line = next(x for x in text.splitlines() if "fine-tune replicates" in x)
    # Units +0.25, +0.25, +0.5, +0.25: mean +31.25 points; all positive of 4: p = 2 / 16.
    assert line.startswith("more_demos vs refine over 4 fine-tune replicates: +31.25 points")
    assert "sign-flip p = 0.125" in line and "paired 5 / 0 of 16" in line
