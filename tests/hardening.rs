//! Edges of the core found by hostile use (issue 38): ranges that can never give a valid
//! rig are refused when built, naming the field and the bound; error messages stay bounded
//! whatever the value; every randomised field of every draw lies in its own range.

use mckibben_env::error::{Error, MAX_MESSAGE_CHARS, MAX_VALUE_CHARS};
use mckibben_env::physics::muscle::{
    Muscle, BLADDER_MODULUS_RANGE, BRAID_ANGLE_RANGE, REST_LENGTH_RANGE, REST_RADIUS_RANGE,
    WALL_THICKNESS_RANGE,
};
use mckibben_env::physics::rig::{
    Noise, Rig, DAMPING_RANGE, INERTIA_RANGE, PRECONTRACTION_RANGE, PULLEY_RADIUS_RANGE,
    SONIC_CONDUCTANCE_RANGE, SUPPLY_PRESSURE_RANGE, VALVE_RATE_RANGE,
};
use mckibben_env::physics::simulator::generator;
use mckibben_env::task::config::EnvConfig;
use mckibben_env::task::randomize::Randomization;

fn rejection(randomization: Randomization) -> String {
    randomization
        .validate()
        .expect_err("ranges that give no valid rig must be refused")
        .to_string()
}

/// A change of a default value, one case of a table of invalid values.
type Change<T> = fn(&mut T);

#[test]
fn ranges_beyond_a_plausible_bound_are_refused_naming_the_field_and_the_bound() {
    // (change, field of Randomization named, bound named)
    let cases: [(Change<Randomization>, &str, &str); 7] = [
        (|r| r.inertia = (1e3, 1e4), "inertia", "upper bound 10"),
        (
            |r| r.supply_pressure = (1e3, 2e4),
            "supply_pressure",
            "lower bound 50000",
        ),
        (
            |r| r.rest_length = (3.0, 4.0),
            "rest_length",
            "upper bound 2",
        ),
        (
            |r| r.bladder_modulus = (1e9, 2e9),
            "bladder_modulus",
            "upper bound 100000000",
        ),
        (
            |r| r.valve_rate = (1e10, 1e11),
            "valve_rate",
            "upper bound 1000000000",
        ),
        // Pulley radius e0 L0 / theta_max of at most 0.1 * 0.25 / 1e3 m: below 1 mm.
        (
            |r| r.stop_angle = (1e3, 2e3),
            "stop_angle",
            "Rig.pulley_radius",
        ),
        (
            |r| {
                r.wall_thickness = (0.03, 0.04);
                r.rest_radius = (0.004, 0.006)
            },
            "wall_thickness",
            "thinner than the largest rest_radius",
        ),
    ];
    for (change, field, bound) in cases {
        let mut randomization = Randomization::default();
        change(&mut randomization);
        let message = rejection(randomization);
        let field = format!("Randomization.{field}");
        assert!(message.contains(&field), "{message:?} names {field:?}");
        assert!(message.contains(bound), "{message:?} names {bound:?}");
        // What validate refuses, sampling could never have given.
        let mut rng = generator(Some(0));
        assert!(randomization
            .sample(&Rig::default(), &Noise::default(), &mut rng)
            .is_err());
    }
}

#[test]
fn ranges_that_only_partly_cross_a_bound_are_kept_and_redrawn() {
    // Half of these inertias are plausible: the draws beyond 10 kg m^2 are re-drawn.
    let partly = Randomization {
        inertia: (5.0, 15.0),
        ..Randomization::default()
    };
    partly
        .validate()
        .expect("a range meeting the bound is valid");
    let mut rng = generator(Some(3));
    for _ in 0..50 {
        let (rig, _) = partly
            .sample(&Rig::default(), &Noise::default(), &mut rng)
            .expect("a valid rig");
        assert!((5.0..=INERTIA_RANGE.1).contains(&rig.inertia));
    }
    Randomization::default()
        .validate()
        .expect("the default ranges are valid");
}

#[test]
fn an_error_message_shows_a_long_value_cut() {
    let config = EnvConfig {
        average_seconds: (1..=1_000_000).map(|k| k as f64 * 0.01).collect(),
        ..EnvConfig::default()
    };
    let message = config
        .validate()
        .expect_err("too many averages")
        .to_string();
    assert!(message.contains("average_seconds"), "{message}");
    assert!(message.contains("more characters"), "{message}");
    assert!(message.chars().count() < MAX_VALUE_CHARS + 200, "{message}");
    let long = Error::parameter("field", "x".repeat(10 * MAX_MESSAGE_CHARS), "anything");
    assert!(long.to_string().chars().count() < MAX_VALUE_CHARS + 100);
}

fn widened((low, high): (f64, f64), mismatch: f64) -> (f64, f64) {
    (low * (1.0 - mismatch), high * (1.0 + mismatch))
}

fn assert_within(field: &str, value: f64, (low, high): (f64, f64)) {
    assert!(
        (low..=high).contains(&value),
        "{field} = {value} outside [{low}, {high}]"
    );
}

/// Each muscle field lies in its range widened by the mismatch, and in the plausible range.
fn assert_muscle_within(name: &str, muscle: &Muscle, ranges: &Randomization) {
    let m = ranges.mismatch;
    for (field, value, range, plausible) in [
        (
            "rest_length",
            muscle.rest_length,
            ranges.rest_length,
            REST_LENGTH_RANGE,
        ),
        (
            "rest_radius",
            muscle.rest_radius,
            ranges.rest_radius,
            REST_RADIUS_RANGE,
        ),
        (
            "rest_braid_angle",
            muscle.rest_braid_angle,
            ranges.rest_braid_angle,
            BRAID_ANGLE_RANGE,
        ),
        (
            "wall_thickness",
            muscle.wall_thickness,
            ranges.wall_thickness,
            WALL_THICKNESS_RANGE,
        ),
        (
            "bladder_modulus",
            muscle.bladder_modulus,
            ranges.bladder_modulus,
            BLADDER_MODULUS_RANGE,
        ),
    ] {
        assert_within(&format!("{name}.{field}"), value, widened(range, m));
        assert_within(&format!("{name}.{field}"), value, plausible);
    }
    assert!(muscle.wall_thickness < muscle.rest_radius);
}

#[test]
fn every_randomised_field_of_every_draw_lies_in_its_own_range() {
    let ranges = Randomization::default();
    let base = Rig::default();
    let base_noise = Noise::default();
    let mut rng = generator(Some(11));
    for _ in 0..2000 {
        let (rig, noise) = ranges
            .sample(&base, &base_noise, &mut rng)
            .expect("default ranges give valid rigs");
        assert_muscle_within("muscle1", &rig.muscle1, &ranges);
        assert_muscle_within("muscle2", &rig.muscle2, &ranges);
        assert_within("precontraction", rig.precontraction, ranges.precontraction);
        assert_within("inertia", rig.inertia, ranges.inertia);
        assert_within("damping", rig.damping, ranges.damping);
        assert_within(
            "supply_pressure",
            rig.supply_pressure,
            ranges.supply_pressure,
        );
        assert_eq!(rig.initial_pressure, 0.5 * rig.supply_pressure);
        assert_within("fill_rate", rig.fill_rate, ranges.valve_rate);
        assert_within("vent_rate", rig.vent_rate, ranges.valve_rate);
        assert_within(
            "sonic_conductance",
            rig.sonic_conductance,
            ranges.sonic_conductance,
        );
        // The stop angle sets the pulley: theta_max = e0 min(L0) / Rp lies in its range.
        let stop = rig.precontraction * rig.muscle1.rest_length.min(rig.muscle2.rest_length)
            / rig.pulley_radius;
        assert_within(
            "stop_angle",
            stop,
            (
                ranges.stop_angle.0 * (1.0 - 1e-12),
                ranges.stop_angle.1 * (1.0 + 1e-12),
            ),
        );
        assert_within("pulley_radius", rig.pulley_radius, PULLEY_RADIUS_RANGE);
        for (field, value, plausible) in [
            ("inertia", rig.inertia, INERTIA_RANGE),
            ("damping", rig.damping, DAMPING_RANGE),
            ("precontraction", rig.precontraction, PRECONTRACTION_RANGE),
            (
                "supply_pressure",
                rig.supply_pressure,
                SUPPLY_PRESSURE_RANGE,
            ),
            ("fill_rate", rig.fill_rate, VALVE_RATE_RANGE),
            ("vent_rate", rig.vent_rate, VALVE_RATE_RANGE),
            (
                "sonic_conductance",
                rig.sonic_conductance,
                SONIC_CONDUCTANCE_RANGE,
            ),
        ] {
            assert_within(field, value, plausible);
        }
        // The fields randomisation leaves alone are the base rig's.
        assert_eq!(rig.force_model, base.force_model);
        assert_eq!(rig.critical_ratio, base.critical_ratio);
        assert_eq!(rig.laminar_ratio, base.laminar_ratio);
        assert_eq!(rig.polytropic_index, base.polytropic_index);
        assert_eq!(rig.dead_volume, base.dead_volume);
        assert_eq!(rig.temperature, base.temperature);
        assert_eq!(rig.atmosphere, base.atmosphere);
        assert_eq!(rig.valve_delay, base.valve_delay);
        // The noise scales both standard deviations by one factor in its range.
        let scale = noise.angle_noise / base_noise.angle_noise;
        assert_within("noise_scale", scale, ranges.noise_scale);
        assert!((noise.pressure_noise / base_noise.pressure_noise - scale).abs() < 1e-12);
        noise.validate().expect("a drawn noise is valid");
        rig.geometry().expect("a drawn rig is valid");
    }
}

/// With `observe_rig` and `observe_fitted_rig`, after every reset (the first and later ones,
/// each on a freshly drawn rig) the observation's rig entries hold the driven rig's values over
/// the nominal rig's, within the entries' bounds, and nothing else.
#[test]
fn the_observed_rig_entries_are_the_values_of_the_rig_driven_after_every_reset() {
    use mckibben_env::physics::valve::Valves;
    use mckibben_env::task::env::Env;
    use mckibben_env::task::observation::{layout, rig_entries, rig_start, RIG_ENTRIES};
    use std::sync::Arc;

    let config = EnvConfig {
        randomize: Some(Randomization::default()),
        observe_rig: true,
        observe_fitted_rig: true,
        episode_seconds: 0.2,
        ..EnvConfig::default()
    };
    let entries = layout(&config);
    let first = rig_start(&config);
    let mut env = Env::new(Arc::new(config.clone())).expect("a valid configuration");
    let mut observation = vec![0.0f32; config.observation_size()];
    let inertia = RIG_ENTRIES
        .iter()
        .position(|entry| entry.name == "inertia")
        .expect("an inertia entry");
    let mut distinct = std::collections::BTreeSet::new();
    for episode in 0..40u64 {
        env.reset(
            if episode % 3 == 0 {
                Some(episode)
            } else {
                None
            },
            &mut observation,
        )
        .expect("reset");
        let rig = &env.simulator().geometry().rig;
        for (k, entry) in rig_entries(&config).enumerate() {
            let observed = observation[first + k];
            assert_eq!(
                observed,
                entry.value(rig) as f32,
                "{} at episode {episode}",
                entry.name
            );
            let bounds = &entries[first + k];
            assert!(
                bounds.low <= observed && observed <= bounds.high,
                "{} = {observed}",
                entry.name
            );
        }
        distinct.insert(observation[first + inertia].to_bits());
        // Play part of the episode so that the next reset starts from a used env.
        for _ in 0..(episode % 25) {
            if env
                .step(Valves::from_bits(episode as u8 & 15), &mut observation)
                .is_err()
                || env.is_done()
            {
                break;
            }
        }
    }
    assert!(
        distinct.len() > 20,
        "the rigs drawn differ: {} inertias",
        distinct.len()
    );
}
