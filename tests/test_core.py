"""The Python face of the Rust core: parameter objects, the Simulator, rollouts and errors."""

import copy
import json
import math
import pickle

import numpy as np
import pytest

import mckibben_env as me
from mckibben_env import _core


def test_model_check_values_hold_through_python():
    muscle = me.Muscle()
    assert muscle.braid_length == pytest.approx(0.148985, rel=1e-4)
    assert muscle.turns == pytest.approx(1.62197, rel=1e-4)
    assert muscle.bladder_volume * 1e6 == pytest.approx(10.996, rel=1e-4)
    assert muscle.force(250e3, 0.14) == pytest.approx(276.80, rel=1e-4)
    assert muscle.force(250e3, 0.95 * 0.14) == pytest.approx(177.73, rel=1e-4)
    assert muscle.force(250e3, 0.95 * 0.14, "ideal") == pytest.approx(233.45, rel=1e-4)
    assert muscle.force(0.0, 0.95 * 0.14) == pytest.approx(-55.72, rel=1e-4)


def test_parameter_objects_expose_fields_and_derived_values():
    rig = me.Rig()
    assert rig.damping == 0.8 and rig.force_model == "thesis"
    assert rig.muscle1 == me.Muscle()
    assert rig.angle_limits == pytest.approx((-0.56, 0.56))
    lengths = rig.lengths(0.1)
    assert lengths == pytest.approx((0.14 * 0.92 - 0.002, 0.14 * 0.92 + 0.002))
    assert "damping=0.8" in repr(rig)
    assert me.Noise().angle_noise == 0.003 and me.Noise.off().pressure_noise == 0.0


def test_replace_copies_and_validates():
    rig = me.Rig()
    softer = rig.replace(damping=0.3, muscle1=me.Muscle(rest_length=0.15))
    assert softer.damping == 0.3 and softer.muscle1.rest_length == 0.15
    assert rig.damping == 0.8, "the original is unchanged"
    with pytest.raises(me.ParameterError, match="Rig.inertia"):
        rig.replace(inertia=-1.0)


def test_parameter_objects_round_trip_through_pickle_copy_and_json():
    for value in [
        me.Rig(damping=0.5),
        me.Muscle(rest_radius=0.006),
        me.Noise(angle_quantum=0.001),
        me.Randomization(inertia=(0.1, 0.15)),
    ]:
        assert pickle.loads(pickle.dumps(value)) == value
        assert copy.deepcopy(value) == value
        restored = type(value).from_dict(json.loads(json.dumps(value.to_dict())))
        assert restored == value


@pytest.mark.parametrize(
    "build, field",
    [
        (lambda: me.Muscle(rest_radius=-1.0), "Muscle.rest_radius"),
        (lambda: me.Muscle(wall_thickness=0.01), "Muscle.wall_thickness"),
        (lambda: me.Muscle(rest_braid_angle=math.radians(55)), "Muscle.rest_braid_angle"),
        (lambda: me.Rig(damping=float("nan")), "Rig.damping"),
        (lambda: me.Rig(muscle2={"bladder_modulus": 0.0}), "Rig.muscle2.bladder_modulus"),
        (lambda: me.Rig(initial_pressure=1e6), "Rig.initial_pressure"),
        (lambda: me.Rig(force_model="magic"), "Rig.force_model"),
        (lambda: me.Rig(inertia="heavy"), "Rig.inertia"),
        (lambda: me.Rig(pulley_diameter=0.04), "pulley_diameter"),
        (lambda: me.Noise(angle_noise=-0.1), "Noise.angle_noise"),
        (lambda: me.Randomization(inertia=(0.3, 0.1)), "Randomization.inertia"),
        (lambda: me.Simulator(valve_model="proportional"), "valve_model"),
        (lambda: me.Simulator(substep=0.003), "substep"),
        (lambda: me.Simulator(control_dt=0.0), "control_dt"),
        (lambda: me.Simulator(seed=-3), "seed"),
    ],
)
def test_invalid_parameters_raise_errors_naming_the_field(build, field):
    with pytest.raises(me.ParameterError) as raised:
        build()
    assert field in str(raised.value)
    assert isinstance(raised.value, ValueError) and isinstance(raised.value, me.McKibbenError)


def test_simulator_steps_with_valves_and_reports_state():
    simulator = me.Simulator(noise=False, seed=0)
    measurement = simulator.reset()
    assert measurement.tolist() == [0.0, 250e3, 250e3]
    for _ in range(10):
        measurement = simulator.step([1, 0, 0, 1])
    state = simulator.state
    assert state["p1"] == pytest.approx(350e3) and state["p2"] == pytest.approx(150e3)
    assert state["theta"] > 0.0, "filling muscle 1 turns the arm positive"
    assert measurement.tolist() == [state["theta"], state["p1"], state["p2"]]
    assert simulator.time == pytest.approx(0.1)
    assert simulator.air_used > 0.0


@pytest.mark.parametrize(
    "valves",
    [[1, 0, 0], [1, 0, 0, 2], [1, 0, 0, -1], [0.5, 0, 0, 0], [float("nan"), 0, 0, 0], "1001", np.ones((2, 4)), None],
)
def test_invalid_valves_raise_action_error_saying_what_is_expected(valves):
    simulator = me.Simulator()
    with pytest.raises(me.ActionError, match=r"4 valve states in \{0, 1\}"):
        simulator.step(valves)


def test_valves_accept_numpy_bool_int_and_float_arrays():
    results = []
    for dtype in [np.bool_, np.int8, np.uint8, np.int32, np.int64, np.float32, np.float64]:
        simulator = me.Simulator(noise=False, seed=0)
        simulator.reset()
        results.append(simulator.step(np.array([1, 0, 0, 1], dtype=dtype)).tolist())
    assert all(result == results[0] for result in results)


@pytest.mark.parametrize("valve_model", ["ramp", "orifice"])
def test_rollout_equals_repeated_step(valve_model):
    rng = np.random.default_rng(3)
    valves = rng.integers(0, 2, size=(150, 4))
    stepped = me.Simulator(valve_model=valve_model, seed=9)
    stepped.reset()
    measurements = np.array([stepped.step(row) for row in valves])
    rolled = me.Simulator(valve_model=valve_model, seed=9)
    rolled.reset()
    trace = rolled.rollout(valves)
    np.testing.assert_array_equal(trace["measured_angle"], measurements[:, 0])
    np.testing.assert_array_equal(trace["measured_p2"], measurements[:, 2])
    assert trace["theta"][-1] == stepped.state["theta"]
    assert trace["air_used"][-1] == stepped.air_used
    np.testing.assert_allclose(trace["time"], 0.01 * np.arange(1, 151))


def test_noise_free_rollout_follows_the_ramp_law_for_a_non_default_rig():
    rig = me.Rig(
        muscle1=me.Muscle(rest_length=0.2, rest_radius=0.008),
        muscle2=me.Muscle(rest_length=0.2, rest_radius=0.008),
        supply_pressure=600e3,
        initial_pressure=200e3,
        fill_rate=0.8e6,
        vent_rate=1.2e6,
        pulley_radius=0.03,
    )
    simulator = me.Simulator(rig=rig, noise=False)
    simulator.reset(seed=0)
    trace = simulator.rollout(np.tile([1, 0, 0, 1], (20, 1)))
    expected_p1 = np.minimum(200e3 + 0.8e6 * trace["time"], 600e3)
    expected_p2 = np.maximum(200e3 - 1.2e6 * trace["time"], 0.0)
    np.testing.assert_allclose(trace["p1"], expected_p1, rtol=1e-12)
    np.testing.assert_allclose(trace["p2"], expected_p2, rtol=1e-12, atol=1e-6)
    np.testing.assert_array_equal(trace["measured_angle"], trace["theta"])


def test_same_seed_reproduces_and_different_seeds_differ():
    def run(seed):
        simulator = me.Simulator(seed=seed)
        simulator.reset()
        return simulator.rollout(np.tile([1, 0, 0, 1], (30, 1)))["measured_angle"]

    np.testing.assert_array_equal(run(5), run(5))
    assert not np.array_equal(run(5), run(6))


def test_replay_of_simulated_pressures_reproduces_the_simulated_angle():
    simulator = me.Simulator(noise=False, substep=0.0005)
    simulator.reset(seed=0)
    valves = np.array([[1, 0, 0, 1]] * 15 + [[0, 0, 0, 0]] * 30 + [[0, 1, 1, 0]] * 20)
    trace = simulator.rollout(valves)
    time = np.concatenate([[0.0], trace["time"]])
    p1 = np.concatenate([[250e3], trace["p1"]])
    p2 = np.concatenate([[250e3], trace["p2"]])
    replayed = _core.replay_pressures(me.Rig(), time, p1, p2, substep=0.0005)
    np.testing.assert_allclose(replayed["theta"][1:], trace["theta"], atol=1e-6)


def test_replay_rejects_time_that_does_not_increase():
    with pytest.raises(me.ParameterError, match=r"time\[2\]"):
        _core.replay_pressures(me.Rig(), np.array([0.0, 0.1, 0.1]), np.zeros(3), np.zeros(3))


def test_randomization_samples_valid_distinct_rigs():
    randomization = me.Randomization()
    first, noise = randomization.sample(1)
    again, _ = randomization.sample(1)
    other, _ = randomization.sample(2)
    assert first == again and first != other
    assert 0.45 <= min(-first.angle_limits[0], first.angle_limits[1]) <= 0.70 * 1.04
    assert 0.5 * 0.003 <= noise.angle_noise <= 2.0 * 0.003
