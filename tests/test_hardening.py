"""Inputs at the edges (issue 16): each case would abort, hang or give a silent NaN unless
checked, and raises a clear McKibbenError naming the field. One table, so new cases are one line."""

import dataclasses
import json
import math
import pickle
import subprocess
import sys
from pathlib import Path

import cloudpickle
import numpy as np
import pytest

from mckibben_env import (
    ActionError,
    EnvConfig,
    KindError,
    McKibbenEnv,
    McKibbenError,
    ParameterError,
    TargetError,
    _core,
)
from mckibben_env.rig.export import pid_artefact

TARGET_NAMES = _core.TARGET_NAMES


def _baselines():
    from mckibben_env import baselines

    return baselines


def _fit_rig(**options):
    from mckibben_env.experiments import fit

    # The options are checked before the recording is read: no recording is needed.
    return fit.fit_rig("no-such-recording.csv", **options)


CASES = {
    # Sizes before allocation: these aborted the interpreter ("memory allocation failed").
    "episode of 1e17 steps": (lambda: McKibbenEnv(episode_seconds=1e15), ParameterError, "episode_seconds"),
    "bank of 2**40 PIDs": (lambda: _core.PidCore(2**40, [1.0] * 6), ParameterError, "num_envs"),
    "randomised noise beyond its bounds": (
        lambda: _core.EnvConfig(randomize={"noise_scale": (1.0, 100.0)}),
        ParameterError,
        "Randomization.noise_scale",
    ),
    "bank of 2**70 PIDs": (lambda: _core.PidCore(2**70, [1.0] * 6), ParameterError, "num_envs"),
    "bank of no bang-bang controllers": (lambda: _core.BangBangCore(0), ParameterError, "num_envs"),
    "batch of 2**62 lanes": (lambda: _core.BatchCore(2**62), ParameterError, "num_envs"),
    # Hangs with the GIL released.
    "replay sub-step 5e-324": (
        lambda: _core.replay_pressures(_core.Rig(), np.array([0.0, 1e-3]), np.zeros(2), np.zeros(2), 5e-324),
        ParameterError,
        "substep",
    ),
    "replay of 1e7 s at 1 us": (
        lambda: _core.replay_pressures(_core.Rig(), np.array([0.0, 1e7]), np.zeros(2), np.zeros(2), 1e-6),
        ParameterError,
        "sub-steps",
    ),
    # Non-finite values that escaped into rewards and observations.
    "sine at 1e308 Hz": (
        lambda: McKibbenEnv(target="sine", target_kwargs={"frequency": 1e308}),
        ParameterError,
        "Nyquist",
    ),
    "target angle 1e39 rad": (lambda: McKibbenEnv(target=[1e39]), ParameterError, "target[0]"),
    "switch weight 1e308": (lambda: McKibbenEnv(reward_weights={"switch": 1e308}), ParameterError, "switch"),
    "control_dt 5e-324": (lambda: McKibbenEnv(control_dt=5e-324), ParameterError, "control_dt"),
    # Wrong kinds are named, not converted: a KindError, both a ParameterError and a TypeError.
    "control_dt given as a string": (lambda: McKibbenEnv(control_dt="0.01"), KindError, "control_dt"),
    "control_dt given as True": (lambda: McKibbenEnv(control_dt=True), KindError, "control_dt"),
    "preview_steps given as True": (lambda: McKibbenEnv(preview_steps=True), KindError, "preview_steps"),
    "preview_steps of 2**70": (lambda: McKibbenEnv(preview_steps=2**70), ParameterError, "preview_steps"),
    "preview_steps of -1": (lambda: McKibbenEnv(preview_steps=-1), ParameterError, "non-negative integer"),
    "average_seconds given as a number": (lambda: McKibbenEnv(average_seconds=0.5), KindError, "average_seconds"),
    "average_seconds holding a string": (lambda: McKibbenEnv(average_seconds=["1"]), KindError, "average_seconds"),
    "average_seconds decreasing": (
        lambda: McKibbenEnv(average_seconds=[1.0, 0.5]),
        ParameterError,
        "average_seconds[1] = 0.5 is invalid: must be in [control_dt = 0.01, 1000] and greater",
    ),
    "average_seconds of NaN": (lambda: McKibbenEnv(average_seconds=[math.nan]), ParameterError, "average_seconds[0]"),
    "nine average_seconds": (
        lambda: McKibbenEnv(average_seconds=[0.1 * k for k in range(1, 10)]),
        ParameterError,
        "at most 8 time constants",
    ),
    "observe_rig given as a number": (lambda: McKibbenEnv(observe_rig=1), KindError, "observe_rig"),
    "observe_response given as a string": (lambda: McKibbenEnv(observe_response="yes"), KindError, "observe_response"),
    "observe_slack given as a list": (lambda: McKibbenEnv(observe_slack=[True]), KindError, "observe_slack"),
    "observe_fitted_rig given as a number": (
        lambda: McKibbenEnv(observe_fitted_rig=0),
        KindError,
        "observe_fitted_rig",
    ),
    "valve_model given as a number": (lambda: McKibbenEnv(valve_model=1), KindError, "valve_model"),
    "episode_seconds given as a string": (lambda: McKibbenEnv(episode_seconds="10"), KindError, "episode"),
    "num_envs given as True": (lambda: _core.BatchCore(True), KindError, "num_envs"),
    "num_envs given as a float": (lambda: _core.BatchCore(2.5), KindError, "num_envs"),
    "target_kwargs given as a list": (
        lambda: McKibbenEnv(target="sine", target_kwargs=[1.0]),
        KindError,
        "target_kwargs",
    ),
    "observation_layout of a list": (lambda: _core.observation_layout([1]), KindError, "config"),
    "noise given as a number": (lambda: _core.Simulator(noise=3), KindError, "noise"),
    "unknown target name": (lambda: McKibbenEnv(target="spiral"), TargetError, "spiral"),
    # The integrator: Rig(inertia=1e-6, damping=10) would reach omega 5e139, then NaN, at the
    # default sub-step: inertia 1e-6 is out of range, the lightest plausible rig is not.
    "inertia below the plausible range": (lambda: McKibbenEnv(rig={"inertia": 1e-6}), ParameterError, "inertia"),
    "temperature 1e-310 K": (lambda: McKibbenEnv(rig={"temperature": 1e-310}), ParameterError, "temperature"),
    "precontraction 5e-324": (lambda: McKibbenEnv(rig={"precontraction": 5e-324}), ParameterError, "precontraction"),
    "supply at 1e308 Pa": (
        lambda: McKibbenEnv(rig={"supply_pressure": 1e308, "initial_pressure": 1e308}),
        ParameterError,
        "supply_pressure",
    ),
    "angle noise 1e38 rad": (lambda: McKibbenEnv(noise={"angle_noise": 1e38}), ParameterError, "angle_noise"),
    # Issue 38: bools are not numbers at any depth of the settings.
    "a target parameter given as True": (
        lambda: McKibbenEnv(target={"name": "sine", "frequency": True}),
        KindError,
        "target.frequency",
    ),
    "target_kwargs holding True": (
        lambda: McKibbenEnv(target="sine", target_kwargs={"frequency": True}),
        KindError,
        "target_kwargs.frequency",
    ),
    "target angles given as bools": (lambda: McKibbenEnv(target=[True, False]), KindError, "target[0]"),
    "target angles given as a bool array": (
        lambda: McKibbenEnv(target=np.array([0.1, True, False], dtype=bool)),
        KindError,
        "target[0]",
    ),
    "a randomised range of bools": (
        lambda: McKibbenEnv(randomize={"inertia": (True, True)}),
        KindError,
        "randomize.inertia[0]",
    ),
    "a randomised range given as a number": (lambda: McKibbenEnv(randomize={"inertia": 0.1}), KindError, "inertia"),
    "a muscle field given as True": (
        lambda: McKibbenEnv(rig={"muscle1": {"rest_length": True}}),
        KindError,
        "rig.muscle1.rest_length",
    ),
    # Sizes before any copy: this array aborted the process in its conversion to a list.
    "target of 150 M angles": (lambda: EnvConfig(target=np.zeros(150_000_000)), ParameterError, "at most"),
    # Ranges that cannot give a valid rig name the field and the bound, when built.
    "randomised inertia beyond its bound": (
        lambda: _core.Randomization(inertia=(1e3, 1e4)),
        ParameterError,
        "Randomization.inertia = (1000, 10000) is invalid: must be a range that meets Rig.inertia",
    ),
    "randomised inertia beyond its bound in an env": (
        lambda: McKibbenEnv(randomize={"inertia": (1e3, 1e4)}),
        ParameterError,
        "upper bound 10",
    ),
    "randomised supply below its bound": (
        lambda: _core.Randomization(supply_pressure=(1e3, 1e4)),
        ParameterError,
        "Randomization.supply_pressure",
    ),
    # Physics functions called directly.
    "torque at a NaN pressure": (lambda: _core.Rig().torque(0, 1e5, math.nan), ParameterError, "pressure2"),
    "torque at an infinite angle": (lambda: _core.Rig().torque(math.inf, 1e5, 1e5), ParameterError, "theta"),
    "force at a NaN length": (lambda: _core.Muscle().force(1e5, math.nan), ParameterError, "length"),
    "force at an infinite pressure": (lambda: _core.Muscle().force(math.inf, 0.13), ParameterError, "pressure"),
    "radius at a NaN length": (lambda: _core.Muscle().radius(math.nan), ParameterError, "length"),
    "lengths at a NaN angle": (lambda: _core.Rig().lengths(math.nan), ParameterError, "theta"),
    # The controllers' and the fit's Python API: the env's errors, naming the field.
    "a PWM period of 2.7": (lambda: _baselines().PIDPolicy(pwm_period=2.7), KindError, "pwm_period = 2.7"),
    "a PWM period of 0": (lambda: _baselines().PIDPolicy(pwm_period=0), ParameterError, "pwm_period"),
    "a modulation given as a number": (lambda: _baselines().PIDPolicy(modulation=1), KindError, "modulation"),
    "an unknown modulation": (lambda: _baselines().PIDPolicy(modulation="pdm"), ParameterError, "modulation"),
    "an integral limit of NaN": (
        lambda: _baselines().PIDPolicy(integral_limit=math.nan),
        ParameterError,
        "integral_limit",
    ),
    "a gain given as a string": (lambda: _baselines().PIDGains(kp_a="1"), KindError, "PIDGains.kp_a"),
    "a gain given as True": (lambda: _baselines().PIDGains(kd_b=True), KindError, "PIDGains.kd_b"),
    "a negative gain": (lambda: _baselines().PIDGains(ki_a=-1.0), ParameterError, "PIDGains.ki_a"),
    "gains given as a list": (lambda: _baselines().PIDPolicy(gains=[1.0] * 6), KindError, "gains"),
    "controller settings of an unknown field": (
        lambda: _core.ControllerSettings(pwm_periods=5),
        ParameterError,
        "pwm_periods",
    ),
    "tuning with a NaN step size": (lambda: _baselines().tune_pid(step_size=math.nan), ParameterError, "step_size"),
    "tuning with a population of 1": (lambda: _baselines().tune_pid(population=1), ParameterError, "population"),
    "tuning with 2.5 iterations": (lambda: _baselines().tune_pid(iterations=2.5), KindError, "iterations"),
    "tuning with a PWM period of 2.7": (lambda: _baselines().tune_pid(pwm_period=2.7), KindError, "pwm_period"),
    "fitting with a population of 1": (lambda: _fit_rig(population=1), ParameterError, "population"),
    "fitting at a sub-step of 0": (lambda: _fit_rig(substep=0), ParameterError, "substep"),
    "fitting a rig given as a string": (lambda: _fit_rig(rig="x"), KindError, "rig"),
    "fitting with a NaN step size": (lambda: _fit_rig(step_size=math.nan), ParameterError, "step_size"),
    "fitting with 0 restarts": (lambda: _fit_rig(restarts=0), ParameterError, "restarts"),
    "sub-step RK4 cannot resolve": (
        lambda: McKibbenEnv(rig={"inertia": 1e-5, "damping": 100.0}),
        ParameterError,
        "substep",
    ),
}


@pytest.mark.parametrize("case", sorted(CASES))
def test_edge_input_raises_a_mckibben_error_naming_the_field(case):
    build, error, named = CASES[case]
    with pytest.raises(error) as raised:
        build()
    assert isinstance(raised.value, McKibbenError)
    assert named in str(raised.value), str(raised.value)
    # Only a wrong kind is a TypeError; a wrong value of the right kind is not.
    assert isinstance(raised.value, TypeError) == (error is KindError), type(raised.value)


def test_a_discrete_action_of_2_to_the_70_is_an_action_error():
    env = McKibbenEnv(action_mode="discrete")
    env.reset(seed=0)
    before = env._core.state
    with pytest.raises(ActionError, match="1180591620717411303424"):
        env.step(2**70)
    assert env._core.state == before


@pytest.mark.parametrize("width", [np.float16, np.float32, np.float64, np.longdouble])
def test_floats_of_any_numpy_width_stand_for_the_decimal_they_print_as(width):
    config = EnvConfig(control_dt=width(0.01), average_seconds=np.array([0.01, 0.5], dtype=width))
    assert config.control_dt == 0.01
    assert config.average_seconds == [0.01, 0.5]
    assert EnvConfig(target=np.array([0.1, -0.2], dtype=width)).target == [0.1, -0.2]


def test_an_error_message_shows_a_long_value_cut():
    with pytest.raises(ParameterError) as raised:
        EnvConfig(average_seconds=list(np.arange(1, 1_000_001) * 0.01))
    message = str(raised.value)
    assert "average_seconds" in message and "more characters" in message
    assert len(message) < 500 and "\n" not in message
    with pytest.raises(KindError) as raised:
        EnvConfig(target={"name": "sine", "frequency": [True] * 1_000_000})
    assert len(str(raised.value)) < 500


def test_bool_flags_still_switch_noise_and_randomisation():
    config = EnvConfig(noise=False, randomize=True, reward_weights={"air_per_muscle_volume": True})
    assert config.randomize == _core.Randomization()
    assert config.noise == _core.Noise.off()
    assert config.reward_weights["air_per_muscle_volume"] is True


def test_the_largest_valid_settings_still_build():
    config = EnvConfig(control_dt=1.0, substep=1e-3, episode_seconds=1e6, reward_weights={"air": 1e6})
    assert config.episode_steps == 1_000_000
    assert math.isfinite(config.reward_weights["air"])


def test_a_non_finite_observation_is_refused_and_does_not_poison_the_controller():
    from mckibben_env import PIDPolicy

    policy = PIDPolicy()
    observation = np.zeros((2, 10), dtype=np.float32)
    clean, _ = policy.predict(observation)
    poisoned = observation.copy()
    poisoned[1, 0] = np.nan
    with pytest.raises(ParameterError, match=r"observation\[1, 0\]"):
        policy.predict(poisoned)
    fresh = PIDPolicy()
    fresh.predict(observation)
    again, _ = policy.predict(observation)
    expected, _ = fresh.predict(observation)
    assert np.array_equal(again, expected)


def test_the_rig_file_save_json_writes_is_what_simulate_rig_reads(tmp_path):
    from mckibben_env import Rig
    from mckibben_env.experiments.cli import main
    from mckibben_env.serialization import load_rig, save_json

    rig = Rig(damping=0.5, inertia=0.12)
    path = tmp_path / "rig.json"
    save_json(rig, path)
    assert load_rig(path) == rig
    bare = tmp_path / "bare.json"
    bare.write_text('{"damping": 0.5, "inertia": 0.12}')
    assert load_rig(bare) == rig
    assert main(["simulate", "--rig", str(path), "--seconds", "0.1", "--out", str(tmp_path / "out")]) == 0
    garbage = tmp_path / "garbage.json"
    garbage.write_text("[[[[")
    with pytest.raises(ParameterError, match="not a rig file"):
        load_rig(garbage)


@pytest.mark.parametrize("seed", [-1, 1.5, "7", True, 2**64])
def test_single_and_vector_env_refuse_the_same_seeds_with_the_same_error(seed):
    import gymnasium

    single = gymnasium.make("McKibben-v0")
    vector = gymnasium.make_vec("McKibben-v0", num_envs=2)
    with pytest.raises(ParameterError, match="seed"):
        single.reset(seed=seed)
    with pytest.raises(ParameterError, match="seed"):
        vector.reset(seed=seed)


def test_numpy_integer_seeds_work_in_both_envs():
    import gymnasium

    single_observation, _ = gymnasium.make("McKibben-v0").reset(seed=np.int64(3))
    vector_observations, _ = gymnasium.make_vec("McKibben-v0", num_envs=2).reset(seed=np.int64(3))
    assert np.array_equal(single_observation, vector_observations[0])


def test_a_batch_step_that_raises_changes_no_lane():
    from mckibben_env import UsageError

    batch = _core.BatchCore(8, autoreset_mode="disabled", episode_seconds=0.05, noise=False)
    batch.reset(seeds=0)
    actions = np.tile(np.array([1, 0, 0, 1], dtype=np.uint8), (8, 1))
    for _ in range(5):
        batch.step(actions)  # every lane's 5-step episode ends
    batch.reset(seeds=[0] * 7 + [None], mask=np.array([True] * 7 + [False]))  # lane 7 stays ended
    before = batch.last_info()["theta"].copy()
    with pytest.raises(UsageError):
        batch.step(actions)
    assert np.array_equal(batch.last_info()["theta"], before)
    # The seven running lanes then step as if the failed call never happened.
    twin = _core.BatchCore(7, autoreset_mode="disabled", episode_seconds=0.05, noise=False)
    twin.reset(seeds=[0] * 7)
    batch.reset(seeds=[0] * 8)
    observations, *_ = batch.step(actions)
    twin_observations, *_ = twin.step(actions[:7])
    assert np.array_equal(observations[:7], twin_observations)


def test_the_info_of_a_numerical_error_step_is_finite_and_reports_the_last_finite_state():
    core = _core.EnvCore(noise=False)
    core.reset(seed=0)
    _, _, _, _, before = core.step(np.array([1, 0, 0, 1], dtype=np.uint8))
    core.force_nonfinite()
    observation, reward, terminated, _, info = core.step(np.array([1, 0, 0, 1], dtype=np.uint8))
    assert terminated and info["termination_reason"] == "numerical_error" and reward == 0.0
    assert np.all(np.isfinite(observation))
    for key, value in info.items():
        if isinstance(value, float):
            assert math.isfinite(value), (key, value)
    for key in ("theta", "omega", "p1", "p2", "air_used"):
        assert info[key] == before[key], key


# ---------------------------------------------------------------------------------------
@pytest.mark.parametrize("dumps, loads", [(pickle.dumps, pickle.loads), (cloudpickle.dumps, cloudpickle.loads)])
@pytest.mark.parametrize("autoreset_mode", ["next_step", "same_step", "disabled"])
def test_a_pickled_vector_env_continues_bit_identically_after_a_seeded_reset(dumps, loads, autoreset_mode):
    from mckibben_env.envs.vector import McKibbenVectorEnv

    env = McKibbenVectorEnv(
        3, target="sine", randomize=True, episode_seconds=0.1, preview_steps=2, autoreset_mode=autoreset_mode
    )
    env.reset(seed=1)
    env.step(np.ones((3, 4), dtype=np.uint8))
    env.set_reward_weights(air=3.0)
    copy = loads(dumps(env))
    assert copy.config == env.config and copy.num_envs == 3 and copy.autoreset_mode == env.autoreset_mode
    actions = np.array([[1, 0, 0, 1], [0, 1, 1, 0], [1, 1, 0, 0]], dtype=np.uint8)
    first, _ = env.reset(seed=5)
    again, _ = copy.reset(seed=5)
    np.testing.assert_array_equal(first, again)
    # Past the episode's end (10 steps), where the lanes reset themselves.
    for _ in range(10 if autoreset_mode == "disabled" else 25):
        original, restored = env.step(actions), copy.step(actions)
        for a, b in zip(original[:4], restored[:4], strict=True):
            np.testing.assert_array_equal(a, b)


@pytest.mark.parametrize("dumps, loads", [(pickle.dumps, pickle.loads), (cloudpickle.dumps, cloudpickle.loads)])
def test_a_pickled_sb3_vec_env_keeps_its_pending_seeds_and_continues_bit_identically(dumps, loads):
    pytest.importorskip("stable_baselines3")
    from mckibben_env.envs.sb3 import McKibbenVecEnv

    env = McKibbenVecEnv(2, seed=4, randomize=True, episode_seconds=0.1)
    copy = loads(dumps(env))
    np.testing.assert_array_equal(env.reset(), copy.reset())
    actions = np.array([[1, 0, 0, 1], [0, 1, 1, 0]], dtype=np.uint8)
    for _ in range(25):
        original, restored = env.step(actions), copy.step(actions)
        for a, b in zip(original[:3], restored[:3], strict=True):
            np.testing.assert_array_equal(a, b)


def test_a_recording_saved_with_a_byte_order_mark_is_read(tmp_path):
    from mckibben_env.experiments import replay

    plain, marked = tmp_path / "plain.csv", tmp_path / "marked.csv"
    text = "time_s,p1_pa,p2_pa,theta_rad\n0.0,2e5,2e5,0.0\n0.01,2.1e5,1.9e5,0.001\n0.02,2.2e5,1.8e5,0.002\n"
    plain.write_text(text, encoding="utf-8")
    marked.write_text(text, encoding="utf-8-sig")
    assert marked.read_bytes().startswith(b"\xef\xbb\xbf")
    a, b = replay.read_recording(plain), replay.read_recording(marked)
    np.testing.assert_array_equal(a.time, b.time)
    np.testing.assert_array_equal(a.theta, b.theta)
    np.testing.assert_array_equal(a.p1, b.p1)


def _recording(commands=None, seconds=5.0):
    from mckibben_env.experiments import fit

    return fit.synthetic_recording(_core.Rig(), seconds=seconds, commands=commands)


@pytest.mark.parametrize(
    "spoil, named",
    [
        (lambda recording: _recording(np.zeros((500, 4), dtype=np.uint8)), "cannot identify any of the parameters"),
        (lambda recording: dataclasses.replace(recording, theta=np.full_like(recording.theta, 0.1)), "stuck"),
        (lambda recording: dataclasses.replace(recording, theta=recording.theta * 1e6), "implausible"),
    ],
    ids=["valves that never open", "a stuck angle sensor", "an angle scaled by 1e6"],
)
def test_a_fit_refuses_a_recording_that_identifies_nothing_before_it_searches(spoil, named, tmp_path):
    from mckibben_env.experiments import fit, replay

    spoiled = spoil(_recording())
    with pytest.raises(fit.FitError, match=named):
        fit.fit_rig(spoiled, iterations=3, restarts=1)
    # The command line: one line, exit 2, no output folder.
    path = tmp_path / "recording.csv"
    replay.write_recording(path, spoiled)
    out = tmp_path / "fit"
    result = subprocess.run(
        [
            sys.executable,
            "-m",
            "mckibben_env.experiments.cli",
            "fit",
            "--recording",
            str(path),
            "--out",
            str(out),
            "--no-progress",
        ],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert result.returncode == 2, result.stderr
    assert len(result.stderr.strip().splitlines()) == 1, result.stderr
    assert named in result.stderr, result.stderr
    assert not out.exists()


def test_a_fit_names_the_parameter_a_recording_cannot_identify_and_writes_no_nan(tmp_path):
    from mckibben_env.experiments import fit

    # Only muscle 1's inlet ever opens: no exhaust vents, so the vent rate changes nothing.
    commands = np.tile(np.array([[1, 0, 0, 0]], dtype=np.uint8), (500, 1))
    result = fit.fit_rig(_recording(commands), ("inertia", "vent_rate"), iterations=5, restarts=1)
    assert list(result.unidentifiable) == ["vent_rate"], result.unidentifiable
    assert result.standard_errors["vent_rate"] is None
    assert result.standard_errors["inertia"] > 0
    assert any("vent_rate is unidentifiable" in warning for warning in result.warnings)
    assert "warning: vent_rate is unidentifiable" in result.report()
    fit.write_fit(tmp_path, result)
    text = (tmp_path / "fit.json").read_text()
    assert "NaN" not in text and "Infinity" not in text
    document = json.loads(text)
    assert document["parameters"]["vent_rate"]["standard_error"] is None
    assert "vent_rate" in document["unidentifiable"]


def test_a_recording_that_excites_the_rig_fits_with_no_warning():
    from mckibben_env.experiments import fit

    result = fit.fit_rig(_recording(), iterations=5, restarts=1)
    assert result.unidentifiable == {} and result.warnings == []
    assert all(error is not None and error > 0 for error in result.standard_errors.values())


# Promises past the first episode (issue 38, item 8): whatever a previous episode left behind
# (ended or not, its averages, integral, preview, randomised rig), reset(seed=s) starts the
# episode a fresh env starts with s, bit for bit.
EXTRA_SETTINGS = {
    "defaults": {},
    "every extra": dict(
        preview_steps=3,
        error_integral_seconds=0.5,
        average_seconds=[0.05, 0.5],
        observe_rig=True,
        observe_fitted_rig=True,
        observe_response=True,
        observe_slack=True,
        randomize=True,
        target="random_steps",
    ),
    "discrete sine on orifice valves": dict(action_mode="discrete", target="sine", valve_model="orifice"),
    "late sensors and jittered commands on orifice valves": dict(
        delays={"sensor_latency_steps": 3, "command_delay": 0.002, "command_jitter": 0.003},
        valve_model="orifice",
        rig={"valve_delay": 0.001},
    ),
    "tracking on drawn valve models": dict(
        target="tracking",
        randomize={"orifice_probability": 0.5, "base_probability": 0.25},
        observe_rig=True,
        observe_response=True,
    ),
    "another rig, period, noise and reward": dict(
        rig={"inertia": 0.12, "damping": 0.6},
        noise=False,
        control_dt=0.02,
        substep=0.002,
        reward_weights={"tracking": 2.0, "air": 1.0, "switch": 0.1},
    ),
    **{f"{name} target": dict(target=name, preview_steps=2) for name in TARGET_NAMES if name != "array"},
    "an array target": dict(target=np.linspace(-0.2, 0.3, 25), preview_steps=4),
}
EPISODE = dict(episode_seconds=0.3)


def test_the_settings_past_the_first_episode_cover_every_env_setting_and_target():
    # A setting added to EnvConfig (or a target to the core) without a case here fails this.
    covered = {name for settings in EXTRA_SETTINGS.values() for name in settings} | set(EPISODE)
    assert covered >= set(EnvConfig().to_dict())
    targets = {settings["target"] for settings in EXTRA_SETTINGS.values() if isinstance(settings.get("target"), str)}
    assert targets | {"array"} == set(TARGET_NAMES)


def _single_trajectory(env, seed, steps, discrete):
    observation, _ = env.reset(seed=seed)
    rows, rewards = [observation], []
    generator = np.random.default_rng(seed + 1)
    for _ in range(steps):
        valves = generator.integers(0, 2, 4)
        action = int(valves @ (1 << np.arange(4))) if discrete else valves.astype(np.uint8)
        observation, reward, terminated, truncated, _ = env.step(action)
        rows.append(observation)
        rewards.append(reward)
        if terminated or truncated:
            break
    return np.array(rows), np.array(rewards)


@pytest.mark.parametrize("settings", sorted(EXTRA_SETTINGS))
@pytest.mark.parametrize("played", [5, 30, 100], ids=["mid-episode", "episode ended", "after the end"])
def test_a_single_env_reset_after_any_episode_is_a_fresh_reset(settings, played):
    kwargs = {**EXTRA_SETTINGS[settings], **EPISODE}
    discrete = kwargs.get("action_mode") == "discrete"
    used = McKibbenEnv(**kwargs)
    _single_trajectory(used, 3, played, discrete)
    if played > 30:  # and a second episode on top, from another seed
        _single_trajectory(used, 4, played, discrete)
    again = _single_trajectory(used, 11, 40, discrete)
    fresh = _single_trajectory(McKibbenEnv(**kwargs), 11, 40, discrete)
    np.testing.assert_array_equal(again[0], fresh[0])
    np.testing.assert_array_equal(again[1], fresh[1])
    assert used.config == McKibbenEnv(**kwargs).config


@pytest.mark.parametrize("settings", sorted(EXTRA_SETTINGS))
@pytest.mark.parametrize("autoreset_mode", ["next_step", "same_step", "disabled"])
def test_every_lane_of_a_vector_env_resets_after_any_episode_as_a_fresh_one(settings, autoreset_mode):
    from mckibben_env.envs.vector import McKibbenVectorEnv

    kwargs = {**EXTRA_SETTINGS[settings], **EPISODE, "autoreset_mode": autoreset_mode}
    discrete = kwargs.get("action_mode") == "discrete"
    lanes = 3

    def actions(generator):
        valves = generator.integers(0, 2, (lanes, 4))
        return valves @ (1 << np.arange(4)) if discrete else valves.astype(np.uint8)

    def trajectory(env, steps):
        observation, _ = env.reset(seed=21)
        rows, rewards = [observation], []
        generator = np.random.default_rng(5)
        for _ in range(steps):
            observation, reward, *_ = env.step(actions(generator))
            rows.append(observation)
            rewards.append(reward)
        return np.array(rows), np.array(rewards)

    used = McKibbenVectorEnv(lanes, **kwargs)
    used.reset(seed=2)
    generator = np.random.default_rng(9)
    # Lanes mid-episode and ended: lane-varied histories.
    episode = used.config.episode_steps
    for _ in range(episode if autoreset_mode == "disabled" else episode * 3 // 2 + 2):
        used.step(actions(generator))
    steps = episode if autoreset_mode == "disabled" else episode * 3 // 2
    again, fresh = trajectory(used, steps), trajectory(McKibbenVectorEnv(lanes, **kwargs), steps)
    np.testing.assert_array_equal(again[0], fresh[0])
    np.testing.assert_array_equal(again[1], fresh[1])


def test_every_randomised_field_lies_in_its_own_range_through_the_bindings():
    ranges = _core.Randomization()
    mismatch = ranges.mismatch
    base, base_noise = _core.Rig(), _core.Noise()
    muscle_fields = ("rest_length", "rest_radius", "rest_braid_angle", "wall_thickness", "bladder_modulus")

    def within(name, value, low, high):
        assert low <= value <= high, f"{name} = {value} outside [{low}, {high}]"

    for seed in range(300):
        rig, noise = ranges.sample(seed)
        for muscle in (rig.muscle1, rig.muscle2):
            for field in muscle_fields:
                low, high = getattr(ranges, field)
                within(field, getattr(muscle, field), low * (1 - mismatch), high * (1 + mismatch))
        for field, drawn in (
            ("precontraction", "precontraction"),
            ("inertia", "inertia"),
            ("damping", "damping"),
            ("supply_pressure", "supply_pressure"),
            ("valve_rate", "fill_rate"),
            ("valve_rate", "vent_rate"),
            ("sonic_conductance", "sonic_conductance"),
        ):
            within(drawn, getattr(rig, drawn), *getattr(ranges, field))
        assert rig.initial_pressure == 0.5 * rig.supply_pressure
        stop = rig.precontraction * min(rig.muscle1.rest_length, rig.muscle2.rest_length) / rig.pulley_radius
        low, high = ranges.stop_angle
        within("stop_angle", stop, low * (1 - 1e-12), high * (1 + 1e-12))
        scale = noise.angle_noise / base_noise.angle_noise
        within("noise_scale", scale, *ranges.noise_scale)
        assert noise.pressure_noise / base_noise.pressure_noise == pytest.approx(scale, rel=1e-12)
        for field in ("temperature", "atmosphere", "valve_delay", "critical_ratio", "dead_volume", "force_model"):
            assert getattr(rig, field) == getattr(base, field), field


# No input aborts the process (issue 16, item 2): every `_core` binding (constructors,
# methods, functions) is called with arbitrary values in a child process, which must
# survive (no abort, no panic) and see only McKibbenError subclasses. The child is this file
# run as a script; hypothesis draws the calls (derandomized under CI=true, tests/conftest.py).

# A controller of the committed benchmark's PID with preview (mckibben export --pid), for the
# no-abort suite's Controller instance.
PID_CONTROLLER = json.dumps(
    pid_artefact(
        Path(__file__).resolve().parents[1] / "docs" / "results" / "benchmark_rollout64_rerun" / "pid_preview.json"
    )
)
NO_ABORT_EXAMPLES = 40  # per binding; about 50 bindings


def _no_abort_child(examples: int) -> int:
    import inspect
    import os
    import sys

    from hypothesis import HealthCheck, given, settings
    from hypothesis import strategies as st
    from hypothesis.extra import numpy as hnp

    edge_floats = st.sampled_from(
        [math.nan, math.inf, -math.inf, 0.0, -0.0, 5e-324, 1e-300, 1e-6, 0.5, 1.0, 2.0, 1e6, 1e38, 1e308, -1e308, -1.0]
    )
    floats = edge_floats | st.floats(-1e3, 1e3)
    edge_ints = st.sampled_from(
        [0, 1, 2, 3, 4, 5, 16, 65_536, 65_537, -1, 2**31, 2**32 + 5, 2**63, 2**64, 2**70, -(2**70)]
    )
    integers = edge_ints | st.integers(-10, 10)
    arrays = hnp.arrays(
        dtype=st.sampled_from([np.float64, np.float32, np.int64, np.uint8, np.bool_]),
        shape=hnp.array_shapes(min_dims=0, max_dims=3, min_side=0, max_side=5),
        elements=None,
    )
    non_contiguous = arrays.map(lambda array: array[::2] if array.ndim else array)
    names = sorted(
        {field for field, _ in _core.EnvConfig.field_docs()}
        | set(_core.Rig().to_dict())
        | set(_core.Muscle().to_dict())
        | set(_core.Noise().to_dict())
        | set(_core.Randomization().to_dict())
        | set(_core.ControllerSettings().to_dict())
        | {"name", "parameters", "frequency", "hold", "amplitude", "tracking", "switch", "air"}
    )
    parameter_objects = st.sampled_from(
        [_core.Rig(), _core.Muscle(), _core.Noise(), _core.Randomization(), _core.ControllerSettings()]
    )
    scalars = st.none() | st.booleans() | integers | floats | st.text(max_size=8) | st.binary(max_size=8)
    values = st.recursive(
        scalars | arrays | non_contiguous | parameter_objects | st.sampled_from([_core.EnvConfig(), "ramp", "orifice"]),
        lambda inner: (
            st.lists(inner, max_size=5)
            | st.tuples(inner, inner)
            | st.dictionaries(st.sampled_from(names) | st.text(max_size=4), inner, max_size=3)
        ),
        max_leaves=8,
    )

    def instances():
        return {
            "Muscle": _core.Muscle(),
            "Rig": _core.Rig(),
            "Noise": _core.Noise(),
            "Randomization": _core.Randomization(),
            "ControllerSettings": _core.ControllerSettings(),
            "EnvConfig": _core.EnvConfig(),
            "Simulator": _core.Simulator(),
            "EnvCore": _core.EnvCore(),
            "BatchCore": _core.BatchCore(5),
            "BangBangCore": _core.BangBangCore(5),
            "PidCore": _core.PidCore(5, [1.0] * 6),
            "Controller": _core.Controller(PID_CONTROLLER),
        }

    def reset_first(name, instance):
        if name in ("EnvCore", "Simulator"):
            instance.reset(seed=0)
        elif name == "BatchCore":
            instance.reset(seeds=0)
        return instance

    # (label, how to get the callable, its signature)
    targets = []
    for name in sorted(dir(_core)):
        obj = getattr(_core, name)
        if name.startswith("_") or not callable(obj) or (isinstance(obj, type) and issubclass(obj, BaseException)):
            continue
        targets.append((name, lambda obj=obj: obj))
        if isinstance(obj, type):
            for method in sorted(vars(obj)):
                if method.startswith("_") or not callable(getattr(obj, method)):
                    continue
                targets.append(
                    (
                        f"{name}.{method}",
                        lambda name=name, method=method: getattr(reset_first(name, instances()[name]), method),
                    )
                )
                if name in ("EnvCore", "Simulator", "BatchCore"):
                    # The same method before any reset, too.
                    targets.append(
                        (
                            f"{name}().{method} before reset",
                            lambda name=name, method=method: getattr(instances()[name], method),
                        )
                    )

    def call_arguments(function):
        try:
            signature = inspect.signature(function)
        except (TypeError, ValueError):
            return st.tuples(st.lists(values, max_size=3), st.just({}))
        positional, keywords = [], {}
        variadic = False
        for parameter in signature.parameters.values():
            if parameter.name == "self":
                continue
            if parameter.kind is inspect.Parameter.VAR_KEYWORD:
                variadic = True
            elif parameter.default is inspect.Parameter.empty and parameter.kind is not inspect.Parameter.KEYWORD_ONLY:
                positional.append(values)
            else:
                keywords[parameter.name] = values
        optional = st.fixed_dictionaries({}, optional=keywords)
        extra = st.dictionaries(st.sampled_from(names), values, max_size=3) if variadic else st.just({})
        return st.tuples(st.tuples(*positional), st.builds(lambda a, b: {**b, **a}, optional, extra))

    def make_call(get):
        @settings(
            max_examples=examples,
            deadline=None,
            suppress_health_check=list(HealthCheck),
            database=None,
            derandomize=derandomize,
        )
        @given(call_arguments(get()))
        def call(arguments):
            positional, keywords = arguments
            try:
                get()(*positional, **keywords)
            except _core.McKibbenError:
                pass
            except TypeError as error:
                # Python's own calling convention (a required argument left out by the draw).
                text = str(error)
                if not any(
                    phrase in text
                    for phrase in ("required positional argument", "missing", "takes", "positional arguments")
                ):
                    raise

        return call

    # Under CI=true the same draws every run, as tests/conftest.py does for the other suites.
    derandomize = os.environ.get("CI", "").strip().lower() in ("true", "1", "yes")
    failures = []
    for label, get in targets:
        print(f"calling {label}", file=sys.stderr, flush=True)
        try:
            make_call(get)()
        except Exception as error:  # noqa: BLE001 - each binding's first bad exception is reported
            failures.append(f"{label}: {type(error).__module__}.{type(error).__name__}: {error}")
    for failure in failures:
        print(f"FAILURE {failure}", flush=True)
    return 1 if failures else 0


def test_no_binding_aborts_or_raises_anything_but_a_mckibben_error():
    import subprocess
    import sys

    result = subprocess.run(
        [sys.executable, __file__, "--no-abort-child", str(NO_ABORT_EXAMPLES)],
        capture_output=True,
        text=True,
        timeout=600,
    )
    last_call = ([line for line in result.stderr.splitlines() if line.startswith("calling ")] or ["none"])[-1]
    assert result.returncode >= 0, f"killed by signal {-result.returncode} during {last_call}\n{result.stderr[-3000:]}"
    assert "PanicException" not in result.stdout + result.stderr, result.stdout + result.stderr[-3000:]
    assert result.returncode == 0, f"{result.stdout}\n(last: {last_call})\n{result.stderr[-2000:]}"


if __name__ == "__main__":
    import sys

    if len(sys.argv) == 3 and sys.argv[1] == "--no-abort-child":
        sys.exit(_no_abort_child(int(sys.argv[2])))
