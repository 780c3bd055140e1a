//! The thesis's controllers: bang-bang decisions, signal mixing, and modulation that
//! delivers the commanded duty.

use mckibben_env::control::{mix, BangBang, Modulation, PidMemory, PidSettings};
use mckibben_env::physics::valve::Valves;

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
