"""The ``delays`` env setting (sensor latency, command delay and jitter) from Python: one
definition in the core's ``EnvConfig`` reaches ``EnvConfig``, ``McKibbenEnv``, the CLI's
flags, the ``Simulator`` and ``mckibben sim-rig``."""

from __future__ import annotations

import numpy as np
import pytest

from mckibben_env import EnvConfig, McKibbenEnv, ParameterError, _core
from mckibben_env.rig.simrig import SimRigSettings

DELAYS = {"sensor_latency_steps": 2, "command_delay": 0.002, "command_jitter": 0.001}


def test_the_setting_round_trips_and_fills_unnamed_fields_with_the_defaults():
    config = EnvConfig(delays={"command_delay": 0.003})
    assert config.delays == {"sensor_latency_steps": 0, "command_delay": 0.003, "command_jitter": 0.0}
    assert EnvConfig.from_dict(config.to_dict()).to_dict() == config.to_dict()
    assert EnvConfig().delays == {"sensor_latency_steps": 0, "command_delay": 0.0, "command_jitter": 0.0}
    assert "delays" in dict(EnvConfig.field_docs())


@pytest.mark.parametrize(
    ("delays", "field"),
    [
        ({"command_delay": 0.01}, "delays.command_delay"),
        ({"command_jitter": -0.001}, "delays.command_jitter"),
        ({"sensor_latency_steps": 1001}, "delays.sensor_latency_steps"),
        ({"command_delay": 0.006, "command_jitter": 0.004}, "delays.command_delay"),
    ],
)
def test_out_of_range_delays_are_refused_by_name_and_change_nothing(delays, field):
    config = EnvConfig(delays=DELAYS)
    with pytest.raises(ParameterError, match=rf"{field} = \S+ is invalid: must be "):
        config.replace(delays=delays)
    assert config.delays == DELAYS
    with pytest.raises(ParameterError, match=field):
        McKibbenEnv(delays=delays)
    with pytest.raises(ParameterError, match=field):
        _core.Simulator(delays=delays)


def test_an_unknown_field_is_refused_by_name():
    with pytest.raises(ParameterError, match="latency"):
        EnvConfig(delays={"latency": 1})
    with pytest.raises(ParameterError, match="latency"):
        _core.Simulator(delays={"latency": 1})


def test_the_simulator_shows_readings_k_steps_late_and_the_env_steps_the_same_physics():
    # The Simulator takes the env's setting: with a latency of 3 steps its readings are the
    # undelayed ones, 3 steps late (noise on: the latency draws nothing).
    rng = np.random.default_rng(0)
    actions = rng.integers(0, 2, size=(60, 4)).astype(np.uint8)
    plain = _core.Simulator(seed=4)
    late = _core.Simulator(seed=4, delays={"sensor_latency_steps": 3})
    assert late.delays["sensor_latency_steps"] == 3
    shown = [plain.reset(seed=4)] + [plain.step(a) for a in actions]
    seen = [late.reset(seed=4)] + [late.step(a) for a in actions]
    for n, reading in enumerate(seen):
        np.testing.assert_array_equal(reading, shown[max(n - 3, 0)])
    assert plain.state == late.state


def test_a_jittered_env_repeats_with_its_seed_and_its_config_carries_the_setting():
    env = McKibbenEnv(config=EnvConfig(delays=DELAYS, episode_seconds=0.5))
    assert env.unwrapped.config.delays == DELAYS

    def run(seed):
        observation, _ = env.reset(seed=seed)
        rows = [observation]
        for k in range(40):
            observation, *_ = env.step(np.array([k % 2, 0, (k // 3) % 2, 1], dtype=np.int8))
            rows.append(observation)
        return np.array(rows)

    first = run(7)
    np.testing.assert_array_equal(first, run(7))
    assert not np.array_equal(first, run(8))


def test_the_cli_flag_and_set_reach_the_env_and_sim_rig_takes_the_setting():
    from mckibben_env.experiments.arguments import training_settings
    from mckibben_env.experiments.cli import build_parser
    from mckibben_env.rig.commands import json_object

    arguments = build_parser().parse_args(["train", "--delays", '{"command_delay": 0.002}'])
    assert training_settings(arguments).env.delays["command_delay"] == 0.002
    arguments = build_parser().parse_args(["train", "--set", 'delays={"sensor_latency_steps": 1}'])
    assert training_settings(arguments).env.delays["sensor_latency_steps"] == 1
    arguments = build_parser().parse_args(["sim-rig", "--delays", '{"sensor_latency_steps": 2}'])
    assert arguments.delays == {"sensor_latency_steps": 2}
    with pytest.raises(Exception, match="must be a JSON object"):
        json_object("[1]")
    simulator = SimRigSettings(delays=DELAYS).simulator()
    assert simulator.delays == DELAYS
    with pytest.raises(ParameterError, match="delays.command_jitter"):
        SimRigSettings(delays={"command_jitter": 0.02})
