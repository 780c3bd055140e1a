"""The gymnasium vector environment, McKibbenVectorEnv, alone and through gymnasium.make_vec."""

import math
import warnings

import gymnasium
import numpy as np
import pytest
from gymnasium.vector import AutoresetMode
from gymnasium.vector.utils import batch_space

from mckibben_env import McKibbenEnv, McKibbenVectorEnv, ParameterError

SHORT = {"episode_seconds": 0.05}  # 5 control steps


def random_actions(count, num_envs, seed=0):
    return np.random.default_rng(seed).integers(0, 2, size=(count, num_envs, 4), dtype=np.int8)


def single_env_next_step_rollout(seed, actions, **settings):
    """What lane i of a NEXT_STEP vector env should return: the single env, reset
    (unseeded, so its generator continues) on the step after an episode ends."""
    env = McKibbenEnv(**settings)
    observation, _ = env.reset(seed=seed)
    observations, rewards, done = [observation], [], False
    for action in actions:
        if done:
            observation, _ = env.reset()
            reward, done = 0.0, False
        else:
            observation, reward, terminated, truncated, _ = env.step(action)
            done = terminated or truncated
        observations.append(observation)
        rewards.append(reward)
    return np.array(observations), np.array(rewards)


def test_make_vec_builds_the_vector_entry_point_class():
    envs = gymnasium.make_vec("McKibben-v0", num_envs=3)
    assert type(envs) is McKibbenVectorEnv
    assert envs.spec.kwargs["vectorization_mode"] == "vector_entry_point"
    assert envs.metadata["autoreset_mode"] is AutoresetMode.NEXT_STEP
    assert envs.observation_space.shape == (3, 10) and envs.single_observation_space.shape == (10,)
    assert envs.single_action_space == gymnasium.spaces.MultiBinary(4)
    assert envs.action_space == batch_space(gymnasium.spaces.MultiBinary(4), 3)
    assert envs.episode_steps == 1000


def test_max_episode_steps_caps_the_episode_like_make_does():
    assert gymnasium.make_vec("McKibben-v0", num_envs=2, max_episode_steps=7).episode_steps == 7
    assert gymnasium.make_vec("McKibben-v0", num_envs=2, **SHORT).episode_steps == 5
    assert gymnasium.make_vec("McKibben-v0", num_envs=2, episode_seconds=20.0).episode_steps == 1000
    with pytest.raises(ParameterError, match="max_episode_steps"):
        McKibbenVectorEnv(2, max_episode_steps=0)


def test_next_step_autoreset_ignores_the_action_and_returns_the_reset_observation():
    envs = gymnasium.make_vec("McKibben-v0", num_envs=2, **SHORT)
    envs.reset(seed=3)
    for _ in range(5):
        _, _, terminations, truncations, infos = envs.step(np.zeros((2, 4), dtype=np.int8))
    assert truncations.all() and not terminations.any()
    assert list(infos["termination_reason"]) == ["time_limit", "time_limit"]
    observations, rewards, terminations, truncations, infos = envs.step(np.ones((2, 4), dtype=np.int8))
    assert infos["autoreset"].all() and infos["_autoreset"].all()
    np.testing.assert_array_equal(rewards, [0.0, 0.0])
    assert not terminations.any() and not truncations.any()
    # The valves stay shut: the all-open action was ignored.
    np.testing.assert_array_equal(observations[:, 6:10], np.zeros((2, 4)))
    for lane in range(2):
        single = McKibbenEnv(**SHORT)
        single.reset(seed=3 + lane)
        for _ in range(5):
            single.step(np.zeros(4, dtype=np.int8))
        np.testing.assert_array_equal(observations[lane], single.reset()[0])
    _, rewards, *_, infos = envs.step(np.ones((2, 4), dtype=np.int8))
    assert not infos["autoreset"].any() and np.all(rewards < 0)


def test_lanes_match_single_envs_seeded_s_plus_i_bit_for_bit_across_autoresets():
    num_envs, seed = 3, 10
    actions = random_actions(13, num_envs)  # two autoresets at 5 steps per episode
    envs = gymnasium.make_vec("McKibben-v0", num_envs=num_envs, randomize=True, **SHORT)
    observation, _ = envs.reset(seed=seed)
    observations, rewards = [observation], []
    for action in actions:
        observation, reward, *_ = envs.step(action)
        observations.append(observation)
        rewards.append(reward)
    observations, rewards = np.array(observations), np.array(rewards)
    for lane in range(num_envs):
        expected_observations, expected_rewards = single_env_next_step_rollout(
            seed + lane, actions[:, lane], randomize=True, **SHORT
        )
        np.testing.assert_array_equal(observations[:, lane], expected_observations)
        np.testing.assert_array_equal(rewards[:, lane], expected_rewards)


def test_same_step_autoreset_reports_the_final_observation_and_info():
    envs = McKibbenVectorEnv(2, autoreset_mode="same_step", **SHORT)
    assert envs.metadata["autoreset_mode"] is AutoresetMode.SAME_STEP
    envs.reset(seed=5)
    action = np.array([[1, 0, 0, 1], [0, 1, 1, 0]], dtype=np.int8)
    for _ in range(4):
        _, _, _, _, infos = envs.step(action)
        assert "final_obs" not in infos
    observations, _, _, truncations, infos = envs.step(action)
    assert truncations.all() and infos["_final_obs"].all() and infos["_final_info"].all()
    for lane in range(2):
        single = McKibbenEnv(**SHORT)
        single.reset(seed=5 + lane)
        for _ in range(5):
            last, *_, single_info = single.step(action[lane])
        np.testing.assert_array_equal(infos["final_obs"][lane], last)
        assert infos["final_info"]["termination_reason"][lane] == "time_limit"
        assert infos["final_info"]["theta"][lane] == single_info["theta"]
        np.testing.assert_array_equal(observations[lane], single.reset()[0])


def test_episode_statistics_are_reported_only_where_episodes_end():
    envs = McKibbenVectorEnv(2, **SHORT)
    envs.reset(seed=0)
    lane_0_return = envs.step(np.zeros((2, 4), dtype=np.int8))[1][0]
    # Lane 1 restarts one step later, so only lane 0 ends on the fifth step.
    envs.reset(options={"reset_mask": np.array([False, True])})
    for _ in range(4):
        _, rewards, _, truncations, infos = envs.step(np.ones((2, 4), dtype=np.int8))
        lane_0_return += rewards[0]
    np.testing.assert_array_equal(truncations, [True, False])
    np.testing.assert_array_equal(infos["_episode"], [True, False])
    assert infos["episode"]["r"][0] == pytest.approx(lane_0_return) and infos["episode"]["l"][0] == 5
    assert infos["episode"]["r"][1] == 0.0 and infos["episode"]["l"][1] == 0
    assert 0.0 < infos["episode"]["t"][0] < 10.0
    assert list(infos["termination_reason"]) == ["time_limit", None]
    np.testing.assert_array_equal(infos["_termination_reason"], [True, False])
    assert infos["episode_length"][0] == 5 and infos["episode_return"][0] == pytest.approx(lane_0_return)


def test_non_finite_lane_terminates_with_numerical_error():
    envs = McKibbenVectorEnv(3)
    envs.reset(seed=0)
    envs._core.force_nonfinite(1)
    observations, rewards, terminations, truncations, infos = envs.step(np.zeros((3, 4), dtype=np.int8))
    np.testing.assert_array_equal(terminations, [False, True, False])
    assert infos["termination_reason"][1] == "numerical_error" and rewards[1] == 0.0
    assert np.all(np.isfinite(observations))


def test_per_step_info_matches_the_single_env_info():
    envs = McKibbenVectorEnv(2)
    envs.reset(seed=8)
    _, _, _, _, infos = envs.step(np.array([[1, 0, 0, 1], [0, 0, 0, 0]], dtype=np.int8))
    single = McKibbenEnv()
    single.reset(seed=9)
    *_, info = single.step(np.zeros(4, dtype=np.int8))
    for key, value in info.items():
        assert infos[key][1] == value, key
        assert infos["_" + key].all()


def test_reset_seeds_lanes_from_a_list_and_resets_only_masked_lanes():
    envs = McKibbenVectorEnv(3)
    observations, _ = envs.reset(seed=[4, None, 6])
    np.testing.assert_array_equal(observations[0], McKibbenEnv().reset(seed=4)[0])
    np.testing.assert_array_equal(observations[2], McKibbenEnv().reset(seed=6)[0])
    stepped, *_ = envs.step(np.ones((3, 4), dtype=np.int8))
    mask = np.array([False, True, False])
    observations, infos = envs.reset(seed=20, options={"reset_mask": mask})
    np.testing.assert_array_equal(observations[[0, 2]], stepped[[0, 2]])
    np.testing.assert_array_equal(observations[1], McKibbenEnv().reset(seed=21)[0])
    np.testing.assert_array_equal(infos["_theta"], mask)


@pytest.mark.parametrize(
    ("options", "error"),
    [
        ({"reset_mask": [True, False]}, TypeError),
        ({"reset_mask": np.array([True])}, ValueError),
        ({"reset_mask": np.array([1, 0])}, TypeError),
        ({"reset_mask": np.array([False, False])}, ValueError),
        ({"speed": 2}, ParameterError),
    ],
    ids=["list", "short", "integers", "none_true", "unknown_key"],
)
def test_reset_rejects_malformed_options(options, error):
    with pytest.raises(error):
        McKibbenVectorEnv(2).reset(seed=0, options=options)


def test_step_returns_fresh_arrays():
    envs = McKibbenVectorEnv(2)
    first = envs.reset(seed=0)[0]
    kept = first.copy()
    second, rewards, terminations, _, infos = envs.step(np.ones((2, 4), dtype=np.int8))
    third, rewards_after, terminations_after, _, infos_after = envs.step(np.zeros((2, 4), dtype=np.int8))
    np.testing.assert_array_equal(first, kept)
    assert not np.shares_memory(second, third) and not np.shares_memory(rewards, rewards_after)
    assert not np.shares_memory(infos["theta"], infos_after["theta"])
    assert not np.shares_memory(terminations, terminations_after)


@pytest.mark.parametrize(
    "actions",
    [np.zeros((2, 3)), np.full((2, 4), 2), np.full((2, 4), -1), np.full((2, 4), math.nan), "0000"],
    ids=["wrong_shape", "value_2", "value_minus_1", "nan", "string"],
)
def test_invalid_actions_raise_value_error_saying_what_was_expected(actions):
    envs = McKibbenVectorEnv(2)
    envs.reset(seed=0)
    with pytest.raises(ValueError, match="expected"):
        envs.step(actions)


def test_discrete_vector_actions_match_multibinary_ones():
    discrete = McKibbenVectorEnv(2, action_mode="discrete")
    multibinary = McKibbenVectorEnv(2)
    assert discrete.action_space == gymnasium.spaces.MultiDiscrete([16, 16])
    discrete.reset(seed=0)
    multibinary.reset(seed=0)
    from_discrete = discrete.step(np.array([9, 6]))[0]
    from_valves = multibinary.step(np.array([[1, 0, 0, 1], [0, 1, 1, 0]]))[0]
    np.testing.assert_array_equal(from_discrete, from_valves)
    with pytest.raises(ValueError, match=r"integer in \[0, 16\)"):
        discrete.step(np.array([16, 0]))


@pytest.mark.parametrize("mode", [AutoresetMode.SAME_STEP, "SameStep", "same_step"])
def test_autoreset_mode_accepts_the_enum_its_value_or_the_core_name(mode):
    assert McKibbenVectorEnv(1, autoreset_mode=mode).metadata["autoreset_mode"] is AutoresetMode.SAME_STEP


def test_unknown_autoreset_mode_raises_parameter_error():
    with pytest.raises(ParameterError, match="autoreset_mode"):
        McKibbenVectorEnv(1, autoreset_mode="later")


def test_make_vec_adds_no_metadata_warning():
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        gymnasium.make_vec("McKibben-v0", num_envs=2)
    assert [str(w.message) for w in caught] == []


def test_async_vector_env_of_single_envs_matches_the_rust_batch():
    settings = {"episode_seconds": 0.03}
    actions = random_actions(7, 2, seed=1)
    asynchronous = gymnasium.make_vec("McKibben-v0", num_envs=2, vectorization_mode="async", **settings)
    batch = gymnasium.make_vec("McKibben-v0", num_envs=2, **settings)
    try:
        np.testing.assert_array_equal(asynchronous.reset(seed=2)[0], batch.reset(seed=2)[0])
        for action in actions:
            from_processes, from_batch = asynchronous.step(action), batch.step(action)
            for got, expected in zip(from_processes[:4], from_batch[:4], strict=False):
                np.testing.assert_array_equal(got, expected)
    finally:
        asynchronous.close()


def test_disabled_autoreset_leaves_ended_lanes_to_a_masked_reset():
    envs = McKibbenVectorEnv(2, autoreset_mode=AutoresetMode.DISABLED, **SHORT)
    envs.reset(seed=0)
    for _ in range(5):
        envs.step(np.zeros((2, 4), dtype=np.int8))
    with pytest.raises(ValueError, match="reset"):
        envs.step(np.zeros((2, 4), dtype=np.int8))
    envs.reset(options={"reset_mask": np.array([True, True])})
    _, _, _, truncations, infos = envs.step(np.zeros((2, 4), dtype=np.int8))
    assert not truncations.any() and "autoreset" not in infos


def _step_terms(envs, actions):
    """(observations, rewards, air terms, tracking terms), one row per lane, of the single env
    (one lane) or the vector env."""
    if isinstance(envs, McKibbenEnv):
        observation, reward, _, _, info = envs.step(actions[0])
        return (
            observation[None],
            np.array([reward]),
            np.array([info["reward_air"]]),
            np.array([info["reward_tracking"]]),
        )
    observations, rewards, _, _, info = envs.step(actions)
    return observations, rewards, info["reward_air"], info["reward_tracking"]


@pytest.mark.parametrize("lanes", [None, 3], ids=["single", "vector"])
def test_new_reward_weights_reprice_the_next_steps_of_the_episode_in_progress(lanes):
    settings = {"randomize": True, "reward_weights": {"air": 20.0, "switch": 0.04, "air_per_muscle_volume": True}}
    plain, repriced = (
        McKibbenEnv(**settings) if lanes is None else McKibbenVectorEnv(lanes, **settings) for _ in range(2)
    )
    filling = np.array([[1, 0, 1, 0]] * (lanes or 1), dtype=np.int8)
    for envs in (plain, repriced):
        envs.reset(seed=5)
        _step_terms(envs, filling)
    repriced.set_reward_weights(air=50.0)
    assert repriced.config.reward_weights["air"] == 50.0
    assert repriced.config.reward_weights["switch"] == 0.04  # the others stay
    (plain_obs, plain_rewards, plain_air, plain_tracking), (obs, rewards, air, tracking) = (
        _step_terms(envs, filling) for envs in (plain, repriced)
    )
    np.testing.assert_array_equal(obs, plain_obs)  # the physics and the episode go on unchanged
    assert np.all(plain_air < 0.0)
    np.testing.assert_allclose(air, 2.5 * plain_air, rtol=1e-12)
    np.testing.assert_array_equal(tracking, plain_tracking)
    np.testing.assert_allclose(rewards - plain_rewards, 1.5 * plain_air, rtol=1e-5)
    with pytest.raises(ParameterError, match=r"reward_weights\.air = NaN.*\[0, 1e6\]"):
        repriced.set_reward_weights(air=float("nan"))
    with pytest.raises(ParameterError, match="colour"):
        repriced.set_reward_weights(colour=1.0)
    assert repriced.config.reward_weights["air"] == 50.0
