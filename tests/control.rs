//! The thesis's controllers: bang-bang decisions, signal mixing, modulation that delivers
//! the commanded duty, and the setpoint preview read from the observation.

use mckibben_env::control::{mix, BangBang, Modulation, PidMemory, PidSettings, Preview};
use mckibben_env::physics::valve::Valves;
use mckibben_env::task::observation::{index, ANGLE_SCALE, OBSERVATION_BASE_SIZE};
use mckibben_env::Error;

fn settings(modulation: Modulation) -> PidSettings {
    PidSettings {
        control_dt: 0.01,
        modulation,
        derivative_filter: 0.0,
        integral_limit: 1.0,
        dead_band: 0.0,
    }
}

#[test]
fn bang_bang_fills_the_muscle_that_moves_toward_the_target_and_holds_in_the_band() {
    let controller = BangBang::new(0.02).unwrap();
    assert_eq!(controller.act(0.0, 0.1), Valves([true, false, false, true]));
    assert_eq!(
        controller.act(0.0, -0.1),
        Valves([false, true, true, false])
    );
    assert_eq!(controller.act(0.0, 0.01), Valves::default());
}

#[test]
fn signal_mixing_routes_each_pid_to_one_valve_of_each_pair() {
    assert_eq!(mix(0.4, 0.7), [0.4, 0.0, 0.0, 0.7]);
    assert_eq!(mix(-0.4, -0.7), [0.0, 0.7, 0.4, 0.0]);
    assert_eq!(
        mix(3.0, -2.0),
        [1.0, 1.0, 0.0, 0.0],
        "duties clip to [0, 1]"
    );
}

/// Drives a pure-proportional controller with a constant error and counts open steps.
fn open_fraction(modulation: Modulation, duty: f64, steps: usize) -> [f64; 4] {
    let gains = [duty / 0.1, 0.0, 0.0, duty / 0.1, 0.0, 0.0];
    let mut memory = PidMemory::default();
    let mut open = [0usize; 4];
    for _ in 0..steps {
        let valves = memory.act(&gains, &settings(modulation), 0.0, 0.1);
        for (count, is_open) in open.iter_mut().zip(valves.0) {
            *count += usize::from(is_open);
        }
    }
    open.map(|count| count as f64 / steps as f64)
}

#[test]
fn pwm_duty_over_whole_periods_equals_the_commanded_duty() {
    for (duty, period) in [(0.4, 5), (0.25, 8), (1.0, 5), (0.0, 4)] {
        let fractions = open_fraction(Modulation::Pwm { period }, duty, period as usize * 20);
        assert!(
            (fractions[0] - duty).abs() < 1e-12,
            "inlet 1 open {} of the time, commanded {duty} (period {period})",
            fractions[0]
        );
        assert!(
            (fractions[3] - duty).abs() < 1e-12,
            "exhaust 2 open {} of the time",
            fractions[3]
        );
        assert_eq!(
            fractions[1] + fractions[2],
            0.0,
            "the other valves stay shut"
        );
    }
}

#[test]
fn sigma_delta_average_duty_equals_the_commanded_duty() {
    for duty in [0.13, 0.5, 0.77] {
        let fractions = open_fraction(Modulation::SigmaDelta, duty, 1000);
        assert!(
            (fractions[0] - duty).abs() <= 1.0 / 1000.0 + 1e-12,
            "open fraction {} vs duty {duty}",
            fractions[0]
        );
    }
}

#[test]
fn integral_action_removes_a_constant_offset_and_anti_windup_bounds_it() {
    let gains = [0.0, 10.0, 0.0, 0.0, 10.0, 0.0];
    let mut memory = PidMemory::default();
    let settings = settings(Modulation::SigmaDelta);
    memory.act(&gains, &settings, 0.0, 0.05);
    let first = memory.duties[0];
    for _ in 0..10 {
        memory.act(&gains, &settings, 0.0, 0.05);
    }
    assert!(
        memory.duties[0] > first,
        "the integral grows with a persistent error"
    );
    for _ in 0..10_000 {
        memory.act(&gains, &settings, 0.0, 0.05);
    }
    // Saturated: the integral stops where the output reaches 1 (I = 0.1 rad s), not at the
    // 1 rad s limit, so reversing takes 0.1 / (0.05 * 0.01) = 200 steps rather than 2000.
    let mut steps_to_reverse = 0;
    while memory.duties[2] == 0.0 && steps_to_reverse < 1000 {
        memory.act(&gains, &settings, 0.0, -0.05);
        steps_to_reverse += 1;
    }
    assert!(
        (195..=205).contains(&steps_to_reverse),
        "anti-windup: {steps_to_reverse} steps to reverse"
    );
}

/// Observation rows as the env writes them for `targets` [rad] with `preview` preview
/// entries: row t holds targets[t] as the next step's target and targets[t + 1 + k] in
/// preview entry k; the measured angle is `angles[t]`.
fn observation_rows(angles: &[f64], targets: &[f64], preview: usize) -> Vec<Vec<f32>> {
    (0..angles.len())
        .map(|t| {
            let mut row = vec![0.0_f32; OBSERVATION_BASE_SIZE + preview];
            row[index::MEASURED_ANGLE] = (angles[t] / ANGLE_SCALE) as f32;
            row[index::TARGET] = (targets[t] / ANGLE_SCALE) as f32;
            for k in 0..preview {
                row[index::PREVIEW + k] = (targets[t + 1 + k] / ANGLE_SCALE) as f32;
            }
            row
        })
        .collect()
}

#[test]
fn a_preview_of_k_steps_is_the_pid_fed_the_target_k_steps_later() {
    let steps = 300;
    let preview = 12;
    // A staircase with levels of odd lengths and a ramp, so that shifts are visible.
    let targets: Vec<f64> = (0..steps + preview + 1)
        .map(|t| match t {
            0..=36 => 0.0,
            37..=110 => 0.31,
            111..=150 => -0.2 + 0.004 * (t - 111) as f64,
            _ => -0.42,
        })
        .collect();
    let angles: Vec<f64> = (0..steps).map(|t| 0.3 * (0.05 * t as f64).sin()).collect();
    let rows = observation_rows(&angles, &targets, preview);
    let gains = [1.3, 0.2, 0.1, 0.9, 0.01, 0.07];
    let settings = settings(Modulation::Pwm { period: 7 });
    for shift in [0, 1, 5, preview] {
        let mut previewing = PidMemory::default();
        let mut shifted = PidMemory::default();
        for t in 0..steps - shift {
            let seen = Preview::new(shift).expect("a valid preview").read(&rows[t]);
            // The target `shift` steps later is what row t + shift calls the next target.
            let later_target = rows[t + shift][index::TARGET] as f64 * ANGLE_SCALE;
            assert_eq!(
                seen.setpoint.to_bits(),
                later_target.to_bits(),
                "shift {shift}, step {t}"
            );
            let a = previewing.act(&gains, &settings, seen.measured_angle, seen.setpoint);
            let b = shifted.act(&gains, &settings, angles[t] as f32 as f64, later_target);
            assert_eq!(a, b, "valves differ at step {t} with shift {shift}");
            assert_eq!(previewing.duties, shifted.duties);
        }
    }
}

#[test]
fn a_preview_longer_than_the_observation_carries_is_an_error_naming_both() {
    let size = OBSERVATION_BASE_SIZE + 4;
    assert!(Preview::new(4)
        .expect("a valid preview")
        .check_fits(size)
        .is_ok());
    assert!(Preview::new(0)
        .expect("a valid preview")
        .check_fits(OBSERVATION_BASE_SIZE)
        .is_ok());
    let error = Preview::new(5)
        .expect("a valid preview")
        .check_fits(size)
        .unwrap_err();
    let message = error.to_string();
    assert!(matches!(error, Error::Parameter { .. }));
    assert!(
        message.contains("preview_steps = 5") && message.contains("4 of them preview"),
        "{message}"
    );
    let short = Preview::new(0)
        .expect("a valid preview")
        .check_fits(3)
        .unwrap_err()
        .to_string();
    assert!(short.contains("observation size = 3"), "{short}");
}

#[test]
fn the_setpoint_entry_is_the_target_without_a_preview_and_a_preview_entry_with_one() {
    assert_eq!(Preview::default().setpoint_index(), index::TARGET);
    assert_eq!(
        Preview::new(1).expect("a valid preview").setpoint_index(),
        index::PREVIEW
    );
    assert_eq!(
        Preview::new(10).expect("a valid preview").setpoint_index(),
        index::PREVIEW + 9
    );
}
