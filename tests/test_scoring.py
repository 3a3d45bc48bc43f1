import numpy as np
import pytest

from lerobot_resample.algorithm.scoring import (
    actions_valid,
    candidate_scores,
    critic_free_order,
    segment_means,
    selection_diagnostics,
    selection_order,
)
from lerobot_resample.algorithm.triggers import InteractionConfig, TriggerSchedule, interaction_score
from lerobot_resample.datasets.mixing import select_recovery_episodes, task_balanced_order, trainable_frames

NAN = np.nan


def select_candidate(j_dev, j_rec, valid):
    """The first valid candidate in selection order, as `augment` checks them (or None)."""
    return next((int(k) for k in selection_order(j_dev, j_rec) if valid[k]), None)


def test_segment_means_split_at_h_e_and_treat_an_early_success_as_covered():
    coverage = np.array(
        [
            [0.2, 0.4, 0.9, 0.7],  # dip then rise
            [0.9, 0.9, 0.8, 0.8],  # stays on the demos
            [0.1, NAN, NAN, NAN],  # reached success during exploration
        ]
    )
    dev, rec = segment_means(coverage, exploratory_steps=2)
    np.testing.assert_allclose(dev, [0.3, 0.9, 0.1])
    np.testing.assert_allclose(rec, [0.8, 0.8, 1.0])


def test_affine_selection_prefers_a_deviation_that_recovers():
    coverage = np.array(
        [
            [0.8, 0.8, 0.9, 0.9],  # never leaves the demos: J_dev 0.2
            [0.2, 0.2, 0.1, 0.1],  # leaves and never comes back: J_rec 0.1
            [0.3, 0.3, 0.8, 0.8],  # dip then rise: min(0.7, 0.8)
        ]
    )
    j_dev, j_rec = candidate_scores(coverage, 2, "affine")
    np.testing.assert_allclose(j_dev, [0.2, 0.8, 0.7])
    np.testing.assert_allclose(j_rec, [0.9, 0.1, 0.8])
    assert select_candidate(j_dev, j_rec, np.array([True, True, True])) == 2
    assert select_candidate(j_dev, j_rec, np.array([True, True, False])) == 0  # next best valid: 0.2 > 0.1
    assert select_candidate(j_dev, j_rec, np.array([False, False, False])) is None


def test_raw_score_ignores_recovery_and_zscore_standardises_over_candidates():
    coverage = np.array([[0.3, 0.3, 0.8, 0.8], [0.2, 0.2, 0.1, 0.1]])
    j_dev, j_rec = candidate_scores(coverage, 2, "raw")
    assert (np.minimum(j_dev, j_rec) == j_dev).all()  # -mean c <= 0 <= mean c: the literal min is J_dev
    assert select_candidate(j_dev, j_rec, np.array([True, True])) == 1  # picks the unrecoverable one
    z_dev, z_rec = candidate_scores(coverage, 2, "zscore")
    np.testing.assert_allclose([z_dev.mean(), z_rec.mean()], [0, 0], atol=1e-9)
    np.testing.assert_allclose([z_dev.std(), z_rec.std()], [1, 1], atol=1e-6)
    with pytest.raises(ValueError, match="--score"):
        candidate_scores(coverage, 2, "best")


# The measured regime that collapses `affine`: c small everywhere, one candidate recovering fast
# without deviating, one deviating hard and recovering a little, one staying flat.
SMALL_C = np.array(
    [
        [0.10, 0.10, 0.30, 0.40],  # barely deviates, recovers most: argmax recovery
        [0.01, 0.01, 0.20, 0.25],  # deviates most, still recovers: the method's target
        [0.05, 0.05, 0.05, 0.05],  # neither
    ]
)


def test_affine_collapses_to_argmax_recovery_when_c_is_small_and_rank_and_log_do_not():
    j_dev, j_rec = candidate_scores(SMALL_C, 2, "affine")
    assert (np.minimum(j_dev, j_rec) == j_rec).all()  # J_dev never takes part
    assert selection_order(j_dev, j_rec)[0] == 0
    for mode in ("rank", "log"):
        assert selection_order(*candidate_scores(SMALL_C, 2, mode))[0] == 1, mode


def test_rank_scores_are_scale_free_ranks_with_shared_ties():
    j_dev, j_rec = candidate_scores(SMALL_C, 2, "rank")
    np.testing.assert_allclose(j_dev, [0.0, 1.0, 0.5])  # -mean c_e: -0.10 < -0.05 < -0.01
    np.testing.assert_allclose(j_rec, [1.0, 0.5, 0.0])
    tied = np.array([[0.2, 0.2, 0.5, 0.5], [0.2, 0.2, 0.5, 0.5]])
    np.testing.assert_allclose(candidate_scores(tied, 2, "rank")[0], [0.5, 0.5])
    np.testing.assert_allclose(candidate_scores(tied[:1], 2, "rank")[0], [1.0])


def test_log_scores_are_signed_around_the_candidates_geometric_mean():
    j_dev, j_rec = candidate_scores(SMALL_C, 2, "log")
    pivot = np.log(SMALL_C).mean()
    np.testing.assert_allclose(j_dev, pivot - np.log(SMALL_C[:, :2]).mean(1))
    np.testing.assert_allclose(j_rec, np.log(SMALL_C[:, 2:]).mean(1) - pivot)
    assert j_dev[1] > 0 > j_dev[0] and j_rec[0] > 0 > j_rec[2]
    early = np.array([[0.5, NAN, NAN, NAN], [0.5, 0.5, 0.5, 0.5]])  # success during exploration
    assert candidate_scores(early, 2, "log")[1][0] == pytest.approx(-np.log(0.5))  # log 1 - pivot


def test_selection_diagnostics_count_where_the_choice_is_not_argmax_recovery():
    traces = [SMALL_C, SMALL_C[[1, 0, 2]]]
    affine = selection_diagnostics(traces, 2, "affine")
    assert affine["triggers"] == 2 and affine["not_argmax_recovery"] == 0.0
    assert affine["not_argmax_deviation"] == 1.0
    rank = selection_diagnostics(traces, 2, "rank")
    assert rank["not_argmax_recovery"] == 1.0 and rank["not_argmax_deviation"] == 0.0
    assert rank["selected_c_exploratory"] == pytest.approx(0.01)
    assert rank["selected_c_exploratory"] < rank["all_c_exploratory"]
    assert selection_diagnostics([], 2, "rank") == {"triggers": 0}


def test_actions_valid_needs_finite_in_bounds_actions():
    low, high = -np.ones(2), np.ones(2)
    assert actions_valid(np.zeros((3, 2)), low, high)
    assert not actions_valid(np.array([[0.0, 1.5]]), low, high)
    assert not actions_valid(np.array([[0.0, np.nan]]), low, high)


def test_interaction_score_is_high_when_slow_and_engaged():
    ee = np.zeros(3)
    assert interaction_score(ee, ee, True, 0.005) == 1.0
    assert interaction_score(ee, ee + [0.005, 0, 0], True, 0.005) == pytest.approx(np.exp(-1))
    assert interaction_score(ee, ee, False, 0.005) == 0.0


def _obs(x, gripper):
    return {"observation.state": np.array([x, 0.0, 0.0, gripper])}


def test_trigger_schedule_applies_preset_cooldown_and_cap():
    cfg = InteractionConfig(cooldown=3, max_triggers_per_episode=2, min_step=1).resolved("metaworld_state")
    assert cfg.gripper_index == 3 and cfg.v0 == 0.005
    schedule = TriggerSchedule(cfg)
    # open gripper, then a closed gripper that barely moves for 10 steps
    fired = [schedule(t, _obs(0.01 * t if t < 3 else 0.03, 1.0 if t < 3 else 0.5)) for t in range(13)]
    # t=3 closes but still moves 1 cm (eta = e^-2); t=4 is slow; then the 3-step cooldown, then the cap.
    assert [t for t, f in enumerate(fired) if f] == [4, 7]


def test_env_without_cues_falls_back_to_every_n_steps():
    cfg = InteractionConfig(every_n_steps=5, cooldown=0, max_triggers_per_episode=10).resolved("some_env")
    assert not cfg.uses_cues
    schedule = TriggerSchedule(cfg)
    assert [t for t in range(16) if schedule(t, {})] == [5, 10, 15]


def test_mix_selection_takes_best_scored_episodes_up_to_the_ratio():
    # 800 demo frames at ratio 0.2 -> 200 recovery frames wanted.
    lengths, scores = [100, 100, 100, 50], [0.1, 0.9, 0.5, None]
    assert select_recovery_episodes(lengths, scores, 800, 0.2) == [1, 2]
    assert select_recovery_episodes(lengths, scores, 800, 0.0) == []
    assert select_recovery_episodes(lengths, scores, 8000, 0.2) == [0, 1, 2, 3]  # too few: all of them


def test_a_task_balanced_mix_keeps_every_tasks_recovery_frames_even():
    sizes, tasks = [10, 10, 10, 30, 10, 10], [0, 0, 0, 1, 1, 2]
    # Each next episode from the task with the fewest frames so far (lower id on a tie), in rollout order.
    assert task_balanced_order(sizes, tasks) == [0, 3, 5, 1, 2, 4]
    # 200 demo frames at 0.2 -> 50 recovery frames: one episode of each task ...
    assert select_recovery_episodes(sizes, [None] * 6, 200, 0.2, "tasks", tasks) == [0, 3, 5]
    # ... where rollout order (negative control) fills the budget from tasks 0 and 1 alone.
    assert select_recovery_episodes(sizes, [None] * 6, 200, 0.2, "rollout") == [0, 1, 2, 3]
    assert task_balanced_order([5, 5], [None, None]) == [0, 1]  # episodes of one unnamed task


def test_the_critic_free_order_is_seeded_and_is_not_the_critics_order():
    j_dev, j_rec = (
        np.array([0.9, 0.1, 0.5, 0.7, 0.3, 0.8, 0.2, 0.6]),
        np.array([0.8, 0.2, 0.6, 0.9, 0.1, 0.7, 0.3, 0.5]),
    )
    ranked = selection_order(j_dev, j_rec)
    orders = [
        critic_free_order(8, rollout_seed=100_000 + i, trigger_index=t) for i in range(5) for t in range(3)
    ]
    # Deterministic: the same rollout seed and trigger give the same order, in any process.
    again = [
        critic_free_order(8, rollout_seed=100_000 + i, trigger_index=t) for i in range(5) for t in range(3)
    ]
    assert all(np.array_equal(a, b) for a, b in zip(orders, again, strict=True))
    assert all(sorted(o) == list(range(8)) for o in orders)  # a permutation of the K candidates
    # Another trigger or rollout gives another order, and no score moves it: it is not the critic's.
    assert len({tuple(o) for o in orders}) == len(orders)
    assert sum(o[0] != ranked[0] for o in orders) >= len(orders) // 2
    assert not any(np.array_equal(o, ranked) for o in orders)


def test_mixes_cut_by_trainable_frames_hold_equal_trainable_frames_across_strategies():
    # Diffusion's sampler starts no window in an episode's last 7 frames. Naive keeps long rollouts,
    # RESample many short branches: equal stored frames would give RESample far fewer trainable ones.
    drop = 7
    naive = [120, 130, 110, 125, 140, 115]
    resample = [12, 30, 9, 45, 8, 20, 15, 60, 11, 25, 14, 33, 10, 18, 40, 9, 22, 13]
    random = [50, 35, 8, 70, 16, 28, 44, 19, 9, 31]
    demos = [100] * 50
    demo_trainable = sum(trainable_frames(demos, drop))
    assert trainable_frames([8, 7, 3], drop) == [1, 0, 0]
    # The shared budget: the fewest trainable frames any strategy has, capped at a 10 % share.
    sizes = {
        name: trainable_frames(lengths, drop)
        for name, lengths in [("naive", naive), ("resample", resample), ("random", random)]
    }
    common = min([0.1 / 0.9 * demo_trainable, *(sum(v) for v in sizes.values())])
    ratio = common / (demo_trainable + common)
    taken = {}
    for name, s in sizes.items():
        chosen = select_recovery_episodes(s, [None] * len(s), demo_trainable, ratio, order="rollout")
        assert chosen == list(range(len(chosen)))  # rollout order: a prefix, whatever the scores
        taken[name] = sum(s[i] for i in chosen)
    longest = max(max(s) for s in sizes.values())
    assert max(taken.values()) - min(taken.values()) <= longest  # equal within one episode
    # Negative control: cut by stored frames, RESample's trainable frames fall well behind naive's.
    stored = {
        name: select_recovery_episodes(lengths, [None] * len(lengths), sum(demos), 0.1, order="rollout")
        for name, lengths in [("naive", naive), ("resample", resample)]
    }
    trainable_of = {name: sum(sizes[name][i] for i in chosen) for name, chosen in stored.items()}
    assert trainable_of["resample"] < 0.8 * trainable_of["naive"]


def test_rollout_order_ignores_scores_and_score_order_follows_them():
    sizes, scores = [100, 100, 100, 100], [0.1, 0.9, 0.5, None]
    assert select_recovery_episodes(sizes, scores, 800, 0.2, order="rollout") == [0, 1]
    assert select_recovery_episodes(sizes, scores, 800, 0.2, order="score") == [1, 2]
    with pytest.raises(ValueError, match="--order"):
        select_recovery_episodes(sizes, scores, 800, 0.2, order="best")
