//! Properties that must hold for every valid rig and every valve sequence (issue 6):
//! the state, observation and reward stay finite, pressures stay within [0, supply],
//! the angle stays within the stops, and the air used is finite and never decreases.
//!
//! Rigs come from the domain-randomisation distribution (MODEL.md section 8) with a
//! proptest-chosen seed, or are the default rig with hand-perturbed fields pushed towards
//! the edges of their valid ranges. Valve sequences hold each random command for a random
//! number of steps, so that muscles saturate at the supply, empty to the room and drive
//! the arm into its stops. Both valve models run; the orifice one at a 0.5 ms sub-step.

use mckibben_env::physics::muscle::ForceModel;
use mckibben_env::physics::rig::{Noise, Rig};
use mckibben_env::physics::simulator::generator;
use mckibben_env::physics::stability;
use mckibben_env::physics::valve::{ValveModel, Valves};
use mckibben_env::task::env::{EndReason, Env, EnvConfig};
use mckibben_env::task::randomize::Randomization;
use proptest::prelude::*;
use proptest::test_runner::{FileFailurePersistence, RngSeed, TestCaseError};
use rand::RngCore;
use std::sync::Arc;

const CONTROL_DT: f64 = 0.01;
const RAMP_SUBSTEP: f64 = 0.001;
const ORIFICE_SUBSTEP: f64 = 0.0005;

/// Few enough cases to run in seconds in a debug build, reproducibly (issue 17, item 7):
///
/// - the generator's seed is `PROPTEST_RNG_SEED` when set; otherwise fixed (`CI_SEED`) when
///   `CI=true`, so every CI run draws the same cases, and random elsewhere. The seed is
///   printed, and cargo test shows a failing test's output, so any failure can be rerun
///   with `PROPTEST_RNG_SEED=<seed> cargo test --test properties`;
/// - failures are persisted next to this file (`tests/properties.proptest-regressions`,
///   meant to be committed) and replayed first on every later run.
fn config() -> ProptestConfig {
    let mut config = ProptestConfig {
        cases: 64,
        failure_persistence: Some(Box::new(FileFailurePersistence::WithSource(
            "proptest-regressions",
        ))),
        ..ProptestConfig::default()
    };
    // `ProptestConfig::default()` has already read PROPTEST_RNG_SEED.
    let seed = match config.rng_seed {
        RngSeed::Fixed(seed) => seed,
        RngSeed::Random if std::env::var("CI").is_ok_and(|v| v.eq_ignore_ascii_case("true")) => {
            CI_SEED
        }
        RngSeed::Random => generator(None).next_u64(),
    };
    config.rng_seed = RngSeed::Fixed(seed);
    eprintln!("proptest seed {seed}: rerun with PROPTEST_RNG_SEED={seed}");
    config
}

/// The seed of CI runs (any fixed value; changing it draws a new fixed set of cases).
const CI_SEED: u64 = 17;

/// Random commands, each held for 1 to 40 control steps (up to 0.4 s: long enough to fill
/// or empty a muscle and to reach a stop).
fn valve_schedule() -> impl Strategy<Value = Vec<Valves>> {
    prop::collection::vec((0u8..16, 1usize..=40), 1..=15).prop_map(|segments| {
        segments
            .into_iter()
            .flat_map(|(bits, hold)| std::iter::repeat_n(Valves::from_bits(bits), hold))
            .collect()
    })
}

fn randomized_rig() -> impl Strategy<Value = (Rig, Noise)> {
    any::<u64>().prop_map(|seed| {
        Randomization::default()
            .sample(
                &Rig::default(),
                &Noise::default(),
                &mut generator(Some(seed)),
            )
            .expect("the default randomisation always yields a valid rig")
    })
}

/// The default rig with its dynamic, supply and valve fields spread over (and to the edges
/// of) their valid ranges, and sensor quantisation on.
fn perturbed_rig() -> impl Strategy<Value = (Rig, Noise)> {
    (
        (
            0.01f64..1.0,
            0.0f64..3.0,
            0.02f64..0.15,
            1e5f64..1e6,
            0.0f64..=1.0,
        ),
        (
            1e5f64..1e7,
            1e5f64..1e7,
            2e-10f64..5e-9,
            0.0f64..=CONTROL_DT,
            1.0f64..=1.4,
        ),
        (0.0f64..5e-5, prop::bool::ANY, 0.0f64..0.01, 0.0f64..5e3),
    )
        .prop_map(
            |(
                (inertia, damping, precontraction, supply_pressure, initial_fraction),
                (fill_rate, vent_rate, sonic_conductance, valve_delay, polytropic_index),
                (dead_volume, ideal, angle_quantum, pressure_quantum),
            )| {
                let rig = Rig {
                    inertia,
                    damping,
                    precontraction,
                    supply_pressure,
                    initial_pressure: initial_fraction * supply_pressure,
                    fill_rate,
                    vent_rate,
                    sonic_conductance,
                    valve_delay,
                    polytropic_index,
                    dead_volume,
                    force_model: if ideal {
                        ForceModel::Ideal
                    } else {
                        ForceModel::Thesis
                    },
                    ..Rig::default()
                };
                let noise = Noise {
                    angle_quantum,
                    pressure_quantum,
                    ..Noise::default()
                };
                (rig, noise)
            },
        )
}

fn valve_model() -> impl Strategy<Value = ValveModel> {
    prop_oneof![Just(ValveModel::Ramp), Just(ValveModel::Orifice)]
}

/// Runs one episode of `schedule` on `rig` and checks every invariant after every step.
fn check_episode(
    rig: Rig,
    noise: Noise,
    valve_model: ValveModel,
    seed: u64,
    schedule: &[Valves],
) -> Result<(), TestCaseError> {
    let fixed = if valve_model == ValveModel::Orifice {
        ORIFICE_SUBSTEP
    } else {
        RAMP_SUBSTEP
    };
    // The properties are claimed for a sub-step RK4 resolves on the rig: the orifice
    // model's air spring and chambers (stability::stepping_rate) can need one below
    // ORIFICE_SUBSTEP on a perturbed rig (the persisted case: a large valve, C = 4.9e-9,
    // on chambers without dead volume, and a light arm, J = 0.01 kg m^2), which the env then
    // rightly rejects. Such a rig runs at the largest divisor of the control period below
    // the largest sub-step it admits.
    let geometry = rig
        .geometry()
        .map_err(|error| TestCaseError::fail(format!("rig rejected: {error}; {rig:?}")))?;
    let substep = if stability::resolves(&geometry, valve_model, fixed) {
        fixed
    } else {
        let largest = stability::largest_substep(&geometry, valve_model);
        CONTROL_DT / ((CONTROL_DT / largest).floor() + 1.0)
    };
    let config = EnvConfig {
        rig,
        valve_model,
        noise,
        control_dt: CONTROL_DT,
        substep,
        ..EnvConfig::default()
    }
    .with_episode_steps(schedule.len());
    let size = config.observation_size();
    let mut env = Env::new(Arc::new(config))
        .map_err(|error| TestCaseError::fail(format!("rig rejected: {error}; {rig:?}")))?;
    let mut observation = vec![0.0f32; size];
    env.reset(Some(seed), &mut observation)
        .expect("a valid env resets");
    prop_assert!(
        observation.iter().all(|x| x.is_finite()),
        "reset observation {observation:?}"
    );
    let (theta_min, theta_max) = (
        env.simulator().geometry().joint.theta_min,
        env.simulator().geometry().joint.theta_max,
    );
    let supply = rig.supply_pressure;
    let mut air_used = env.simulator().air_used();
    for (step, valves) in schedule.iter().enumerate() {
        let outcome = env
            .step(*valves, &mut observation)
            .expect("step within the episode");
        let state = *env.simulator().state();
        let context = format!("step {step}, valves {valves:?}, state {state:?}");
        prop_assert!(state.is_finite(), "non-finite state at {context}");
        prop_assert!(
            outcome.reason != EndReason::NumericalError,
            "numerical error at {context}"
        );
        prop_assert!(
            outcome.reward.is_finite(),
            "reward {} at {context}",
            outcome.reward
        );
        prop_assert!(
            observation.iter().all(|x| x.is_finite()),
            "observation {observation:?} at {context}"
        );
        for (name, pressure) in [("p1", state.pressure1), ("p2", state.pressure2)] {
            prop_assert!(
                (0.0..=supply).contains(&pressure),
                "{name} = {pressure} Pa outside [0, {supply}] at {context}"
            );
        }
        prop_assert!(
            (theta_min..=theta_max).contains(&state.theta),
            "theta outside the stops [{theta_min}, {theta_max}] at {context}"
        );
        let used = env.simulator().air_used();
        prop_assert!(
            used.is_finite() && used >= air_used,
            "air used went from {air_used} to {used} standard litres at {context}"
        );
        air_used = used;
    }
    Ok(())
}

proptest! {
    // Half the cases from each strategy: as many per strategy as the other properties have.
    #![proptest_config(ProptestConfig { cases: 2 * config().cases, ..config() })]

    #[test]
    fn randomized_and_perturbed_rigs_keep_state_finite_and_within_bounds(
        (rig, noise) in prop_oneof![randomized_rig(), perturbed_rig()],
        valve_model in valve_model(),
        seed in any::<u64>(),
        schedule in valve_schedule(),
    ) {
        check_episode(rig, noise, valve_model, seed, &schedule)?;
    }
}
