"""Ray RLlib (new API stack) through the native McKibbenVectorEnv (mckibben_env.envs.rllib).

Skipped without Ray. The tests marked `slow` start a local Ray instance (2 CPUs, 2 env
runners) and train PPO for an iteration or two on 0.5 s episodes; deselect them with
`-m "not slow"`.
"""

import json
import math
import pickle
import subprocess
import sys

import gymnasium
import numpy as np
import pytest

ray = pytest.importorskip("ray", reason="Ray is not installed: pip install 'ray[rllib]' (the 'rllib' extra)")
pytest.importorskip("ray.rllib", reason="Ray RLlib is not installed: pip install 'ray[rllib]' (the 'rllib' extra)")

from mckibben_env import EnvConfig, McKibbenEnv, McKibbenVectorEnv, ParameterError, Randomization, Rig  # noqa: E402
from mckibben_env.envs.rllib import (  # noqa: E402
    ENV_NAME,
    GYM_ID,
    check_env_config,
    env_kwargs,
    make_env,
    ppo_config,
    sampling_throughput,
)

SHORT = {"episode_seconds": 0.5}  # 50 control steps: episodes end inside a tiny batch
# A JSON-friendly env_config: every value survives json.dumps/loads.
JSON_CONFIG = {
    **SHORT,
    "target": "sine",
    "target_kwargs": {"amplitude": 0.15},
    "rig": {"inertia": 0.12, "muscle1": {"rest_length": 0.15}},
    "randomize": {"inertia": [0.08, 0.16]},
    "noise": {"angle_noise": 0.001},
}


def test_json_values_of_an_env_config_give_the_package_objects():
    # EnvConfig reads dicts and lists itself, so a JSON env_config needs no conversion.
    config = EnvConfig(**env_kwargs(json.loads(json.dumps(JSON_CONFIG))))
    assert config.rig == Rig().replace(inertia=0.12, muscle1=Rig().muscle1.replace(rest_length=0.15))
    assert config.randomize == Randomization().replace(inertia=(0.08, 0.16))
    assert config.noise.angle_noise == 0.001
    assert config.action_mode == "discrete"
    assert EnvConfig(**env_kwargs({"target": [0.0, 0.1, 0.2]})).target == [0.0, 0.1, 0.2]


def test_env_kwargs_refuses_what_rllib_cannot_run():
    with pytest.raises(ParameterError, match="multibinary"):
        env_kwargs({"action_mode": "multibinary"})
    with pytest.raises(ParameterError, match="next-step"):
        env_kwargs({"autoreset_mode": "same_step"})
    assert "autoreset_mode" not in env_kwargs({"autoreset_mode": "next_step"})


def test_make_env_builds_the_native_vector_env_when_rllib_asks_for_lanes():
    envs = make_env({**JSON_CONFIG, "num_envs": 3})
    assert isinstance(envs.unwrapped, McKibbenVectorEnv) and envs.num_envs == 3
    assert envs.unwrapped.episode_steps == 50
    assert envs.single_action_space == gymnasium.spaces.Discrete(16)
    observations, _ = envs.reset(seed=0)
    assert observations.shape == (3, 10)
    envs.close()
    single = make_env({**SHORT, "max_episode_steps": 20})
    assert isinstance(single.unwrapped, McKibbenEnv)
    single.close()


def test_env_config_with_objects_pickles_for_the_runners():
    config = {**SHORT, "rig": Rig(inertia=0.12), "randomize": Randomization(), "target": np.zeros(10)}
    restored = pickle.loads(pickle.dumps(config))
    assert restored["rig"] == config["rig"] and restored["randomize"] == config["randomize"]
    envs = make_env({**restored, "num_envs": 2})
    assert envs.num_envs == 2
    envs.close()


def test_runner_seeds_never_repeat_across_runners():
    # RLlib resets runner i with seed config.seed + i; plain lanes (seed + lane) would overlap.
    settings = {**SHORT, "randomize": True}
    runner_1, runner_2 = (make_env({**settings, "num_envs": 4}) for _ in range(2))
    first, _ = runner_1.reset(seed=1)
    second, _ = runner_2.reset(seed=2)
    inertias = [rig.inertia for envs in (runner_1, runner_2) for rig in envs.unwrapped._core.rigs()]
    assert len(set(inertias)) == 8
    # Lane j of the runner seeded s behaves like McKibbenEnv reset with seed s * num_envs + j.
    single = McKibbenEnv(**env_kwargs(settings))
    observation, _ = single.reset(seed=2 * 4 + 3)
    np.testing.assert_array_equal(second[3], observation)
    assert single.rig == runner_2.unwrapped._core.rigs()[3]


def test_check_env_config_reports_a_bad_value_in_the_driver():
    with pytest.raises(ParameterError, match="control_dt"):
        check_env_config({"control_dt": -1.0})


def test_gym_id_resolves_in_a_process_that_never_imported_mckibben_env():
    # The "module:" prefix is what lets a fresh runner process find McKibben-v0.
    code = (
        "import gymnasium\n"
        f"envs = gymnasium.make_vec({GYM_ID!r}, num_envs=2, vectorization_mode='vector_entry_point', episode_seconds=0.5)\n"
        "print(type(envs).__name__, envs.num_envs, envs.episode_steps)\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.split() == ["McKibbenVectorEnv", "2", "50"]


def test_sampling_throughput_adds_the_runners_rates():
    result = {
        "env_runners": {
            "mckibben_sampling": {
                "runner_1": {"seconds": 2.0, "env_steps": 1000},
                "runner_2": {"seconds": 1.0, "env_steps": 1000},
            }
        }
    }
    assert sampling_throughput(result) == pytest.approx(1500.0)
    assert math.isnan(sampling_throughput({"env_runners": {}}))


def test_env_name_is_the_default_registration():
    assert ENV_NAME == "McKibben-v0-rllib"


@pytest.fixture(scope="module")
def local_ray():
    # address="local": a private instance even where `ray start` left a cluster running.
    ray.init(address="local", num_cpus=2, include_dashboard=False, log_to_driver=False)
    yield
    ray.shutdown()


def tiny_ppo(env_config, **overrides):
    settings = dict(
        num_env_runners=2,
        num_envs_per_env_runner=4,
        num_cpus_per_env_runner=1,
        train_batch_size=400,  # 2 runners x 4 lanes x 50 steps: each lane ends an episode
        minibatch_size=100,
        num_epochs=1,
        hidden=(16, 16),
        seed=0,
    )
    settings.update(overrides)
    return ppo_config(env_config, **settings)


@pytest.mark.slow
def test_ppo_trains_on_two_env_runners_each_stepping_a_native_vector_env(local_ray):
    algo = tiny_ppo(JSON_CONFIG).build_algo()
    try:
        runners = algo.env_runner_group.foreach_env_runner(
            lambda runner: (
                type(runner.env.unwrapped).__name__,
                runner.env.num_envs,
                runner.env.unwrapped.episode_steps,
                all(0.08 <= rig.inertia <= 0.16 for rig in runner.env.unwrapped._core.rigs()),
            ),
            local_env_runner=False,
        )
        # env_config reached each runner's McKibbenVectorEnv: 4 lanes, 50-step episodes, rigs
        # drawn from the dict's randomisation ranges.
        assert runners == [("McKibbenVectorEnv", 4, 50, True)] * 2
        results = [algo.train() for _ in range(2)]
    finally:
        algo.stop()
    episodes = sum(result["env_runners"]["num_episodes"] for result in results)
    assert episodes >= 8
    for result in results:
        stats = result["env_runners"]
        assert stats["num_env_steps_sampled"] >= 400
        if stats["num_episodes"]:
            assert math.isfinite(stats["episode_return_mean"]) and stats["episode_return_mean"] < 0
            assert stats["episode_len_mean"] == 50
        assert sampling_throughput(result) > 0
        assert math.isfinite(result["learners"]["default_policy"]["total_loss"])


@pytest.mark.slow
def test_ppo_runs_from_the_gymnasium_id_with_objects_in_env_config(local_ray):
    config = tiny_ppo({**SHORT, "rig": Rig(inertia=0.12)}, env=GYM_ID, num_env_runners=1)
    algo = config.build_algo()
    try:
        inertia = algo.env_runner_group.foreach_env_runner(
            lambda runner: runner.env.unwrapped._core.rigs()[0].inertia, local_env_runner=False
        )
        assert inertia == [0.12]
        result = algo.train()
    finally:
        algo.stop()
    assert result["env_runners"]["num_episodes"] >= 4
    assert math.isfinite(result["env_runners"]["episode_return_mean"])
