"""The thesis's baselines: policies' SB3 contract, modulation laws, gain tuning."""

import json
from pathlib import Path

import numpy as np
import pytest

from mckibben_env import ANGLE_SCALE, OBSERVATION_BASE_SIZE, ParameterError, Rig, _core, observation
from mckibben_env.baselines import (
    PWM_PERIOD_RANGE,
    BangBangPolicy,
    PIDCandidates,
    PIDGains,
    PIDPolicy,
    episode_iae,
    tune_pid,
)
from mckibben_env.experiments.evaluate import run_policy


class ClosedValves:
    """Do-nothing policy: every valve closed, so the pressures hold their reset values."""

    def predict(self, observation, state=None, episode_start=None, deterministic=True):
        return np.zeros((len(observation), 4), dtype=np.uint8), state


def observations(measured_angle, target, lanes=None):
    """Observation rows in the env's layout with the given angles [rad] (other entries zero)."""
    rows = np.zeros((1 if lanes is None else lanes, OBSERVATION_BASE_SIZE), dtype=np.float32)
    rows[:, observation.INDEX["measured_angle"]] = np.asarray(measured_angle) / ANGLE_SCALE
    rows[:, observation.INDEX["target"]] = np.asarray(target) / ANGLE_SCALE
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


def test_an_unknown_tuning_method_is_refused_naming_the_allowed_method():
    with pytest.raises(ValueError, match=r"method = 'nelder_mead' is invalid: must be one of \['cma'\]"):
        tune_pid(method="nelder_mead")


def test_tune_modulation_returns_a_pwm_period_in_range_used_by_the_policy():
    result = tune_pid(population=6, iterations=3, tune_modulation=True)
    assert PWM_PERIOD_RANGE[0] <= result.pwm_period <= PWM_PERIOD_RANGE[1]
    assert result.policy().settings["pwm_period"] == result.pwm_period
    measured = run_policy(result.policy(), dict(noise=True), seeds=(0,))[0]["iae"]
    assert measured == pytest.approx(result.iae_tuned, rel=1e-12)


def test_the_tuning_objective_still_scores_the_committed_pid_as_when_it_was_tuned():
    # The committed headline PID was tuned with the old, hand-written loop; the shared rollout
    # loop must give its objective to the last bit.
    document = json.loads((Path(__file__).resolve().parents[1] / "docs/results/headline/pid.json").read_text())
    policy = PIDPolicy(PIDGains(**document["gains"]), **document["settings"])
    tuning = document["tuning"]
    env_kwargs = dict(rig=Rig(), valve_model=tuning["valve_model"], noise=True, target="steps", episode_seconds=10.0)
    objective = episode_iae(policy.gains.as_array()[None, :], env_kwargs, tuning["seeds"], policy.settings)[0]
    assert objective == document["metrics"]["iae_tuned"]


def test_tune_pid_rejects_unknown_method():
    with pytest.raises(ValueError, match="method"):
        tune_pid(method="grid")


def test_tune_pid_reports_progress_per_batched_evaluation():
    counts = []
    tune_pid(population=4, iterations=3, progress=counts.append)
    assert counts == [4, 4, 4], counts


# --- preview ------------------------------------------------------------------------------

PREVIEW = 12
TUNED_GAINS = PIDGains(1.277, 0.208, 0.115, 0.852, 0.0044, 0.073)


def recorded_observations(steps=300, lanes=2):
    """(T, N, D) observations of a closed-loop "sine" episode with PREVIEW preview entries,
    sensor noise on (the PID with a 5-step preview drives it, so the angles move)."""
    batch = _core.BatchCore(
        lanes, target="sine", preview_steps=PREVIEW, episode_seconds=steps * 0.01, autoreset_mode="disabled", noise=True
    )
    driver = PIDPolicy(TUNED_GAINS, pwm_period=10, preview_steps=5)
    rows = [batch.reset(seeds=list(range(lanes)))]
    for _ in range(steps - 1):
        actions, _ = driver.predict(rows[-1])
        rows.append(batch.step(actions)[0])
    return np.stack(rows)


def shifted_target(recorded, shift):
    """The recording with each row's target replaced by the one ``shift`` steps later (the
    last ``shift`` rows have no later target and are dropped)."""
    rows = recorded[: len(recorded) - shift].copy()
    column = observation.INDEX["target"]
    rows[:, :, column] = recorded[shift:, :, column]
    return rows


@pytest.mark.parametrize("shift", [1, 4, PREVIEW])
@pytest.mark.parametrize(
    "make_policy",
    [
        lambda shift: PIDPolicy(TUNED_GAINS, pwm_period=7, preview_steps=shift),
        lambda shift: PIDPolicy(TUNED_GAINS, modulation="sigma_delta", preview_steps=shift),
        lambda shift: BangBangPolicy(0.02, preview_steps=shift),
    ],
    ids=["pid_pwm", "pid_sigma_delta", "bang_bang"],
)
def test_a_preview_of_k_steps_is_the_controller_fed_the_target_k_steps_later(make_policy, shift):
    recorded = recorded_observations()
    previewing, fed_shifted, fed_unshifted = make_policy(shift), make_policy(0), make_policy(0)
    shifted = shifted_target(recorded, shift)
    opened, differs = 0, 0
    for k in range(len(shifted)):
        valves, _ = previewing.predict(recorded[k])
        expected, _ = fed_shifted.predict(shifted[k])
        np.testing.assert_array_equal(valves, expected, err_msg=f"step {k}")
        opened += int(valves.sum())
        differs += int(not np.array_equal(valves, fed_unshifted.predict(recorded[k])[0]))
    assert opened > 0  # the recording moves the valves, so the comparison has teeth
    assert differs > 0  # and the shift changes what the controller does


def test_the_preview_reads_float64_observations_like_the_envs_float32():
    recorded = recorded_observations(steps=100)
    single, double = PIDPolicy(TUNED_GAINS, preview_steps=3), PIDPolicy(TUNED_GAINS, preview_steps=3)
    for rows in recorded:
        np.testing.assert_array_equal(single.predict(rows)[0], double.predict(rows.astype(np.float64))[0])
    np.testing.assert_array_equal(single.duties(), double.duties())


@pytest.mark.parametrize("policy_type", [PIDPolicy, BangBangPolicy])
def test_a_preview_longer_than_the_observation_carries_is_an_error_naming_both(policy_type):
    rows = np.zeros((2, OBSERVATION_BASE_SIZE + 3), dtype=np.float32)
    policy_type(preview_steps=3).predict(rows)  # fits exactly
    with pytest.raises(ParameterError, match=r"preview_steps = 4 is invalid.* 3 of them preview"):
        policy_type(preview_steps=4).predict(rows)
    with pytest.raises(ParameterError, match="preview_steps = -1"):
        policy_type(preview_steps=-1)


def test_pid_candidates_run_their_own_gains_period_and_shift_per_lane():
    recorded = recorded_observations(steps=120, lanes=3)
    gains = np.array([TUNED_GAINS.as_array(), 2 * TUNED_GAINS.as_array(), 0.5 * TUNED_GAINS.as_array()])
    periods, shifts = [5, 9, 20], [0, 3, PREVIEW]
    bank = PIDCandidates(gains, PIDPolicy().settings, pwm_periods=periods, preview_steps=shifts)
    singles = [
        PIDPolicy(PIDGains.from_array(gains[i]), pwm_period=periods[i], preview_steps=shifts[i]) for i in range(3)
    ]
    for rows in recorded:
        valves, _ = bank.predict(rows)
        for lane, single in enumerate(singles):
            np.testing.assert_array_equal(valves[lane], single.predict(rows[lane])[0])


def test_episode_iae_of_a_preview_candidate_is_what_run_policy_measures():
    policy = PIDPolicy(TUNED_GAINS, pwm_period=20, preview_steps=6)
    env_kwargs = dict(noise=True, target="steps", episode_seconds=10.0, preview_steps=8)
    objective = episode_iae(policy.gains.as_array()[None, :], env_kwargs, (0, 1), policy.settings)[0]
    iae = np.mean([result["iae"] for result in run_policy(policy, env_kwargs, seeds=(0, 1))])
    assert iae == pytest.approx(objective, rel=1e-12)
    thesis = episode_iae(policy.gains.as_array()[None, :], env_kwargs, (0, 1), {**policy.settings, "preview_steps": 0})
    assert thesis[0] != objective  # the shift reached the candidate lanes


def test_a_tuning_with_randomize_runs_each_seeds_drawn_rig_episode():
    # Every lane of seed s draws rig s and its random steps, as an env's reset with seed s does:
    # the tuner's start scores what run_policy measures on that drawn episode, not the base rig's.
    policy = PIDPolicy(TUNED_GAINS, pwm_period=20)
    drawn = dict(target="random_steps", randomize=_core.Randomization())
    seed = 20_000_003
    result = tune_pid(seeds=(seed,), initial=policy.gains, population=4, iterations=1, **drawn, **policy.settings)
    (episode,) = run_policy(policy, {**drawn, "episode_seconds": 10.0}, seeds=[seed])
    assert result.iae_initial == pytest.approx(episode["iae"], rel=1e-12)
    base = tune_pid(
        seeds=(seed,), initial=policy.gains, population=4, iterations=1, target="random_steps", **policy.settings
    )
    assert base.iae_initial != pytest.approx(episode["iae"], rel=1e-6)


def test_tune_preview_finds_a_positive_shift_on_the_steps_target():
    # From the default gains and the thesis's 5-step PWM, no preview: 48 candidates.
    result = tune_pid(population=8, iterations=6, seed=0, tune_preview=True, max_preview=10)
    assert result.initial_gains == PIDGains() and result.iae_initial > 0.6
    assert 0 < result.preview_steps <= 10
    assert result.pid_settings["preview_steps"] == result.preview_steps
    # The settings rebuild the tuned controller, and it scores what the tuner saw.
    policy = PIDPolicy(result.gains, **result.pid_settings)
    assert policy.settings == result.policy().settings == result.pid_settings
    measured = run_policy(policy, dict(noise=True, preview_steps=10), seeds=(0,))[0]["iae"]
    assert measured == pytest.approx(result.iae_tuned, rel=1e-12)
    assert result.iae_tuned < 0.8 * result.iae_initial


def test_a_fixed_preview_is_kept_and_recorded_in_the_settings():
    result = tune_pid(population=4, iterations=2, preview_steps=3)
    assert result.preview_steps == result.pid_settings["preview_steps"] == 3
    assert result.policy().preview_steps == 3


def test_tune_preview_arguments_are_checked():
    with pytest.raises(ValueError, match="max_preview .* needs tune_preview=True"):
        tune_pid(max_preview=5)
    with pytest.raises(ValueError, match="preview_steps = 6 is invalid: .* <= max_preview = 5"):
        tune_pid(tune_preview=True, preview_steps=6, max_preview=5)
    with pytest.raises(ValueError, match="max_preview = 0 is invalid"):
        tune_pid(tune_preview=True, max_preview=0)


def test_the_bang_bang_band_has_one_default_for_the_bank_and_the_policy():
    assert _core.BangBangCore(1).band == _core.BangBangCore.DEFAULT_BAND == BangBangPolicy().band == 0.02
