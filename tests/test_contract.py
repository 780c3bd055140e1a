"""The environment's contract through the public Python API (issue 17).

Expected values come from the documented definitions (README "The environment", the
`McKibbenEnv` docstring, docs/MODEL.md), computed here, never read back from the code under
test: the reward formula with non-default weights, every observation entry (the pressures
as noisy measurements, the velocity filter, the previous valves, the preview), every info
key, `valve_switches`, the per-muscle validation, "a bad action leaves the environment as it
was" for the single, vector and SB3 environments, and the PID step response docs/BENCHMARK.md
reports. Rigs are asymmetric so that a formula applied to the wrong muscle or stop shows.
"""

import json
import math
from pathlib import Path

import gymnasium
import numpy as np
import pytest
from helpers import seeded_episode as episode

import mckibben_env
from mckibben_env import ActionError, McKibbenEnv, Muscle, ParameterError, Rig, Simulator
from mckibben_env._core import observation_layout
from mckibben_env.baselines import PIDGains, PIDPolicy
from mckibben_env.envs.sb3 import McKibbenVecEnv

DOCS = Path(__file__).resolve().parent.parent / "docs"

# The observation layout of the McKibbenEnv docstring: the only place with index literals.
OBSERVATION_LAYOUT = {
    "angle": 0,
    "target": 1,
    "error": 2,
    "velocity": 3,
    "p1": 4,
    "p2": 5,
    "valves": slice(6, 10),
    "preview": slice(10, None),
}


def entry(observation: np.ndarray, name: str) -> np.ndarray:
    """The named entry (or entries) of an observation, or of each row of a batch."""
    return np.asarray(observation)[..., OBSERVATION_LAYOUT[name]]


# Documented scales and defaults.
ANGLE_SCALE = 0.5  # [rad]
VELOCITY_SCALE = 5.0  # [rad/s]
PRESSURE_SCALE = 500e3  # [Pa]
VELOCITY_SMOOTHING = 0.5  # v += 0.5 (raw - v)
CONTROL_DT = 0.01  # [s]
PRESSURE_NOISE = 2e3  # [Pa], the default sensor noise

INFO_KEYS = {
    "theta",
    "omega",
    "p1",
    "p2",
    "target",
    "abs_error",
    "air_used",
    "valve_switches",
    "reward_tracking",
    "reward_switch",
    "reward_air",
    "reward_pressure",
}
END_KEYS = {"termination_reason", "episode_return", "episode_length"}

SHUT = [0, 0, 0, 0]
VALVES = np.array(
    [[1, 0, 0, 1], [1, 0, 0, 1], SHUT, [0, 1, 1, 0], [1, 0, 0, 0], [1, 1, 1, 1], [0, 1, 0, 0], [0, 0, 1, 0]],
    dtype=np.int8,
)
# Valves that differ from the previous step's (closed before the first), counted by hand.
SWITCHES = [2, 0, 2, 2, 3, 3, 3, 2]


def asymmetric_rig() -> Rig:
    """Different muscles: the stops are -0.56 rad (muscle 1's) and +0.72 rad (muscle 2's)."""
    return Rig(
        muscle1=Muscle(rest_length=0.14, rest_radius=0.005),
        muscle2=Muscle(rest_length=0.18, rest_radius=0.008, rest_braid_angle=math.radians(25), bladder_modulus=1.5e6),
        temperature=310.0,
    )


def stop_angle(rig: Rig) -> float:
    """The smaller stop magnitude: min(e0 L0_2 / Rp, e0 L0_1 / Rp) (MODEL.md 2)."""
    return min(rig.precontraction * rig.muscle2.rest_length, rig.precontraction * rig.muscle1.rest_length) / (
        rig.pulley_radius
    )


TARGETS = 0.3 - 0.013 * np.arange(12)


def quiet_env(**settings) -> McKibbenEnv:
    arguments = {"rig": asymmetric_rig(), "noise": False, "target": TARGETS, **settings}
    return McKibbenEnv(**arguments)


# ---------------------------------------------------------------------------------------
# Reward and info.


def test_reward_is_the_documented_formula_with_non_default_weights():
    weights = {"tracking": 2.5, "switch": 0.3, "air": 7.0, "pressure": 0.9}
    env = quiet_env(reward_weights=weights)
    _, rewards, infos = episode(env, 0, VALVES)
    stop = stop_angle(env.rig)
    assert stop == pytest.approx(0.56, abs=1e-12)
    supply = env.rig.supply_pressure
    for k, (reward, info) in enumerate(zip(rewards, infos[1:], strict=True)):
        tracking = -2.5 * abs(TARGETS[k] - info["theta"]) / stop
        switch = -0.3 * SWITCHES[k]
        air = -7.0 * (info["air_used"] - infos[k]["air_used"])
        # The true pressures at the step's end (info), as a fraction of the supply.
        pressure = -0.9 * (info["p1"] + info["p2"]) / (2.0 * supply)
        expected_terms = (
            ("reward_tracking", tracking),
            ("reward_switch", switch),
            ("reward_air", air),
            ("reward_pressure", pressure),
        )
        for key, expected in expected_terms:
            assert info[key] == pytest.approx(expected, abs=1e-12), f"step {k}: {key} {info[key]}, expected {expected}"
        total = tracking + switch + air + pressure
        assert reward == pytest.approx(total, abs=1e-12), f"step {k}: reward {reward}, expected {total}"
    assert sum(SWITCHES) > 0 and infos[-1]["air_used"] > 0
    # The pressures differ between the muscles on some step, so p1 + p2 is really both.
    assert any(abs(info["p1"] - info["p2"]) > 1e3 for info in infos[1:])


@pytest.mark.parametrize("make", ["single", "vector", "sb3"])
def test_valve_switches_count_changes_from_the_previous_step(make):
    weights = {"switch": 0.7}
    if make == "single":
        env = quiet_env(reward_weights=weights)
        _, _, infos = episode(env, 0, VALVES)
        switches = [info["valve_switches"] for info in infos[1:]]
        switch_terms = [info["reward_switch"] for info in infos[1:]]
    elif make == "vector":
        # Four lanes: the batch steps them in lockstep, a different path from the single env.
        envs = gymnasium.make_vec("McKibben-v0", num_envs=4, rig=asymmetric_rig(), noise=False, reward_weights=weights)
        envs.reset(seed=0)
        switches, switch_terms = [], []
        for valves in VALVES:
            _, _, _, _, infos = envs.step(np.tile(valves, (4, 1)))
            assert len(set(infos["valve_switches"].tolist())) == 1, infos["valve_switches"]
            switches.append(int(infos["valve_switches"][0]))
            switch_terms.append(float(infos["reward_switch"][0]))
    else:
        envs = McKibbenVecEnv(num_envs=4, seed=0, rig=asymmetric_rig(), noise=False, reward_weights=weights)
        envs.reset()
        switches, switch_terms = [], []
        for valves in VALVES:
            _, _, _, infos = envs.step(np.tile(valves, (4, 1)))
            switches.append(infos[0]["valve_switches"])
            switch_terms.append(infos[0]["reward_switch"])
    assert switches == SWITCHES, f"valve_switches {switches}, expected {SWITCHES}"
    np.testing.assert_allclose(switch_terms, -0.7 * np.array(SWITCHES), atol=1e-12, err_msg="reward_switch")


def test_every_info_key_reports_its_documented_quantity():
    rig = asymmetric_rig()
    env = quiet_env(episode_seconds=len(VALVES) * CONTROL_DT)
    _, rewards, infos = episode(env, 0, VALVES)
    # The truth, from the plain simulator of the same rig and valves (another public path).
    simulator = Simulator(rig=rig, noise=False)
    simulator.reset(seed=0)
    trace = simulator.rollout(VALVES)
    assert set(infos[0]) == INFO_KEYS, f"reset info keys {sorted(infos[0])}"
    assert (infos[0]["theta"], infos[0]["omega"], infos[0]["p1"], infos[0]["p2"]) == (0.0, 0.0, 250e3, 250e3)
    assert infos[0]["target"] == TARGETS[0] and infos[0]["abs_error"] == abs(TARGETS[0])
    assert infos[0]["air_used"] == 0.0 and infos[0]["valve_switches"] == 0
    for k, info in enumerate(infos[1:]):
        last = k == len(VALVES) - 1
        assert set(info) == (INFO_KEYS | END_KEYS if last else INFO_KEYS), f"step {k}: keys {sorted(info)}"
        for key, column in (
            ("theta", "theta"),
            ("omega", "omega"),
            ("p1", "p1"),
            ("p2", "p2"),
            ("air_used", "air_used"),
        ):
            assert info[key] == trace[column][k], f"step {k}: info[{key!r}] {info[key]}, simulator {trace[column][k]}"
        assert info["target"] == TARGETS[k], f"step {k}: target {info['target']}, expected {TARGETS[k]}"
        assert info["abs_error"] == abs(TARGETS[k] - info["theta"]), f"step {k}: abs_error {info['abs_error']}"
        assert info["valve_switches"] == SWITCHES[k]
    end = infos[-1]
    assert end["termination_reason"] == "time_limit"
    assert end["episode_length"] == len(VALVES)
    assert end["episode_return"] == pytest.approx(rewards.sum(), abs=1e-12)


def test_info_pressures_follow_each_muscles_own_valves_by_the_ramp_law():
    # MODEL.md 3a: dP_i/dt = fill_rate inlet_i - vent_rate exhaust_i, clamped to [0, supply].
    rig = asymmetric_rig().replace(fill_rate=0.9e6, vent_rate=1.3e6)
    env = quiet_env(rig=rig)
    _, _, infos = episode(env, 0, VALVES)
    pressures = np.array([rig.initial_pressure, rig.initial_pressure])
    for k, valves in enumerate(VALVES):
        rates = rig.fill_rate * valves[[0, 2]] - rig.vent_rate * valves[[1, 3]]
        pressures = np.clip(pressures + rates * CONTROL_DT, 0.0, rig.supply_pressure)
        measured = [infos[k + 1]["p1"], infos[k + 1]["p2"]]
        np.testing.assert_allclose(measured, pressures, atol=1e-6, err_msg=f"step {k} {valves}: (p1, p2) [Pa]")


# ---------------------------------------------------------------------------------------
# Observation entries.


def test_observation_entries_match_their_definitions_without_noise():
    rig = asymmetric_rig()
    env = quiet_env(preview_steps=3)
    assert env.observation_space.shape == (13,)
    observations, _, infos = episode(env, 0, VALVES)
    held = lambda k: TARGETS[min(k, len(TARGETS) - 1)]  # noqa: E731  (the last target is held)
    previous_theta, velocity = 0.0, 0.0
    for k, (observation, info) in enumerate(zip(observations, infos, strict=True)):
        theta, next_target = info["theta"], TARGETS[k]
        if k > 0:
            velocity += VELOCITY_SMOOTHING * ((theta - previous_theta) / CONTROL_DT - velocity)
        previous_theta = theta
        expected = {
            "angle": theta / ANGLE_SCALE,
            "target": next_target / ANGLE_SCALE,
            "error": (next_target - theta) / ANGLE_SCALE,
            "velocity": velocity / VELOCITY_SCALE,
            "p1": info["p1"] / PRESSURE_SCALE,
            "p2": info["p2"] / PRESSURE_SCALE,
            "valves": VALVES[k - 1] if k > 0 else np.zeros(4),
            "preview": np.array([held(k + 1 + j) for j in range(3)]) / ANGLE_SCALE,
        }
        for name, value in expected.items():
            np.testing.assert_allclose(
                entry(observation, name), value, rtol=1e-6, atol=1e-7, err_msg=f"after {k} steps: {name} entry"
            )
    assert abs(velocity) > 0.1 and rig.muscle1 != rig.muscle2


def test_pressure_entries_are_noisy_measurements_of_their_own_muscle():
    # Noise on: entry x 500 kPa = true p_i + N(0, 2 kPa). Muscle 1 is filled while muscle 2
    # holds, then swapped, so the two truths are far apart next to the noise.
    actions = [[1, 0, 0, 0]] * 40 + [[0, 1, 1, 0]] * 40 + [[1, 0, 0, 1]] * 40
    env = McKibbenEnv(rig=asymmetric_rig(), target=np.zeros(5), episode_seconds=len(actions) * CONTROL_DT)
    observations, _, infos = episode(env, 5, actions)
    for name in ("p1", "p2"):
        residual = entry(observations[1:], name).astype(np.float64) * PRESSURE_SCALE - [i[name] for i in infos[1:]]
        assert np.std(residual, ddof=1) == pytest.approx(PRESSURE_NOISE, rel=0.25) and abs(residual.mean()) < 600, (
            f"{name} entry minus the true {name}: mean {residual.mean()} Pa, deviation {np.std(residual, ddof=1)} Pa; "
            f"expected the sensor noise N(0, {PRESSURE_NOISE} Pa)"
        )
        assert np.all(residual != 0.0), f"{name}: a measurement equals the truth exactly with noise on"


def test_velocity_entry_low_pass_filters_measured_angle_differences_with_noise_on():
    actions = [[1, 0, 0, 1]] * 15 + [[0, 1, 1, 0]] * 25
    env = McKibbenEnv(rig=asymmetric_rig(), target=np.zeros(5), episode_seconds=len(actions) * CONTROL_DT)
    observations, _, infos = episode(env, 3, actions)
    measured = entry(observations, "angle").astype(np.float64) * ANGLE_SCALE
    assert np.any(np.abs(measured - [info["theta"] for info in infos]) > 1e-3), "the angle entry must be noisy"
    velocity, expected = 0.0, [0.0]
    for k in range(1, len(measured)):
        velocity += VELOCITY_SMOOTHING * ((measured[k] - measured[k - 1]) / CONTROL_DT - velocity)
        expected.append(velocity / VELOCITY_SCALE)
    # The angle entry is f32: its rounding (<= 3e-8 rad) moves a difference by <= 6e-6 rad/s.
    np.testing.assert_allclose(entry(observations, "velocity"), expected, atol=1e-5, err_msg="velocity entry")


def test_error_integral_entry_is_the_documented_leaky_sum_of_measured_errors():
    # The entry after the preview: I <- I exp(-dt / T) + dt (target of the step - measured
    # angle after it), from 0 at reset, / 0.5 rad s. Noise on, so that a sum of true errors
    # instead of measured ones shows.
    memory = 0.37  # [s]
    actions = [[1, 0, 0, 1]] * 15 + [[0, 1, 1, 0]] * 25
    targets = 0.2 * np.sin(np.arange(len(actions) + 1) * 0.3)
    env = McKibbenEnv(
        rig=asymmetric_rig(),
        target=targets,
        episode_seconds=len(actions) * CONTROL_DT,
        preview_steps=2,
        error_integral_seconds=memory,
    )
    assert env.observation_space.shape == (13,)
    observations, _, infos = episode(env, 4, actions)
    measured = entry(observations, "angle").astype(np.float64) * ANGLE_SCALE
    decay = math.exp(-CONTROL_DT / memory)
    integral, expected = 0.0, [0.0]
    for k in range(1, len(observations)):
        integral = integral * decay + CONTROL_DT * (targets[k - 1] - measured[k])
        expected.append(integral / ANGLE_SCALE)
    # The angle entry is f32: its rounding (<= 3e-8 rad) moves each term by <= 3e-10 rad s.
    np.testing.assert_allclose(observations[:, 12], expected, atol=1e-6, err_msg="error integral entry")
    true_integral = 0.0
    for k, info in enumerate(infos[1:], 1):
        true_integral = true_integral * decay + CONTROL_DT * (targets[k - 1] - info["theta"])
    assert abs(true_integral) > 0.01, "the integral must be far from 0 to test anything"
    assert abs(true_integral / ANGLE_SCALE - observations[-1, 12]) > 1e-5, "the sum must be of measured errors"
    no_integral = McKibbenEnv(rig=asymmetric_rig(), target=targets, preview_steps=2)
    assert no_integral.observation_space.shape == (12,)


def test_average_entries_are_moving_averages_that_restart_in_each_lane_of_the_vector_env():
    # CORE_API "Observation": with average_seconds = [T, ...] the observation ends with one
    # block per T of the averages of the measured angle, error, velocity, pressures and valve
    # states: A <- A + (1 - exp(-dt / T)) (entry - A), from the entry's value at the reset.
    # Through gymnasium's make_vec (next-step autoreset: the step after an episode's last
    # returns the new episode's first observation), episodes of 30 steps, two lanes.
    times = [0.05, 0.8]
    averaged = [0, 2, 3, 4, 5, 6, 7, 8, 9]  # angle, error, velocity, P1, P2, the four valves
    start = 10 + 1 + 1  # after one preview entry and the error integral
    envs = gymnasium.make_vec(
        "McKibben-v0",
        num_envs=2,
        rig=asymmetric_rig(),
        target="random_steps",
        episode_seconds=30 * CONTROL_DT,
        preview_steps=1,
        error_integral_seconds=2.0,
        average_seconds=times,
    )
    assert envs.single_observation_space.shape == (start + len(times) * len(averaged),)
    observations, _ = envs.reset(seed=5)
    expected = np.tile(observations[:, averaged], len(times)).astype(np.float64)
    np.testing.assert_array_equal(observations[:, start:], expected, err_msg="averages at the reset")
    weights = np.repeat([1.0 - math.exp(-CONTROL_DT / t) for t in times], len(averaged))
    rng = np.random.default_rng(0)
    restarting = np.zeros(2, dtype=bool)
    restarts, largest_lag = 0, 0.0
    for _ in range(75):
        observations, _, terminated, truncated, _ = envs.step(rng.integers(0, 2, size=(2, 4)))
        current = np.tile(observations[:, averaged], len(times)).astype(np.float64)
        expected = np.where(restarting[:, None], current, expected + weights * (current - expected))
        np.testing.assert_allclose(observations[:, start:], expected, atol=1e-6, err_msg="average entries")
        largest_lag = max(largest_lag, np.abs(expected - current).max())
        restarting = terminated | truncated
        restarts += int(restarting.sum())
    assert restarts >= 4, "the run must cross an autoreset in each lane"
    assert largest_lag > 0.05, "the averages must lag their entries to test anything"


# CORE_API "Observation": with observe_rig the observation ends with these rig parameters,
# each over the nominal rig's (Rig() defaults, written out here as the thesis's values).
NOMINAL_RIG_PARAMETERS = {
    "muscle1_rest_length": (lambda rig: rig.muscle1.rest_length, 0.14),
    "muscle1_rest_radius": (lambda rig: rig.muscle1.rest_radius, 0.005),
    "muscle1_wall_thickness": (lambda rig: rig.muscle1.wall_thickness, 0.001),
    "muscle1_rest_braid_angle": (lambda rig: rig.muscle1.rest_braid_angle, math.radians(20.0)),
    "muscle2_rest_length": (lambda rig: rig.muscle2.rest_length, 0.14),
    "muscle2_rest_radius": (lambda rig: rig.muscle2.rest_radius, 0.005),
    "muscle2_wall_thickness": (lambda rig: rig.muscle2.wall_thickness, 0.001),
    "muscle2_rest_braid_angle": (lambda rig: rig.muscle2.rest_braid_angle, math.radians(20.0)),
    "pulley_radius": (lambda rig: rig.pulley_radius, 0.02),
    "precontraction": (lambda rig: rig.precontraction, 0.08),
    "inertia": (lambda rig: rig.inertia, 0.1),
    "supply_pressure": (lambda rig: rig.supply_pressure, 500e3),
    "fill_rate": (lambda rig: rig.fill_rate, 1e6),
    "vent_rate": (lambda rig: rig.vent_rate, 1e6),
    "sonic_conductance": (lambda rig: rig.sonic_conductance, 1e-9),
}


def rig_entries_over_nominal(rigs, parameters: dict) -> np.ndarray:
    """Each rig's parameters over the nominal rig's, (lanes, parameters) float32."""
    return np.array(
        [[value(rig) / nominal for value, nominal in parameters.values()] for rig in rigs], dtype=np.float32
    )


def test_rig_entries_are_each_lanes_rig_over_the_nominal_and_change_at_each_autoreset():
    # Randomised rigs, two lanes, episodes of 20 steps: after the reset and after every
    # autoreset each lane's entries are its new rig's parameters over the nominal ones, and
    # they stay put within an episode. The bladder modulus and damping are not shown.
    envs = gymnasium.make_vec(
        "McKibben-v0",
        num_envs=2,
        randomize=True,
        episode_seconds=20 * CONTROL_DT,
        preview_steps=1,
        average_seconds=[0.5],
        observe_rig=True,
    )
    start = 10 + 1 + 9  # after one preview entry and one block of averages
    assert envs.single_observation_space.shape == (start + len(NOMINAL_RIG_PARAMETERS),)
    core = envs.unwrapped._core

    def expected() -> np.ndarray:
        return rig_entries_over_nominal(core.rigs(), NOMINAL_RIG_PARAMETERS)

    observations, _ = envs.reset(seed=11)
    np.testing.assert_array_equal(observations[:, start:], expected(), err_msg="rig entries at the reset")
    first = observations[:, start:].copy()
    assert np.abs(first - 1.0).max() > 0.3, "randomised rigs must differ from the nominal one"
    seen = {tuple(row) for row in first}
    for _ in range(45):
        observations, *_ = envs.step(np.ones((2, 4), dtype=np.uint8))
        np.testing.assert_array_equal(observations[:, start:], expected(), err_msg="rig entries")
        assert envs.single_observation_space.contains(observations[0])
        seen.update(tuple(row) for row in observations[:, start:])
    assert len(seen) >= 6, "every episode must show its own rig: two lanes, three episodes each"
    nominal = McKibbenEnv(observe_rig=True, preview_steps=0)
    observation, _ = nominal.reset(seed=0)
    np.testing.assert_allclose(observation[10:], 1.0, rtol=1e-7, err_msg="the nominal rig reads 1")
    names = [entry["name"] for entry in observation_layout(nominal.config)][10:]
    assert names == [f"rig_{name}" for name in NOMINAL_RIG_PARAMETERS]


# CORE_API "Observation": with observe_fitted_rig, after the builder's entries, the rig
# parameters a fit gives, each over the nominal rig's (Rig() defaults, the thesis's and MODEL.md's).
NOMINAL_FITTED_PARAMETERS = {
    "muscle1_bladder_modulus": (lambda rig: rig.muscle1.bladder_modulus, 1e6),
    "muscle2_bladder_modulus": (lambda rig: rig.muscle2.bladder_modulus, 1e6),
    "damping": (lambda rig: rig.damping, 0.8),
}


def test_fitted_rig_entries_follow_the_builders_and_are_each_lanes_rig_over_the_nominal():
    envs = gymnasium.make_vec(
        "McKibben-v0",
        num_envs=2,
        randomize=True,
        episode_seconds=20 * CONTROL_DT,
        observe_rig=True,
        observe_fitted_rig=True,
    )
    start = 10 + len(NOMINAL_RIG_PARAMETERS)
    names = [entry["name"] for entry in observation_layout(envs.unwrapped._core.config)][start:]
    assert names == [f"rig_{name}" for name in NOMINAL_FITTED_PARAMETERS]
    core = envs.unwrapped._core

    def expected() -> np.ndarray:
        return rig_entries_over_nominal(core.rigs(), NOMINAL_FITTED_PARAMETERS)

    observations, _ = envs.reset(seed=5)
    seen = set()
    for _ in range(45):
        np.testing.assert_array_equal(observations[:, start:], expected(), err_msg="fitted rig entries")
        seen.update(tuple(row) for row in observations[:, start:])
        observations, *_ = envs.step(np.ones((2, 4), dtype=np.uint8))
    assert len(seen) >= 6, "every episode must show its own rig: two lanes, three episodes each"
    nominal = McKibbenEnv(observe_fitted_rig=True)
    observation, _ = nominal.reset(seed=0)
    np.testing.assert_allclose(observation[10:], 1.0, rtol=1e-7, err_msg="the nominal rig reads 1")


def thesis_tension(muscle, pressure: float, length: float) -> float:
    """MODEL.md section 1, Eq. 10: the thesis model's tension [N] at gauge pressure [Pa] and length [m]."""
    braid = muscle.rest_length / math.cos(muscle.rest_braid_angle)
    turns = braid * math.sin(muscle.rest_braid_angle) / (2 * math.pi * muscle.rest_radius)
    radius = math.sqrt(braid**2 - length**2) / (2 * math.pi * turns)
    bladder_volume = math.pi * muscle.rest_radius**2 * muscle.rest_length
    ideal = pressure * (3 * length**2 - braid**2) / (4 * math.pi * turns**2)
    hoop = muscle.bladder_modulus * muscle.wall_thickness * length**2 / (2 * math.pi * turns**2)
    hoop *= 1 / muscle.rest_radius - 1 / radius
    axial = muscle.bladder_modulus * bladder_volume * (1 / muscle.rest_length - 1 / length)
    return ideal - hoop + axial


def test_slack_entries_are_where_each_muscles_tension_crosses_zero_at_the_measured_angle():
    # CORE_API "Observation": with observe_slack the observation ends with each muscle's slack
    # pressure at the measured angle (MODEL.md sections 1-2: L1 = L0_1 (1 - e0) - Rp theta,
    # L2 = L0_2 (1 - e0) + Rp theta), over 500 kPa; randomised rigs and noisy angles.
    envs = gymnasium.make_vec(
        "McKibben-v0", num_envs=2, randomize=True, episode_seconds=20 * CONTROL_DT, observe_slack=True
    )
    core = envs.unwrapped._core
    observations, _ = envs.reset(seed=7)
    checked = 0
    for step in range(45):
        for observation, rig in zip(observations, core.rigs(), strict=True):
            theta = float(observation[0]) * ANGLE_SCALE
            travel = rig.pulley_radius * theta
            lengths = (
                rig.muscle1.rest_length * (1 - rig.precontraction) - travel,
                rig.muscle2.rest_length * (1 - rig.precontraction) + travel,
            )
            for k, (muscle, length) in enumerate(zip((rig.muscle1, rig.muscle2), lengths, strict=True)):
                slack = float(observation[-2 + k]) * PRESSURE_SCALE
                # Both the angle and the slack entry are float32: the tension at the entry is 0
                # within its rounding (a relative 1e-7 of the pressure times the force per pascal).
                assert abs(thesis_tension(muscle, slack, length)) < 1e-3, (
                    step,
                    k,
                    thesis_tension(muscle, slack, length),
                )
                assert thesis_tension(muscle, slack + 5e3, length) > 0.0
                checked += 1
        observations, *_ = envs.step(np.array([[1, 0, 0, 1], [0, 1, 1, 0]], dtype=np.uint8))
    assert checked == 180


def test_response_entries_restart_at_each_autoreset_and_tell_the_valve_models_apart():
    # CORE_API "Observation": with observe_response the observation ends with four running
    # estimates of the pressure rates, which read the nominal ramps (+1, -1, +1, -1) before a
    # step counts. Two lanes, one with ramp valves and one with orifice valves of a large
    # muscle, muscle 1 filling and muscle 2 venting; episodes of 15 steps, without sensor noise
    # so that the ramp reads its rate exactly.
    prior = np.array([1.0, -1.0, 1.0, -1.0], dtype=np.float32)
    large = {"rest_length": 0.14, "rest_radius": 0.012, "wall_thickness": 0.001}
    for valve_model, rig, fill_between in [
        ("ramp", {}, (1.0 - 1e-6, 1.0 + 1e-6)),
        ("orifice", {"muscle1": large, "muscle2": large}, (0.05, 0.8)),
    ]:
        envs = gymnasium.make_vec(
            "McKibben-v0",
            num_envs=2,
            valve_model=valve_model,
            rig=rig,
            episode_seconds=15 * CONTROL_DT,
            noise=False,
            observe_response=True,
        )
        names = [entry["name"] for entry in observation_layout(envs.unwrapped._core.config)][-4:]
        assert names == ["response_fill1", "response_vent1", "response_fill2", "response_vent2"]
        observations, _ = envs.reset(seed=4)
        np.testing.assert_array_equal(observations[:, -4:], np.stack([prior, prior]), err_msg="at the reset")
        fill1_vent2 = np.array([[1, 0, 0, 1]] * 2, dtype=np.uint8)
        restarts = 0
        for step in range(40):
            observations, _, terminated, truncated, _ = envs.step(fill1_vent2)
            episode_step = step % 16  # 15 steps, then the autoreset's observation
            if episode_step == 15:
                np.testing.assert_array_equal(
                    observations[:, -4:], np.stack([prior, prior]), err_msg="after an autoreset"
                )
                restarts += 1
            elif episode_step >= 2:
                fill = observations[:, -4]
                assert np.all((fill_between[0] < fill) & (fill < fill_between[1])), (valve_model, step, fill)
                # Muscle 2's inlet never opens and muscle 1's exhaust never does.
                np.testing.assert_array_equal(observations[:, [-3, -2]], [[-1.0, 1.0]] * 2)
        assert restarts == 2


def test_observation_space_bounds_are_the_sensor_and_target_ranges():
    # README/CORE_API: angle and targets in +-pi rad, error in +-2 pi, velocity in +-2 pi /
    # control_dt rad/s, pressures in [-100 kPa, 2.1 MPa], valves in [0, 1], each / its scale
    # and widened by one float32 step.
    env = McKibbenEnv(preview_steps=2, control_dt=0.02, substep=0.001)
    space = env.observation_space
    widened = lambda value: np.nextafter(np.float32(value), np.float32(np.inf))  # noqa: E731
    expected_high = [
        widened(math.pi / ANGLE_SCALE),
        widened(math.pi / ANGLE_SCALE),
        widened(2 * math.pi / ANGLE_SCALE),
        widened(2 * math.pi / 0.02 / VELOCITY_SCALE),
        widened(2.1e6 / PRESSURE_SCALE),
        widened(2.1e6 / PRESSURE_SCALE),
        *[1.0] * 4,
        widened(math.pi / ANGLE_SCALE),
        widened(math.pi / ANGLE_SCALE),
    ]
    np.testing.assert_array_equal(space.high, np.array(expected_high, dtype=np.float32))
    assert space.low[4] == np.nextafter(np.float32(-100e3 / PRESSURE_SCALE), np.float32(-np.inf))
    np.testing.assert_array_equal(space.low[[0, 1, 2, 3, 10, 11]], -space.high[[0, 1, 2, 3, 10, 11]])
    np.testing.assert_array_equal(space.low[6:10], 0.0)
    outside = env.observation_space.sample()
    outside[4] = 5.0  # 2.5 MPa: no pressure sensor of the rig reads it
    assert not space.contains(outside)


def test_pressure_readings_saturate_at_the_sensor_range_so_observations_stay_in_the_space():
    # Supply 2 MPa with 100 kPa of noise: about one reading in six of a full muscle lies above
    # the sensor's 2.1 MPa before saturation; the observation shows exactly the range's end.
    rig = Rig(supply_pressure=2e6, initial_pressure=2e6)
    from mckibben_env import Noise

    env = McKibbenEnv(
        rig=rig, noise=Noise(pressure_noise=1e5), target=np.zeros(3), episode_seconds=0.5, preview_steps=1
    )
    observations, _, infos = episode(env, 7, [[1, 0, 1, 0]] * 50)
    pressures = entry(observations, "p1").astype(np.float64) * PRESSURE_SCALE
    assert max(info["p1"] for info in infos) == pytest.approx(2e6, rel=1e-6)
    assert pressures.max() == pytest.approx(2.1e6, rel=1e-6) and np.sum(pressures >= 2.1e6 * (1 - 1e-6)) >= 2
    assert all(env.observation_space.contains(observation) for observation in observations)


# ---------------------------------------------------------------------------------------
# Validation per muscle (MODEL.md 2): lengths must stay above b / sqrt(3) between the stops.


@pytest.mark.parametrize("muscle", ["muscle1", "muscle2"])
def test_a_rig_where_only_one_muscle_passes_the_braid_limit_is_rejected_naming_it(muscle):
    # Equal lengths, e0 = 0.08: shortest length 0.84 L0; at 50 degrees b / sqrt(3) = 0.898 L0.
    steep = Muscle(rest_braid_angle=math.radians(50))
    other = "muscle2" if muscle == "muscle1" else "muscle1"
    with pytest.raises(ParameterError, match=rf"Rig\.{muscle} .*b/sqrt\(3\)") as raised:
        Rig(**{muscle: steep, other: Muscle()})
    assert other not in str(raised.value)


# ---------------------------------------------------------------------------------------
# A bad action leaves the environment as it was: the next valid steps are bit-identical to
# a twin that never saw it. Sensor noise is on, so a consumed random draw would show; the
# episodes are 5 steps long, so the bad action also lands where an autoreset is due.

SHORT = {"episode_seconds": 0.05, "rig": asymmetric_rig()}
VALID = np.array(
    [[1, 0, 0, 1], [0, 1, 1, 0], [1, 0, 0, 0], [0, 0, 1, 1], [1, 1, 0, 0], [0, 1, 0, 1]] * 2, dtype=np.int8
)
BAD_SINGLE = [
    np.array([2, 0, 0, 0]),
    np.array([0.5, 0, 0, 0]),
    np.array([np.nan, 0, 0, 0]),
    np.zeros(3),
    np.zeros((1, 4)),
    "open",
    [1, 0, 0],
]


def without_wall_time(info):
    """An info without the vector env's episode wall-clock time (`episode["t"]`)."""
    if isinstance(info, dict) and "episode" in info:
        return {**info, "episode": {key: value for key, value in info["episode"].items() if key != "t"}}
    return info


def assert_same_steps(left, right, what):
    for k, (a, b) in enumerate(zip(left, right, strict=True)):
        (obs_a, reward_a, *flags_a, info_a), (obs_b, reward_b, *flags_b, info_b) = a, b
        info_a, info_b = without_wall_time(info_a), without_wall_time(info_b)
        assert np.asarray(obs_a).tobytes() == np.asarray(obs_b).tobytes(), f"{what}, step {k}: {obs_a} != {obs_b}"
        assert np.asarray(reward_a).tobytes() == np.asarray(reward_b).tobytes(), f"{what}, step {k}: rewards"
        assert [np.asarray(f).tolist() for f in flags_a] == [np.asarray(f).tolist() for f in flags_b]
        assert repr(info_a) == repr(info_b), f"{what}, step {k}: infos {info_a} != {info_b}"


@pytest.mark.parametrize("through_make", [False, True])
@pytest.mark.parametrize("bad_at", [2, 5])
def test_a_rejected_action_leaves_the_single_env_as_it_was(through_make, bad_at):
    def make():
        if through_make:
            return gymnasium.make("McKibben-v0", **SHORT).unwrapped
        return McKibbenEnv(**SHORT)

    env, twin = make(), make()
    env.reset(seed=9)
    twin.reset(seed=9)
    for k, action in enumerate(VALID):
        if k == bad_at:
            for bad in BAD_SINGLE:
                with pytest.raises(ActionError):
                    env.step(bad)
        if k % 5 == 0 and k > 0:
            env.reset()
            twin.reset()
        assert_same_steps([env.step(action)], [twin.step(action)], f"after bad actions at step {bad_at}, step {k}")


def test_a_rejected_discrete_action_leaves_the_single_env_as_it_was():
    env, twin = McKibbenEnv(action_mode="discrete", **SHORT), McKibbenEnv(action_mode="discrete", **SHORT)
    env.reset(seed=4)
    twin.reset(seed=4)
    env.step(9)
    twin.step(9)
    for bad in (16, -1, 2.5, True, np.array([3, 4])):
        with pytest.raises(ActionError):
            env.step(bad)
    assert_same_steps([env.step(a) for a in (6, 1, 15)], [twin.step(a) for a in (6, 1, 15)], "discrete")


def bad_batches(num_envs: int) -> list:
    lane_bad = np.tile(VALID[0], (num_envs, 1))
    lane_bad[num_envs - 1, 2] = 3  # one bad lane after valid ones
    lane_nan = np.tile(VALID[0], (num_envs, 1)).astype(np.float64)
    lane_nan[1, 0] = np.nan
    return [lane_bad, lane_nan, np.zeros((num_envs - 1, 4)), np.zeros((num_envs, 3)), np.zeros(num_envs)]


def test_a_rejected_action_leaves_every_lane_of_the_vector_env_as_it_was():
    num_envs = 4
    envs, twin = (gymnasium.make_vec("McKibben-v0", num_envs=num_envs, **SHORT) for _ in range(2))
    envs.reset(seed=21)
    twin.reset(seed=21)
    left, right = [], []
    for k in range(len(VALID)):
        actions = np.roll(VALID, -k, axis=0)[:num_envs]  # a different action per lane
        if k in (2, 5):  # mid-episode, and where every lane's next-step autoreset is due
            for bad in bad_batches(num_envs):
                with pytest.raises(ActionError):
                    envs.step(bad)
        left.append(envs.step(actions))
        right.append(twin.step(actions))
    assert any(step[4]["autoreset"].any() for step in left), "the run must cross an autoreset"
    assert_same_steps(left, right, "vector env")


def test_a_rejected_action_leaves_every_lane_of_the_sb3_vec_env_as_it_was():
    num_envs = 4
    envs, twin = (McKibbenVecEnv(num_envs=num_envs, seed=21, **SHORT) for _ in range(2))
    envs.reset()
    twin.reset()
    left, right = [], []
    for k in range(len(VALID)):
        actions = np.roll(VALID, -k, axis=0)[:num_envs]  # a different action per lane
        if k in (2, 5):  # mid-episode, and right after every lane's same-step autoreset
            for bad in bad_batches(num_envs):
                with pytest.raises(ActionError):
                    envs.step(bad)
        left.append(envs.step(actions))
        right.append(twin.step(actions))
    assert any(step[2].any() for step in left), "the run must cross an episode end"
    assert_same_steps(left, right, "SB3 VecEnv")


# ---------------------------------------------------------------------------------------
# The PID step response docs/BENCHMARK.md reports (the PIDs): "On a single 0.35 rad step it rises in 0.15 s
# (10-90 %) and overshoots 33 % (Fig. 19 below)". Fig. 19 draws the gains saved with the
# figures (docs/figures/pid_gains.json, the other PIDPolicy settings at their defaults),
# sensor noise on, seed 0 (examples/thesis_figures.py).

STEP = 0.35  # [rad]


def step_response(policy, seed=0, seconds=2.0) -> tuple[float, float]:
    """(10-90 % rise time [s], overshoot [% of the step]) of the true angle after a STEP from
    rest at t = 0; sample k is the end of control step k, at (k + 1) control_dt."""
    steps = round(seconds / CONTROL_DT)
    env = McKibbenEnv(target=np.full(steps, STEP), episode_seconds=seconds)
    observation, _ = env.reset(seed=seed)
    theta = []
    for k in range(steps):
        action, _ = policy.predict(observation[None, :], episode_start=np.array([k == 0]))
        observation, _, _, _, info = env.step(action[0])
        theta.append(info["theta"])
    theta = np.array(theta)
    time = (np.arange(steps) + 1) * CONTROL_DT
    rise = time[np.argmax(theta >= 0.9 * STEP)] - time[np.argmax(theta >= 0.1 * STEP)]
    return rise, 100 * (theta.max() - STEP) / STEP


def test_fig19_pid_rises_in_about_0_15_s_and_overshoots_about_33_percent():
    policy = PIDPolicy(PIDGains.from_json(DOCS / "figures" / "pid_gains.json"))
    rise, overshoot = step_response(policy)
    # Bands: one control step either side of 0.15 s; 33 % +- 8 points.
    assert 0.13 <= rise <= 0.17, f"rise time {rise} s, docs/BENCHMARK.md: 0.15 s"
    assert 25 <= overshoot <= 41, f"overshoot {overshoot} %, docs/BENCHMARK.md: 33 %"


def test_headline_pid_step_response_is_fast_and_moderately_damped():
    # The headline's optimised PID (docs/results/headline/pid.json, PWM period 20) measured
    # 0.19 s rise and 16-18 % overshoot on this step (seeds 0-3); bands around that.
    saved = json.loads((DOCS / "results" / "headline" / "pid.json").read_text())
    policy = PIDPolicy(PIDGains(**saved["gains"]), **saved["settings"])
    rise, overshoot = step_response(policy)
    assert 0.16 <= rise <= 0.22, f"rise time {rise} s, measured 0.19 s"
    assert 10 <= overshoot <= 25, f"overshoot {overshoot} %, measured 16 %"


def test_importing_the_package_exports_the_documented_scales():
    # The scales this file uses are the ones the package exports.
    assert (mckibben_env.ANGLE_SCALE, mckibben_env.VELOCITY_SCALE, mckibben_env.PRESSURE_SCALE) == (
        ANGLE_SCALE,
        VELOCITY_SCALE,
        PRESSURE_SCALE,
    )
