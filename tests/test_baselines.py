"""The thesis's baselines: policies' SB3 contract, modulation laws, gain tuning."""

import numpy as np
import pytest

from mckibben_env import ANGLE_SCALE, OBSERVATION_BASE_SIZE, ParameterError, Rig
from mckibben_env.baselines import (
    PWM_PERIOD_RANGE,
    BangBangPolicy,
    PIDGains,
    PIDPolicy,
    tune_pid,
)
from mckibben_env.evaluate import run_policy


class ClosedValves:
    """Do-nothing policy: every valve closed, so the pressures hold their reset values."""

    def predict(self, observation, state=None, episode_start=None, deterministic=True):
        return np.zeros((len(observation), 4), dtype=np.uint8), state


def observations(measured_angle, target, lanes=None):
    """Observation rows in the env's layout with the given angles [rad] (other entries zero)."""
    rows = np.zeros((1 if lanes is None else lanes, OBSERVATION_BASE_SIZE), dtype=np.float32)
    rows[:, 0] = np.asarray(measured_angle) / ANGLE_SCALE
    rows[:, 1] = np.asarray(target) / ANGLE_SCALE
    return rows[0] if lanes is None else rows


def open_fraction(policy, error, steps):
    """Fraction of steps each valve is open under a constant error [rad] (constant measurement)."""
    opened = np.zeros(4)
    observation = observations(0.0, error)
    for _ in range(steps):
        valves, _ = policy.predict(observation)
        opened += valves
    return opened / steps


# --- gains --------------------------------------------------------------------------------


def test_gains_json_round_trip_is_exact(tmp_path):
    gains = PIDGains(kp_a=2.198278772261608, ki_a=0.1, kd_a=1 / 3, kp_b=0.0, ki_b=7.0, kd_b=1e-5)
    path = tmp_path / "gains.json"
    gains.to_json(path)
    assert PIDGains.from_json(path) == gains
    np.testing.assert_array_equal(PIDGains.from_array(gains.as_array()).as_array(), gains.as_array())


def test_gains_reject_negative_values_and_wrong_json_keys(tmp_path):
    with pytest.raises(ParameterError, match="kd_b"):
        PIDGains(kd_b=-0.1)
    path = tmp_path / "bad.json"
    path.write_text('{"kp_a": 1.0}')
    with pytest.raises(ParameterError, match="keys"):
        PIDGains.from_json(path)


# --- modulation laws ----------------------------------------------------------------------


@pytest.mark.parametrize("period, duty", [(5, 0.0), (5, 0.2), (5, 0.6), (5, 1.0), (10, 0.3), (4, 0.75)])
def test_pwm_open_time_over_whole_periods_equals_commanded_duty(period, duty):
    # Proportional only, constant measurement: both PIDs output kp * error, so U1 (inlet 1) and
    # U4 (exhaust 2) carry the duty and U2, U3 stay shut.
    error = 0.1
    policy = PIDPolicy(PIDGains(duty / error, 0, 0, duty / error, 0, 0), pwm_period=period)
    fraction = open_fraction(policy, error, steps=4 * period)
    np.testing.assert_allclose(fraction, [duty, 0.0, 0.0, duty], atol=1e-12)
    np.testing.assert_allclose(policy.duties()[0], [duty, 0.0, 0.0, duty], atol=1e-12)


def test_pwm_opens_at_the_start_of_each_period():
    policy = PIDPolicy(PIDGains(4.0, 0, 0, 4.0, 0, 0), pwm_period=5)  # duty 0.4 at 0.1 rad
    inlet = [int(policy.predict(observations(0.0, 0.1))[0][0]) for _ in range(10)]
    assert inlet == [1, 1, 0, 0, 0] * 2


def test_sigma_delta_average_duty_matches_commanded_duty():
    error, duty, steps = 0.1, 0.37, 200
    policy = PIDPolicy(PIDGains(duty / error, 0, 0, duty / error, 0, 0), modulation="sigma_delta")
    fraction = open_fraction(policy, error, steps)
    # A first-order modulator's open count stays within one step of duty * steps.
    assert abs(fraction[0] * steps - duty * steps) <= 1
    assert abs(fraction[3] * steps - duty * steps) <= 1
    assert fraction[1] == fraction[2] == 0


def test_negative_error_inflates_muscle_two_and_vents_muscle_one():
    error = -0.1
    policy = PIDPolicy(PIDGains(6.0, 0, 0, 6.0, 0, 0), pwm_period=5)  # duty 0.6
    np.testing.assert_allclose(open_fraction(policy, error, steps=10), [0.0, 0.6, 0.6, 0.0])


# --- SB3 contract -------------------------------------------------------------------------


@pytest.mark.parametrize("policy_type", [BangBangPolicy, PIDPolicy])
def test_policies_give_one_row_per_observation_row(policy_type):
    single, _ = policy_type().predict(observations(0.0, 0.3))
    assert single.shape == (4,)
    batched, state = policy_type().predict(observations([0.0, 0.0, 0.0], [0.3, -0.3, 0.0], lanes=3), state="kept")
    assert batched.shape == (3, 4)
    assert state == "kept"
    np.testing.assert_array_equal(batched[0], single)
    # Opposite errors open the opposite inlet/exhaust pairs; zero error keeps everything shut.
    np.testing.assert_array_equal(batched[0], [1, 0, 0, 1])
    np.testing.assert_array_equal(batched[1], [0, 1, 1, 0])
    np.testing.assert_array_equal(batched[2], [0, 0, 0, 0])


def test_batched_lanes_match_separate_single_lane_policies():
    rng = np.random.default_rng(3)
    angles, targets = rng.uniform(-0.3, 0.3, (2, 30, 3))
    batched, separate = PIDPolicy(), [PIDPolicy() for _ in range(3)]
    for k in range(30):
        rows, _ = batched.predict(observations(angles[k], targets[k], lanes=3))
        for lane, policy in enumerate(separate):
            valves, _ = policy.predict(observations(angles[k, lane], targets[k, lane]))
            np.testing.assert_array_equal(rows[lane], valves)


def test_episode_start_clears_the_integral_of_flagged_lanes_only():
    # Integral only: after k calls at a constant error e the duty is ki * e * dt * k.
    ki, error, dt = 10.0, 0.1, 0.01
    policy = PIDPolicy(PIDGains(0, ki, 0, 0, ki, 0), control_dt=dt)
    rows = observations([0.0, 0.0], [error, error], lanes=2)
    for _ in range(5):
        policy.predict(rows, episode_start=np.array([False, False]))
    np.testing.assert_allclose(policy.duties()[:, 0], 5 * ki * error * dt)
    policy.predict(rows, episode_start=np.array([True, False]))
    np.testing.assert_allclose(policy.duties()[:, 0], [ki * error * dt, 6 * ki * error * dt])


def test_bang_bang_ends_inside_its_band_on_a_held_step():
    # Slow valve ramps (0.05 MPa/s, as on a throttled apparatus): the pressures stop changing
    # before the arm overshoots the band, so the logic settles (see the fast-valve test).
    band, level = 0.02, 0.2
    rig = Rig(fill_rate=5e4, vent_rate=5e4)
    env_kwargs = dict(rig=rig, target=[level], noise=False)
    trace = run_policy(BangBangPolicy(band), env_kwargs, episode_seconds=8.0, record=True)[0]["trace"]
    assert abs(level - trace["theta"][-1]) <= band
    last_second = trace["theta"][-100:]
    assert last_second.max() - last_second.min() < 1e-3  # at rest, valves shut
    assert not trace["valves"][-100:].any()


def test_bang_bang_limit_cycles_with_the_default_fast_valves():
    # At 1 MPa/s the pressure difference built while the arm lags is far more than the
    # target needs: the arm swings past the band and the logic never holds.
    env_kwargs = dict(target=[0.2], noise=False)
    theta = run_policy(BangBangPolicy(0.02), env_kwargs, episode_seconds=8.0, record=True)[0]["trace"]["theta"]
    assert theta[-200:].max() - theta[-200:].min() > 0.2


# --- tuning -------------------------------------------------------------------------------

NAIVE_GAINS = PIDGains(10.0, 1.0, 0.5, 10.0, 1.0, 0.5)  # a high-gain guess (kp 10 duty/rad)


def test_tuned_pid_beats_its_starting_gains_and_closed_valves_on_iae():
    result = tune_pid(initial=NAIVE_GAINS, population=12, iterations=10, seed=0)
    closed = run_policy(ClosedValves(), dict(noise=True), seeds=(0,))[0]["iae"]
    assert result.iae_tuned < 0.7 * result.iae_initial
    assert result.iae_tuned < 0.7 * closed
    # The tuner's objective is the IAE that run_policy measures on the same episode.
    measured = run_policy(result.policy(), dict(noise=True), seeds=(0,))[0]["iae"]
    assert measured == pytest.approx(result.iae_tuned, rel=1e-12)
    assert result.history == sorted(result.history, reverse=True)
    assert result.elapsed_seconds > 0


def test_tune_pid_gives_the_same_gains_for_the_same_seed():
    first = tune_pid(population=6, iterations=3, seed=7)
    second = tune_pid(population=6, iterations=3, seed=7)
    other = tune_pid(population=6, iterations=3, seed=8)
    assert first.gains == second.gains
    assert first.history == second.history
    assert other.history != first.history


def test_nelder_mead_improves_on_its_start():
    result = tune_pid(method="nelder_mead", initial=NAIVE_GAINS, iterations=10)
    assert result.iae_tuned < 0.7 * result.iae_initial
    assert result.method == "nelder_mead"


def test_tune_modulation_returns_a_pwm_period_in_range_used_by_the_policy():
    result = tune_pid(population=6, iterations=3, tune_modulation=True)
    assert PWM_PERIOD_RANGE[0] <= result.pwm_period <= PWM_PERIOD_RANGE[1]
    assert result.policy().settings["pwm_period"] == result.pwm_period
    measured = run_policy(result.policy(), dict(noise=True), seeds=(0,))[0]["iae"]
    assert measured == pytest.approx(result.iae_tuned, rel=1e-12)


def test_tune_pid_rejects_unknown_method():
    with pytest.raises(ValueError, match="method"):
        tune_pid(method="grid")


def test_tune_pid_reports_progress_per_batched_evaluation():
    counts = []
    tune_pid(population=4, iterations=3, progress=counts.append)
    assert counts == [4, 4, 4], counts
