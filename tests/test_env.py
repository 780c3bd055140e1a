"""The single environment, McKibbenEnv, alone and through gymnasium.make."""

import math
import warnings

import cloudpickle
import gymnasium
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env
from helpers import seeded_episode as rollout

import mckibben_env
from mckibben_env import STEP_LEVELS, McKibbenEnv, ParameterError

SHUT = np.zeros(4, dtype=np.int8)
FILL_1_VENT_2 = np.array([1, 0, 0, 1], dtype=np.int8)


def targets_over_episode(**settings):
    """info["target"] of every step of one episode."""
    env = McKibbenEnv(noise=False, **settings)
    env.reset(seed=0)
    targets, done = [], False
    while not done:
        _, _, terminated, truncated, info = env.step(SHUT)
        targets.append(info["target"])
        done = terminated or truncated
    return np.array(targets)


@pytest.mark.parametrize("action_mode", ["multibinary", "discrete"])
def test_gymnasium_check_env_passes_without_warnings(action_mode):
    env = gymnasium.make("McKibben-v0", action_mode=action_mode)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        check_env(env.unwrapped)
    assert [str(w.message) for w in caught] == []


def test_check_env_through_make_warns_only_about_the_wrappers():
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        check_env(gymnasium.make("McKibben-v0"))
    messages = [str(w.message) for w in caught]
    assert len(messages) == 1 and "different from the unwrapped version" in messages[0], messages


def test_made_env_passes_the_passive_checker_without_warnings():
    env = gymnasium.make("McKibben-v0")
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        env.reset(seed=0)
        for _ in range(3):
            env.step(env.action_space.sample())
    assert [str(w.message) for w in caught] == []
    assert isinstance(env.unwrapped, McKibbenEnv)


def test_step_returns_float32_observation_python_float_reward_and_bool_flags():
    env = McKibbenEnv(preview_steps=2)
    observation, _ = env.reset(seed=0)
    assert observation.dtype == np.float32 and observation.shape == (12,)
    observation, reward, terminated, truncated, info = env.step(FILL_1_VENT_2)
    assert observation.dtype == np.float32 and observation.shape == (12,)
    assert type(reward) is float and type(terminated) is bool and type(truncated) is bool
    terms = ("reward_tracking", "reward_switch", "reward_air", "reward_pressure")
    assert reward == pytest.approx(sum(info[term] for term in terms))
    assert env.observation_space.contains(observation)


def test_same_seed_gives_identical_episodes():
    actions = [FILL_1_VENT_2] * 20 + [SHUT] * 20
    first = rollout(McKibbenEnv(), 7, actions)
    second = rollout(McKibbenEnv(), 7, actions)
    np.testing.assert_array_equal(first[0], second[0])
    np.testing.assert_array_equal(first[1], second[1])
    assert first[2] == second[2]


def test_different_seeds_give_different_sensor_noise():
    # A fixed target and the same actions: only the measurement noise differs.
    actions = [FILL_1_VENT_2] * 10
    first = rollout(McKibbenEnv(target="steps"), 1, actions)
    second = rollout(McKibbenEnv(target="steps"), 2, actions)
    assert not np.array_equal(first[0][:, 0], second[0][:, 0])
    # The truth is the same.
    assert [i["theta"] for i in first[2]] == [i["theta"] for i in second[2]]


def test_first_reset_without_a_seed_draws_one_from_the_system():
    first, _ = McKibbenEnv().reset()
    second, _ = McKibbenEnv().reset()
    assert not np.array_equal(first, second)


def test_unseeded_resets_continue_from_the_first_seed():
    env = McKibbenEnv()
    starts = [env.reset(seed=3)[0], env.reset()[0], env.reset()[0]]
    again = McKibbenEnv()
    np.testing.assert_array_equal(starts, [again.reset(seed=3)[0], again.reset()[0], again.reset()[0]])
    assert not np.array_equal(starts[0], starts[1])


@pytest.mark.parametrize(
    "action",
    [
        np.array([1, 0, 0]),
        np.zeros((2, 4)),
        [2, 0, 0, 0],
        [-1, 0, 0, 0],
        [math.nan, 0, 0, 0],
        "1001",
    ],
    ids=["three_valves", "two_rows", "value_2", "value_minus_1", "nan", "string"],
)
def test_invalid_action_raises_value_error_saying_what_was_expected(action):
    env = McKibbenEnv()
    env.reset(seed=0)
    with pytest.raises(ValueError, match=r"expected 4 valve states in \{0, 1\}"):
        env.step(action)


@pytest.mark.parametrize(
    "action", [16, -1, 2.5, "3", np.array([1, 2])], ids=["16", "minus_1", "fraction", "string", "pair"]
)
def test_invalid_discrete_action_raises_value_error_saying_what_was_expected(action):
    env = McKibbenEnv(action_mode="discrete")
    env.reset(seed=0)
    with pytest.raises(ValueError, match=r"expected an integer in \[0, 16\)"):
        env.step(action)


def test_discrete_action_bit_i_opens_valve_i():
    discrete = McKibbenEnv(action_mode="discrete")
    multibinary = McKibbenEnv()
    assert discrete.action_space == gymnasium.spaces.Discrete(16)
    assert multibinary.action_space == gymnasium.spaces.MultiBinary(4)
    # 9 = 0b1001: valves 0 and 3 (fill muscle 1, vent muscle 2).
    from_discrete = rollout(discrete, 4, [np.int64(9)] * 5)
    from_valves = rollout(multibinary, 4, [FILL_1_VENT_2] * 5)
    np.testing.assert_array_equal(from_discrete[0], from_valves[0])
    np.testing.assert_array_equal(from_discrete[0][-1, 6:10], [1, 0, 0, 1])


def test_episode_is_truncated_after_episode_seconds_with_its_summary():
    env = McKibbenEnv(episode_seconds=0.05)
    assert env.episode_steps == 5
    env.reset(seed=0)
    rewards = []
    for step in range(5):
        _, reward, terminated, truncated, info = env.step(FILL_1_VENT_2)
        rewards.append(reward)
        assert truncated == (step == 4) and not terminated
    assert info["termination_reason"] == "time_limit"
    assert info["episode_length"] == 5
    assert info["episode_return"] == pytest.approx(sum(rewards))


def test_non_finite_state_terminates_with_numerical_error():
    env = McKibbenEnv()
    env.reset(seed=0)
    env._core.force_nonfinite()
    observation, reward, terminated, truncated, info = env.step(SHUT)
    assert terminated and not truncated
    assert reward == 0.0 and info["termination_reason"] == "numerical_error"
    assert np.all(np.isfinite(observation))


def test_make_caps_the_episode_at_the_registered_1000_steps():
    env = gymnasium.make("McKibben-v0", episode_seconds=20.0)
    assert env.unwrapped.episode_steps == 2000
    env.reset(seed=0)
    for _ in range(1000):
        _, _, terminated, truncated, _ = env.step(SHUT)
    assert truncated and not terminated


def test_fixed_steps_target_holds_each_level_one_second():
    targets = targets_over_episode(target="steps")
    expected = np.repeat(STEP_LEVELS, 100)
    np.testing.assert_allclose(targets, expected, atol=1e-12)


def test_random_steps_target_holds_uniform_levels_within_the_fraction_of_the_stop():
    targets = targets_over_episode(target="random_steps")
    levels = targets.reshape(10, 100)
    assert np.all(levels == levels[:, :1]), "each level is held for one second"
    bound = 0.625 * 0.56  # fraction * stop angle of the default rig [rad]
    assert np.all(np.abs(levels[:, 0]) <= bound + 1e-12)
    assert len(set(levels[:, 0])) == 10


def test_thesis_cycle_target_steps_small_large_then_neutral():
    targets = targets_over_episode(target="thesis_cycle", episode_seconds=2.8)
    expected = np.concatenate([np.full(70, 0.1), np.full(140, 0.3), np.full(70, 0.0)])
    np.testing.assert_allclose(targets, expected, atol=1e-12)


def test_sine_target_follows_its_amplitude_and_frequency():
    targets = targets_over_episode(
        target="sine", target_kwargs={"amplitude": 0.1, "frequency": 2.0}, episode_seconds=1.0
    )
    times = np.arange(100) * 0.01  # [s]
    np.testing.assert_allclose(targets, 0.1 * np.sin(2 * np.pi * 2.0 * times), atol=1e-12)


def test_chirp_target_oscillates_faster_over_the_episode():
    targets = targets_over_episode(target="chirp")
    assert np.max(np.abs(targets)) <= 0.2 + 1e-12 and targets[0] == 0.0
    crossings = np.flatnonzero(np.diff(np.signbit(targets)))
    early = np.count_nonzero(crossings < 500)
    late = np.count_nonzero(crossings >= 500)
    assert late > 2 * early > 0


def test_user_array_target_is_followed_then_its_last_value_held():
    angles = np.linspace(-0.2, 0.2, 50)
    targets = targets_over_episode(target=angles, episode_seconds=1.0)
    np.testing.assert_array_equal(targets[:50], angles)
    np.testing.assert_array_equal(targets[50:], np.full(50, 0.2))


def test_preview_appends_the_following_targets_to_the_observation():
    angles = np.arange(30) * 0.01
    env = McKibbenEnv(target=angles, preview_steps=3)
    observation, _ = env.reset(seed=0)
    np.testing.assert_allclose(observation[1], angles[0] / 0.5, rtol=1e-6)
    np.testing.assert_allclose(observation[10:], angles[1:4] / 0.5, rtol=1e-6)


def test_randomize_draws_a_new_rig_each_reset():
    env = McKibbenEnv(randomize=True)
    env.reset(seed=0)
    first = env.rig
    env.reset()
    assert env.rig != first and env.rig != mckibben_env.Rig()
    assert (
        McKibbenEnv(randomize=mckibben_env.Randomization()).reset(seed=0)[0].tolist()
        == McKibbenEnv(randomize=True).reset(seed=0)[0].tolist()
    )


def test_base_probability_keeps_the_configured_rig_in_that_share_of_episodes():
    heavy = mckibben_env.Rig().replace(inertia=0.15)
    always = McKibbenEnv(rig=heavy, randomize={"base_probability": 1.0})
    mixed = McKibbenEnv(rig=heavy, randomize={"base_probability": 0.25})
    always.reset(seed=0)
    mixed.reset(seed=0)
    kept = 0
    for _ in range(400):
        always.reset()
        mixed.reset()
        assert always.rig == heavy
        kept += mixed.rig == heavy
    # Binomial(400, 0.25): mean 100, standard deviation 8.7.
    assert 65 <= kept <= 135


def test_reward_weights_scale_the_terms():
    env = McKibbenEnv(reward_weights={"tracking": 2.0, "switch": 0.0, "air": 0.0})
    baseline = McKibbenEnv()
    _, rewards, infos = rollout(env, 0, [FILL_1_VENT_2])
    _, _, baseline_infos = rollout(baseline, 0, [FILL_1_VENT_2])
    assert infos[1]["reward_tracking"] == pytest.approx(2.0 * baseline_infos[1]["reward_tracking"])
    assert infos[1]["reward_switch"] == 0.0 and infos[1]["reward_air"] == 0.0
    assert rewards[0] == pytest.approx(infos[1]["reward_tracking"])


@pytest.mark.parametrize(
    ("settings", "named"),
    [
        ({"episode_seconds": 0.0}, "episode_seconds"),
        ({"episode_seconds": math.inf}, "episode_seconds"),
        ({"control_dt": 0.0}, "control_dt"),
        ({"randomize": "yes"}, "randomize"),
        ({"action_mode": "continuous"}, "action_mode"),
        ({"render_mode": "video"}, "render_mode"),
        ({"target": "square"}, "square"),
        ({"reward_weights": {"speed": 1.0}}, "reward_weights.speed"),
    ],
)
def test_invalid_argument_raises_parameter_error_naming_it(settings, named):
    with pytest.raises(ValueError, match=named):
        McKibbenEnv(**settings)


def test_reset_rejects_options_it_does_not_define():
    env = McKibbenEnv()
    env.reset(seed=0, options={})
    with pytest.raises(ParameterError, match="speed"):
        env.reset(seed=0, options={"speed": 2})


def test_cloudpickled_env_steps_identically_after_a_seeded_reset():
    env = McKibbenEnv(target="sine", randomize=True, episode_seconds=0.2, preview_steps=1)
    env.reset(seed=1)
    env.step(FILL_1_VENT_2)
    copy = cloudpickle.loads(cloudpickle.dumps(env))
    actions = [FILL_1_VENT_2] * 10 + [SHUT] * 10
    original, restored = rollout(env, 5, actions), rollout(copy, 5, actions)
    np.testing.assert_array_equal(original[0], restored[0])
    np.testing.assert_array_equal(original[1], restored[1])


def test_cloudpickled_made_env_keeps_its_spec():
    env = gymnasium.make("McKibben-v0").unwrapped
    assert cloudpickle.loads(cloudpickle.dumps(env)).spec.id == "McKibben-v0"
