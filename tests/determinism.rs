//! Sensors, seeding and batches: noise-free readings are the truth, seeds reproduce
//! trajectories bit for bit, and a lane does not depend on its batch or the thread count.

use mckibben_env::physics::rig::{Noise, Rig};
use mckibben_env::physics::simulator::Simulator;
use mckibben_env::physics::valve::{ValveModel, Valves};
use mckibben_env::task::batch::{Autoreset, Batch, PARALLEL_THRESHOLD};
use mckibben_env::task::env::{EndReason, Env, EnvConfig};
use mckibben_env::task::randomize::Randomization;
use mckibben_env::task::target::Target;
use std::sync::Arc;

mod common;
use common::valve_sequence;

/// The default rig with ramp valves, 10 ms control steps of 1 ms sub-steps, its generator
/// seeded with `seed` and reset.
fn seeded_ramp_simulator(noise: Noise, seed: u64) -> Simulator {
    let mut simulator = Simulator::new(
        &Rig::default(),
        ValveModel::Ramp,
        noise,
        0.01,
        0.001,
        Some(seed),
    )
    .unwrap();
    simulator.reset(None);
    simulator
}

fn measured_trajectory(seed: u64, noise: Noise) -> Vec<[f64; 3]> {
    let mut simulator =
        Simulator::new(&Rig::default(), ValveModel::Ramp, noise, 0.01, 0.001, None).unwrap();
    simulator.reset(Some(seed));
    valve_sequence(200, 7)
        .into_iter()
        .map(|v| {
            let m = simulator.step(v);
            [m.angle, m.pressure1, m.pressure2]
        })
        .collect()
}

#[test]
fn noise_off_gives_measurement_equal_to_truth() {
    let mut simulator = Simulator::new(
        &Rig::default(),
        ValveModel::Orifice,
        Noise::off(),
        0.01,
        0.0005,
        Some(3),
    )
    .unwrap();
    simulator.reset(None);
    for valves in valve_sequence(100, 1) {
        let m = simulator.step(valves);
        let s = *simulator.state();
        assert_eq!(
            (m.angle, m.pressure1, m.pressure2),
            (s.theta, s.pressure1, s.pressure2)
        );
    }
}

#[test]
fn measurement_noise_has_the_configured_deviation() {
    let noise = Noise::default();
    let mut simulator = seeded_ramp_simulator(noise, 5);
    let samples: Vec<f64> = (0..20_000).map(|_| simulator.measure().angle).collect();
    let mean = samples.iter().sum::<f64>() / samples.len() as f64;
    let deviation =
        (samples.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / samples.len() as f64).sqrt();
    assert!(mean.abs() < 1e-4, "angle noise mean {mean}");
    assert!(
        (deviation / noise.angle_noise - 1.0).abs() < 0.03,
        "angle noise deviation {deviation}, configured {}",
        noise.angle_noise
    );
}

#[test]
fn quantisation_rounds_readings_to_the_step() {
    let noise = Noise {
        angle_quantum: 0.01,
        pressure_quantum: 5e3,
        ..Noise::default()
    };
    let mut simulator = seeded_ramp_simulator(noise, 5);
    for valves in valve_sequence(50, 2) {
        let m = simulator.step(valves);
        assert!(
            ((m.angle / 0.01) - (m.angle / 0.01).round()).abs() < 1e-9,
            "angle {} not on the 0.01 grid",
            m.angle
        );
        assert!(((m.pressure1 / 5e3) - (m.pressure1 / 5e3).round()).abs() < 1e-9);
    }
}

#[test]
fn same_seed_gives_identical_trajectory_and_different_seeds_different_noise() {
    let a = measured_trajectory(42, Noise::default());
    let b = measured_trajectory(42, Noise::default());
    let c = measured_trajectory(43, Noise::default());
    assert_eq!(a, b, "same seed, same trajectory");
    assert_ne!(a, c, "different seeds, different noise");
    // The truth underneath does not depend on the noise seed.
    assert_eq!(
        measured_trajectory(1, Noise::off()),
        measured_trajectory(2, Noise::off())
    );
}

/// With the response entries, whose memory of the readings and valves each lane keeps.
fn config(target: Target, randomization: Option<Randomization>, episode_steps: usize) -> EnvConfig {
    EnvConfig {
        target,
        randomize: randomization,
        observe_response: true,
        ..EnvConfig::default()
    }
    .with_episode_steps(episode_steps)
}

/// An env of `config` reset with `seed`, and its observation buffer.
fn reset_env(config: &EnvConfig, seed: u64) -> (Env, Vec<f32>) {
    let mut env = Env::new(Arc::new(config.clone())).unwrap();
    let mut observation = vec![0.0; config.observation_size()];
    env.reset(Some(seed), &mut observation).unwrap();
    (env, observation)
}

fn run_single(config: &EnvConfig, seed: u64, actions: &[Valves]) -> Vec<(Vec<f32>, f64)> {
    let (mut env, mut observation) = reset_env(config, seed);
    let mut out = vec![(observation.clone(), 0.0)];
    for action in actions {
        if env.is_done() {
            // Mirror the batch's next-step autoreset: an unseeded reset, action ignored.
            env.reset(None, &mut observation).unwrap();
            out.push((observation.clone(), 0.0));
            continue;
        }
        let outcome = env.step(*action, &mut observation).unwrap();
        out.push((observation.clone(), outcome.reward));
    }
    out
}

fn run_batch(
    config: &EnvConfig,
    lanes: usize,
    seed: u64,
    actions: &[Valves],
) -> Vec<Vec<(Vec<f32>, f64)>> {
    let mut batch = Batch::new(lanes, config.clone(), Autoreset::NextStep).unwrap();
    let seeds: Vec<Option<u64>> = (0..lanes as u64).map(|i| Some(seed + i)).collect();
    batch.reset(&seeds, None).unwrap();
    let size = batch.observation_size();
    let mut out: Vec<Vec<(Vec<f32>, f64)>> = (0..lanes)
        .map(|i| vec![(batch.observations[i * size..(i + 1) * size].to_vec(), 0.0)])
        .collect();
    for action in actions {
        batch.step(&vec![*action; lanes]).unwrap();
        for (i, lane) in out.iter_mut().enumerate() {
            lane.push((
                batch.observations[i * size..(i + 1) * size].to_vec(),
                batch.outcomes[i].outcome.reward,
            ));
        }
    }
    out
}

/// Each of `lanes` lanes of a batch seeded `first_seed` follows, under `actions`, the
/// trajectory of a single env seeded `first_seed + i`.
fn assert_lanes_are_single_envs(
    config: &EnvConfig,
    lanes: usize,
    first_seed: u64,
    actions: &[Valves],
) {
    for (i, lane) in run_batch(config, lanes, first_seed, actions)
        .iter()
        .enumerate()
    {
        let single = run_single(config, first_seed + i as u64, actions);
        assert_eq!(
            lane,
            &single,
            "lane {i} differs from a single env seeded {}",
            first_seed + i as u64
        );
    }
}

#[test]
fn batch_lane_equals_single_env_with_offset_seed_across_autoresets() {
    let config = config(
        Target::RandomSteps {
            hold: 0.2,
            fraction: 0.6,
        },
        Some(Randomization::default()),
        40,
    );
    let actions = valve_sequence(130, 3);
    assert_lanes_are_single_envs(&config, 5, 100, &actions);
}

#[test]
fn lanes_with_drawn_valve_models_equal_single_envs() {
    // Half the episodes draw the orifice model: lockstep groups then mix valve models and
    // step lane by lane, which must give each lane the single env's trajectory.
    let config = config(
        Target::named("tracking", &[], None).unwrap(),
        Some(Randomization {
            orifice_probability: 0.5,
            ..Randomization::default()
        }),
        40,
    );
    let actions = valve_sequence(130, 5);
    assert_lanes_are_single_envs(&config, 9, 300, &actions);
    let mut models = std::collections::BTreeSet::new();
    let mut env = Env::new(Arc::new(config.clone())).unwrap();
    let mut observation = vec![0.0; config.observation_size()];
    for seed in 0..40 {
        env.reset(Some(seed), &mut observation).unwrap();
        models.insert(format!("{:?}", env.simulator().stepping().valve_model));
    }
    assert_eq!(models.len(), 2, "40 episodes drew only {models:?}");
}

#[test]
fn lanes_do_not_depend_on_batch_size_or_thread_count() {
    let config = config(
        Target::Steps { hold: 0.1 },
        Some(Randomization::default()),
        50,
    );
    let actions = valve_sequence(60, 9);
    let single_thread = rayon::ThreadPoolBuilder::new()
        .num_threads(1)
        .build()
        .unwrap();
    let two_threads = rayon::ThreadPoolBuilder::new()
        .num_threads(2)
        .build()
        .unwrap();
    // Large batches run in parallel (at or above the threshold), 3 lanes sequentially.
    let large = PARALLEL_THRESHOLD + 16;
    let large_one = single_thread.install(|| run_batch(&config, large, 7, &actions));
    let large_two = two_threads.install(|| run_batch(&config, large, 7, &actions));
    // Called from outside any pool, the caller shares the lanes with the helper pool.
    let large_shared = run_batch(&config, large, 7, &actions);
    let small = run_batch(&config, 3, 7, &actions);
    assert_eq!(large_one, large_two, "1 vs 2 threads");
    assert_eq!(
        large_one, large_shared,
        "1 thread vs the caller and its helpers"
    );
    assert_eq!(&large_one[..3], &small[..], "a large batch vs 3 lanes");
}

#[test]
fn same_step_autoreset_keeps_the_final_observation() {
    let config = config(Target::Steps { hold: 1.0 }, None, 3);
    let mut batch = Batch::new(2, config.clone(), Autoreset::SameStep).unwrap();
    batch.reset(&[Some(1), Some(2)], None).unwrap();
    let actions = [Valves([true, false, false, true]); 2];
    batch.step(&actions).unwrap();
    batch.step(&actions).unwrap();
    let before_end = batch.observations.clone();
    batch.step(&actions).unwrap();
    let outcome = batch.outcomes[0].outcome;
    assert!(outcome.truncated && outcome.reason == EndReason::TimeLimit);
    // The reset observation shows closed valves; the final one shows the last command.
    let size = batch.observation_size();
    assert_eq!(&batch.final_observations[6..10], &[1.0, 0.0, 0.0, 1.0]);
    assert_eq!(&batch.observations[6..10], &[0.0, 0.0, 0.0, 0.0]);
    assert_ne!(&batch.final_observations[..size], &before_end[..size]);
    assert_eq!(outcome.info.episode_length, 3);
}

#[test]
fn non_finite_state_ends_the_episode_with_a_finite_observation() {
    let config = config(Target::Steps { hold: 1.0 }, None, 100);
    let (mut env, mut observation) = reset_env(&config, 1);
    env.step(Valves::default(), &mut observation).unwrap();
    env.force_nonfinite();
    let outcome = env.step(Valves::default(), &mut observation).unwrap();
    assert!(outcome.terminated && !outcome.truncated);
    assert_eq!(outcome.reason, EndReason::NumericalError);
    assert!(outcome.reward.is_finite());
    assert!(
        observation.iter().all(|x| x.is_finite()),
        "observation {observation:?}"
    );
    assert!(
        env.step(Valves::default(), &mut observation).is_err(),
        "stepping an ended episode is an error"
    );
    env.reset(None, &mut observation).unwrap();
    assert!(env.simulator().state().is_finite());
}

#[test]
fn steps_target_follows_the_benchmark_schedule() {
    let config = config(Target::Steps { hold: 1.0 }, None, 1000);
    let (env, _) = reset_env(&config, 0);
    let targets = env.targets();
    for (level_index, level) in mckibben_env::task::target::STEP_LEVELS.iter().enumerate() {
        for (k, target) in targets.iter().enumerate().skip(level_index * 100).take(100) {
            assert_eq!(*target, *level, "step {k}");
        }
    }
}

#[test]
fn randomized_rigs_are_valid_and_differ_between_episodes() {
    let randomization = Randomization::default();
    let mut rng = mckibben_env::physics::simulator::generator(Some(11));
    let mut pulleys = Vec::new();
    for _ in 0..200 {
        let (rig, noise) = randomization
            .sample(&Rig::default(), &Noise::default(), &mut rng)
            .unwrap();
        let geometry = rig.geometry().expect("every sample is a valid rig");
        let stop = geometry.joint.theta_max.min(-geometry.joint.theta_min);
        assert!(
            stop >= 0.45 * 0.96 && geometry.joint.theta_max <= 0.70 * 1.04,
            "stop angle {stop}"
        );
        assert!((0.10 * 0.97..=0.25 * 1.03).contains(&rig.muscle1.rest_length));
        assert!((0.5 * 0.003..=2.0 * 0.003 + 1e-12).contains(&noise.angle_noise));
        assert_eq!(rig.initial_pressure, 0.5 * rig.supply_pressure);
        pulleys.push(rig.pulley_radius);
    }
    pulleys.dedup();
    assert!(pulleys.len() > 150);
}
