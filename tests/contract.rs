//! The environment's contract (issue 17): every reward term, observation entry, info field
//! and air litre checked against its documented definition, and the per-muscle validation.
//!
//! Expected values are computed here from the formulas of README.md ("The environment"),
//! the `McKibbenEnv` docstring (mckibben_env/env.py) and docs/MODEL.md, never read back from
//! the code under test. Noise is off unless a test is about noise; valve sequences are short
//! and made by hand. Rigs are asymmetric (different muscles, so different stops and
//! volumes), so that a formula applied to the wrong muscle or the wrong stop shows.

use mckibben_env::control::{Modulation, PidMemory, PidSettings};
use mckibben_env::physics::muscle::Muscle;
use mckibben_env::physics::rig::{Noise, Rig};
use mckibben_env::physics::valve::{ValveModel, Valves};
use mckibben_env::task::env::{EndReason, Env, EnvConfig, StepInfo, StepOutcome};
use mckibben_env::task::observation::layout as exported_layout;
use mckibben_env::task::reward::RewardWeights;
use mckibben_env::task::target::Target;
use std::f64::consts::PI;
use std::sync::Arc;

/// The observation layout of the `McKibbenEnv` docstring. Every index literal of this file
/// is here, so that switching to an exported layout is a one-place change.
mod layout {
    pub const ANGLE: usize = 0;
    pub const TARGET: usize = 1;
    pub const ERROR: usize = 2;
    pub const VELOCITY: usize = 3;
    pub const PRESSURE1: usize = 4;
    pub const PRESSURE2: usize = 5;
    /// Valve states of the last step, in action order: `VALVES + i` is valve i.
    pub const VALVES: usize = 6;
    /// Preview entry k (0-based) is the target k + 1 steps after the next one.
    pub const PREVIEW: usize = 10;
}

/// Documented scales (README, env.py docstring) and constants of air (MODEL.md 3).
const ANGLE_SCALE: f64 = 0.5; // [rad]
const VELOCITY_SCALE: f64 = 5.0; // [rad/s]
const PRESSURE_SCALE: f64 = 500e3; // [Pa]
const R_AIR: f64 = 287.05; // [J/(kg K)]
const RHO0: f64 = 1.185; // [kg/m^3], one standard litre is RHO0 / 1000 kg
/// The documented velocity estimate: v += 0.5 (raw - v), raw = finite difference of angles.
const VELOCITY_SMOOTHING: f64 = 0.5;

const SHUT: Valves = Valves([false; 4]);
const FILL1: Valves = Valves([true, false, false, false]);
const VENT1: Valves = Valves([false, true, false, false]);
const FILL2: Valves = Valves([false, false, true, false]);
const FILL1_VENT2: Valves = Valves([true, false, false, true]);
const VENT1_FILL2: Valves = Valves([false, true, true, false]);

mod common;
use common::asymmetric_rig;

/// MODEL.md 2: theta_min = -e0 L0_1 / Rp, theta_max = e0 L0_2 / Rp; the reward's stop
/// angle is the smaller magnitude.
fn stops(rig: &Rig) -> (f64, f64) {
    (
        -rig.precontraction * rig.muscle1.rest_length / rig.pulley_radius,
        rig.precontraction * rig.muscle2.rest_length / rig.pulley_radius,
    )
}

fn stop_angle(rig: &Rig) -> f64 {
    let (low, high) = stops(rig);
    high.min(-low)
}

/// MODEL.md 1: b = L0 / cos a0, n = b sin a0 / (2 pi R0), V(L) = L (b^2 - L^2) / (4 pi n^2).
fn braid_length(muscle: &Muscle) -> f64 {
    muscle.rest_length / muscle.rest_braid_angle.cos()
}

fn volume(muscle: &Muscle, length: f64) -> f64 {
    let b = braid_length(muscle);
    let n = b * muscle.rest_braid_angle.sin() / (2.0 * PI * muscle.rest_radius);
    length * (b * b - length * length) / (4.0 * PI * n * n)
}

/// MODEL.md 2: L1 = L0_1 (1 - e0) - Rp theta, L2 = L0_2 (1 - e0) + Rp theta.
fn lengths(rig: &Rig, theta: f64) -> (f64, f64) {
    (
        rig.muscle1.rest_length * (1.0 - rig.precontraction) - rig.pulley_radius * theta,
        rig.muscle2.rest_length * (1.0 - rig.precontraction) + rig.pulley_radius * theta,
    )
}

fn standard_litres(mass: f64) -> f64 {
    mass / RHO0 * 1000.0
}

fn quiet_config(rig: Rig, targets: &[f64], episode_steps: usize) -> EnvConfig {
    EnvConfig {
        rig,
        noise: Noise::off(),
        target: Target::Array(targets.to_vec()),
        ..EnvConfig::default()
    }
    .with_episode_steps(episode_steps)
}

/// One seeded episode of `valves`: the reset's observation and info, then each step's
/// observation and outcome.
struct Run {
    reset_observation: Vec<f32>,
    reset_info: StepInfo,
    observations: Vec<Vec<f32>>,
    outcomes: Vec<StepOutcome>,
}

impl Run {
    fn info(&self, step: usize) -> &StepInfo {
        &self.outcomes[step].info
    }
    /// The true angle after `step` (step -1: the reset).
    fn theta_after(&self, step: isize) -> f64 {
        if step < 0 {
            self.reset_info.theta
        } else {
            self.info(step as usize).theta
        }
    }
}

fn run(config: EnvConfig, seed: u64, valves: &[Valves]) -> Run {
    let size = config.observation_size();
    let mut env = Env::new(Arc::new(config)).expect("a valid configuration");
    let mut observation = vec![0.0f32; size];
    let reset_info = env.reset(Some(seed), &mut observation).expect("resets");
    let reset_observation = observation.clone();
    let mut observations = Vec::new();
    let mut outcomes = Vec::new();
    for action in valves {
        outcomes.push(
            env.step(*action, &mut observation)
                .expect("within the episode"),
        );
        observations.push(observation.clone());
    }
    Run {
        reset_observation,
        reset_info,
        observations,
        outcomes,
    }
}

fn assert_close(what: &str, measured: f64, expected: f64, tolerance: f64) {
    assert!(
        (measured - expected).abs() <= tolerance,
        "{what}: measured {measured}, expected {expected} (difference {:e} > {tolerance:e})",
        measured - expected
    );
}

/// An observation entry against its expected value in f64: the entry is that value
/// rounded to f32, so a relative 1e-7 plus an absolute 1e-9 covers the rounding.
fn assert_entry(what: &str, observation: &[f32], index: usize, expected: f64) {
    let measured = f64::from(observation[index]);
    assert!(
        (measured - expected).abs() <= 1e-7 * expected.abs() + 1e-9,
        "{what} (observation[{index}]): measured {measured}, expected {expected}"
    );
}

/// Targets that change every step, so that "this step's", "the next" and the preview differ.
fn ramp_targets(count: usize) -> Vec<f64> {
    (0..count).map(|k| 0.3 - 0.013 * k as f64).collect()
}

const VALVE_SEQUENCE: [Valves; 8] = [
    FILL1_VENT2,
    FILL1_VENT2,
    SHUT,
    VENT1_FILL2,
    FILL1,
    Valves([true, true, true, true]),
    VENT1,
    FILL2,
];

// ---------------------------------------------------------------------------------------
// Reward: -tracking |target - theta| / stop - switch (valves changed) - air (standard litres)
// - pressure (p1 + p2) / (2 supply).

fn weights(tracking: f64, switch: f64, air: f64) -> RewardWeights {
    RewardWeights {
        tracking,
        switch,
        air,
        pressure: 0.0,
        air_per_muscle_volume: false,
    }
}

/// The reward tests' episode: the asymmetric rig, noiseless, 10 steps of `targets` under
/// `VALVE_SEQUENCE`, rewarded with `reward_weights`.
fn weighted_run(reward_weights: RewardWeights, targets: &[f64]) -> Run {
    let config = EnvConfig {
        reward_weights,
        ..quiet_config(asymmetric_rig(), targets, 10)
    };
    run(config, 0, &VALVE_SEQUENCE)
}

#[test]
fn tracking_reward_is_weight_times_abs_error_over_the_smaller_stop_angle() {
    let rig = asymmetric_rig();
    let targets = ramp_targets(12);
    let run = weighted_run(weights(3.0, 0.0, 0.0), &targets);
    let stop = stop_angle(&rig);
    assert_close("stop angle of the asymmetric rig [rad]", stop, 0.56, 1e-12);
    for (k, outcome) in run.outcomes.iter().enumerate() {
        let info = &outcome.info;
        let error = (targets[k] - info.theta).abs();
        assert_close(
            &format!("step {k}: reward_tracking = -3 |target - theta| / {stop}"),
            info.terms.tracking,
            -3.0 * error / stop,
            1e-12,
        );
        assert_close(
            &format!("step {k}: reward with only the tracking weight"),
            outcome.reward,
            -3.0 * error / stop,
            1e-12,
        );
    }
}

#[test]
fn valve_switches_count_changes_from_the_previous_step() {
    let run = weighted_run(weights(0.0, 0.7, 0.0), &[0.1]);
    // By hand: from closed (reset) to 1001 is 2 changes; 1001 again 0; to 0000 2; to 0110 2;
    // to 1000 3; to 1111 3; to 0100 3; to 0010 2.
    let expected = [2, 0, 2, 2, 3, 3, 3, 2];
    for (k, (outcome, switches)) in run.outcomes.iter().zip(expected).enumerate() {
        assert_eq!(
            outcome.info.valve_switches,
            switches,
            "step {k}: valve_switches from {:?} to {:?}: measured {}, expected {switches}",
            if k == 0 { SHUT } else { VALVE_SEQUENCE[k - 1] },
            VALVE_SEQUENCE[k],
            outcome.info.valve_switches
        );
        assert_close(
            &format!("step {k}: reward_switch = -0.7 x {switches}"),
            outcome.info.terms.switch,
            -0.7 * f64::from(switches),
            1e-12,
        );
        assert_close(
            &format!("step {k}: reward with only the switch weight"),
            outcome.reward,
            -0.7 * f64::from(switches),
            1e-12,
        );
    }
}

#[test]
fn valve_switches_restart_from_closed_valves_after_a_reset() {
    let config = quiet_config(asymmetric_rig(), &[0.1], 3);
    let mut env = Env::new(Arc::new(config)).expect("valid");
    let mut observation = vec![0.0f32; env.config().observation_size()];
    env.reset(Some(0), &mut observation).expect("resets");
    let all_open = Valves([true; 4]);
    env.step(all_open, &mut observation).expect("step");
    env.reset(Some(1), &mut observation).expect("resets");
    let outcome = env.step(all_open, &mut observation).expect("step");
    assert_eq!(
        outcome.info.valve_switches, 4,
        "all four valves opened after a reset (valves closed): measured {}, expected 4",
        outcome.info.valve_switches
    );
}

#[test]
fn air_reward_is_weight_times_the_standard_litres_drawn_this_step() {
    let run = weighted_run(weights(0.0, 0.0, 11.0), &[0.1]);
    let mut previous = 0.0;
    for (k, outcome) in run.outcomes.iter().enumerate() {
        let drawn = outcome.info.air_used - previous;
        previous = outcome.info.air_used;
        assert_close(
            &format!("step {k}: reward_air = -11 x litres drawn this step"),
            outcome.info.terms.air,
            -11.0 * drawn,
            1e-12,
        );
        assert_close(
            &format!("step {k}: reward with only the air weight"),
            outcome.reward,
            -11.0 * drawn,
            1e-12,
        );
        let inlet_open = VALVE_SEQUENCE[k].0[0] || VALVE_SEQUENCE[k].0[2];
        if !inlet_open {
            assert_eq!(
                drawn, 0.0,
                "step {k}: no inlet open, yet {drawn} standard litres drawn"
            );
        }
    }
    assert!(
        previous > 0.0,
        "filling drew no air at all ({previous} standard litres)"
    );
}

#[test]
fn pressure_reward_is_weight_times_the_mean_gauge_pressure_over_the_supply() {
    let rig = asymmetric_rig();
    let pressure_only = RewardWeights {
        pressure: 0.8,
        ..weights(0.0, 0.0, 0.0)
    };
    let run = weighted_run(pressure_only, &[0.1]);
    let mut unequal = false;
    for (k, outcome) in run.outcomes.iter().enumerate() {
        let info = &outcome.info;
        // The true gauge pressures at the step's end (info), each muscle its own.
        let expected = -0.8 * (info.pressure1 + info.pressure2) / (2.0 * rig.supply_pressure);
        unequal |= (info.pressure1 - info.pressure2).abs() > 1e3;
        assert_close(
            &format!("step {k}: reward_pressure = -0.8 (p1 + p2) / (2 supply)"),
            info.terms.pressure,
            expected,
            1e-12,
        );
        assert_close(
            &format!("step {k}: reward with only the pressure weight"),
            outcome.reward,
            expected,
            1e-12,
        );
    }
    assert!(
        unequal,
        "the muscles' pressures never differed: p1 for p2 would pass"
    );
}

#[test]
fn reward_is_the_sum_of_the_documented_terms_with_every_weight_set() {
    let rig = asymmetric_rig();
    let targets = ramp_targets(12);
    let every_weight = RewardWeights {
        pressure: 0.9,
        ..weights(2.5, 0.3, 7.0)
    };
    let run = weighted_run(every_weight, &targets);
    let mut previous_air = 0.0;
    let mut episode_return = 0.0;
    for (k, outcome) in run.outcomes.iter().enumerate() {
        let info = &outcome.info;
        let previous_valves = if k == 0 { SHUT } else { VALVE_SEQUENCE[k - 1] };
        let changed = (0..4)
            .filter(|&i| VALVE_SEQUENCE[k].0[i] != previous_valves.0[i])
            .count() as f64;
        let expected = -2.5 * (targets[k] - info.theta).abs() / stop_angle(&rig)
            - 0.3 * changed
            - 7.0 * (info.air_used - previous_air)
            - 0.9 * (info.pressure1 + info.pressure2) / (2.0 * rig.supply_pressure);
        previous_air = info.air_used;
        episode_return += expected;
        assert_close(
            &format!("step {k}: reward"),
            outcome.reward,
            expected,
            1e-12,
        );
        assert_close(
            &format!("step {k}: episode_return"),
            info.episode_return,
            episode_return,
            1e-12,
        );
    }
}

// ---------------------------------------------------------------------------------------
// Info: the truth behind the measurements, and the step's costs.

#[test]
fn info_reports_this_steps_target_its_error_and_the_episode_so_far() {
    let targets = ramp_targets(12);
    let run = run(
        quiet_config(asymmetric_rig(), &targets, 8),
        0,
        &VALVE_SEQUENCE,
    );
    assert_eq!(run.reset_info.target, targets[0], "reset info target");
    assert_close(
        "reset info abs_error",
        run.reset_info.abs_error,
        targets[0].abs(),
        0.0,
    );
    assert_eq!(
        (run.reset_info.air_used, run.reset_info.valve_switches),
        (0.0, 0),
        "reset info air_used and valve_switches"
    );
    for (k, outcome) in run.outcomes.iter().enumerate() {
        let info = &outcome.info;
        assert_eq!(
            info.target, targets[k],
            "step {k}: info target (the target of the step taken)"
        );
        assert_close(
            &format!("step {k}: abs_error = |target - theta|"),
            info.abs_error,
            (targets[k] - info.theta).abs(),
            0.0,
        );
        assert_eq!(info.episode_length, k + 1, "step {k}: episode_length");
        assert_close(
            &format!("step {k}: reward is the sum of the terms in info"),
            outcome.reward,
            info.terms.tracking + info.terms.switch + info.terms.air + info.terms.pressure,
            1e-15,
        );
    }
}

/// MODEL.md 3a: dP_i/dt = fill_rate inlet_i - vent_rate exhaust_i, clamped to [0, Ps],
/// exact over a step. Each muscle's info pressure must follow its own valves.
#[test]
fn info_pressures_follow_each_muscles_own_valves_by_the_ramp_law() {
    let rig = Rig {
        fill_rate: 0.9e6,
        vent_rate: 1.3e6,
        ..asymmetric_rig()
    };
    let sequence = [
        FILL1,
        FILL1,
        VENT1_FILL2,
        FILL2,
        VENT1,
        FILL1_VENT2,
        SHUT,
        VENT1,
    ];
    let run = run(quiet_config(rig, &[0.0], 10), 0, &sequence);
    let dt = 0.01;
    let mut expected = [rig.initial_pressure; 2];
    for (k, valves) in sequence.iter().enumerate() {
        for (muscle, pressure) in expected.iter_mut().enumerate() {
            let mut rate = 0.0;
            if valves.0[2 * muscle] {
                rate += rig.fill_rate;
            }
            if valves.0[2 * muscle + 1] {
                rate -= rig.vent_rate;
            }
            *pressure = (*pressure + rate * dt).clamp(0.0, rig.supply_pressure);
        }
        let info = run.info(k);
        assert_close(
            &format!("step {k} {valves:?}: info p1 [Pa]"),
            info.pressure1,
            expected[0],
            1e-6,
        );
        assert_close(
            &format!("step {k} {valves:?}: info p2 [Pa]"),
            info.pressure2,
            expected[1],
            1e-6,
        );
    }
}

#[test]
fn info_angle_moves_toward_the_filled_muscle_and_omega_is_its_rate() {
    // Fill muscle 1 / vent muscle 2: theta > 0 (muscle 1 shortens, MODEL.md 2), and the
    // mean of omega over a step is the angle's change over that step.
    let run = run(
        quiet_config(Rig::default(), &[0.0], 30),
        0,
        &[FILL1_VENT2; 30],
    );
    let dt = 0.01;
    for k in 1..30 {
        let (before, after) = (run.info(k - 1), run.info(k));
        if after.theta >= stops(&Rig::default()).1 {
            break;
        }
        let mean_omega = 0.5 * (before.omega + after.omega);
        let rate = (after.theta - before.theta) / dt;
        assert!(
            (mean_omega - rate).abs() <= 0.05 * rate.abs() + 1e-3,
            "step {k}: mean info omega {mean_omega} rad/s, angle change rate {rate} rad/s"
        );
    }
    assert!(
        run.info(29).theta > 0.1,
        "filling muscle 1 must raise theta: {}",
        run.info(29).theta
    );
}

#[test]
fn episode_is_truncated_after_exactly_episode_steps() {
    let steps = 7;
    let run = run(
        quiet_config(asymmetric_rig(), &[0.1], steps),
        0,
        &[FILL1_VENT2; 7],
    );
    for (k, outcome) in run.outcomes.iter().enumerate() {
        let last = k + 1 == steps;
        assert_eq!(
            (outcome.truncated, outcome.terminated, outcome.reason),
            (
                last,
                false,
                if last {
                    EndReason::TimeLimit
                } else {
                    EndReason::None
                }
            ),
            "step {k} of {steps}: (truncated, terminated, reason)"
        );
    }
}

// ---------------------------------------------------------------------------------------
// Observation entries.

#[test]
fn angle_target_and_error_entries_are_measured_angle_next_target_and_their_difference_over_half_a_radian(
) {
    let targets = ramp_targets(12);
    let run = run(
        quiet_config(asymmetric_rig(), &targets, 10),
        0,
        &VALVE_SEQUENCE,
    );
    // After the reset the next target is targets[0]; after step k it is targets[k + 1].
    let observations = std::iter::once(&run.reset_observation).chain(&run.observations);
    for (k, observation) in observations.enumerate() {
        let theta = run.theta_after(k as isize - 1);
        let next = targets[k];
        let label = |entry: &str| format!("after {k} steps: {entry}");
        assert_entry(
            &label("angle"),
            observation,
            layout::ANGLE,
            theta / ANGLE_SCALE,
        );
        assert_entry(
            &label("target"),
            observation,
            layout::TARGET,
            next / ANGLE_SCALE,
        );
        assert_entry(
            &label("error"),
            observation,
            layout::ERROR,
            (next - theta) / ANGLE_SCALE,
        );
    }
}

/// The asymmetric rig holding angle 0 for `steps` steps, with the default sensor noise.
fn noisy_config(steps: usize) -> EnvConfig {
    EnvConfig {
        noise: Noise::default(),
        ..quiet_config(asymmetric_rig(), &[0.0], steps)
    }
}

#[test]
fn velocity_entry_is_the_documented_low_pass_of_measured_angle_differences() {
    // With sensor noise, so that the filter must run on the measured angles (recovered from
    // the angle entry; its f32 rounding gives at most ~3e-8 rad, 6e-6 rad/s in a difference).
    let config = noisy_config(40);
    let sequence: Vec<Valves> = (0..40)
        .map(|k| if k < 15 { FILL1_VENT2 } else { VENT1_FILL2 })
        .collect();
    let run = run(config, 3, &sequence);
    let dt = 0.01;
    assert_entry(
        "velocity after the reset",
        &run.reset_observation,
        layout::VELOCITY,
        0.0,
    );
    let mut previous = f64::from(run.reset_observation[layout::ANGLE]) * ANGLE_SCALE;
    let mut velocity = 0.0;
    let mut largest: f64 = 0.0;
    for (k, observation) in run.observations.iter().enumerate() {
        let measured = f64::from(observation[layout::ANGLE]) * ANGLE_SCALE;
        velocity += VELOCITY_SMOOTHING * ((measured - previous) / dt - velocity);
        previous = measured;
        largest = largest.max(velocity.abs());
        let entry = f64::from(observation[layout::VELOCITY]);
        assert_close(
            &format!("step {k}: velocity entry (v / 5 rad/s)"),
            entry,
            velocity / VELOCITY_SCALE,
            1e-5,
        );
    }
    assert!(
        largest > 1.0,
        "the arm should move (largest estimate {largest} rad/s)"
    );
}

#[test]
fn pressure_entries_are_each_muscles_measured_pressure_not_the_truth() {
    // Noise on: entry = (true p_i + N(0, 2 kPa)) / 500 kPa. The muscles are driven ~250 kPa
    // apart, so a swapped or shared entry is off by far more than the noise.
    let config = noisy_config(200);
    let sequence: Vec<Valves> = (0..200)
        .map(|k| {
            if (k / 40) % 2 == 0 {
                FILL1
            } else {
                VENT1_FILL2
            }
        })
        .collect();
    let run = run(config, 5, &sequence);
    for (index, name) in [(layout::PRESSURE1, "p1"), (layout::PRESSURE2, "p2")] {
        let residuals: Vec<f64> = run
            .observations
            .iter()
            .zip(&run.outcomes)
            .map(|(observation, outcome)| {
                let truth = if index == layout::PRESSURE1 {
                    outcome.info.pressure1
                } else {
                    outcome.info.pressure2
                };
                f64::from(observation[index]) * PRESSURE_SCALE - truth
            })
            .collect();
        let mean = residuals.iter().sum::<f64>() / residuals.len() as f64;
        let deviation = (residuals.iter().map(|r| (r - mean).powi(2)).sum::<f64>()
            / (residuals.len() - 1) as f64)
            .sqrt();
        let largest = residuals.iter().fold(0.0f64, |m, r| m.max(r.abs()));
        // 200 draws: the sample deviation is within +-20 % of 2 kPa and the mean within
        // 0.5 kPa (3.5 standard errors) with overwhelming probability; the seed is fixed.
        assert!(
            (1.6e3..=2.4e3).contains(&deviation) && mean.abs() < 0.5e3 && largest < 10e3,
            "{name} entry minus the true {name}: mean {mean} Pa, deviation {deviation} Pa, largest {largest} Pa; expected the sensor noise (0, 2000 Pa)"
        );
    }
}

#[test]
fn pressure_entries_equal_the_true_pressures_over_500_kpa_without_noise() {
    let run = run(
        quiet_config(asymmetric_rig(), &[0.0], 10),
        0,
        &VALVE_SEQUENCE,
    );
    assert_entry(
        "p1 after reset",
        &run.reset_observation,
        layout::PRESSURE1,
        250e3 / PRESSURE_SCALE,
    );
    assert_entry(
        "p2 after reset",
        &run.reset_observation,
        layout::PRESSURE2,
        250e3 / PRESSURE_SCALE,
    );
    for (k, observation) in run.observations.iter().enumerate() {
        let info = run.info(k);
        assert_entry(
            &format!("step {k}: p1"),
            observation,
            layout::PRESSURE1,
            info.pressure1 / PRESSURE_SCALE,
        );
        assert_entry(
            &format!("step {k}: p2"),
            observation,
            layout::PRESSURE2,
            info.pressure2 / PRESSURE_SCALE,
        );
    }
}

#[test]
fn valve_entries_are_the_valves_applied_in_the_last_step() {
    let run = run(
        quiet_config(asymmetric_rig(), &[0.0], 10),
        0,
        &VALVE_SEQUENCE,
    );
    for i in 0..4 {
        assert_entry(
            &format!("valve {i} after reset (closed)"),
            &run.reset_observation,
            layout::VALVES + i,
            0.0,
        );
    }
    for (k, observation) in run.observations.iter().enumerate() {
        for i in 0..4 {
            let open = if VALVE_SEQUENCE[k].0[i] { 1.0 } else { 0.0 };
            assert_entry(
                &format!("step {k} {:?}: valve {i}", VALVE_SEQUENCE[k]),
                observation,
                layout::VALVES + i,
                open,
            );
        }
    }
}

#[test]
fn preview_entries_are_the_targets_after_the_next_one_with_the_last_held() {
    let targets: Vec<f64> = (0..6).map(|k| 0.05 * k as f64 - 0.1).collect();
    let preview = 3;
    let config = EnvConfig {
        preview_steps: preview,
        ..quiet_config(asymmetric_rig(), &targets, 8)
    };
    assert_eq!(
        config.observation_size(),
        layout::PREVIEW + preview,
        "observation size"
    );
    let run = run(config, 0, &VALVE_SEQUENCE);
    // A target array's last value is held past its end.
    let target = |k: usize| targets[k.min(targets.len() - 1)];
    let observations = std::iter::once(&run.reset_observation).chain(&run.observations);
    for (k, observation) in observations.enumerate() {
        for j in 0..preview {
            assert_entry(
                &format!(
                    "after {k} steps: preview {j} (target of step {})",
                    k + 1 + j
                ),
                observation,
                layout::PREVIEW + j,
                target(k + 1 + j) / ANGLE_SCALE,
            );
        }
    }
}

/// docs/CORE_API.md "Observation": each entry's name, index, unit and scale, and its bounds
/// (`low`, `high`, "widened by one float32 step"): the potentiometer reads within +-pi, the
/// targets are validated to +-pi, the pressure sensors read within [-100 kPa, 2.1 MPa], so the
/// angle and targets lie in +-2pi, the error in +-4pi, the velocity in +-(2 pi / control_dt)
/// / 5, the pressures in [-0.2, 4.2], the valves in [0, 1], the error integral in
/// +-2 pi control_dt / (1 - exp(-control_dt / T)) / 0.5. A control period other than the
/// default and a short integral time, so that a bound computed from the wrong quantity shows.
#[test]
fn observation_layout_has_the_documented_names_scales_and_bounds() {
    let control_dt = 0.02;
    let integral_seconds = 0.5;
    let preview = 2;
    let config = EnvConfig {
        control_dt,
        preview_steps: preview,
        error_integral_seconds: integral_seconds,
        ..EnvConfig::default()
    };
    config.validate().expect("a valid configuration");
    // Widened by one float32 step: the next f32 above the bound's magnitude.
    let symmetric = |limit: f64| {
        let high = (limit as f32).next_up();
        (-high, high)
    };
    let angle = symmetric(2.0 * PI);
    let valve = (0.0, 1.0);
    let integral_limit = 2.0 * PI * control_dt / (1.0 - (-control_dt / integral_seconds).exp());
    // (name, unit, scale, (low, high)), in index order.
    let expected = [
        ("measured_angle", "rad", ANGLE_SCALE, angle),
        ("target", "rad", ANGLE_SCALE, angle),
        ("error", "rad", ANGLE_SCALE, symmetric(4.0 * PI)),
        (
            "velocity",
            "rad/s",
            VELOCITY_SCALE,
            symmetric(2.0 * PI / control_dt / VELOCITY_SCALE),
        ),
        (
            "measured_pressure1",
            "Pa",
            PRESSURE_SCALE,
            ((-0.2f32).next_down(), 4.2f32.next_up()),
        ),
        (
            "measured_pressure2",
            "Pa",
            PRESSURE_SCALE,
            ((-0.2f32).next_down(), 4.2f32.next_up()),
        ),
        ("inlet1", "-", 1.0, valve),
        ("exhaust1", "-", 1.0, valve),
        ("inlet2", "-", 1.0, valve),
        ("exhaust2", "-", 1.0, valve),
        ("preview_1", "rad", ANGLE_SCALE, angle),
        ("preview_2", "rad", ANGLE_SCALE, angle),
        (
            "error_integral",
            "rad s",
            0.5,
            symmetric(integral_limit / 0.5),
        ),
    ];
    let entries = exported_layout(&config);
    let names: Vec<&str> = entries.iter().map(|entry| entry.name.as_str()).collect();
    assert_eq!(
        entries.len(),
        expected.len(),
        "layout length (measured entries {names:?})"
    );
    assert_eq!(
        entries.len(),
        config.observation_size(),
        "layout length against observation_size"
    );
    for (index, (entry, &(name, unit, scale, bounds))) in entries.iter().zip(&expected).enumerate()
    {
        assert_eq!(
            (
                entry.name.as_str(),
                entry.index,
                entry.unit,
                entry.scale,
                (entry.low, entry.high)
            ),
            (name, index, unit, scale, bounds),
            "entry {index}, (name, index, unit, scale, (low, high)): measured, then expected"
        );
    }
}

/// docs/CORE_API.md "Observation": with `error_integral_seconds` = T > 0 the last entry is
/// I / 0.5 rad s, with I <- I exp(-control_dt / T) + control_dt (target - measured angle) each
/// step from I = 0 at the reset; the target is the step's own (info `target`), the measured
/// angle the one this step's observation shows. Noise on, so that an integral of the true
/// angle is off by ~3e-5 rad s a step (angle noise 3 mrad x 10 ms), and changing targets, so
/// that the next step's target is off by 1.3e-4 rad s; the angle entry's f32 rounding gives
/// ~1e-9. A short T (50 ms) so that the leak matters within the run.
#[test]
fn error_integral_entry_is_the_documented_leaky_integral_of_target_minus_measured_angle() {
    let steps = 30;
    let targets = ramp_targets(steps + 2);
    let integral_seconds = 0.05;
    let preview = 2;
    let config = EnvConfig {
        noise: Noise::default(),
        preview_steps: preview,
        error_integral_seconds: integral_seconds,
        ..quiet_config(asymmetric_rig(), &targets, steps)
    };
    let entry = layout::PREVIEW + preview;
    assert_eq!(config.observation_size(), entry + 1, "observation size");
    let sequence: Vec<Valves> = (0..steps)
        .map(|k| if k < 12 { FILL1_VENT2 } else { VENT1_FILL2 })
        .collect();
    let run = run(config, 7, &sequence);
    let dt = 0.01;
    let decay = (-dt / integral_seconds).exp();
    assert_entry(
        "error integral after the reset",
        &run.reset_observation,
        entry,
        0.0,
    );
    let mut integral = 0.0;
    let mut largest: f64 = 0.0;
    for (k, observation) in run.observations.iter().enumerate() {
        let measured = f64::from(observation[layout::ANGLE]) * ANGLE_SCALE;
        integral = integral * decay + dt * (run.info(k).target - measured);
        largest = largest.max(integral.abs());
        assert_close(
            &format!("step {k}: error integral entry (I / 0.5 rad s)"),
            f64::from(observation[entry]),
            integral / 0.5,
            1e-7,
        );
    }
    assert!(
        largest > 1e-3,
        "the integral should grow (largest {largest} rad s)"
    );
}

/// docs/CORE_API.md "Observation": with `average_seconds` = [T1, T2, ...] the observation ends
/// with one block per time constant of the averages of the measured angle, error, velocity,
/// both pressures and the four valve states, in that order; each starts the episode at its
/// entry's value and moves each step by w = 1 - exp(-control_dt / T) of the way to the entry's
/// new value. Recomputed here from the observation's own entries (rounded to f32, so the
/// recursion is off by ~1e-7 per step; 1e-6 covers it). Noise on, targets changing and valves
/// switching, so that every averaged entry moves; a short and a long T, so that a weight of
/// exp(-control_dt / T) in place of 1 - exp(...), or the blocks swapped, shows.
#[test]
fn average_entries_are_the_documented_moving_averages_of_the_measured_entries() {
    let steps = 40;
    let targets = ramp_targets(steps + 2);
    let times = [0.03, 1.0];
    let config = EnvConfig {
        noise: Noise::default(),
        preview_steps: 1,
        error_integral_seconds: 2.0,
        average_seconds: times.to_vec(),
        ..quiet_config(asymmetric_rig(), &targets, steps)
    };
    let averaged = [
        layout::ANGLE,
        layout::ERROR,
        layout::VELOCITY,
        layout::PRESSURE1,
        layout::PRESSURE2,
        layout::VALVES,
        layout::VALVES + 1,
        layout::VALVES + 2,
        layout::VALVES + 3,
    ];
    let start = layout::PREVIEW + 1 + 1; // after one preview entry and the error integral
    assert_eq!(
        config.observation_size(),
        start + times.len() * averaged.len(),
        "observation size"
    );
    let sequence: Vec<Valves> = (0..steps)
        .map(|k| match k % 10 {
            0..=4 => FILL1_VENT2,
            5..=7 => VENT1_FILL2,
            _ => Valves([false; 4]),
        })
        .collect();
    let run = run(config, 11, &sequence);
    let entry = |observation: &[f32], index: usize| f64::from(observation[index]);
    let mut expected: Vec<f64> = times
        .iter()
        .flat_map(|_| {
            averaged
                .iter()
                .map(|&index| entry(&run.reset_observation, index))
        })
        .collect();
    let mut observations = vec![&run.reset_observation];
    observations.extend(run.observations.iter());
    let mut largest_gap: f64 = 0.0;
    for (k, observation) in observations.iter().enumerate() {
        for (t, seconds) in times.iter().enumerate() {
            let weight = 1.0 - (-0.01 / seconds).exp();
            for (j, &index) in averaged.iter().enumerate() {
                let slot = t * averaged.len() + j;
                if k > 0 {
                    expected[slot] += weight * (entry(observation, index) - expected[slot]);
                }
                assert_close(
                    &format!("step {k}: average of entry {index} with T = {seconds} s"),
                    entry(observation, start + slot),
                    expected[slot],
                    1e-6,
                );
                largest_gap = largest_gap.max((expected[slot] - entry(observation, index)).abs());
            }
        }
    }
    assert!(
        largest_gap > 0.1,
        "the averages should lag their entries (largest gap {largest_gap})"
    );
}

/// The averages restart at each reset from the new episode's first entries (no memory of the
/// previous episode).
#[test]
fn average_entries_restart_at_a_reset_from_the_first_observation() {
    let config = EnvConfig {
        average_seconds: vec![0.5],
        ..EnvConfig::default()
    };
    let size = config.observation_size();
    let start = size - 9;
    let mut env = Env::new(Arc::new(config)).expect("a valid configuration");
    let mut observation = vec![0.0f32; size];
    for seed in [3, 4] {
        env.reset(Some(seed), &mut observation).expect("resets");
        for (j, index) in [0, 2, 3, 4, 5, 6, 7, 8, 9].into_iter().enumerate() {
            assert_eq!(
                observation[start + j],
                observation[index],
                "seed {seed}: average {j} at the reset against entry {index}"
            );
        }
        for _ in 0..50 {
            env.step(FILL1_VENT2, &mut observation).expect("steps");
        }
        assert_ne!(
            observation[start], observation[0],
            "the angle's average lags it"
        );
    }
}

/// The response entries (`observe_response`) as the env's docstring defines them, recomputed
/// from the observation's own measured pressures and valve entries: for each muscle, a step
/// counts towards its fill (vent) estimate when its inlet (exhaust) alone was open in that step
/// and in the one before, and the pressure read before it lay below 0.9 (above 0.1) times the
/// supply; the first counted step sets the estimate to the step's rate, later ones move it 0.2
/// of the way; before any, the estimates are +1 (fill) and -1 (vent), and the scale is 1e6 Pa/s.
fn expected_responses(run: &Run, supply_pressure: f64) -> Vec<[f64; 4]> {
    let pressure = |observation: &[f32], muscle: usize| {
        f64::from(observation[layout::PRESSURE1 + muscle]) * PRESSURE_SCALE
    };
    let open = |observation: &[f32], valve: usize| observation[layout::VALVES + valve] == 1.0;
    let mut estimates = [1.0, -1.0, 1.0, -1.0];
    let mut counted = [false; 4];
    let mut expected = vec![estimates];
    let mut before = &run.reset_observation;
    for observation in &run.observations {
        for muscle in 0..2 {
            let (inlet, exhaust) = (
                open(observation, 2 * muscle),
                open(observation, 2 * muscle + 1),
            );
            let held = inlet == open(before, 2 * muscle) && exhaust == open(before, 2 * muscle + 1);
            let previous = pressure(before, muscle);
            let slot = if inlet && !exhaust && previous < 0.9 * supply_pressure {
                2 * muscle
            } else if exhaust && !inlet && previous > 0.1 * supply_pressure {
                2 * muscle + 1
            } else {
                continue;
            };
            if held {
                let rate = (pressure(observation, muscle) - previous) / 0.01 / 1e6;
                estimates[slot] = if counted[slot] {
                    estimates[slot] + 0.2 * (rate - estimates[slot])
                } else {
                    rate
                };
                counted[slot] = true;
            }
        }
        expected.push(estimates);
        before = observation;
    }
    expected
}

/// The response entries of every observation of `run` (the reset's first), which close the
/// observation.
fn response_entries(run: &Run) -> Vec<[f64; 4]> {
    std::iter::once(&run.reset_observation)
        .chain(run.observations.iter())
        .map(|observation| {
            let start = observation.len() - 4;
            std::array::from_fn(|k| f64::from(observation[start + k]))
        })
        .collect()
}

#[test]
fn response_entries_are_the_documented_running_estimates_of_measured_pressure_rates() {
    // Orifice valves and sensor noise, so that the rates vary with the pressure and from step to
    // step; a sequence that holds, switches, opens both valves of a muscle and shuts both, and
    // runs each muscle into both ends of the window.
    let steps = 160;
    let rig = asymmetric_rig();
    let config = EnvConfig {
        valve_model: ValveModel::Orifice,
        noise: Noise::default(),
        observe_response: true,
        ..quiet_config(rig, &[0.0], steps)
    };
    assert_eq!(
        config.observation_size(),
        layout::PREVIEW + 4,
        "observation size"
    );
    let both1_shut2 = Valves([true, true, false, false]);
    let sequence: Vec<Valves> = (0..steps)
        .map(|k| match k % 80 {
            0..=29 => FILL1_VENT2,
            30..=32 => both1_shut2,
            33..=34 => Valves([false; 4]),
            35..=69 => VENT1_FILL2,
            _ => FILL1_VENT2,
        })
        .collect();
    let run = run(config, 5, &sequence);
    let expected = expected_responses(&run, rig.supply_pressure);
    let measured = response_entries(&run);
    for (k, (measured, expected)) in measured.iter().zip(&expected).enumerate() {
        for slot in 0..4 {
            // The observation's pressures are f32: a rate from them differs by about 1e-6 of
            // the scale from the one the env computes from its f64 readings.
            assert_close(
                &format!("step {k}: response entry {slot}"),
                measured[slot],
                expected[slot],
                1e-4,
            );
        }
    }
    let last = expected.last().expect("steps");
    for slot in 0..4 {
        assert!(
            (last[slot] - [1.0, -1.0, 1.0, -1.0][slot]).abs() > 0.05,
            "estimate {slot} should have left the prior: {last:?}"
        );
    }
}

#[test]
fn response_entries_read_the_ramp_rates_and_keep_them_where_the_ramp_clamps() {
    let rig = Rig {
        fill_rate: 0.8e6,
        vent_rate: 1.2e6,
        ..asymmetric_rig()
    };
    let steps = 100;
    let config = EnvConfig {
        observe_response: true,
        ..quiet_config(rig, &[0.0], steps)
    };
    let run = run(config, 3, &vec![FILL1_VENT2; steps]);
    let measured = response_entries(&run);
    // The first step switches from the resting valves, so it does not count: the prior stays.
    assert_eq!(measured[1], [1.0, -1.0, 1.0, -1.0]);
    for (k, entries) in measured.iter().enumerate().skip(2) {
        assert_close(&format!("step {k}: fill 1"), entries[0], 0.8, 1e-6);
        assert_close(&format!("step {k}: vent 2"), entries[3], -1.2, 1e-6);
        assert_eq!(
            (entries[1], entries[2]),
            (-1.0, 1.0),
            "step {k}: unused valves"
        );
    }
    // By the end muscle 1 sits at the supply and muscle 2 at the room, where the rate is 0.
    let info = run.info(steps - 1);
    assert_close(
        "pressure 1 at the end",
        info.pressure1,
        rig.supply_pressure,
        1.0,
    );
    assert_close("pressure 2 at the end", info.pressure2, 0.0, 1.0);
}

// ---------------------------------------------------------------------------------------
// Air from first principles (MODEL.md 3): standard litres = drawn mass / rho0 * 1000.

/// Ramp model, MODEL.md 3a: the mass drawn by muscle i is V_i(L_i) dP_i / (R T) summed over
/// the RK4 sub-steps while its inlet is open and its pressure rises (V: the braid volume,
/// without the orifice model's dead volume; T: the rig's temperature). With
/// `control_dt = substep = 1 ms` each step is one sub-step, so the angle at both ends of
/// every sub-step is in `info`; V is taken as the mean of its ends (trapezoid). Its
/// difference from V at any other point of the sub-step is (1/8) |V''| (Rp dtheta)^2 /
/// V ~ 1e-6 relative at the fastest motion here (dtheta ~ 5e-3 rad per ms); the sums agree
/// to 1.4e-7 (measured), so the bound is 2e-6.
#[test]
fn ramp_air_of_each_muscle_is_its_volume_times_its_pressure_rise_over_r_t() {
    let rig = asymmetric_rig();
    let millisecond = 0.001;
    // Fill muscle 1 to the supply and past it (held at the supply: no more air), vent it,
    // then fill muscle 2 alone, then both inlets with muscle 1 venting too (no rise: no air).
    let phases: [(Valves, usize); 4] = [
        (FILL1, 300),
        (VENT1, 100),
        (FILL2, 300),
        (Valves([true, true, false, false]), 50),
    ];
    let sequence: Vec<Valves> = phases
        .iter()
        .flat_map(|&(valves, count)| std::iter::repeat_n(valves, count))
        .collect();
    let config = EnvConfig {
        control_dt: millisecond,
        substep: millisecond,
        ..quiet_config(rig, &[0.0], sequence.len())
    };
    let run = run(config, 0, &sequence);
    let mass_per_volume_pascal = 1.0 / (R_AIR * rig.temperature);
    let mut start = 0;
    for (valves, count) in phases {
        let (mut expected, mut reported) = (0.0, 0.0);
        for k in start..start + count {
            let before = if k == 0 {
                &run.reset_info
            } else {
                run.info(k - 1)
            };
            let after = run.info(k);
            let (l1_before, l2_before) = lengths(&rig, before.theta);
            let (l1_after, l2_after) = lengths(&rig, after.theta);
            let mut mass = 0.0;
            if valves.0[0] && after.pressure1 > before.pressure1 {
                let mean_volume =
                    0.5 * (volume(&rig.muscle1, l1_before) + volume(&rig.muscle1, l1_after));
                mass += mean_volume * (after.pressure1 - before.pressure1) * mass_per_volume_pascal;
            }
            if valves.0[2] && after.pressure2 > before.pressure2 {
                let mean_volume =
                    0.5 * (volume(&rig.muscle2, l2_before) + volume(&rig.muscle2, l2_after));
                mass += mean_volume * (after.pressure2 - before.pressure2) * mass_per_volume_pascal;
            }
            expected += standard_litres(mass);
            reported += after.air_used - before.air_used;
        }
        let tolerance = 2e-6 * expected + 1e-15;
        assert_close(
            &format!("{valves:?} for {count} ms: standard litres drawn"),
            reported,
            expected,
            tolerance,
        );
        if valves == FILL1 || valves == FILL2 {
            assert!(
                expected > 1e-3,
                "{valves:?}: filling a muscle draws air ({expected})"
            );
        }
        start += count;
    }
}

/// The same law at the default control period (10 sub-steps of 1 ms per step), with V the
/// mean of its values at the ends of each 10 ms step: V changes by up to ~2 % over a step,
/// and the trapezoid over 10 ms instead of 1 ms differs by 3.6e-5 (measured); bound 3e-4.
#[test]
fn ramp_air_at_the_default_control_period_is_volume_times_pressure_rise_over_r_t() {
    let rig = asymmetric_rig();
    for (muscle, valves) in [(0, FILL1), (1, FILL2)] {
        let run = run(quiet_config(rig, &[0.0], 30), 0, &[valves; 30]);
        let geometry = if muscle == 0 {
            &rig.muscle1
        } else {
            &rig.muscle2
        };
        let mut expected = 0.0;
        for k in 0..30 {
            let before = if k == 0 {
                &run.reset_info
            } else {
                run.info(k - 1)
            };
            let after = run.info(k);
            let pick = |info: &StepInfo| {
                let (l1, l2) = lengths(&rig, info.theta);
                if muscle == 0 {
                    (l1, info.pressure1)
                } else {
                    (l2, info.pressure2)
                }
            };
            let ((l_before, p_before), (l_after, p_after)) = (pick(before), pick(after));
            let mean_volume = 0.5 * (volume(geometry, l_before) + volume(geometry, l_after));
            expected += standard_litres(
                mean_volume * (p_after - p_before).max(0.0) / (R_AIR * rig.temperature),
            );
        }
        assert_close(
            &format!(
                "muscle {} filled for 0.3 s: air_used [standard litres]",
                muscle + 1
            ),
            run.info(29).air_used,
            expected,
            3e-4 * expected,
        );
    }
}

/// Orifice model, MODEL.md 3b, with kappa = 1 (isothermal): the chamber law
/// dP/dt = (R T / V)(mdot_in - mdot_out) - (P / V) dV/dt is d(P V)/dt = R T (mdot_in -
/// mdot_out), so the air drawn through an inlet, with the exhaust closed, equals the gain of
/// the chamber's mass P_abs (V(L) + dead volume) / (R T). The RK4 error of that invariant at
/// a 0.5 ms sub-step is far below the 1e-9 relative tolerance (measured 2e-13); the pressures
/// stay below the supply and the angle inside the stops, where clamps would break it.
#[test]
fn orifice_air_of_each_muscle_equals_the_mass_gain_of_its_chamber() {
    let rig = Rig {
        polytropic_index: 1.0,
        dead_volume: 7e-6,
        ..asymmetric_rig()
    };
    let (theta_min, theta_max) = stops(&rig);
    let chamber_mass = |muscle: usize, info: &StepInfo| {
        let (l1, l2) = lengths(&rig, info.theta);
        let (geometry, length, pressure) = if muscle == 0 {
            (&rig.muscle1, l1, info.pressure1)
        } else {
            (&rig.muscle2, l2, info.pressure2)
        };
        (pressure + rig.atmosphere) * (volume(geometry, length) + rig.dead_volume)
            / (R_AIR * rig.temperature)
    };
    for (muscle, valves) in [(0, FILL1), (1, FILL2)] {
        let steps = 25;
        let config = EnvConfig {
            valve_model: ValveModel::Orifice,
            substep: 0.0005,
            ..quiet_config(rig, &[0.0], steps)
        };
        let run = run(config, 0, &vec![valves; steps]);
        let last = run.info(steps - 1);
        let gain =
            standard_litres(chamber_mass(muscle, last) - chamber_mass(muscle, &run.reset_info));
        assert_close(
            &format!(
                "muscle {} filled through the orifice: air_used [standard litres]",
                muscle + 1
            ),
            last.air_used,
            gain,
            1e-9 * gain,
        );
        // The closed muscle keeps its mass while its volume changes with the angle.
        let other = 1 - muscle;
        let (before, after) = (
            chamber_mass(other, &run.reset_info),
            chamber_mass(other, last),
        );
        assert_close(
            &format!("muscle {} (closed): chamber mass [kg]", other + 1),
            after,
            before,
            1e-9 * before,
        );
        // The conditions of the invariant (checked after it, so that a broken chamber law
        // fails on the invariant's message first).
        for k in 0..steps {
            let info = run.info(k);
            assert!(
                info.theta > theta_min && info.theta < theta_max,
                "step {k}: theta {} reached a stop; the invariant needs free motion",
                info.theta
            );
            assert!(
                info.pressure1 < rig.supply_pressure && info.pressure2 < rig.supply_pressure,
                "step {k}: a pressure reached the supply"
            );
        }
        assert!(
            (last.theta - run.reset_info.theta).abs() > 0.01,
            "the arm should move while muscle {} fills (theta {})",
            muscle + 1,
            last.theta
        );
    }
}

// ---------------------------------------------------------------------------------------
// Validation per muscle (MODEL.md 2): every length over [theta_min, theta_max] in
// (b / sqrt(3), L0]. Muscle 1 is shortest at theta_max, muscle 2 at theta_min:
// L1_min = L0_1 (1 - e0) - e0 L0_2 and L2_min = L0_2 (1 - e0) - e0 L0_1.

fn message_of(rig: &Rig) -> String {
    match rig.geometry() {
        Ok(_) => panic!("rig accepted, but it must be rejected: {rig:?}"),
        Err(error) => error.to_string(),
    }
}

fn with_braid_angle(degrees: f64) -> Muscle {
    Muscle {
        rest_braid_angle: degrees.to_radians(),
        ..Muscle::default()
    }
}

#[test]
fn a_rig_where_only_one_muscle_passes_the_braid_limit_is_rejected_naming_that_muscle() {
    // Equal lengths, e0 = 0.08: each muscle's shortest length is 0.84 L0. At a 50 degree rest
    // braid angle b / sqrt(3) = L0 / (cos 50 sqrt 3) = 0.898 L0 > 0.84 L0: past the limit.
    // At 20 degrees it is 0.614 L0: fine.
    for (name, other, rig) in [
        (
            "muscle1",
            "muscle2",
            Rig {
                muscle1: with_braid_angle(50.0),
                muscle2: with_braid_angle(20.0),
                ..Rig::default()
            },
        ),
        (
            "muscle2",
            "muscle1",
            Rig {
                muscle1: with_braid_angle(20.0),
                muscle2: with_braid_angle(50.0),
                ..Rig::default()
            },
        ),
    ] {
        let message = message_of(&rig);
        assert!(
            message.contains(name) && !message.contains(other) && message.contains("b/sqrt(3)"),
            "only {name} passes the braid limit: the error {message:?} must name {name} (not {other}) and b/sqrt(3)"
        );
    }
}

#[test]
fn the_braid_limit_of_each_muscle_is_checked_at_its_own_stop() {
    // Critical precontraction where muscle i just reaches b_i / sqrt(3) at its stop:
    // e1* = (L0_1 - b1/sqrt 3) / (L0_1 + L0_2), e2* = (L0_2 - b2/sqrt 3) / (L0_1 + L0_2).
    // Each rig is built so that the named muscle binds first (the other has room to spare).
    let short_steep = Muscle {
        rest_length: 0.12,
        ..with_braid_angle(40.0)
    };
    let long_shallow = Muscle {
        rest_length: 0.2,
        ..with_braid_angle(20.0)
    };
    for (name, rig) in [
        (
            "muscle1",
            Rig {
                muscle1: short_steep,
                muscle2: long_shallow,
                pulley_radius: 0.017,
                ..Rig::default()
            },
        ),
        (
            "muscle2",
            Rig {
                muscle1: long_shallow,
                muscle2: short_steep,
                pulley_radius: 0.023,
                ..Rig::default()
            },
        ),
    ] {
        let (binding, free) = if name == "muscle1" {
            (&rig.muscle1, &rig.muscle2)
        } else {
            (&rig.muscle2, &rig.muscle1)
        };
        let total = rig.muscle1.rest_length + rig.muscle2.rest_length;
        let critical = |m: &Muscle| (m.rest_length - braid_length(m) / 3f64.sqrt()) / total;
        let e_star = critical(binding);
        assert!(
            e_star < critical(free),
            "the test rig must make {name} bind first"
        );
        let inside = Rig {
            precontraction: e_star * (1.0 - 1e-6),
            ..rig
        };
        assert!(
            inside.geometry().is_ok(),
            "{name}: precontraction {} just inside the critical {e_star} must be accepted: {:?}",
            inside.precontraction,
            inside.geometry().err()
        );
        let outside = Rig {
            precontraction: e_star * (1.0 + 1e-6),
            ..rig
        };
        let message = message_of(&outside);
        assert!(
            message.contains(name),
            "{name}: precontraction {} just past the critical {e_star}: the error {message:?} must name {name}",
            outside.precontraction
        );
    }
}

/// Makes one field of a valid muscle invalid.
type Spoil = fn(&mut Muscle);

#[test]
fn every_field_of_either_muscle_is_validated() {
    let cases: [(&str, Spoil); 12] = [
        ("rest_length", |m| m.rest_length = 0.0),
        ("rest_length", |m| m.rest_length = f64::INFINITY),
        ("rest_radius", |m| m.rest_radius = -0.005),
        ("rest_radius", |m| m.rest_radius = f64::NAN),
        ("wall_thickness", |m| m.wall_thickness = 0.0),
        ("wall_thickness", |m| m.wall_thickness = m.rest_radius),
        ("rest_braid_angle", |m| m.rest_braid_angle = 0.0),
        ("rest_braid_angle", |m| {
            m.rest_braid_angle = 2.0_f64.sqrt().atan()
        }),
        ("bladder_modulus", |m| m.bladder_modulus = 0.0),
        ("bladder_modulus", |m| m.bladder_modulus = f64::NAN),
        ("rest_braid_angle", |m| m.rest_braid_angle = f64::NAN),
        ("wall_thickness", |m| m.wall_thickness = -1e-4),
    ];
    for muscle_name in ["muscle1", "muscle2"] {
        for (field, spoil) in cases {
            let mut muscle = Muscle::default();
            spoil(&mut muscle);
            let rig = if muscle_name == "muscle1" {
                Rig {
                    muscle1: muscle,
                    ..Rig::default()
                }
            } else {
                Rig {
                    muscle2: muscle,
                    ..Rig::default()
                }
            };
            let message = message_of(&rig);
            let named = format!("Rig.{muscle_name}.{field}");
            assert!(
                message.contains(&named),
                "{named} = {muscle:?}: the error {message:?} must name {named}"
            );
        }
    }
}

// ---------------------------------------------------------------------------------------
// The PID (MODEL.md 6): u = kp e + ki integral(e) + kd de/dt with e = target - measured
// angle; at a constant target de/dt = -(measured angle rate).

#[test]
fn pid_derivative_term_is_kd_times_the_rate_of_the_error() {
    let settings = PidSettings {
        control_dt: 0.01,
        modulation: Modulation::SigmaDelta,
        derivative_filter: 0.0,
        integral_limit: 1.0,
        dead_band: 0.0,
    };
    // Only the derivative gains: kd_a = 0.4, kd_b = 0.25.
    let gains = [0.0, 0.0, 0.4, 0.0, 0.0, 0.25];
    let mut memory = PidMemory::default();
    memory.act(&gains, &settings, 0.0, 0.1);
    // The measured angle rises by 0.005 rad in 0.01 s: de/dt = -0.5 rad/s, so
    // uA = 0.4 x -0.5 = -0.2 and uB = 0.25 x -0.5 = -0.125; mixing
    // U = [clip(uA), clip(-uB), clip(-uA), clip(uB)] = [0, 0.125, 0.2, 0].
    memory.act(&gains, &settings, 0.005, 0.1);
    let expected = [0.0, 0.125, 0.2, 0.0];
    for (j, (measured, expected)) in memory.duties.iter().zip(expected).enumerate() {
        assert_close(
            &format!("duty U{} with a rising angle", j + 1),
            *measured,
            expected,
            1e-12,
        );
    }
}

// ---------------------------------------------------------------------------------------
// What the bindings read from the core: documented defaults, names and accessors.

#[test]
fn default_reward_weights_are_the_documented_ones() {
    // README: -|target - theta| / theta_max - 0.002 x valve switches - 0.5 x standard litres.
    assert_eq!(
        RewardWeights::default(),
        weights(1.0, 0.002, 0.5),
        "default reward weights"
    );
}

#[test]
fn reward_weights_from_settings_set_the_named_weight_and_reject_bad_ones() {
    // The weights come from the env's settings (serde), validated like every setting.
    let parse = |json: &str| -> Result<RewardWeights, String> {
        let weights: RewardWeights = serde_json::from_str(json).map_err(|e| e.to_string())?;
        weights.validate().map_err(|e| e.to_string())?;
        Ok(weights)
    };
    assert_eq!(
        parse(r#"{"air": 4.0, "tracking": 2.0, "switch": 3.0}"#),
        Ok(weights(2.0, 3.0, 4.0)),
        "each key sets its own weight"
    );
    assert_eq!(
        parse(r#"{"switch": 0.25}"#),
        Ok(weights(1.0, 0.25, 0.5)),
        "unnamed weights keep their defaults"
    );
    for (bad, named) in [
        (r#"{"speed": 1.0}"#, "speed"),
        (r#"{"air": -1.0}"#, "reward_weights.air"),
        (r#"{"tracking": 1e300}"#, "reward_weights.tracking"),
    ] {
        let message = parse(bad).expect_err("must be rejected");
        assert!(
            message.contains(named),
            "{bad}: the error {message:?} must name {named}"
        );
    }
}

#[test]
fn episode_end_reasons_have_the_documented_names() {
    // README: every episode end carries "time_limit" or "numerical_error".
    assert_eq!(EndReason::None.name(), None);
    assert_eq!(EndReason::TimeLimit.name(), Some("time_limit"));
    assert_eq!(EndReason::NumericalError.name(), Some("numerical_error"));
}

#[test]
fn an_episode_of_zero_steps_is_rejected() {
    let config = EnvConfig {
        episode_seconds: 0.0,
        ..EnvConfig::default()
    };
    let message = Env::new(Arc::new(config))
        .expect_err("must be rejected")
        .to_string();
    assert!(
        message.contains("episode_seconds"),
        "the error {message:?} must name episode_seconds"
    );
}

#[test]
fn env_accessors_report_the_episode_position_targets_and_stop_angle() {
    let rig = asymmetric_rig();
    let targets = ramp_targets(12);
    let config = quiet_config(rig, &targets, 3);
    let mut env = Env::new(Arc::new(config)).expect("valid");
    assert_eq!(
        (env.config().episode_steps(), env.config().preview_steps),
        (3, 0),
        "config() is the env's configuration"
    );
    assert!(env.is_done(), "a new env has no episode running");
    assert!(
        env.targets().is_empty(),
        "no targets before the first reset"
    );
    let mut observation = vec![0.0f32; env.config().observation_size()];
    env.reset(Some(0), &mut observation).expect("resets");
    assert_eq!((env.step_index(), env.is_done()), (0, false), "after reset");
    assert_eq!(
        env.targets(),
        &targets[..3],
        "one target per step of the episode"
    );
    assert_close(
        "stop_angle [rad]",
        env.stop_angle(),
        stop_angle(&rig),
        1e-15,
    );
    for k in 1..=3 {
        env.step(FILL1, &mut observation).expect("step");
        assert_eq!(env.step_index(), k, "step_index after {k} steps");
    }
    assert!(env.is_done(), "the episode ended after episode_steps");
    assert!(
        env.step(FILL1, &mut observation).is_err(),
        "stepping an ended episode is an error"
    );
}

#[test]
fn a_non_finite_state_ends_the_episode_with_zero_reward_and_a_finite_observation() {
    let mut env = Env::new(Arc::new(quiet_config(asymmetric_rig(), &[0.1], 10))).expect("valid");
    let mut observation = vec![0.0f32; env.config().observation_size()];
    env.reset(Some(0), &mut observation).expect("resets");
    env.step(FILL1, &mut observation).expect("step");
    env.force_nonfinite();
    let outcome = env.step(FILL1, &mut observation).expect("step");
    assert_eq!(
        (outcome.terminated, outcome.truncated, outcome.reason),
        (true, false, EndReason::NumericalError),
        "(terminated, truncated, reason)"
    );
    assert_eq!(outcome.reward, 0.0, "reward of a numerical error");
    assert!(
        observation.iter().all(|x| x.is_finite()),
        "observation {observation:?} must be finite"
    );
    assert!(env.is_done(), "the episode ended");
}
