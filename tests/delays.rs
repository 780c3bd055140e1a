//! Sensor latency and command delay (`physics::timing::Delays`, docs/MODEL.md "Sensor latency
//! and command delay"): readings shifted by whole periods, commands reaching the valves late
//! by a fixed delay plus a seeded jitter, the same in every lane of a batch, and refused out
//! of range.

use mckibben_env::physics::plant::{advance_lanes, RigLanes, State, Stepping};
use mckibben_env::physics::rig::{Noise, Rig};
use mckibben_env::physics::simulator::Simulator;
use mckibben_env::physics::timing::Delays;
use mckibben_env::physics::valve::{ValveModel, Valves};
use mckibben_env::task::batch::{Autoreset, Batch};
use mckibben_env::task::env::{Env, EnvConfig};
use mckibben_env::task::randomize::Randomization;
use mckibben_env::task::target::Target;
use std::sync::Arc;

mod common;
use common::{step_from_rest, valve_sequence};

/// A simulator of `rig` (10 ms steps of 1 ms sub-steps) with `delays`, seeded and reset.
fn simulator(rig: &Rig, model: ValveModel, noise: Noise, delays: Delays, seed: u64) -> Simulator {
    let mut simulator = Simulator::new(rig, model, noise, 0.01, 0.001, Some(seed))
        .expect("valid")
        .with_delays(delays)
        .expect("valid delays");
    simulator.reset(None);
    simulator
}

fn bits(state: &State) -> [u64; 5] {
    [
        state.theta,
        state.omega,
        state.pressure1,
        state.pressure2,
        state.air_mass,
    ]
    .map(f64::to_bits)
}

fn reading_bits(m: &mckibben_env::physics::sensor::Measurement) -> [u64; 3] {
    [m.angle, m.pressure1, m.pressure2].map(f64::to_bits)
}

#[test]
fn a_sensor_latency_of_k_steps_shows_exactly_the_readings_of_k_steps_earlier() {
    // Noise on and quantised: the latency draws nothing, so the delayed sensor shows the very
    // readings (noise included) of the undelayed one, k periods late; the first reading of an
    // episode stands for the periods before it, after every reset.
    let noise = Noise {
        pressure_quantum: 500.0,
        ..Noise::default()
    };
    let actions = valve_sequence(120, 9);
    for model in [ValveModel::Ramp, ValveModel::Orifice] {
        for k in [1, 4] {
            let latency = Delays {
                sensor_latency_steps: k,
                ..Delays::default()
            };
            let mut plain = simulator(&Rig::default(), model, noise, Delays::default(), 5);
            let mut delayed = simulator(&Rig::default(), model, noise, latency, 5);
            for episode in 0..2u64 {
                let mut shown = vec![plain.reset(Some(episode))];
                let mut late = vec![delayed.reset(Some(episode))];
                for &valves in &actions {
                    shown.push(plain.step(valves));
                    late.push(delayed.step(valves));
                    assert_eq!(
                        bits(plain.state()),
                        bits(delayed.state()),
                        "the truth is the same"
                    );
                }
                for (n, reading) in late.iter().enumerate() {
                    assert_eq!(
                        reading_bits(reading),
                        reading_bits(&shown[n.saturating_sub(k)]),
                        "{model:?}, latency {k}, episode {episode}, step {n}"
                    );
                }
            }
        }
    }
}

#[test]
fn an_env_with_sensor_latency_observes_the_readings_of_k_steps_earlier() {
    let config = |k| EnvConfig {
        delays: Delays {
            sensor_latency_steps: k,
            ..Delays::default()
        },
        ..EnvConfig::default()
    };
    let readings = |k: usize| -> Vec<[u64; 3]> {
        let config = config(k);
        let mut env = Env::new(Arc::new(config.clone())).expect("valid");
        let mut observation = vec![0.0; config.observation_size()];
        env.reset(Some(3), &mut observation).expect("reset");
        let mut readings = vec![reading_bits(env.measurement())];
        for valves in valve_sequence(60, 2) {
            env.step(valves, &mut observation).expect("step");
            readings.push(reading_bits(env.measurement()));
        }
        readings
    };
    let (plain, late) = (readings(0), readings(3));
    for (n, reading) in late.iter().enumerate() {
        assert_eq!(reading, &plain[n.saturating_sub(3)], "step {n}");
    }
}

#[test]
fn a_command_delay_on_the_ramp_model_starts_the_pressure_rise_that_much_later() {
    // Inlet 1 opens at the step's start, delayed by d: muscle 1's pressure holds for d
    // (rounded to the 1 ms sub-steps: the valves switch on the first sub-step whose midpoint
    // is past d) and then rises at the fill rate, so at the step's end it has risen by
    // fill_rate (control_dt - held sub-steps x 1 ms); the step equals the held sub-steps under
    // the previous valves followed by the rest under the command.
    let rig = Rig::default();
    let ten_substeps = Stepping {
        valve_model: ValveModel::Ramp,
        control_dt: 0.01,
        substeps: 10,
    };
    let one_substep = Stepping {
        control_dt: 0.001,
        substeps: 1,
        ..ten_substeps
    };
    let inlet1 = Valves([true, false, false, false]);
    let start = rig.initial_pressure;
    for (delay, held) in [
        (0.0, 0usize),
        (0.0004, 0),
        (0.0006, 1),
        (0.0032, 3),
        (0.0068, 7),
        (0.0099, 10),
    ] {
        let delayed = step_from_rest(&rig, ten_substeps, Valves::default(), inlet1, delay);
        let rise = delayed.pressure1 - start;
        let expected_rise = rig.fill_rate * (0.01 - held as f64 * 0.001);
        assert!(
            (rise - expected_rise).abs() <= 1e-9 * expected_rise.max(1.0),
            "delay {delay} s: rise {rise} Pa, expected {expected_rise} Pa ({held} sub-steps held)"
        );
        assert_eq!(delayed.pressure2, start, "muscle 2 stays closed");
        // The mechanics: the same as stepping sub-step by sub-step with the valves switched
        // after `held` of them.
        let geometry = rig.geometry().expect("valid");
        let constants = RigLanes::gather([&geometry]);
        let mut expected = [State::at_rest(&geometry)];
        for k in 0..10 {
            let valves = if k < held { Valves::default() } else { inlet1 };
            advance_lanes(
                &constants,
                &one_substep,
                &mut expected,
                &[valves],
                &[valves],
                &[0.0],
            );
        }
        for (name, measured, wanted) in [
            ("theta", delayed.theta, expected[0].theta),
            ("omega", delayed.omega, expected[0].omega),
            ("pressure1", delayed.pressure1, expected[0].pressure1),
            ("air_mass", delayed.air_mass, expected[0].air_mass),
        ] {
            assert!(
                (measured - wanted).abs() <= 1e-9 * wanted.abs().max(1e-12),
                "delay {delay} s: {name} {measured:e}, sub-step by sub-step {wanted:e}"
            );
        }
        assert!(
            (held < 10) == (delayed.air_mass > 0.0),
            "air is drawn once the inlet opens"
        );
    }
}

#[test]
fn the_orifice_models_valve_delay_and_the_command_delay_add_up() {
    // valve_delay a with a command delay b steps exactly as valve_delay a + b without one.
    let actions = valve_sequence(200, 4);
    let (a, b) = (0.0021, 0.0033);
    let with_rig_delay = |valve_delay: f64| Rig {
        valve_delay,
        ..Rig::default()
    };
    let command_delay = Delays {
        command_delay: b,
        ..Delays::default()
    };
    let mut split = simulator(
        &with_rig_delay(a),
        ValveModel::Orifice,
        Noise::off(),
        command_delay,
        1,
    );
    let mut summed = simulator(
        &with_rig_delay(a + b),
        ValveModel::Orifice,
        Noise::off(),
        Delays::default(),
        1,
    );
    let mut undelayed = simulator(
        &with_rig_delay(a),
        ValveModel::Orifice,
        Noise::off(),
        Delays::default(),
        1,
    );
    let mut differs = false;
    for &valves in &actions {
        split.step(valves);
        summed.step(valves);
        undelayed.step(valves);
        assert_eq!(bits(split.state()), bits(summed.state()));
        differs |= bits(split.state()) != bits(undelayed.state());
    }
    assert!(differs, "the command delay changes the trajectory");
}

#[test]
fn each_steps_delay_is_the_fixed_delay_plus_a_seeded_draw_within_the_jitter() {
    // Each step of a jittered simulator equals a step of a copy whose fixed delay is the draw
    // its generator gives (in [d, d + jitter]); the draws cover the interval.
    let jittered = Delays {
        command_delay: 0.002,
        command_jitter: 0.004,
        ..Delays::default()
    };
    for model in [ValveModel::Ramp, ValveModel::Orifice] {
        let mut sim = simulator(&Rig::default(), model, Noise::off(), jittered, 8);
        let mut drawn = Vec::new();
        for valves in valve_sequence(300, 6) {
            let mut copy = sim.clone();
            let delay = jittered.draw_command_delay(copy.rng());
            assert!((0.002..=0.006).contains(&delay), "{delay}");
            drawn.push(delay);
            let mut fixed = sim.clone();
            fixed
                .set_delays(Delays {
                    command_delay: delay,
                    command_jitter: 0.0,
                    ..jittered
                })
                .expect("valid");
            fixed.step(valves);
            sim.step(valves);
            assert_eq!(bits(sim.state()), bits(fixed.state()), "{model:?}");
        }
        let (low, high) = drawn
            .iter()
            .fold((f64::MAX, f64::MIN), |(l, h), &d| (l.min(d), h.max(d)));
        assert!(
            low < 0.0021 && high > 0.0059,
            "{model:?}: draws in [{low}, {high}]"
        );
    }
}

fn jittered_config(seed_salt: u32) -> (EnvConfig, Vec<Valves>) {
    let config = EnvConfig {
        delays: Delays {
            sensor_latency_steps: 2,
            command_delay: 0.002,
            command_jitter: 0.003,
        },
        target: Target::Steps { hold: 0.2 },
        randomize: Some(Randomization {
            orifice_probability: 0.5,
            ..Randomization::default()
        }),
        ..EnvConfig::default()
    }
    .with_episode_steps(40);
    (config, valve_sequence(130, seed_salt))
}

/// The observations and rewards of a single env seeded `seed` under `actions`, reset (unseeded)
/// where an episode ends.
fn run_single(config: &EnvConfig, seed: u64, actions: &[Valves]) -> Vec<(Vec<f32>, f64)> {
    let mut env = Env::new(Arc::new(config.clone())).expect("valid");
    let mut observation = vec![0.0; config.observation_size()];
    env.reset(Some(seed), &mut observation).expect("reset");
    let mut out = vec![(observation.clone(), 0.0)];
    for action in actions {
        if env.is_done() {
            env.reset(None, &mut observation).expect("reset");
            out.push((observation.clone(), 0.0));
            continue;
        }
        let outcome = env.step(*action, &mut observation).expect("step");
        out.push((observation.clone(), outcome.reward));
    }
    out
}

#[test]
fn jittered_envs_repeat_bit_for_bit_with_a_seed_and_differ_between_seeds() {
    let (config, actions) = jittered_config(1);
    let first = run_single(&config, 11, &actions);
    assert_eq!(first, run_single(&config, 11, &actions), "same seed");
    assert_ne!(first, run_single(&config, 12, &actions), "another seed");
    // The jitter alone (noise off, one rig) changes the trajectory with the seed too.
    let jitter_only = EnvConfig {
        noise: Noise::off(),
        randomize: None,
        target: Target::Steps { hold: 0.2 },
        ..config.clone()
    };
    assert_ne!(
        run_single(&jitter_only, 11, &actions),
        run_single(&jitter_only, 12, &actions),
        "the jitter is drawn from the seeded generator"
    );
}

#[test]
fn lanes_with_delays_equal_single_envs() {
    // 9 lanes: two lockstep groups (which draw each lane's delay from its own generator) and a
    // lane stepped alone; half the episodes draw the orifice model, so groups also step lane
    // by lane. Each lane follows the single env seeded like it.
    let (config, actions) = jittered_config(5);
    let lanes = 9;
    let mut batch = Batch::new(lanes, config.clone(), Autoreset::NextStep).expect("valid");
    let seeds: Vec<Option<u64>> = (0..lanes as u64).map(|i| Some(200 + i)).collect();
    batch.reset(&seeds, None).expect("reset");
    let size = batch.observation_size();
    let mut out: Vec<Vec<(Vec<f32>, f64)>> = (0..lanes)
        .map(|i| vec![(batch.observations[i * size..(i + 1) * size].to_vec(), 0.0)])
        .collect();
    for action in &actions {
        batch.step(&vec![*action; lanes]).expect("step");
        for (i, lane) in out.iter_mut().enumerate() {
            lane.push((
                batch.observations[i * size..(i + 1) * size].to_vec(),
                batch.outcomes[i].outcome.reward,
            ));
        }
    }
    for (i, lane) in out.iter().enumerate() {
        assert_eq!(
            lane,
            &run_single(&config, 200 + i as u64, &actions),
            "lane {i}"
        );
    }
}

#[test]
fn out_of_range_delays_are_refused_by_name_and_change_nothing() {
    let refused = |delays: Delays, valve_model: ValveModel, valve_delay: f64| {
        let config = EnvConfig {
            delays,
            valve_model,
            rig: Rig {
                valve_delay,
                ..Rig::default()
            },
            ..EnvConfig::default()
        };
        Env::new(Arc::new(config)).expect_err("refused").to_string()
    };
    // (delays, valve model, the rig's valve delay [s], what the message must name)
    let cases: [(Delays, ValveModel, f64, &[&str]); 4] = [
        (
            Delays {
                command_delay: 0.011,
                ..Delays::default()
            },
            ValveModel::Ramp,
            0.0,
            &["delays.command_delay", "0.011", "< control_dt = 0.01"],
        ),
        (
            Delays {
                command_jitter: -1e-3,
                ..Delays::default()
            },
            ValveModel::Ramp,
            0.0,
            &["delays.command_jitter", "-0.001"],
        ),
        (
            Delays {
                sensor_latency_steps: 5000,
                ..Delays::default()
            },
            ValveModel::Ramp,
            0.0,
            &["delays.sensor_latency_steps", "[0, 1000]"],
        ),
        // With the orifice model the valve delay counts: 6 ms + 4 ms fill the whole period.
        (
            Delays {
                command_delay: 0.004,
                ..Delays::default()
            },
            ValveModel::Orifice,
            0.006,
            &["delays.command_delay", "Rig.valve_delay = 0.006"],
        ),
    ];
    for (delays, valve_model, valve_delay, names) in cases {
        let text = refused(delays, valve_model, valve_delay);
        for name in names {
            assert!(text.contains(name), "{name:?} not in {text}");
        }
    }

    // A simulator keeps its delays when others are refused.
    let kept = Delays {
        command_delay: 0.003,
        command_jitter: 0.001,
        sensor_latency_steps: 2,
    };
    let mut sim = simulator(&Rig::default(), ValveModel::Ramp, Noise::default(), kept, 4);
    let mut untouched = sim.clone();
    let bad = Delays {
        command_jitter: 0.008,
        ..kept
    };
    assert!(sim.set_delays(bad).is_err());
    assert_eq!(sim.delays(), &kept);
    for valves in valve_sequence(30, 1) {
        assert_eq!(
            reading_bits(&sim.step(valves)),
            reading_bits(&untouched.step(valves))
        );
    }
}
