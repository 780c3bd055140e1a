//! Invalid parameters are rejected at construction with an error naming the field,
//! the value and the allowed range.

use mckibben_env::error::Error;
use mckibben_env::physics::muscle::Muscle;
use mckibben_env::physics::rig::{Noise, Rig};
use mckibben_env::physics::simulator::Simulator;
use mckibben_env::physics::valve::ValveModel;
use mckibben_env::task::randomize::Randomization;
use mckibben_env::task::target::Target;

/// A change of a default value, one case of a table of invalid values.
type Change<T> = fn(&mut T);

fn message_of(result: Result<impl std::fmt::Debug, Error>) -> String {
    result.expect_err("must be rejected").to_string()
}

fn assert_names(message: &str, parts: &[&str]) {
    for part in parts {
        assert!(
            message.contains(part),
            "message {message:?} should mention {part:?}"
        );
    }
}

/// The lightest, most damped plausible rig: the lower bound of `Rig.inertia` and the upper
/// bound of `Rig.damping`.
fn lightest_most_damped_rig() -> Rig {
    Rig {
        inertia: 1e-5,
        damping: 100.0,
        ..Rig::default()
    }
}

#[test]
fn muscle_fields_out_of_range_are_named() {
    let cases: [(Change<Muscle>, &str); 5] = [
        (|m| m.rest_length = -0.1, "Rig.muscle1.rest_length"),
        (|m| m.rest_radius = f64::NAN, "Rig.muscle1.rest_radius"),
        (|m| m.wall_thickness = 0.005, "Rig.muscle1.wall_thickness"),
        (
            |m| m.rest_braid_angle = 54.7357_f64.to_radians(),
            "Rig.muscle1.rest_braid_angle",
        ),
        (|m| m.bladder_modulus = 0.0, "Rig.muscle1.bladder_modulus"),
    ];
    for (change, field) in cases {
        let mut rig = Rig::default();
        change(&mut rig.muscle1);
        let message = message_of(rig.geometry());
        assert_names(&message, &[field, "must be"]);
    }
}

#[test]
fn rig_fields_out_of_range_are_named() {
    let cases: [(Change<Rig>, &str, &str); 6] = [
        (|r| r.inertia = 0.0, "Rig.inertia", "[1e-5, 10] kg m^2"),
        (|r| r.damping = -1.0, "Rig.damping", "[0, 100] N m s/rad"),
        (
            |r| r.initial_pressure = 600e3,
            "Rig.initial_pressure",
            "supply_pressure",
        ),
        (
            |r| r.supply_pressure = f64::INFINITY,
            "Rig.supply_pressure",
            "finite",
        ),
        (
            |r| r.polytropic_index = 2.0,
            "Rig.polytropic_index",
            "[1.0, 1.4]",
        ),
        (|r| r.laminar_ratio = 0.2, "Rig.laminar_ratio", "0.3"),
    ];
    for (change, field, range) in cases {
        let mut rig = Rig::default();
        change(&mut rig);
        assert_names(&message_of(rig.geometry()), &[field, range]);
    }
}

#[test]
fn a_range_of_motion_past_the_braid_limit_is_rejected() {
    // e0 = 0.25 with Rp = 0.02 would shorten muscle 1 to 0.07 m < b / sqrt(3) = 0.086 m at the stop.
    let message = message_of(
        Rig {
            precontraction: 0.25,
            ..Rig::default()
        }
        .geometry(),
    );
    assert_names(&message, &["muscle1", "b/sqrt(3)"]);
}

#[test]
fn substeps_that_do_not_divide_the_control_period_are_rejected() {
    // A default ramp simulator at a 10 ms control step and `substep`.
    let simulator = |substep| {
        Simulator::new(
            &Rig::default(),
            ValveModel::Ramp,
            Noise::off(),
            0.01,
            substep,
            None,
        )
    };
    for (substep, parts) in [
        (0.003, ["substep", "0.003", "whole fraction"].as_slice()),
        (0.02, ["substep", "<= control_dt"].as_slice()),
    ] {
        assert_names(&message_of(simulator(substep)), parts);
    }
    assert!(simulator(0.0025).is_ok());
}

#[test]
fn noise_and_randomization_ranges_are_checked() {
    assert_names(
        &Noise {
            angle_noise: -1.0,
            ..Noise::default()
        }
        .validate()
        .unwrap_err()
        .to_string(),
        &["Noise.angle_noise", "[0, 0.1] rad"],
    );
    let inverted = Randomization {
        inertia: (0.2, 0.05),
        ..Randomization::default()
    };
    assert_names(
        &inverted.validate().unwrap_err().to_string(),
        &["Randomization.inertia", "low <= high"],
    );
    let non_finite = Randomization {
        damping: (0.1, f64::NAN),
        ..Randomization::default()
    };
    assert_names(
        &non_finite.validate().unwrap_err().to_string(),
        &["Randomization.damping", "finite"],
    );
    for probability in [-0.1, 1.5, f64::NAN] {
        let mixed = Randomization {
            base_probability: probability,
            ..Randomization::default()
        };
        assert_names(
            &mixed.validate().unwrap_err().to_string(),
            &["Randomization.base_probability", "in [0, 1]"],
        );
    }
}

#[test]
fn targets_reject_unknown_names_keys_and_bad_arrays() {
    assert_names(
        &Target::named("spiral", &[], None).unwrap_err().to_string(),
        &["spiral", "steps"],
    );
    assert_names(
        &Target::named("sine", &[("speed".into(), 1.0)], None)
            .unwrap_err()
            .to_string(),
        &["speed", "amplitude"],
    );
    assert_names(
        &Target::named("array", &[], Some(vec![0.0, f64::NAN]))
            .unwrap_err()
            .to_string(),
        &["target[1]", "not finite"],
    );
    assert_names(
        &Target::named("random_steps", &[("hold".into(), 0.0)], None)
            .unwrap_err()
            .to_string(),
        &["hold", "> 0"],
    );
}

#[test]
fn stepping_ended_lanes_without_autoreset_is_an_error_in_parallel_batches_too() {
    use mckibben_env::physics::valve::Valves;
    use mckibben_env::task::batch::{Autoreset, Batch, PARALLEL_THRESHOLD};
    use mckibben_env::task::env::EnvConfig;
    for lanes in [3, PARALLEL_THRESHOLD + 44] {
        let config = EnvConfig::default().with_episode_steps(2);
        let mut batch = Batch::new(lanes, config, Autoreset::Disabled).expect("valid");
        batch.reset(&vec![Some(1); lanes], None).expect("reset");
        let actions = vec![Valves::default(); lanes];
        batch.step(&actions).expect("first step");
        batch.step(&actions).expect("second step ends the episodes");
        let message = message_of(batch.step(&actions));
        assert_names(&message, &["ended", "reset()"]);
        batch
            .reset(&vec![None; lanes], None)
            .expect("reset after the error");
        batch
            .step(&actions)
            .expect("the batch steps again after a reset");
    }
}

#[test]
fn replay_refuses_a_sub_step_that_would_run_for_hours_before_running() {
    use mckibben_env::physics::replay::replay_pressures;
    let geometry = Rig::default().geometry().expect("the default rig is valid");
    let (times, pressures) = (vec![0.0, 1e-3], vec![0.0, 0.0]);
    let message = message_of(replay_pressures(
        &geometry, &times, &pressures, &pressures, 5e-324,
    ));
    assert_names(&message, &["substep", "1e-6"]);
    // 1e7 s at 1 us would be 1e13 sub-steps: without the budget this test would not end.
    let long = vec![0.0, 1e7];
    let message = message_of(replay_pressures(
        &geometry, &long, &pressures, &pressures, 1e-6,
    ));
    assert_names(&message, &["substep", "sub-steps"]);
}

#[test]
fn a_sub_step_too_long_for_the_rigs_fastest_rate_is_rejected_naming_one_that_works() {
    use mckibben_env::physics::stability::{check_substep, fastest_rate};
    let default = Rig::default().geometry().expect("valid");
    // MODEL.md section 9: the default rig's natural frequency is about 15 rad/s.
    let rate = fastest_rate(&default);
    assert!(
        (5.0..50.0).contains(&rate),
        "default rig's fastest rate {rate} 1/s"
    );
    check_substep(&default, ValveModel::Ramp, 1e-3)
        .expect("the default sub-step resolves the default rig");
    // B / J = 1e7 1/s, which 1 ms cannot follow.
    let stiff = lightest_most_damped_rig().geometry().expect("a valid rig");
    let message = message_of(check_substep(&stiff, ValveModel::Ramp, 1e-3));
    assert_names(&message, &["substep", "below 2.78"]);
    check_substep(&stiff, ValveModel::Ramp, 2.0e-7)
        .expect("a sub-step below 2.78e-7 s resolves it");
}

#[test]
fn the_orifice_models_chamber_rate_limits_the_sub_step_too() {
    use mckibben_env::physics::stability::{chamber_rate, check_substep, fastest_rate};
    let default = Rig::default().geometry().expect("valid");
    // Section 3b linearised: kappa R T / V_min x 2 C rho0 (1 + sqrt(1 - x_lam^2) / (1 - r_lam))
    // = 1.2 x 287.05 x 293.15 / (11.0 + 10) mL x 2 x 1.185e-12 x 54.4, about 620 1/s.
    let rate = chamber_rate(&default);
    assert!((500.0..750.0).contains(&rate), "chamber rate {rate} 1/s");
    check_substep(&default, ValveModel::Orifice, 1e-3).expect("1 ms resolves the default chambers");
    // A large valve on a small chamber: the mechanics are as slow as the default's, yet
    // 1 ms cannot follow the pressure.
    let fast_valve = Rig {
        sonic_conductance: 1e-7,
        dead_volume: 0.0,
        ..Rig::default()
    }
    .geometry()
    .expect("a valid rig");
    assert!(1e-3 * fastest_rate(&fast_valve) < 0.1);
    check_substep(&fast_valve, ValveModel::Ramp, 1e-3).expect("the ramp model has no chamber");
    let message = message_of(check_substep(&fast_valve, ValveModel::Orifice, 1e-3));
    assert_names(&message, &["substep", "chambers' pressure rate"]);
    let largest = 2.78 / chamber_rate(&fast_valve);
    check_substep(&fast_valve, ValveModel::Orifice, 0.9 * largest)
        .expect("the named sub-step works");
}

#[test]
fn a_state_past_the_speed_bound_is_flagged_before_it_is_infinite() {
    // Simulator::new checks no stability (an env's config does): the lightest, most damped
    // plausible rig at 1 ms diverges, and the bound catches it while the state is finite.
    let rig = lightest_most_damped_rig();
    let mut simulator =
        Simulator::new(&rig, ValveModel::Ramp, Noise::off(), 0.01, 1e-3, Some(0)).expect("valid");
    assert!(simulator.state_is_physical(), "at rest");
    let limit = simulator.speed_limit();
    // 2 x sqrt(2 x the largest torque x the range of motion / J): finite and positive.
    assert!(limit.is_finite() && limit > 0.0, "limit {limit}");
    let valves = mckibben_env::physics::valve::Valves([true, false, false, true]);
    let mut flagged_finite = false;
    for _ in 0..20 {
        simulator.step(valves);
        if !simulator.state_is_physical() {
            flagged_finite = simulator.state().is_finite();
            break;
        }
    }
    assert!(flagged_finite, "flagged only once non-finite, or never");
    // The default rig at its default sub-step stays inside for a long run of bang-bang.
    let mut default = Simulator::new(
        &Rig::default(),
        ValveModel::Orifice,
        Noise::off(),
        0.01,
        1e-3,
        Some(0),
    )
    .expect("valid");
    for step in 0..2000 {
        let toward = (step / 50) % 2 == 0;
        default.step(mckibben_env::physics::valve::Valves([
            toward, !toward, !toward, toward,
        ]));
        assert!(
            default.state_is_physical(),
            "step {step}: {:?}",
            default.state()
        );
        assert!(default.state().omega.abs() < default.speed_limit() / 2.0);
    }
}

#[test]
fn randomised_rigs_the_sub_step_cannot_resolve_are_rejected_or_redrawn() {
    use mckibben_env::physics::simulator::generator;
    use mckibben_env::physics::stability::resolves;
    let base = Rig::default();
    let noise = Noise::default();
    // The default ranges at the default sub-step: every probe resolves.
    Randomization::default()
        .check_resolved(&base, &noise, ValveModel::Orifice, 1e-3)
        .expect("default ranges at 1 ms");
    // Inertia down to the plausible minimum with heavy damping: no 1 ms sub-step works.
    let stiff = Randomization {
        inertia: (1e-5, 1e-3),
        damping: (50.0, 100.0),
        ..Randomization::default()
    };
    let message = message_of(stiff.check_resolved(&base, &noise, ValveModel::Ramp, 1e-3));
    assert_names(&message, &["substep", "randomised rigs", "Randomization"]);
    // Half the draws resolvable: every rig sample_resolved gives is, and the defaults give
    // the same rigs as sample (none is re-drawn).
    let mixed = Randomization {
        inertia: (1e-4, 0.2),
        damping: (0.4, 100.0),
        ..Randomization::default()
    };
    let mut rng = generator(Some(1));
    for _ in 0..50 {
        let (geometry, _) = mixed
            .sample_resolved(&base, &noise, ValveModel::Ramp, 1e-3, &mut rng)
            .expect("a resolvable rig");
        assert!(resolves(
            &geometry.rig.geometry().expect("valid"),
            ValveModel::Ramp,
            1e-3
        ));
    }
    let (mut a, mut b) = (generator(Some(2)), generator(Some(2)));
    for _ in 0..20 {
        let drawn = Randomization::default()
            .sample(&base, &noise, &mut a)
            .expect("valid");
        let (geometry, resolved_noise) = Randomization::default()
            .sample_resolved(&base, &noise, ValveModel::Ramp, 1e-3, &mut b)
            .expect("valid");
        let resolved = (geometry.rig, resolved_noise);
        assert_eq!(drawn, resolved);
    }
}

#[test]
fn a_batch_whose_targets_would_not_fit_is_refused_before_allocating() {
    use mckibben_env::task::batch::{Autoreset, Batch};
    use mckibben_env::task::config::EnvConfig;
    let config = EnvConfig {
        episode_seconds: 1e4,
        ..EnvConfig::default()
    };
    let message = message_of(Batch::new(65_536, config, Autoreset::NextStep).map(|_| ()));
    assert_names(&message, &["num_envs", "at most 134 lanes"]);
}

#[test]
fn the_air_spring_of_a_large_muscle_on_a_small_pulley_limits_the_orifice_sub_step() {
    // Found by tests/test_properties.py over the whole validated space: at 20 ms this rig's
    // closed chambers (a 10 cm radius muscle, kappa P / V (dV/dL)^2 Rp^2) made RK4 diverge,
    // though the muscles' own stiffness and the chambers' flow rate allowed it.
    use mckibben_env::physics::stability::{air_spring_stiffness, check_substep};
    let muscle = |rest_radius: f64, wall_thickness: f64| Muscle {
        rest_length: 1.0,
        rest_radius,
        wall_thickness,
        rest_braid_angle: 5f64.to_radians(),
        bladder_modulus: 1e4,
    };
    let rig = Rig {
        muscle1: muscle(0.01, 0.0078125),
        muscle2: muscle(0.1, 0.0625),
        pulley_radius: 0.01,
        inertia: 0.01,
        damping: 0.0,
        precontraction: 0.0625,
        supply_pressure: 5e4,
        initial_pressure: 0.0,
        force_model: mckibben_env::physics::muscle::ForceModel::Ideal,
        fill_rate: 1e3,
        vent_rate: 1e3,
        sonic_conductance: 1e-8,
        critical_ratio: 0.0,
        laminar_ratio: 0.5,
        polytropic_index: 1.0,
        dead_volume: 0.0,
        temperature: 200.0,
        atmosphere: 5e4,
        valve_delay: 0.0,
    }
    .geometry()
    .expect("a valid rig");
    assert!(
        air_spring_stiffness(&rig) > 1e3,
        "{}",
        air_spring_stiffness(&rig)
    );
    check_substep(&rig, ValveModel::Ramp, 0.02).expect("the ramp model has no air spring");
    let message = message_of(check_substep(&rig, ValveModel::Orifice, 0.02));
    assert_names(&message, &["substep", "air spring"]);
}

#[test]
fn rest_braid_angles_are_accepted_from_5_to_50_degrees_only() {
    // MODEL.md 9: `rest_braid_angle` 5-50 deg (below the 54.7 deg neutral angle).
    for (degrees, valid) in [
        (4.99, false),
        (5.01, true),
        (20.0, true),
        (49.99, true),
        (50.01, false),
        (54.0, false),
    ] {
        let muscle = Muscle {
            rest_braid_angle: f64::to_radians(degrees),
            ..Muscle::default()
        };
        let result = muscle.validate("muscle");
        assert_eq!(
            result.is_ok(),
            valid,
            "rest braid angle {degrees} deg: {result:?}"
        );
        if !valid {
            assert_names(
                &message_of(result),
                &["muscle.rest_braid_angle", "5 to 50 degrees"],
            );
        }
    }
}

/// `average_seconds`: at most 8 time constants, each in [control_dt, 1000] s and greater than
/// the one before it; the error names the index, the value and the range.
#[test]
fn average_time_constants_must_increase_within_the_control_period_to_1000_seconds() {
    use mckibben_env::task::config::EnvConfig;
    let with = |times: &[f64]| EnvConfig {
        average_seconds: times.to_vec(),
        ..EnvConfig::default()
    };
    for valid in [
        vec![],
        vec![0.01],
        vec![0.1, 0.3, 1.0],
        vec![1000.0],
        (1..=8).map(f64::from).collect::<Vec<_>>(),
    ] {
        with(&valid)
            .validate()
            .unwrap_or_else(|error| panic!("{valid:?} must be accepted: {error}"));
    }
    let range = "in [control_dt = 0.01, 1000] and greater than the time constant before it";
    let cases: [(&[f64], &str); 6] = [
        (&[0.009], "average_seconds[0] = 0.009"),
        (&[1000.5], "average_seconds[0] = 1000.5"),
        (&[f64::NAN], "average_seconds[0] = NaN"),
        (&[0.5, 0.5], "average_seconds[1] = 0.5"),
        (&[0.1, 1.0, 0.3], "average_seconds[2] = 0.3"),
        (&[-1.0], "average_seconds[0] = -1"),
    ];
    for (times, named) in cases {
        assert_names(&message_of(with(times).validate()), &[named, range]);
    }
    let nine: Vec<f64> = (1..=9).map(f64::from).collect();
    assert_names(
        &message_of(with(&nine).validate()),
        &["average_seconds", "at most 8 time constants"],
    );
}
