"""Property tests of the Python surface (issue 6), with hypothesis.

Valid keyword arguments (valve model, named targets with their keyword arguments or a
target array, noise, preview length, control_dt/substep pairs where the sub-step divides
the control period) must build `_core.EnvCore`, `_core.BatchCore` and `McKibbenEnv`, and
any valid action sequence must give finite observations of the documented shape and
finite rewards. A valid configuration with one field made invalid, and any malformed
action, must raise `mckibben_env.McKibbenError` (a ValueError), never another exception.
"""

import math

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import mckibben_env
from mckibben_env import McKibbenError
from mckibben_env._core import OBSERVATION_BASE_SIZE, BatchCore, EnvCore

SETTINGS = settings(max_examples=30, deadline=None, suppress_health_check=[HealthCheck.too_slow])

angles = st.floats(-0.4, 0.4)
holds = st.floats(0.05, 2.0)
frequencies = st.floats(0.0, 5.0)
TARGET_KWARGS = {
    "steps": {"hold": holds},
    "random_steps": {"hold": holds, "fraction": st.floats(0.0, 1.0)},
    "thesis_cycle": {"small": angles, "large": angles, "small_hold": holds, "large_hold": holds, "neutral_hold": holds},
    "sine": {"amplitude": angles, "frequency": frequencies, "offset": st.floats(-0.2, 0.2)},
    "chirp": {"amplitude": angles, "start_frequency": frequencies, "end_frequency": frequencies},
    "triangle": {"amplitude": angles, "frequency": frequencies, "offset": st.floats(-0.2, 0.2)},
    # Ranges whose every combination is valid (min <= max).
    "tracking": {
        "fraction": st.floats(0.05, 1.0),
        "min_segment": st.floats(0.05, 2.0),
        "max_segment": st.floats(2.0, 6.0),
        "min_frequency": st.floats(0.01, 0.5),
        "max_frequency": st.floats(0.5, 5.0),
        "max_speed": st.floats(0.1, 10.0),
    },
}


@st.composite
def target_arguments(draw) -> dict:
    name = draw(st.sampled_from([*TARGET_KWARGS, "array"]))
    if name == "array":
        return {"target": draw(st.lists(angles, min_size=1, max_size=30))}
    # Any subset of the target's keyword arguments; the rest keep their defaults.
    return {"target": name, "target_kwargs": draw(st.fixed_dictionaries({}, optional=TARGET_KWARGS[name]))}


@st.composite
def core_arguments(draw) -> dict:
    """Valid keyword arguments of EnvConfig (and so of EnvCore, BatchCore and McKibbenEnv)."""
    control_dt = draw(st.sampled_from([0.005, 0.01, 0.02]))
    # Sub-steps that divide the control period, from control_dt itself down to 0.5 ms.
    divisor = draw(st.integers(math.ceil(control_dt / 0.002), round(control_dt / 0.0005)))
    return {
        "valve_model": draw(st.sampled_from(["ramp", "orifice"])),
        "noise": draw(st.booleans()),
        "control_dt": control_dt,
        "substep": control_dt / divisor,
        "episode_seconds": draw(st.integers(1, 40)) * control_dt,
        "preview_steps": draw(st.integers(0, 20)),
        **draw(target_arguments()),
    }


valve_rows = st.lists(st.integers(0, 1), min_size=4, max_size=4)
action_sequences = st.lists(valve_rows, min_size=1, max_size=60)


def assert_finite_observation(observation: np.ndarray, arguments: dict) -> None:
    assert observation.dtype == np.float32
    assert observation.shape[-1] == OBSERVATION_BASE_SIZE + arguments["preview_steps"]
    assert np.all(np.isfinite(observation)), f"non-finite observation {observation} for {arguments}"


@SETTINGS
@given(arguments=core_arguments(), actions=action_sequences, seed=st.integers(0, 2**64 - 1))
def test_env_core_gives_finite_observations_and_rewards(arguments, actions, seed):
    env = EnvCore(**arguments)
    observation, _ = env.reset(seed=seed)
    assert_finite_observation(observation, arguments)
    for action in actions:
        observation, reward, terminated, truncated, info = env.step(action)
        assert_finite_observation(observation, arguments)
        assert math.isfinite(reward), f"reward {reward} for {arguments}"
        assert all(math.isfinite(value) for value in info.values() if isinstance(value, float)), info
        if terminated or truncated:
            assert info["termination_reason"] == "time_limit", info
            env.reset()


@SETTINGS
@given(
    arguments=core_arguments(),
    num_envs=st.integers(1, 6),
    steps=st.integers(1, 60),
    autoreset_mode=st.sampled_from(["next_step", "same_step"]),
    seed=st.integers(0, 2**32),
    data=st.data(),
)
def test_batch_core_gives_finite_observations_and_rewards(arguments, num_envs, steps, autoreset_mode, seed, data):
    batch = BatchCore(num_envs, autoreset_mode=autoreset_mode, **arguments)
    assert_finite_observation(batch.reset(seeds=seed), arguments)
    for _ in range(steps):
        actions = np.array(data.draw(st.lists(valve_rows, min_size=num_envs, max_size=num_envs)), dtype=np.int8)
        observations, rewards, terminated, truncated = batch.step(actions)
        assert observations.shape[0] == num_envs
        assert_finite_observation(observations, arguments)
        assert np.all(np.isfinite(rewards)), f"rewards {rewards} for {arguments}"
        assert not terminated.any(), "a valid configuration must not end with a numerical error"
        assert_finite_observation(batch.last_info()["final_obs"], arguments)


@SETTINGS
@given(arguments=core_arguments(), actions=action_sequences, seed=st.integers(0, 2**32))
def test_mckibben_env_observations_lie_in_its_space(arguments, actions, seed):
    env = mckibben_env.McKibbenEnv(**arguments)
    observation, _ = env.reset(seed=seed)
    assert env.observation_space.contains(observation)
    for action in actions:
        observation, reward, terminated, truncated, _ = env.step(np.array(action, dtype=np.int8))
        assert env.observation_space.contains(observation), observation
        assert math.isfinite(reward)
        if terminated or truncated:
            env.reset()


# One field of a valid configuration made invalid; each must be refused with McKibbenError.
INVALID_CHANGES = {
    "unknown valve model": {"valve_model": "solenoid"},
    "unknown target": {"target": "square", "target_kwargs": None},
    "unknown target argument": {"target": "sine", "target_kwargs": {"period": 1.0}},
    "non-finite target argument": {"target": "sine", "target_kwargs": {"amplitude": math.nan}},
    "zero hold": {"target": "steps", "target_kwargs": {"hold": 0.0}},
    "fraction above one": {"target": "random_steps", "target_kwargs": {"fraction": 1.5}},
    "array target given by name": {"target": "array", "target_kwargs": None},
    "empty target array": {"target": [], "target_kwargs": None},
    "non-finite target array": {"target": [0.1, math.inf], "target_kwargs": None},
    "target dict without name": {"target": {"hold": 1.0}, "target_kwargs": None},
    "target_kwargs on an array": {"target": [0.1], "target_kwargs": {"hold": 1.0}},
    "zero control_dt": {"control_dt": 0.0},
    "non-finite control_dt": {"control_dt": math.nan},
    "negative substep": {"substep": -0.001},
    "substep longer than control_dt": {"control_dt": 0.01, "substep": 0.02},
    "substep that does not divide control_dt": {"control_dt": 0.01, "substep": 0.0037},
    "negative preview": {"preview_steps": -1},
    "preview too long": {"preview_steps": 1001},
    "empty episode": {"episode_seconds": 0.0},
    "non-finite episode": {"episode_seconds": math.inf},
    "unknown setting": {"episode_steps": 10},
    "episode too long to allocate": {"episode_seconds": 1e15},
    "control_dt longer than a second": {"control_dt": 2.0, "substep": 0.001},
    "substep below a microsecond": {"substep": 5e-324},
    "frequency above the Nyquist rate": {"target": "sine", "target_kwargs": {"frequency": 1e308}},
    "target beyond half a turn": {"target": [0.1, 1e39], "target_kwargs": None},
    "reward weight beyond 1e6": {"reward_weights": {"switch": 1e308}},
    "number given as a string": {"control_dt": "0.01"},
    "noise of the wrong kind": {"noise": "loud"},
    "negative reward weight": {"reward_weights": {"tracking": -1.0}},
    "unknown reward weight": {"reward_weights": {"speed": 1.0}},
}


@SETTINGS
@given(arguments=core_arguments(), change=st.sampled_from(sorted(INVALID_CHANGES)))
def test_invalid_configurations_raise_mckibben_error(arguments, change):
    invalid = {**arguments, **INVALID_CHANGES[change]}
    with pytest.raises(McKibbenError):
        EnvCore(**invalid)
    with pytest.raises(McKibbenError):
        BatchCore(2, **invalid)


@SETTINGS
@given(arguments=core_arguments(), change=st.sampled_from(sorted(INVALID_CHANGES)))
def test_invalid_configurations_raise_mckibben_error_in_mckibben_env(arguments, change):
    invalid = {**arguments, **INVALID_CHANGES[change]}
    with pytest.raises(McKibbenError):
        mckibben_env.McKibbenEnv(**invalid)


invalid_valve_values = st.one_of(
    st.sampled_from([2, -1, 0.5, math.nan, math.inf]), st.floats().filter(lambda x: x not in (0.0, 1.0))
)
invalid_single_actions = st.one_of(
    st.lists(st.integers(0, 1), min_size=0, max_size=3),
    st.lists(st.integers(0, 1), min_size=5, max_size=8),
    st.tuples(valve_rows, st.integers(0, 3), invalid_valve_values).map(
        lambda t: [t[2] if i == t[1] else v for i, v in enumerate(t[0])]
    ),
    st.just("1010"),
    st.just(None),
)


@SETTINGS
@given(arguments=core_arguments(), action=invalid_single_actions)
def test_invalid_actions_raise_mckibben_error(arguments, action):
    env = EnvCore(**arguments)
    env.reset(seed=0)
    with pytest.raises(McKibbenError):
        env.step(action)


@SETTINGS
@given(num_envs=st.integers(1, 6), extra_lanes=st.integers(1, 3), bad_value=invalid_valve_values, data=st.data())
def test_invalid_batch_actions_raise_mckibben_error(num_envs, extra_lanes, bad_value, data):
    batch = BatchCore(num_envs)
    batch.reset(seeds=0)
    with pytest.raises(McKibbenError):
        batch.step(np.zeros((num_envs + extra_lanes, 4)))
    with pytest.raises(McKibbenError):
        batch.step(np.zeros((num_envs, 5)))
    actions = np.zeros((num_envs, 4))
    actions[data.draw(st.integers(0, num_envs - 1)), data.draw(st.integers(0, 3))] = bad_value
    with pytest.raises(McKibbenError):
        batch.step(actions)


def test_mckibben_error_is_a_value_error():
    assert issubclass(McKibbenError, ValueError)


# ---------------------------------------------------------------------------------------
# The whole validated parameter space (issue 16, "Done when"): any rig, noise and timing that
# EnvConfig accepts (MODEL.md section 9's bounds, drawn log-uniformly where they span decades),
# stepped with random valves, gives finite float32 observations, finite rewards, pressures in
# [0, supply], |omega| below its documented limit (twice the energy bound of the rig; RK4 at
# the stability edge overshoots the bound itself near a stop, by up to 1.37x in this test's
# examples) and never a numerical_error. Each valve model gets 10 examples x 1000 lanes x
# 100 steps = 10^6 steps.

WHOLE_SPACE_EXAMPLES = 10
WHOLE_SPACE_LANES = 1000
WHOLE_SPACE_STEPS = 100
# The sub-steps tried per control period, largest first; rigs that need more than 50
# sub-steps per control step are left out (they are valid but too slow for CI).
SUBSTEP_DIVISORS = (1, 2, 4, 5, 10, 20, 25, 50)


def _log_uniform(low: float, high: float):
    return st.floats(math.log10(low), math.log10(high)).map(lambda exponent: 10.0**exponent)


@st.composite
def whole_space_settings(draw, valve_model: str) -> dict:
    def muscle():
        radius = draw(_log_uniform(1e-3, 0.1))
        return {
            "rest_length": draw(_log_uniform(0.01, 2.0)),
            "rest_radius": radius,
            "wall_thickness": draw(st.floats(1e-4, 0.999 * radius)) if radius > 1.001e-4 else 1e-4,
            "rest_braid_angle": math.radians(draw(st.floats(5.0, 50.0))),
            "bladder_modulus": draw(_log_uniform(1e4, 1e8)),
        }

    supply = draw(st.floats(5e4, 2e6))
    critical = draw(st.floats(0.0, 0.99))
    rig = {
        "muscle1": muscle(),
        "muscle2": muscle(),
        "pulley_radius": draw(_log_uniform(1e-3, 0.2)),
        "inertia": draw(_log_uniform(1e-5, 10.0)),
        "damping": draw(st.floats(0.0, 100.0)),
        "precontraction": draw(st.floats(0.01, 0.3)),
        "supply_pressure": supply,
        "initial_pressure": draw(st.floats(0.0, 1.0)) * supply,
        "force_model": draw(st.sampled_from(["thesis", "ideal"])),
        "fill_rate": draw(_log_uniform(1e3, 1e9)),
        "vent_rate": draw(_log_uniform(1e3, 1e9)),
        "sonic_conductance": draw(_log_uniform(1e-12, 1e-6)),
        "critical_ratio": critical,
        "laminar_ratio": draw(st.floats(critical + 0.001, 0.9999)),
        "polytropic_index": draw(st.floats(1.0, 1.4)),
        "dead_volume": draw(st.floats(0.0, 0.01)),
        "temperature": draw(st.floats(200.0, 400.0)),
        "atmosphere": draw(st.floats(5e4, 1.2e5)),
    }
    control_dt = draw(_log_uniform(1e-4, 1.0))
    rig["valve_delay"] = draw(st.floats(0.0, 1.0)) * control_dt
    noise = {
        "angle_noise": draw(st.floats(0.0, 0.1)),
        "pressure_noise": draw(st.floats(0.0, 1e5)),
    }
    return {
        "rig": rig,
        "noise": noise,
        "valve_model": valve_model,
        "control_dt": control_dt,
        "episode_seconds": draw(st.integers(1, 2 * WHOLE_SPACE_STEPS)) * control_dt,
        "target": "random_steps",
    }


def _largest_working_config(settings: dict):
    """The EnvConfig of ``settings`` with the longest sub-step of SUBSTEP_DIVISORS it accepts,
    or None when the rig is invalid or needs a shorter sub-step."""
    from hypothesis import assume

    for divisor in SUBSTEP_DIVISORS:
        substep = settings["control_dt"] / divisor
        try:
            return mckibben_env.EnvConfig(**settings, substep=substep)
        except McKibbenError:
            continue
    assume(False)
    return None


def _speed_bound(rig) -> float:
    """MODEL.md section 9: sqrt(2 tau_max (theta_max - theta_min) / J), computed here from
    Rig.torque rather than read from the core."""
    low, high = rig.angle_limits
    supply = rig.supply_pressure
    torque = max(
        max(abs(rig.torque(theta, supply, 0.0)), abs(rig.torque(theta, 0.0, supply)))
        for theta in np.linspace(low, high, 257)
    )
    return math.sqrt(2.0 * torque * (high - low) / rig.inertia)


@pytest.mark.parametrize("valve_model", ["ramp", "orifice"])
def test_the_whole_validated_space_stays_finite_and_physical_for_a_million_steps(valve_model):
    steps_run = []

    @settings(
        max_examples=WHOLE_SPACE_EXAMPLES,
        deadline=None,
        suppress_health_check=list(HealthCheck),
    )
    @given(settings_=whole_space_settings(valve_model), seed=st.integers(0, 2**32))
    def run(settings_, seed):
        config = _largest_working_config(settings_)
        batch = BatchCore(WHOLE_SPACE_LANES, config)
        observations = batch.reset(seeds=seed)
        rig = config.rig
        supply, bound = rig.supply_pressure, _speed_bound(rig)
        rng = np.random.default_rng(seed)
        for _ in range(WHOLE_SPACE_STEPS):
            actions = rng.integers(0, 2, size=(WHOLE_SPACE_LANES, 4), dtype=np.uint8)
            observations, rewards, terminated, _ = batch.step(actions)
            info = batch.last_info()
            assert observations.dtype == np.float32 and np.all(np.isfinite(observations)), config
            assert np.all(np.isfinite(rewards)), config
            assert not terminated.any(), f"numerical_error on a validated config: {config}"
            for pressure in (info["p1"], info["p2"]):
                assert np.all((pressure >= 0.0) & (pressure <= supply)), (pressure.min(), pressure.max(), config)
            assert np.all(np.abs(info["omega"]) <= 2.0 * bound), (np.abs(info["omega"]).max(), bound, config)
        steps_run.append(WHOLE_SPACE_LANES * WHOLE_SPACE_STEPS)

    run()
    # Examples whose rig was invalid or too stiff are rejected before stepping; the
    # accepted ones must still add up to 10^6 steps.
    assert sum(steps_run) >= 10**6, f"{len(steps_run)} examples stepped"
