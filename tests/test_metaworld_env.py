import numpy as np
import pytest
from lerobot.envs.utils import preprocess_observation
from lerobot.utils.constants import OBS_ENV_STATE, OBS_STATE

from lerobot_resample.envs import MetaworldStateEnv, MetaworldStateEnvConfig, make_single_env
from lerobot_resample.envs.experts import make_scripted_expert


def test_observation_splits_the_raw_state_without_duplication():
    env = MetaworldStateEnv("pick-place-v3")
    obs, info = env.reset(seed=1)
    raw = env.sim_env._get_obs()  # the 39-d Meta-World obs of the same state
    assert obs["agent_pos"].shape == (4,) and obs["environment_state"].shape == (35,)
    np.testing.assert_array_equal(np.concatenate([obs["agent_pos"], obs["environment_state"]]), raw)
    assert info == {"is_success": False}
    batch = preprocess_observation({k: v[None] for k, v in obs.items()})
    assert batch[OBS_STATE].shape == (1, 4) and batch[OBS_ENV_STATE].shape == (1, 35)


def test_seeding_is_reproducible_on_one_instance_and_across_instances():
    a, b = MetaworldStateEnv("push-v3"), MetaworldStateEnv("push-v3")
    first, _ = a.reset(seed=7)
    a.reset(seed=8)
    again, _ = a.reset(seed=7)
    other, _ = b.reset(seed=7)
    different, _ = b.reset(seed=8)
    for key in first:
        np.testing.assert_array_equal(first[key], again[key])
        np.testing.assert_array_equal(first[key], other[key])
    assert not np.array_equal(first["environment_state"], different["environment_state"])


def test_envs_of_a_task_share_one_benchmark_and_run_the_episodes_a_fresh_one_gives():
    """MT1 is built once per task and process; an env on the shared one steps exactly as one on a
    benchmark built afresh, as every env was built before the sharing (the negative control: another
    seed's episode differs)."""
    import metaworld

    from lerobot_resample.envs.metaworld_state import MT1_SEED, task_benchmark

    shared = [MetaworldStateEnv("pick-place-wall-v3").sim_env for _ in range(2)]
    assert task_benchmark("pick-place-wall-v3") is task_benchmark("pick-place-wall-v3")
    fresh_mt1 = metaworld.MT1("pick-place-wall-v3", seed=MT1_SEED)
    fresh = fresh_mt1.train_classes["pick-place-wall-v3"]()
    fresh.set_task(fresh_mt1.train_tasks[0])
    fresh._freeze_rand_vec, fresh.seeded_rand_vec = False, True
    actions = np.random.default_rng(0).uniform(-1, 1, (30, 4)).astype(np.float32)

    def episode(env, seed):
        env.seed(seed)
        observations = [env.reset()[0]]
        observations += [env.step(a)[0] for a in actions]
        return np.stack(observations)

    reference = episode(fresh, 3)
    for env in shared:
        np.testing.assert_array_equal(episode(env, 3), reference)
    assert not np.array_equal(episode(shared[0], 4), reference)


def test_expert_reaches_success_reported_as_termination():
    cfg = MetaworldStateEnvConfig(task="pick-place-v3")
    env, expert = make_single_env(cfg), make_scripted_expert(cfg)
    obs, _ = env.reset(seed=0)
    for step in range(cfg.episode_length):  # noqa: B007 (the step count is checked below)
        obs, reward, terminated, truncated, info = env.step(expert(obs))
        assert "is_success" in info and isinstance(reward, float)
        if terminated:
            break
    assert info["is_success"] and terminated and not truncated
    assert step < 200


def test_time_limit_truncates_and_env_contract_for_lerobot_eval():
    cfg = MetaworldStateEnvConfig(task="door-open-v3", episode_length=5)
    vec = cfg.create_envs(n_envs=2)["door-open-v3"][0]
    assert vec.call("_max_episode_steps") == (5, 5)
    assert vec.call("task_description")[0].startswith("Open")
    vec.reset(seed=[0, 1])
    for _ in range(5):
        _, _, terminated, truncated, _ = vec.step(np.zeros((2, 4), dtype=np.float32))
    assert truncated.all() and not terminated.any()
    # lerobot-eval's videos show the scene (corner2, as LeRobot's metaworld env), not black frames.
    frame = vec.envs[0].render()
    assert frame.shape == (64, 64, 3) and frame.std() > 10
    bigger = MetaworldStateEnvConfig(task="door-open-v3", image_size=96).create_envs(n_envs=1)[
        "door-open-v3"
    ][0]
    bigger.reset(seed=0)
    assert bigger.envs[0].render().shape == (96, 96, 3)
    # Negative control: no video camera, black frames and no GL context.
    blind = MetaworldStateEnvConfig(task="door-open-v3", video_camera="").create_envs(n_envs=1)[
        "door-open-v3"
    ][0]
    blind.reset(seed=0)
    assert not blind.envs[0].render().any()


@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"task": "pick-place-v2"}, r"--env.task='pick-place-v2'.*Did you mean pick-place-v3"),
        ({"task": "nope"}, "not a Meta-World v3 task"),
        ({"episode_length": 0}, "--env.episode_length"),
        ({"video_camera": "ceiling"}, "--env.video_camera: \\['ceiling'\\] are not Meta-World cameras"),
    ],
)
def test_bad_config_is_refused(kwargs, match):
    with pytest.raises(ValueError, match=match):
        MetaworldStateEnvConfig(**kwargs)
