"""The stable-baselines3 vector environment, McKibbenVecEnv, and SB3 on the single env."""

import subprocess
import sys
import warnings

import numpy as np
import pytest
import torch
from stable_baselines3 import PPO
from stable_baselines3.common.env_checker import check_env
from stable_baselines3.common.monitor import Monitor
from stable_baselines3.common.vec_env import DummyVecEnv, VecMonitor, VecNormalize

from mckibben_env import McKibbenEnv, Rig
from mckibben_env.envs.sb3 import McKibbenVecEnv

SHORT = {"episode_seconds": 0.05}  # 5 control steps


def random_actions(count, num_envs, seed=0):
    return np.random.default_rng(seed).integers(0, 2, size=(count, num_envs, 4), dtype=np.int8)


def test_sb3_check_env_passes_on_the_single_env_without_warnings():
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        check_env(McKibbenEnv())
        check_env(McKibbenEnv(action_mode="discrete"))
    assert [str(w.message) for w in caught] == []


def test_importing_the_package_and_making_envs_loads_neither_sb3_nor_torch():
    script = (
        "import sys, gymnasium, mckibben_env\n"
        "gymnasium.make('McKibben-v0').reset(seed=0)\n"
        "gymnasium.make_vec('McKibben-v0', num_envs=2).reset(seed=0)\n"
        "print(sorted(name for name in ('stable_baselines3', 'torch') if name in sys.modules))\n"
    )
    result = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, check=True)
    assert result.stdout.strip() == "[]"


def test_lanes_match_a_dummy_vec_env_of_single_envs_including_terminal_observations():
    num_envs, seed = 3, 11
    batch = McKibbenVecEnv(num_envs=num_envs, seed=seed, randomize=True, **SHORT)
    singles = DummyVecEnv([lambda: McKibbenEnv(randomize=True, **SHORT) for _ in range(num_envs)])
    singles.seed(seed)
    np.testing.assert_array_equal(batch.reset(), singles.reset())
    ends = 0
    for action in random_actions(12, num_envs):
        observations, rewards, dones, infos = batch.step(action)
        expected_observations, expected_rewards, expected_dones, expected_infos = singles.step(action)
        np.testing.assert_array_equal(observations, expected_observations)
        np.testing.assert_array_equal(rewards, expected_rewards)
        np.testing.assert_array_equal(dones, expected_dones)
        for info, expected in zip(infos, expected_infos, strict=False):
            assert ("terminal_observation" in info) == ("terminal_observation" in expected)
            if "terminal_observation" in info:
                ends += 1
                np.testing.assert_array_equal(info["terminal_observation"], expected["terminal_observation"])
                assert info["TimeLimit.truncated"] is True
                assert info["termination_reason"] == expected["termination_reason"] == "time_limit"
                assert info["episode_length"] == 5
    assert ends == 2 * num_envs


END_KEYS = {"terminal_observation", "TimeLimit.truncated", "termination_reason", "episode_return", "episode_length"}


def test_without_step_infos_the_lanes_step_alike_and_infos_keep_only_the_episode_end_keys():
    full, lean = (
        McKibbenVecEnv(num_envs=3, seed=4, randomize=True, step_infos=flag, **SHORT) for flag in (True, False)
    )
    np.testing.assert_array_equal(full.reset(), lean.reset())
    assert lean.reset_infos == [{}, {}, {}] and set(full.reset_infos[0]) > {"theta"}
    ends = 0
    for action in random_actions(12, 3, seed=2):
        expected, got = full.step(action), lean.step(action)
        for expected_array, array in zip(expected[:3], got[:3], strict=True):
            np.testing.assert_array_equal(array, expected_array)
        for expected_info, info in zip(expected[3], got[3], strict=True):
            assert set(info) == set(expected_info) & END_KEYS
            for key in info:
                np.testing.assert_array_equal(info[key], expected_info[key])
            ends += "terminal_observation" in info
    assert ends == 2 * 3


def test_step_returns_float32_rewards_bool_dones_and_fresh_arrays():
    envs = McKibbenVecEnv(num_envs=2, seed=0)
    first = envs.reset()
    second, rewards, dones, infos = envs.step(np.ones((2, 4), dtype=np.int8))
    third, rewards_after, dones_after, _ = envs.step(np.ones((2, 4), dtype=np.int8))
    assert rewards.dtype == np.float32 and dones.dtype == np.bool_
    assert len(infos) == 2 and isinstance(infos[0]["theta"], float)
    assert not np.shares_memory(first, second) and not np.shares_memory(second, third)
    assert not np.shares_memory(rewards, rewards_after) and not np.shares_memory(dones, dones_after)


def test_numerical_error_ends_a_lane_without_time_limit_truncation():
    envs = McKibbenVecEnv(num_envs=2, seed=0)
    envs.reset()
    envs._core.force_nonfinite(0)
    _, rewards, dones, infos = envs.step(np.zeros((2, 4), dtype=np.int8))
    np.testing.assert_array_equal(dones, [True, False])
    assert infos[0]["TimeLimit.truncated"] is False and infos[0]["termination_reason"] == "numerical_error"
    assert "terminal_observation" not in infos[1]


def test_seed_applies_to_the_next_reset_only():
    envs = McKibbenVecEnv(num_envs=2)
    assert envs.seed(40) == [40, 41]
    seeded = envs.reset()
    np.testing.assert_array_equal(seeded[1], McKibbenEnv().reset(seed=41)[0])
    single = McKibbenEnv()
    single.reset(seed=40)
    np.testing.assert_array_equal(envs.reset()[0], single.reset()[0])
    assert envs.reset_infos[0]["theta"] == 0.0


def test_reset_rejects_options_it_does_not_define():
    envs = McKibbenVecEnv(num_envs=2)
    envs.set_options({"speed": 2})
    with pytest.raises(ValueError, match="speed"):
        envs.reset()


def test_attributes_methods_and_wrappers_are_answered_per_lane():
    envs = McKibbenVecEnv(num_envs=3, render_mode="rgb_array", randomize=True, seed=0)
    envs.reset()
    assert envs.get_attr("render_mode") == ["rgb_array"] * 3
    rigs = envs.get_attr("rig", indices=[0, 2])
    assert len(rigs) == 2 and all(isinstance(rig, Rig) for rig in rigs) and rigs[0] != rigs[1]
    assert envs.env_is_wrapped(Monitor) == [False, False, False]
    assert envs.has_attr("render_mode") and not envs.has_attr("no_such_attribute")
    with pytest.raises(AttributeError, match="fixed"):
        envs.set_attr("render_mode", None)
    frames = envs.env_method("render", indices=1)
    assert len(frames) == 1 and frames[0].shape == (400, 400, 3)
    with pytest.raises(AttributeError, match="compute_reward"):
        envs.env_method("compute_reward")


def test_new_reward_weights_reprice_the_next_steps_and_refuse_bad_values_by_name():
    from mckibben_env import ParameterError

    settings = {"randomize": True, "reward_weights": {"air": 20.0, "switch": 0.04, "air_per_muscle_volume": True}}
    plain, repriced = (McKibbenVecEnv(num_envs=3, seed=5, **settings) for _ in range(2))
    filling = np.array([[1, 0, 1, 0]] * 3, dtype=np.int8)
    for envs in (plain, repriced):
        envs.reset()
        envs.step(filling)
    repriced.set_reward_weights(air=50.0)
    assert repriced.config.reward_weights["air"] == 50.0
    assert repriced.config.reward_weights["switch"] == 0.04  # the others stay
    (plain_obs, plain_rewards, _, plain_infos), (obs, rewards, _, infos) = (
        envs.step(filling) for envs in (plain, repriced)
    )
    np.testing.assert_array_equal(obs, plain_obs)
    for before, after in zip(plain_infos, infos, strict=True):
        assert before["reward_air"] < 0.0
        assert after["reward_air"] == pytest.approx(2.5 * before["reward_air"], rel=1e-12)
        assert after["reward_tracking"] == before["reward_tracking"]
    np.testing.assert_allclose(rewards - plain_rewards, [1.5 * info["reward_air"] for info in plain_infos], rtol=1e-5)
    with pytest.raises(ParameterError, match=r"reward_weights\.air.*-1"):
        repriced.set_reward_weights(air=-1.0)
    with pytest.raises(ParameterError, match="colour"):
        repriced.set_reward_weights(colour=1.0)
    assert repriced.config.reward_weights["air"] == 50.0


def test_vec_monitor_and_vec_normalize_wrap_and_record_episodes():
    envs = VecNormalize(VecMonitor(McKibbenVecEnv(num_envs=2, seed=0, **SHORT)))
    observations = envs.reset()
    returns = np.zeros(2)
    for _ in range(5):
        observations, rewards, dones, infos = envs.step(np.ones((2, 4), dtype=np.int8))
        returns += envs.get_original_reward()
    assert dones.all() and observations.shape == (2, 10)
    for lane in range(2):
        assert infos[lane]["episode"]["l"] == 5
        assert infos[lane]["episode"]["r"] == pytest.approx(returns[lane], abs=1e-5)
        assert infos[lane]["terminal_observation"].shape == (10,)


def _mean_return(envs, act, steps):
    """Mean undiscounted return over the lanes' first episodes (`steps` long) under `act`."""
    observations = envs.reset()
    total, ended = np.zeros(envs.num_envs), np.zeros(envs.num_envs, dtype=bool)
    for _ in range(steps):
        observations, rewards, dones, _ = envs.step(act(observations))
        total += np.where(ended, 0.0, rewards)
        ended |= dones
    assert ended.all()
    return float(total.mean())


def test_ppo_learns_to_beat_closed_valves_in_a_short_run():
    # 61,440 steps of PPO (about 20 s on 2 cores, one torch thread, fixed seeds) on 2 s
    # episodes of random steps. Closed valves hold the arm at 0 (tracking cost only); a
    # policy that learned nothing does no better (switching and air cost more). Measured:
    # PPO's mean return on 16 held-out episodes is 0.47 of closed valves' (seeds 0-2 of
    # training: 0.47, 0.33, 0.35); the test asks for at most 0.7.
    settings = {"episode_seconds": 2.0}
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    try:
        model = PPO(
            "MlpPolicy",
            McKibbenVecEnv(num_envs=16, seed=0, **settings),
            n_steps=64,
            batch_size=256,
            n_epochs=4,
            learning_rate=3e-3,
            gamma=0.9,
            policy_kwargs={"net_arch": [64, 64]},
            seed=0,
            device="cpu",
        )
        model.learn(61_440)
        evaluation = McKibbenVecEnv(num_envs=16, seed=1000, **settings)
        steps = 200
        learned = _mean_return(evaluation, lambda obs: model.predict(obs, deterministic=True)[0], steps)
        closed = _mean_return(evaluation, lambda obs: np.zeros((16, 4), dtype=np.int8), steps)
    finally:
        torch.set_num_threads(threads)
    assert learned > 0.7 * closed, f"PPO mean return {learned}, closed valves {closed} (needs > 0.7 x closed)"
