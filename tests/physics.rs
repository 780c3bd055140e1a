//! Laws and numbers of the plant (MODEL.md sections 1-2): check values, symmetry,
//! equilibrium, stops, energy, and RK4 convergence.

use mckibben_env::physics::muscle::{ForceModel, Muscle};
use mckibben_env::physics::plant::{advance_lanes, RigLanes, State, Stepping};
use mckibben_env::physics::rig::{Noise, Rig};
use mckibben_env::physics::simulator::Simulator;
use mckibben_env::physics::valve::{ValveModel, Valves};

const CLOSED: Valves = Valves([false; 4]);
/// Muscle 1's inlet and muscle 2's exhaust open: the arm turns towards muscle 1.
const FILL_1_VENT_2: Valves = Valves([true, false, false, true]);

mod common;
use common::{assert_relative, step_from_rest};

/// A noiseless simulator of `rig` at a 10 ms control step, reset: at rest, valves closed.
fn quiet_simulator(rig: &Rig, model: ValveModel, substep: f64) -> Simulator {
    let mut simulator =
        Simulator::new(rig, model, Noise::off(), 0.01, substep, Some(0)).expect("valid rig");
    simulator.reset(None);
    simulator
}

/// Holds `valves` for `steps` control steps.
fn hold(simulator: &mut Simulator, valves: Valves, steps: usize) {
    for _ in 0..steps {
        simulator.step(valves);
    }
}

/// The noiseless state of `rig` under the orifice model (0.5 ms sub-steps) after holding
/// `valves` for `steps` control steps from rest.
fn orifice_state_after(rig: &Rig, valves: Valves, steps: usize) -> State {
    let mut simulator = quiet_simulator(rig, ValveModel::Orifice, 0.0005);
    hold(&mut simulator, valves, steps);
    *simulator.state()
}

/// The simulator's air mass is still `air`, its mass before the valves stayed closed.
fn assert_no_air_drawn(simulator: &Simulator, air: f64) {
    assert_eq!(
        simulator.state().air_mass,
        air,
        "no air is drawn with the valves closed"
    );
}

#[test]
fn default_muscle_matches_model_check_values() {
    let geometry = Muscle::default().geometry();
    let l0 = 0.14;
    assert_relative("braid length b [m]", geometry.braid_length, 0.148985, 1e-4);
    assert_relative("turns n", geometry.turns, 1.62197, 1e-4);
    assert_relative(
        "bladder volume [mL]",
        geometry.bladder_volume * 1e6,
        10.996,
        1e-4,
    );
    assert_relative(
        "F(250 kPa, L0) [N]",
        geometry.thesis_force(250e3, l0),
        276.80,
        1e-4,
    );
    assert_relative(
        "F(250 kPa, 0.95 L0) [N]",
        geometry.thesis_force(250e3, 0.95 * l0),
        177.73,
        1e-4,
    );
    assert_relative(
        "F_ideal(250 kPa, 0.95 L0) [N]",
        geometry.ideal_force(250e3, 0.95 * l0),
        233.45,
        1e-4,
    );
    assert_relative(
        "F(0 Pa, 0.95 L0) [N]",
        geometry.thesis_force(0.0, 0.95 * l0),
        -55.72,
        1e-4,
    );
    assert_eq!(
        geometry.cord_force(ForceModel::Thesis, 0.0, 0.95 * l0),
        0.0,
        "a cord cannot push"
    );
}

/// The slack pressure (the observation's `observe_slack`) from MODEL.md's check values: at
/// 0.95 L0 the default muscle's tension is -55.72 N at 0 Pa and 177.73 N at 250 kPa, and linear
/// in the pressure between, so it crosses zero at 250 kPa x 55.72 / (55.72 + 177.73).
#[test]
fn slack_pressure_is_where_the_tension_crosses_zero() {
    let joint = Rig::default().geometry().expect("valid").joint;
    // L1 = L0 (1 - e0) - Rp theta = 0.95 L0 at theta = -0.03 L0 / Rp; L2 is then 0.89 L0.
    let theta = -0.03 * 0.14 / 0.02;
    let (slack1, slack2) = joint.slack_pressures(theta);
    assert_relative(
        "slack pressure at 0.95 L0 [Pa]",
        slack1,
        250e3 * 55.72 / (55.72 + 177.73),
        2e-4,
    );
    let (length1, length2) = joint.lengths(theta);
    for (muscle, slack, length) in [
        (&joint.muscle1, slack1, length1),
        (&joint.muscle2, slack2, length2),
    ] {
        let tension = muscle.thesis_force(slack, length);
        assert!(
            tension.abs() < 1e-9,
            "tension at the slack pressure: {tension} N"
        );
        assert!(muscle.thesis_force(slack + 1e3, length) > 0.0);
    }
    // The shorter muscle 2 needs more pressure before it pulls.
    assert!(slack2 > slack1, "{slack2} against {slack1}");
    let ideal = Rig {
        force_model: ForceModel::Ideal,
        ..Rig::default()
    };
    let (ideal1, ideal2) = ideal
        .geometry()
        .expect("valid")
        .joint
        .slack_pressures(theta);
    assert_eq!(
        (ideal1.abs(), ideal2.abs()),
        (0.0, 0.0),
        "Eq. 1 pulls at any pressure"
    );
}

#[test]
fn radius_at_rest_length_is_rest_radius_and_ideal_force_vanishes_at_min_length() {
    let geometry = Muscle::default().geometry();
    assert_relative("R(L0)", geometry.radius(0.14), 0.005, 1e-12);
    let at_min = geometry.ideal_force(300e3, geometry.min_length());
    assert!(at_min.abs() < 1e-9, "F_ideal(b/sqrt 3) = {at_min}");
    // dV/dL is the derivative of V(L): compare with a central difference.
    let (length, h) = (0.12, 1e-6);
    let numeric = (geometry.volume(length + h) - geometry.volume(length - h)) / (2.0 * h);
    assert_relative("dV/dL", geometry.volume_slope(length), numeric, 1e-6);
}

#[test]
fn ideal_force_is_pressure_times_volume_slope() {
    // Virtual work: an ideal muscle's tension is P dV/dL with the sign of shortening (Eq. 1).
    let geometry = Muscle::default().geometry();
    for length in [0.10, 0.12, 0.14] {
        assert_relative(
            "F_ideal = -P dV/dL",
            geometry.ideal_force(2e5, length),
            -2e5 * geometry.volume_slope(length),
            1e-12,
        );
    }
}

#[test]
fn equal_pressures_in_a_symmetric_rig_give_zero_torque() {
    let geometry = Rig::default().geometry().unwrap();
    for pressure in [0.0, 100e3, 250e3, 500e3] {
        let torque = geometry.joint.muscle_torque(0.0, pressure, pressure);
        assert!(
            torque.abs() < 1e-12,
            "torque at theta=0, P={pressure}: {torque}"
        );
    }
    // Mirror symmetry: swapping the pressures and the angle flips the torque.
    let a = geometry.joint.muscle_torque(0.2, 300e3, 150e3);
    let b = geometry.joint.muscle_torque(-0.2, 150e3, 300e3);
    assert!(
        (a + b).abs() < 1e-9,
        "torque(0.2, p1, p2) = {a}, torque(-0.2, p2, p1) = {b}"
    );
}

#[test]
fn arm_settles_where_the_muscle_torques_balance() {
    let rig = Rig::default();
    let geometry = rig.geometry().unwrap();
    let mut simulator = quiet_simulator(&rig, ValveModel::Ramp, 0.001);
    // Three steps of filling muscle 1 and venting muscle 2, then hold (pressures constant).
    hold(&mut simulator, FILL_1_VENT_2, 3);
    hold(&mut simulator, CLOSED, 1500);
    let s = *simulator.state();
    // Equilibrium by bisection on the torque at the held pressures.
    let (mut low, mut high) = (geometry.joint.theta_min, geometry.joint.theta_max);
    for _ in 0..200 {
        let mid = 0.5 * (low + high);
        if geometry.joint.muscle_torque(mid, s.pressure1, s.pressure2) > 0.0 {
            low = mid;
        } else {
            high = mid;
        }
    }
    let equilibrium = 0.5 * (low + high);
    assert!(
        equilibrium > 0.01,
        "filling muscle 1 must move the equilibrium to theta > 0, got {equilibrium}"
    );
    assert!(
        (s.theta - equilibrium).abs() < 1e-6,
        "theta = {} after 15 s, equilibrium {equilibrium}",
        s.theta
    );
    assert!(s.omega.abs() < 1e-6, "omega = {}", s.omega);
}

#[test]
fn closed_valves_hold_pressure_in_the_ramp_model() {
    let rig = Rig::default();
    let mut simulator = quiet_simulator(&rig, ValveModel::Ramp, 0.001);
    simulator.step(FILL_1_VENT_2);
    let (p1, p2, air) = (
        simulator.state().pressure1,
        simulator.state().pressure2,
        simulator.state().air_mass,
    );
    for _ in 0..200 {
        simulator.step(CLOSED);
        assert_eq!(
            (simulator.state().pressure1, simulator.state().pressure2),
            (p1, p2)
        );
    }
    assert_no_air_drawn(&simulator, air);
}

#[test]
fn ramp_pressures_change_at_the_fill_and_vent_rates_and_stay_within_supply() {
    let rig = Rig::default();
    let mut simulator = quiet_simulator(&rig, ValveModel::Ramp, 0.001);
    simulator.step(FILL_1_VENT_2);
    assert_relative(
        "p1 after one step",
        simulator.state().pressure1,
        250e3 + 1e6 * 0.01,
        1e-12,
    );
    assert_relative(
        "p2 after one step",
        simulator.state().pressure2,
        250e3 - 1e6 * 0.01,
        1e-12,
    );
    hold(&mut simulator, FILL_1_VENT_2, 100);
    assert_eq!(simulator.state().pressure1, rig.supply_pressure);
    assert_eq!(simulator.state().pressure2, 0.0);
}

#[test]
fn closed_valves_conserve_air_in_the_orifice_model() {
    // With no flow, each chamber is polytropic: P_abs V^kappa is constant while the arm moves.
    let rig = Rig {
        pulley_radius: 0.02,
        ..Rig::default()
    };
    let geometry = rig.geometry().unwrap();
    let mut simulator = quiet_simulator(&rig, ValveModel::Orifice, 0.0005);
    hold(&mut simulator, FILL_1_VENT_2, 5);
    let invariant = |s: &State| {
        let (l1, l2) = geometry.joint.lengths(s.theta);
        let v1 = geometry.joint.muscle1.volume(l1) + rig.dead_volume;
        let v2 = geometry.joint.muscle2.volume(l2) + rig.dead_volume;
        let k = rig.polytropic_index;
        (
            (s.pressure1 + rig.atmosphere) * v1.powf(k),
            (s.pressure2 + rig.atmosphere) * v2.powf(k),
        )
    };
    let start = invariant(simulator.state());
    let (air, theta_start) = (simulator.state().air_mass, simulator.state().theta);
    let mut travel: f64 = 0.0;
    for _ in 0..100 {
        simulator.step(CLOSED);
        travel = travel.max((simulator.state().theta - theta_start).abs());
    }
    let end = invariant(simulator.state());
    assert!(
        travel > 0.01,
        "the arm must move for the test to mean anything (moved {travel} rad)"
    );
    assert_relative("P1 V1^kappa", end.0, start.0, 1e-6);
    assert_relative("P2 V2^kappa", end.1, start.1, 1e-6);
    assert_no_air_drawn(&simulator, air);
}

#[test]
fn orifice_pressures_stay_between_atmosphere_and_supply() {
    let rig = Rig::default();
    let mut simulator = quiet_simulator(&rig, ValveModel::Orifice, 0.0005);
    let mut air = 0.0;
    for k in 0..600u32 {
        let bits = (k.wrapping_mul(2_654_435_761) >> 7) as u8 & 0x0f;
        simulator.step(Valves::from_bits(bits));
        let s = *simulator.state();
        assert!(
            (0.0..=rig.supply_pressure).contains(&s.pressure1),
            "p1 = {} at step {k}",
            s.pressure1
        );
        assert!(
            (0.0..=rig.supply_pressure).contains(&s.pressure2),
            "p2 = {} at step {k}",
            s.pressure2
        );
        assert!(s.air_mass >= air, "air used must never decrease");
        air = s.air_mass;
    }
    assert!(air > 0.0);
}

#[test]
fn orifice_filling_approaches_supply_and_venting_approaches_atmosphere() {
    let rig = Rig::default();
    let s = orifice_state_after(&rig, FILL_1_VENT_2, 300);
    assert!(
        s.pressure1 > 0.99 * rig.supply_pressure,
        "p1 = {} after 3 s filling",
        s.pressure1
    );
    assert!(
        s.pressure2 < 0.01 * rig.supply_pressure,
        "p2 = {} after 3 s venting",
        s.pressure2
    );
}

#[test]
fn stops_clamp_angle_and_zero_velocity_into_the_stop() {
    let rig = Rig::default();
    let geometry = rig.geometry().unwrap();
    let mut simulator = quiet_simulator(&rig, ValveModel::Ramp, 0.001);
    for _ in 0..100 {
        simulator.step(FILL_1_VENT_2);
        assert!(simulator.state().theta <= geometry.joint.theta_max);
    }
    assert_eq!(
        simulator.state().theta,
        geometry.joint.theta_max,
        "the arm rests on the upper stop"
    );
    assert_eq!(
        simulator.state().omega,
        0.0,
        "inelastic stop: no velocity into the stop"
    );
    for _ in 0..200 {
        simulator.step(Valves([false, true, true, false]));
        assert!(simulator.state().theta >= geometry.joint.theta_min);
    }
    assert_eq!(simulator.state().theta, geometry.joint.theta_min);
    assert_eq!(simulator.state().omega, 0.0);
    assert!(
        (geometry.joint.theta_max - 0.56).abs() < 1e-12,
        "default stop angle e0 L0 / Rp = 0.56 rad"
    );
}

/// Mechanical energy of the ideal model with both pressures held: kinetic plus the
/// potential of each muscle, U_i(L) = P_i (L^3 - b^2 L) / (4 pi n^2), since dU_i/dL_i = F_i.
fn ideal_energy(rig: &Rig, s: &State) -> f64 {
    let geometry = rig.geometry().unwrap();
    let (l1, l2) = geometry.joint.lengths(s.theta);
    let potential = |m: &mckibben_env::physics::muscle::MuscleGeometry, p: f64, l: f64| {
        p * (l.powi(3) - m.braid_length.powi(2) * l)
            / (4.0 * std::f64::consts::PI * m.turns.powi(2))
    };
    0.5 * rig.inertia * s.omega * s.omega
        + potential(&geometry.joint.muscle1, s.pressure1, l1)
        + potential(&geometry.joint.muscle2, s.pressure2, l2)
}

fn free_response(damping: f64) -> (Rig, Vec<State>) {
    let rig = Rig {
        damping,
        force_model: ForceModel::Ideal,
        ..Rig::default()
    };
    let mut simulator = quiet_simulator(&rig, ValveModel::Ramp, 0.001);
    hold(&mut simulator, FILL_1_VENT_2, 2);
    let mut states = vec![*simulator.state()];
    for _ in 0..300 {
        simulator.step(CLOSED);
        states.push(*simulator.state());
    }
    (rig, states)
}

#[test]
fn undamped_ideal_free_response_conserves_energy() {
    let (rig, states) = free_response(0.0);
    let geometry = rig.geometry().unwrap();
    let swing = states.iter().map(|s| s.theta).fold(f64::MIN, f64::max)
        - states.iter().map(|s| s.theta).fold(f64::MAX, f64::min);
    assert!(swing > 0.01, "the arm must oscillate (swing {swing} rad)");
    assert!(
        states
            .iter()
            .all(|s| s.theta < geometry.joint.theta_max && s.theta > geometry.joint.theta_min),
        "stay off the stops"
    );
    let start = ideal_energy(&rig, &states[0]);
    let kinetic_scale = states
        .iter()
        .map(|s| 0.5 * rig.inertia * s.omega * s.omega)
        .fold(0.0, f64::max);
    let drift = states
        .iter()
        .map(|s| (ideal_energy(&rig, s) - start).abs())
        .fold(0.0, f64::max);
    eprintln!("energy drift {drift:e} J, kinetic scale {kinetic_scale:e} J, swing {swing} rad");
    assert!(
        drift < 1e-6 * kinetic_scale,
        "energy drift {drift:e} J vs kinetic energy scale {kinetic_scale:e} J"
    );
}

#[test]
fn damped_free_response_loses_energy() {
    let (rig, states) = free_response(0.8);
    let energies: Vec<f64> = states.iter().map(|s| ideal_energy(&rig, s)).collect();
    for (k, pair) in energies.windows(2).enumerate() {
        assert!(
            pair[1] <= pair[0] + 1e-12,
            "energy rose at step {k}: {} -> {}",
            pair[0],
            pair[1]
        );
    }
    let kinetic_scale = states
        .iter()
        .map(|s| 0.5 * rig.inertia * s.omega * s.omega)
        .fold(0.0, f64::max);
    assert!(
        energies[0] - energies.last().unwrap() > 0.5 * kinetic_scale,
        "damping must dissipate most of the swing"
    );
}

fn theta_after(substep: f64, model: ValveModel) -> f64 {
    let rig = Rig::default();
    let mut simulator = quiet_simulator(&rig, model, substep);
    // Pressures stay well inside [0, Ps] and the arm away from the stops, so the solution is smooth.
    let pattern = [
        FILL_1_VENT_2,
        CLOSED,
        Valves([false, true, true, false]),
        CLOSED,
        CLOSED,
    ];
    for k in 0..30 {
        simulator.step(pattern[k % pattern.len()]);
    }
    simulator.state().theta
}

#[test]
fn rk4_error_falls_sixteen_fold_when_the_substep_halves() {
    let reference = theta_after(0.01 / 256.0, ValveModel::Ramp);
    let errors: Vec<f64> = [0.01 / 2.0, 0.01 / 4.0, 0.01 / 8.0]
        .iter()
        .map(|h| (theta_after(*h, ValveModel::Ramp) - reference).abs())
        .collect();
    eprintln!("RK4 errors at control_dt/2, /4, /8: {errors:?}");
    for pair in errors.windows(2) {
        let ratio = pair[0] / pair[1];
        assert!(
            (11.0..24.0).contains(&ratio),
            "error ratio {ratio} (errors {errors:?}); RK4 expects about 16"
        );
    }
}

#[test]
fn orifice_model_converges_as_the_substep_shrinks() {
    let reference = theta_after(0.01 / 256.0, ValveModel::Orifice);
    let coarse = (theta_after(0.001, ValveModel::Orifice) - reference).abs();
    let fine = (theta_after(0.00025, ValveModel::Orifice) - reference).abs();
    eprintln!("orifice errors: 1 ms {coarse:e}, 0.25 ms {fine:e}");
    assert!(
        fine < coarse / 4.0,
        "orifice errors: 1 ms {coarse:e}, 0.25 ms {fine:e}"
    );
    assert!(coarse < 1e-4, "1 ms sub-step error {coarse:e} rad");
}

#[test]
fn orifice_flow_is_choked_below_the_critical_ratio_and_continuous_to_zero_at_equal_pressures() {
    use mckibben_env::physics::valve::{orifice_mass_flow, OrificeConstants};
    let rig = Rig::default();
    let constants = OrificeConstants::new(
        rig.sonic_conductance,
        rig.critical_ratio,
        rig.laminar_ratio,
        rig.temperature,
    );
    let upstream = 600e3;
    let choked = rig.sonic_conductance * 1.185 * upstream * (293.15 / rig.temperature).sqrt();
    assert_relative(
        "choked flow [kg/s]",
        orifice_mass_flow(&constants, upstream, 0.2 * upstream),
        choked,
        1e-12,
    );
    // ISO 6358 subsonic law at r = 0.65: sqrt(1 - ((r - b) / (1 - b))^2).
    assert_relative(
        "subsonic flow",
        orifice_mass_flow(&constants, upstream, 0.65 * upstream),
        choked * (1.0 - 0.25f64).sqrt(),
        1e-12,
    );
    for ratio in [rig.critical_ratio, rig.laminar_ratio] {
        let below = orifice_mass_flow(&constants, upstream, (ratio - 1e-9) * upstream);
        let above = orifice_mass_flow(&constants, upstream, (ratio + 1e-9) * upstream);
        assert!(
            (below - above).abs() < 1e-6 * choked,
            "flow jumps at r = {ratio}: {below} vs {above}"
        );
    }
    assert_eq!(orifice_mass_flow(&constants, upstream, upstream), 0.0);
    assert_eq!(
        orifice_mass_flow(&constants, upstream, 1.1 * upstream),
        0.0,
        "no reverse flow"
    );
}

#[test]
fn orifice_flow_in_the_laminar_end_is_linear_in_one_minus_r_and_matches_the_subsonic_law_at_r_lam()
{
    // MODEL.md 3b: above r_lam the flow is linear in (1 - r), zero at r = 1 and equal to the
    // subsonic law at r_lam, so mdot(r) = k sqrt(1 - ((r_lam - b)/(1 - b))^2) (1 - r)/(1 - r_lam).
    use mckibben_env::physics::valve::{orifice_mass_flow, OrificeConstants};
    let (conductance, b, r_lam, temperature) = (1.0e-9, 0.3, 0.99, 300.0);
    let constants = OrificeConstants::new(conductance, b, r_lam, temperature);
    let upstream = 500e3;
    let k = conductance * 1.185 * upstream * (293.15f64 / temperature).sqrt();
    // x = (0.99 - 0.3) / 0.7 = 0.69 / 0.7; 1 - x^2 = (0.49 - 0.4761) / 0.49 = 0.0139 / 0.49.
    let at_r_lam = k * (0.0139f64 / 0.49).sqrt();
    for r in [0.991, 0.995, 0.999] {
        assert_relative(
            &format!("laminar flow at r = {r}"),
            orifice_mass_flow(&constants, upstream, r * upstream),
            at_r_lam * (1.0 - r) / (1.0 - r_lam),
            1e-9,
        );
    }
    // Subsonic, just below r_lam: the elliptic law itself.
    let r = 0.98;
    let x = (r - b) / (1.0 - b);
    assert_relative(
        "subsonic flow at r = 0.98",
        orifice_mass_flow(&constants, upstream, r * upstream),
        k * (1.0 - x * x).sqrt(),
        1e-12,
    );
}

#[test]
fn orifice_flow_is_zero_not_nan_without_upstream_pressure() {
    // "Zero when the downstream pressure is not lower": an empty upstream (0 Pa absolute,
    // or below) gives no flow, including 0 -> 0, where r = 0/0 is undefined.
    use mckibben_env::physics::valve::{orifice_mass_flow, OrificeConstants};
    let constants = OrificeConstants::new(1.0e-9, 0.3, 0.999, 293.15);
    assert_eq!(orifice_mass_flow(&constants, 0.0, 0.0), 0.0);
    assert_eq!(orifice_mass_flow(&constants, -1.0, -1.0), 0.0);
    assert_eq!(orifice_mass_flow(&constants, 0.0, 100e3), 0.0);
}

#[test]
fn valve_model_names_parse_back_and_unknown_names_are_rejected() {
    assert_eq!(ValveModel::Ramp.name(), "ramp");
    assert_eq!(ValveModel::Orifice.name(), "orifice");
    assert_eq!(ValveModel::ALL, [ValveModel::Ramp, ValveModel::Orifice]);
    for model in ValveModel::ALL {
        assert_eq!(ValveModel::parse(model.name()).unwrap(), model);
    }
    assert!(ValveModel::parse("").is_err());
    let message = ValveModel::parse("Ramp").unwrap_err().to_string();
    assert!(
        message.contains("valve_model") && message.contains(r#"one of "ramp", "orifice""#),
        "{message}"
    );
}

#[test]
fn valve_bits_and_accessors_follow_the_action_order() {
    // Action order (MODEL.md, Discrete(16)): bit 0 inlet 1, bit 1 exhaust 1, bit 2 inlet 2,
    // bit 3 exhaust 2.
    for bits in 0u8..16 {
        let valves = Valves::from_bits(bits);
        let expected = [
            bits % 2 == 1,
            (bits / 2) % 2 == 1,
            (bits / 4) % 2 == 1,
            bits >= 8,
        ];
        assert_eq!(valves.0, expected, "bits {bits}");
        assert_eq!(valves.inlet(0), expected[0], "inlet 1, bits {bits}");
        assert_eq!(valves.exhaust(0), expected[1], "exhaust 1, bits {bits}");
        assert_eq!(valves.inlet(1), expected[2], "inlet 2, bits {bits}");
        assert_eq!(valves.exhaust(1), expected[3], "exhaust 2, bits {bits}");
        assert_eq!(valves.switches_from(&valves), 0);
        assert_eq!(
            valves.switches_from(&Valves::default()),
            expected.iter().filter(|&&open| open).count() as u32
        );
    }
}

#[test]
fn ramp_with_inlet_and_exhaust_open_moves_at_fill_minus_vent() {
    // MODEL.md 3a: dP/dt = fill_rate * inlet - vent_rate * exhaust.
    use mckibben_env::physics::valve::ramp_rate;
    assert_eq!(ramp_rate(1.5e6, 0.5e6, true, true), 1.0e6);
    assert_eq!(ramp_rate(1.5e6, 0.5e6, true, false), 1.5e6);
    assert_eq!(ramp_rate(1.5e6, 0.5e6, false, true), -0.5e6);
    assert_eq!(ramp_rate(1.5e6, 0.5e6, false, false), 0.0);
}

#[test]
fn force_model_names_parse_back_and_unknown_names_are_rejected() {
    // MODEL.md 2: `force_model` is "thesis" (Eq. 10) or "ideal" (Eq. 1).
    assert_eq!(ForceModel::Thesis.name(), "thesis");
    assert_eq!(ForceModel::Ideal.name(), "ideal");
    assert_eq!(ForceModel::parse("thesis").unwrap(), ForceModel::Thesis);
    assert_eq!(ForceModel::parse("ideal").unwrap(), ForceModel::Ideal);
    for bad in ["Thesis", "", "xyzzy"] {
        let message = ForceModel::parse(bad).expect_err(bad).to_string();
        assert!(
            message.contains("force_model"),
            "{bad:?}: {message:?} should name the field"
        );
    }
}

#[test]
fn muscle_geometry_and_forces_follow_the_model_formulas_for_a_non_default_muscle() {
    // MODEL.md 1, every derived quantity from its definition, for a muscle whose numbers
    // differ from the default's and from each other (so that a coefficient built from the
    // wrong field shows): b = L0 / cos a0, n = b sin a0 / (2 pi R0), R(L) = sqrt(b^2 - L^2)
    // / (2 pi n), V(L) = L (b^2 - L^2) / (4 pi n^2), dV/dL = (b^2 - 3 L^2) / (4 pi n^2),
    // V_b = pi R0^2 L0, F_ideal = P (3 L^2 - b^2) / (4 pi n^2), F = F_ideal - E t L^2 /
    // (2 pi n^2) (1/R0 - 1/R(L)) + E V_b (1/L0 - 1/L), cord max(F, 0), b / sqrt 3 shortest.
    use std::f64::consts::PI;
    let (l0, r0, t, a0, e) = (0.2, 0.008, 0.0015, 25f64.to_radians(), 2.5e6);
    let muscle = Muscle {
        rest_length: l0,
        rest_radius: r0,
        wall_thickness: t,
        rest_braid_angle: a0,
        bladder_modulus: e,
    };
    let geometry = muscle.geometry();
    let b = l0 / a0.cos();
    let n = b * a0.sin() / (2.0 * PI * r0);
    let bladder_volume = PI * r0 * r0 * l0;
    let tight = 1e-12;
    assert_relative("b [m]", geometry.braid_length, b, tight);
    assert_relative("n", geometry.turns, n, tight);
    assert_relative("V_b [m^3]", geometry.bladder_volume, bladder_volume, tight);
    assert_relative("L0 [m]", geometry.rest_length, l0, tight);
    assert_relative("R0 [m]", geometry.rest_radius, r0, tight);
    assert_relative("E_R [Pa]", geometry.bladder_modulus(), e, tight);
    assert_relative(
        "b / sqrt 3 [m]",
        geometry.min_length(),
        b / 3f64.sqrt(),
        tight,
    );
    for length in [0.15, 0.18, 0.2] {
        let radius = (b * b - length * length).sqrt() / (2.0 * PI * n);
        let volume = length * (b * b - length * length) / (4.0 * PI * n * n);
        let slope = (b * b - 3.0 * length * length) / (4.0 * PI * n * n);
        assert_relative(
            &format!("R({length})"),
            geometry.radius(length),
            radius,
            tight,
        );
        assert_relative(
            &format!("V({length})"),
            geometry.volume(length),
            volume,
            tight,
        );
        assert_relative(
            &format!("dV/dL({length})"),
            geometry.volume_slope(length),
            slope,
            tight,
        );
        for pressure in [0.0, 80e3, 400e3] {
            let ideal = pressure * (3.0 * length * length - b * b) / (4.0 * PI * n * n);
            let thesis = ideal
                - e * t * length * length / (2.0 * PI * n * n) * (1.0 / r0 - 1.0 / radius)
                + e * bladder_volume * (1.0 / l0 - 1.0 / length);
            let case = format!("P = {pressure} Pa, L = {length} m");
            // Forces [N] to 1e-9 of the larger of their size and 1 N: F_ideal is 0 at P = 0
            // and F is 0 at P = 0, L = L0, where a relative error is undefined.
            let near = |name: &str, measured: f64, expected: f64| {
                let error = (measured - expected).abs() / expected.abs().max(1.0);
                assert!(
                    error <= 1e-9,
                    "{name}, {case}: measured {measured}, expected {expected}, error {error:e}"
                );
            };
            near("F_ideal", geometry.ideal_force(pressure, length), ideal);
            near("F thesis", geometry.thesis_force(pressure, length), thesis);
            for (model, expected) in [(ForceModel::Ideal, ideal), (ForceModel::Thesis, thesis)] {
                near(
                    &format!("force({model:?})"),
                    geometry.force(model, pressure, length),
                    expected,
                );
                near(
                    &format!("cord force({model:?}) = max(F, 0)"),
                    geometry.cord_force(model, pressure, length),
                    expected.max(0.0),
                );
            }
        }
    }
}

#[test]
fn orifice_steepest_slope_is_the_choked_slope_times_one_plus_the_laminar_ends() {
    // MODEL.md 9 ("What the code enforces", stability): the flow's steepest |d mdot / d P| is
    // C rho0 sqrt(T0/T) (1 + sqrt(1 - x_lam^2) / (1 - r_lam)), x_lam = (r_lam - b) / (1 - b):
    // the laminar end's slope plus, against the upstream pressure, the choked slope.
    use mckibben_env::physics::valve::OrificeConstants;
    for (conductance, b, r_lam, temperature) in
        [(1.0e-9, 0.3, 0.999, 293.15), (2.0e-9, 0.45, 0.99, 330.0)]
    {
        let constants = OrificeConstants::new(conductance, b, r_lam, temperature);
        let x: f64 = (r_lam - b) / (1.0 - b);
        let choked_slope = conductance * 1.185 * (293.15f64 / temperature).sqrt();
        let expected = choked_slope * (1.0 + (1.0 - x * x).sqrt() / (1.0 - r_lam));
        assert_relative(
            &format!(
                "steepest slope, C = {conductance}, b = {b}, r_lam = {r_lam}, T = {temperature}"
            ),
            constants.steepest_slope(),
            expected,
            1e-12,
        );
    }
}

#[test]
fn a_state_is_finite_only_when_every_field_is() {
    // Simulator::state_is_physical (MODEL.md 9): a non-finite angle, velocity, pressure or air
    // mass ends the episode as a numerical error, each on its own.
    let finite = State {
        theta: 0.1,
        omega: -2.0,
        pressure1: 3e5,
        pressure2: 1e5,
        air_mass: 1e-4,
    };
    assert!(finite.is_finite());
    for field in 0..5 {
        for bad in [f64::NAN, f64::INFINITY, f64::NEG_INFINITY] {
            let mut state = finite;
            *[
                &mut state.theta,
                &mut state.omega,
                &mut state.pressure1,
                &mut state.pressure2,
                &mut state.air_mass,
            ][field] = bad;
            assert!(!state.is_finite(), "field {field} = {bad}: {state:?}");
        }
    }
}

#[test]
fn orifice_valves_switch_at_the_sub_step_nearest_the_valve_delay() {
    // MODEL.md 3b: `valve_delay` is the dead time between the command and the valves; the
    // plant switches them at the sub-step boundary nearest to it (the command applies to
    // the sub-steps whose midpoint is at or past the delay). So a 10 ms step of 1 ms sub-steps
    // with the delay at 3.2 ms equals 3 one-sub-step steps of the previous valves, then 7 of
    // the command; 0 s, 7 ms and 10 ms give 0, 7 and 10 sub-steps of the previous valves.
    let previous = Valves([false, true, true, false]);
    let command = FILL_1_VENT_2;
    let one_substep = Stepping {
        valve_model: ValveModel::Orifice,
        control_dt: 0.001,
        substeps: 1,
    };
    let ten_substeps = Stepping {
        control_dt: 0.01,
        substeps: 10,
        ..one_substep
    };
    for (delay, held) in [(0.0032, 3), (0.0, 0), (0.0068, 7), (0.01, 10)] {
        let rig = Rig {
            valve_delay: delay,
            ..Rig::default()
        };
        let delayed = step_from_rest(&rig, ten_substeps, previous, command, 0.0);
        let geometry = rig.geometry().expect("valid rig");
        let constants = RigLanes::gather([&geometry]);
        let mut expected = [State::at_rest(&geometry)];
        for k in 0..10 {
            let valves = if k < held { previous } else { command };
            advance_lanes(
                &constants,
                &one_substep,
                &mut expected,
                &[valves],
                &[valves],
                &[0.0],
            );
        }
        let expected = expected[0];
        let fields = |s: &State| [s.theta, s.omega, s.pressure1, s.pressure2, s.air_mass];
        let names = ["theta", "omega", "pressure1", "pressure2", "air_mass"];
        for ((name, measured), wanted) in names.iter().zip(fields(&delayed)).zip(fields(&expected))
        {
            assert!(
                (measured - wanted).abs() <= 1e-9 * wanted.abs().max(1e-9),
                "delay {delay} s, {held} sub-steps of the previous valves: {name} measured \
                 {measured:e}, expected {wanted:e}"
            );
        }
    }
}

#[test]
fn ramp_air_is_not_drawn_while_the_exhaust_outpaces_the_open_inlet() {
    // MODEL.md 3a: air is V / (R T) times the pressure *rise* while the inlet is open. With
    // both valves of a muscle open and vent_rate > fill_rate the pressure falls: no air.
    let rig = Rig {
        fill_rate: 0.6e6,
        vent_rate: 1.2e6,
        ..Rig::default()
    };
    for valves in [
        Valves([true, true, false, false]),
        Valves([false, false, true, true]),
    ] {
        let mut simulator = quiet_simulator(&rig, ValveModel::Ramp, 0.001);
        hold(&mut simulator, valves, 10);
        let state = simulator.state();
        let muscle = if valves.inlet(0) { 1 } else { 2 };
        let pressure = if muscle == 1 {
            state.pressure1
        } else {
            state.pressure2
        };
        assert_relative(
            &format!("muscle {muscle}: pressure after 0.1 s at fill - vent"),
            pressure,
            250e3 - 0.6e6 * 0.1,
            1e-12,
        );
        assert_eq!(
            state.air_mass, 0.0,
            "muscle {muscle}: inlet open but pressure falling, yet air drawn"
        );
    }
}

#[test]
fn orifice_rig_of_identical_muscles_rests_at_equal_pressures_and_mirrors_mirrored_valves() {
    // MODEL.md 2: J theta'' = Rp (max(F1, 0) - max(F2, 0)) - B theta', with L1 = L0 (1 - e0)
    // - Rp theta and L2 = L0 (1 - e0) + Rp theta, each muscle's force from its own gauge
    // pressure. Two identical muscles at equal pressures pull equally at theta = 0, so with
    // the valves closed the arm stays at rest; and swapping the two muscles' valves mirrors
    // the motion: theta -> -theta, P1 <-> P2 (section 3b's chambers are the same law).
    let rig = Rig::default();
    let s = orifice_state_after(&rig, CLOSED, 100);
    assert!(
        s.theta.abs() < 1e-12 && s.omega.abs() < 1e-12,
        "closed valves at equal pressures: theta {} rad, omega {} rad/s after 1 s",
        s.theta,
        s.omega
    );
    let run = |valves: Valves| {
        let mut simulator = quiet_simulator(&rig, ValveModel::Orifice, 0.0005);
        (0..20)
            .map(|_| {
                simulator.step(valves);
                *simulator.state()
            })
            .collect::<Vec<State>>()
    };
    let fill1 = run(FILL_1_VENT_2);
    let fill2 = run(Valves([false, true, true, false]));
    for (k, (a, b)) in fill1.iter().zip(&fill2).enumerate() {
        let pairs = [
            ("theta vs -theta", a.theta, -b.theta),
            ("omega vs -omega", a.omega, -b.omega),
            ("P1 vs mirrored P2", a.pressure1, b.pressure2),
            ("P2 vs mirrored P1", a.pressure2, b.pressure1),
            ("air", a.air_mass, b.air_mass),
        ];
        for (name, x, y) in pairs {
            assert!(
                (x - y).abs() <= 1e-12 * x.abs().max(y.abs()).max(1e-9),
                "step {k}, {name}: {x:e} against {y:e}"
            );
        }
    }
    assert!(
        fill1[19].theta > 0.05,
        "filling muscle 1 moves the arm: {:?}",
        fill1[19]
    );
}
