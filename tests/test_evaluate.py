"""Tracking metrics on hand-computable traces, and run_policy / summarize."""

import numpy as np
import pytest

from mckibben_env import STEP_LEVELS, Rig, _core
from mckibben_env.baselines import BangBangPolicy, PIDGains, PIDPolicy, episode_iae
from mckibben_env.experiments.evaluate import SETTLING_FLOOR, run_policy, summarize, tracking_metrics
from mckibben_env.rollout import run_episodes

DT = 0.01


class ClosedValves:
    """Do-nothing policy: every valve closed."""

    def predict(self, observation, state=None, episode_start=None, deterministic=True):
        return np.zeros((len(observation), 4), dtype=np.uint8), state


def times(count):
    return DT * np.arange(1, count + 1)


def metrics(theta, target, **kwargs):
    count = len(theta)
    return tracking_metrics(times(count), theta, target, np.zeros(count), np.zeros(count), DT, **kwargs)


# --- tracking_metrics ---------------------------------------------------------------------


def test_iae_rmse_and_max_error_of_a_constant_error():
    result = metrics(np.zeros(100), np.full(100, 0.1))
    assert result["iae"] == pytest.approx(0.1 * 100 * DT)  # 0.1 rad for 1 s
    assert result["rmse"] == pytest.approx(0.1)
    assert result["max_abs_error"] == pytest.approx(0.1)
    assert result["duration"] == pytest.approx(1.0)
    assert result["step_count"] == 0  # no level before the first sample was given


def test_overshoot_of_a_trace_that_peaks_past_the_level():
    # 0 -> 1 rad at sample 10; the angle ramps to 1.2, then returns to 1.
    target = np.concatenate([np.zeros(10), np.ones(90)])
    theta = np.concatenate([np.zeros(10), np.linspace(0, 1.2, 20), np.linspace(1.2, 1.0, 20), np.ones(50)])
    step = metrics(theta, target)["steps"][0]
    assert step["size"] == pytest.approx(1.0)
    assert step["time"] == pytest.approx(0.1)
    assert step["overshoot"] == pytest.approx(0.2)
    assert step["overshoot_percent"] == pytest.approx(20.0)


def test_overshoot_of_a_downward_step_counts_below_the_level():
    target = np.concatenate([np.full(10, 0.5), np.full(40, 0.1)])
    theta = np.concatenate([np.full(10, 0.5), np.full(5, 0.3), np.full(5, 0.05), np.full(30, 0.1)])
    step = metrics(theta, target)["steps"][0]
    assert step["size"] == pytest.approx(-0.4)
    assert step["overshoot"] == pytest.approx(0.05)
    assert step["overshoot_percent"] == pytest.approx(12.5)


def test_rise_and_settling_time_of_a_first_order_response():
    # theta = 1 - exp(-(t - 0.1) / tau) after a unit step at t = 0.1 s, sampled every 10 ms:
    # 10 % first reached at sample time 0.12 s, 90 % at 0.34 s (tau ln 10 = 0.230 s after the
    # step), 2 % band for good at 0.50 s (tau ln 50 = 0.391 s after the step).
    tau = 0.1
    time = times(100)
    target = np.where(np.arange(100) >= 10, 1.0, 0.0)
    theta = np.where(target > 0, 1 - np.exp(-(time - 0.1) / tau), 0.0)
    step = metrics(theta, target)["steps"][0]
    assert step["rise_time"] == pytest.approx(0.34 - 0.12)
    assert step["settling_time"] == pytest.approx(0.50 - 0.1)
    assert step["overshoot"] == 0.0


def test_settling_band_has_an_absolute_floor_for_small_steps():
    # A 0.1 rad step: 2 % would be 0.002 rad, the floor makes the band 0.005 rad.
    target = np.concatenate([np.zeros(10), np.full(50, 0.1)])
    inside = np.concatenate([np.zeros(10), np.full(50, 0.1 - 0.8 * SETTLING_FLOOR)])
    outside = np.concatenate([np.zeros(10), np.full(50, 0.1 - 1.2 * SETTLING_FLOOR)])
    assert metrics(inside, target)["steps"][0]["settling_time"] == pytest.approx(DT)
    unsettled = metrics(outside, target)
    assert np.isnan(unsettled["steps"][0]["settling_time"])
    assert unsettled["settled_fraction"] == 0.0
    assert np.isnan(unsettled["mean_settling_time"])


def test_initial_target_makes_the_first_level_a_step():
    target = np.full(50, 0.3)
    theta = np.full(50, 0.3)
    assert metrics(theta, target)["step_count"] == 0
    result = metrics(theta, target, initial_target=0.0)
    assert result["step_count"] == 1
    assert result["steps"][0]["size"] == pytest.approx(0.3)


def test_continuously_changing_targets_have_no_steps():
    target = 0.2 * np.sin(2 * np.pi * 0.5 * times(300))
    result = metrics(np.zeros(300), target)
    assert result["step_count"] == 0
    assert np.isnan(result["mean_overshoot"])


def test_air_is_the_final_cumulative_value_and_switches_are_a_rate():
    count = 200  # 2 s
    air = np.linspace(0.0, 0.4, count)
    switches = np.zeros(count)
    switches[::10] = 2  # 40 toggles
    result = tracking_metrics(times(count), np.zeros(count), np.zeros(count), air, switches, DT)
    assert result["air_used"] == pytest.approx(0.4)
    assert result["switches_per_second"] == pytest.approx(20.0)


def test_level_end_errors_counts_and_time_on_target_of_a_hand_built_trace():
    # Four levels: 0 rad for 0.2 s, 0.3 rad for 0.3 s, 0.5 rad for 0.05 s (shorter than the
    # 0.1 s window: not judged) and -0.2 rad for 0.15 s.
    target = np.concatenate([np.zeros(20), np.full(30, 0.3), np.full(5, 0.5), np.full(15, -0.2)])
    theta = np.concatenate(
        [
            np.full(20, 0.01),  # level 0: off by 0.01 throughout
            np.full(20, 0.0),  # level 1: off by 0.3, then its last 10 samples
            np.full(5, 0.27),  # off by 0.03 ...
            np.full(5, 0.29),  # ... and 0.01: end error 0.02 exactly, not more than 0.02
            np.full(5, 0.5),  # level 2: on target
            np.full(5, 0.0),  # level 3: off by 0.2, then its last 10 samples
            np.full(10, -0.14),  # off by 0.06
        ]
    )
    result = metrics(theta, target)
    assert result["level_count"] == 3
    ends = [level["end_error"] for level in result["level_ends"]]
    assert ends == pytest.approx([0.01, 0.02, 0.06])
    assert [level["level"] for level in result["level_ends"]] == [0.0, 0.3, -0.2]
    assert [(level["start_index"], level["end_index"]) for level in result["level_ends"]] == [
        (0, 20),
        (20, 50),
        (55, 70),
    ]
    assert result["mean_level_end_error"] == pytest.approx(0.03)
    assert result["max_level_end_error"] == pytest.approx(0.06)
    assert result["level_ends_off_20_mrad"] == 1  # 0.02 is not more than 0.02; 0.06 is
    assert result["level_ends_off_50_mrad"] == 1
    # Within 0.02 rad: 20 (level 0) + 5 (0.01 off) + 5 (level 2) of 70 samples; 0.03 and more are out.
    assert result["time_within_20_mrad"] == pytest.approx(30 / 70)


def test_a_continuous_target_has_no_levels_to_judge():
    target = 0.2 * np.sin(2 * np.pi * 0.5 * times(300))
    result = metrics(target + 0.01, target)
    assert result["level_count"] == 0
    assert np.isnan(result["mean_level_end_error"]) and np.isnan(result["max_level_end_error"])
    assert result["level_ends_off_20_mrad"] == result["level_ends_off_50_mrad"] == 0
    assert result["time_within_20_mrad"] == 1.0


def test_the_level_end_window_must_hold_a_control_step():
    with pytest.raises(ValueError, match="level_end_window = 0.001 s is invalid"):
        metrics(np.zeros(10), np.zeros(10), level_end_window=0.001)


def test_the_steps_schedule_judges_every_level_end():
    result = run_policy(PIDPolicy(), dict(noise=False))[0]
    assert result["level_count"] == len(STEP_LEVELS)
    assert 0 <= result["level_ends_off_50_mrad"] <= result["level_ends_off_20_mrad"] <= len(STEP_LEVELS)
    assert 0 < result["time_within_20_mrad"] < 1


# --- run_policy ---------------------------------------------------------------------------


def test_closed_valves_leave_the_arm_at_rest_so_iae_is_the_schedule_area():
    result = run_policy(ClosedValves(), dict(noise=False))[0]
    hold = 1.0  # [s] per level of the "steps" schedule
    assert result["iae"] == pytest.approx(sum(abs(level) for level in STEP_LEVELS) * hold)
    assert result["duration"] == pytest.approx(len(STEP_LEVELS) * hold)
    assert result["air_used"] == 0.0
    assert result["switches_per_second"] == 0.0
    assert result["termination"] == "time_limit"


def test_run_policy_gives_one_result_per_rig_and_seed_with_traces():
    rigs = [Rig(), Rig(damping=1.2)]
    # 2 s of the "steps" schedule: level 0, then the 0.1 rad step.
    results = run_policy(PIDPolicy(), seeds=(0, 1), rigs=rigs, episode_seconds=2.0, record=True)
    assert [(r["rig_index"], r["seed"]) for r in results] == [(0, 0), (0, 1), (1, 0), (1, 1)]
    trace = results[0]["trace"]
    assert trace["time"].shape == (200,)
    assert trace["time"][-1] == pytest.approx(2.0)
    assert trace["valves"].shape == trace["duties"].shape == (200, 4)
    assert set(np.unique(trace["valves"])) == {0, 1}
    assert results[0]["step_count"] == 1
    assert results[0]["iae"] != results[1]["iae"]  # different seeds, different noise
    assert results[0]["iae"] != results[2]["iae"]  # different rigs


def test_bang_bang_traces_have_no_duties():
    trace = run_policy(BangBangPolicy(), episode_seconds=0.5, record=True)[0]["trace"]
    assert "duties" not in trace
    assert trace["measured_angle"].shape == (50,)


def test_run_policy_measures_the_tuning_objective():
    # Two independent evaluation paths (policy.predict vs PidCore lanes) give the same IAE.
    policy = PIDPolicy()
    env_kwargs = dict(noise=True, target="steps", episode_seconds=10.0)
    objective = episode_iae(policy.gains.as_array()[None, :], env_kwargs, (0, 1), policy.settings)[0]
    iae = np.mean([r["iae"] for r in run_policy(policy, env_kwargs, seeds=(0, 1))])
    assert iae == pytest.approx(objective, rel=1e-12)


def test_episode_return_is_the_sum_of_a_single_envs_rewards_under_the_same_valves():
    # An independent path: the registered single env, stepped by hand with the PID's valves,
    # summing its rewards, against run_policy's per-episode return (noise on, same seed).
    from mckibben_env import McKibbenEnv

    weights = {"tracking": 1.0, "switch": 0.05, "air": 3.0}
    settings = dict(noise=True, target="steps", episode_seconds=3.0, reward_weights=weights)
    result = run_policy(PIDPolicy(), settings, seeds=(4,), record=True)[0]
    env = McKibbenEnv(**settings)
    env.reset(seed=4)
    rewards = [env.step(valves)[1] for valves in result["trace"]["valves"]]
    assert result["episode_return"] == pytest.approx(sum(rewards), rel=1e-12)
    assert result["episode_return"] < 0


def test_run_policy_rejects_arguments_it_sets_itself():
    with pytest.raises(ValueError, match="autoreset_mode"):
        run_policy(ClosedValves(), dict(autoreset_mode="next_step"))
    with pytest.raises(ValueError, match="rigs"):
        run_policy(ClosedValves(), dict(rig=Rig()), rigs=[Rig()])


# --- summarize ----------------------------------------------------------------------------


def test_summarize_gives_median_and_10_90_percentiles_ignoring_nan():
    results = [
        {"seed": i, "iae": float(i + 1), "mean_settling_time": np.nan if i < 2 else 1.0, "steps": []} for i in range(11)
    ]
    summary = summarize(results)
    assert summary["iae"] == {"median": 6.0, "p10": 2.0, "p90": 10.0, "max": 11.0, "count": 11}
    assert summary["mean_settling_time"]["count"] == 9
    assert "seed" not in summary and "steps" not in summary


# --- the shared rollout loop --------------------------------------------------------------


def test_classical_controllers_score_the_same_in_an_env_with_preview_entries():
    # The preview entries are extra observations, not extra dynamics: evaluating the thesis
    # controllers in the learner's env (preview_steps=10) leaves every episode unchanged.
    for policy in (PIDPolicy(PIDGains(1.277, 0.208, 0.115, 0.852, 0.0044, 0.073), pwm_period=20), BangBangPolicy()):
        plain = run_policy(policy, dict(noise=True), seeds=(0, 1), record=True)
        with_preview = run_policy(policy, dict(noise=True, preview_steps=10), seeds=(0, 1), record=True)
        for a, b in zip(plain, with_preview, strict=True):
            assert a["iae"] == b["iae"] and a["air_used"] == b["air_used"]
            np.testing.assert_array_equal(a["trace"]["valves"], b["trace"]["valves"])


def test_run_episodes_stops_counting_a_lane_at_its_numerical_error():
    class Exploding:
        """Both inlets open (air drawn every step); lane 1 is poisoned before its 6th step."""

        def __init__(self, batch):
            self.batch, self.calls, self.starts = batch, 0, []

        def predict(self, observation, state=None, episode_start=None, deterministic=True):
            self.starts.append(np.asarray(episode_start).copy())
            self.calls += 1
            if self.calls == 6:
                self.batch.force_nonfinite(1)
            return np.tile(np.array([1, 0, 1, 0], dtype=np.uint8), (len(observation), 1)), state

    batch = _core.BatchCore(3, target="steps", episode_seconds=0.2, autoreset_mode="disabled", noise=False)
    policy = Exploding(batch)
    episodes = run_episodes(policy, batch, seeds=[0, 1, 2], trace="scored")
    np.testing.assert_array_equal(episodes.lengths, [20, 6, 20])
    np.testing.assert_array_equal(episodes.failed, [False, True, False])
    assert episodes.termination_reasons == ["time_limit", "numerical_error", "time_limit"]
    # The error sums of the healthy lanes are their traces' sums; the failed lane's stops at
    # its failure (its restarted episode does not count).
    traces = episodes.traces
    error = np.abs(traces["target"] - traces["theta"])
    assert episodes.absolute_error_sum[0] == pytest.approx(error[0].sum(), rel=1e-12)
    assert episodes.absolute_error_sum[2] == pytest.approx(error[2].sum(), rel=1e-12)
    # Returns stop at the failure too: the failed lane paid for 6 steps of air, not 20.
    assert episodes.returns[0] < episodes.returns[1] < 0
    assert policy.starts[0].all() and policy.starts[6].tolist() == [False, True, False]
    assert not policy.starts[7].any()


def test_run_episodes_rejects_an_unknown_trace_level():
    batch = _core.BatchCore(1, autoreset_mode="disabled")
    with pytest.raises(ValueError, match="trace = 'all' is invalid"):
        run_episodes(BangBangPolicy(), batch, [0], trace="all")
