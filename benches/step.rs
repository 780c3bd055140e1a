//! Throughput of the control step, in env-steps per second.
//!
//! - `env_step/{ramp,orifice}`: one `Env` with `EnvConfig::default()` (noise on), reset at
//!   each episode end, so the reset cost is amortised as in training (1 per 1000 steps).
//! - `batch_step/{ramp,orifice}/N`: a `Batch` of N lanes in `Autoreset::NextStep` mode, for
//!   N = 1, 64, 1024, 16384; lanes at or above `PARALLEL_THRESHOLD` run on the rayon pool.
//!
//! Actions are random valve states drawn before timing from a seeded generator, so every run
//! times the same work. Kept short (10 samples, 2 s) so the whole suite takes a few minutes
//! on a 2-core machine: `cargo bench --bench step`.

use criterion::{criterion_group, criterion_main, BenchmarkId, Criterion, Throughput};
use mckibben_env::physics::simulator::generator;
use mckibben_env::physics::valve::{ValveModel, Valves};
use mckibben_env::task::batch::{Autoreset, Batch};
use mckibben_env::task::env::{Env, EnvConfig};
use rand::Rng;
use std::hint::black_box;
use std::sync::Arc;
use std::time::Duration;

const LANE_COUNTS: [usize; 4] = [1, 64, 1024, 16384];
/// Distinct pre-drawn action rows cycled through while timing; enough that the branch
/// predictor cannot learn the valve pattern.
const ACTION_ROWS: usize = 64;
const VALVE_MODELS: [ValveModel; 2] = [ValveModel::Ramp, ValveModel::Orifice];

fn config(valve_model: ValveModel) -> EnvConfig {
    EnvConfig {
        valve_model,
        ..EnvConfig::default()
    }
}

fn random_valves(count: usize, seed: u64) -> Vec<Valves> {
    let mut rng = generator(Some(seed));
    (0..count)
        .map(|_| Valves::from_bits(rng.random_range(0..16)))
        .collect()
}

fn env_step(c: &mut Criterion) {
    let mut group = c.benchmark_group("env_step");
    group
        .sample_size(10)
        .warm_up_time(Duration::from_secs(1))
        .measurement_time(Duration::from_secs(2));
    group.throughput(Throughput::Elements(1));
    for valve_model in VALVE_MODELS {
        let config = Arc::new(config(valve_model));
        let mut env = Env::new(Arc::clone(&config)).expect("default config is valid");
        let mut observation = vec![0.0f32; config.observation_size()];
        env.reset(Some(0), &mut observation).expect("reset");
        let actions = random_valves(4096, 1);
        let mut index = 0;
        group.bench_function(valve_model.name(), |b| {
            b.iter(|| {
                if env.is_done() {
                    env.reset(None, &mut observation).expect("reset");
                }
                let outcome = env
                    .step(actions[index % actions.len()], &mut observation)
                    .expect("step");
                index += 1;
                black_box(outcome.reward)
            })
        });
    }
    group.finish();
}

fn batch_step(c: &mut Criterion) {
    for valve_model in VALVE_MODELS {
        let mut group = c.benchmark_group(format!("batch_step/{}", valve_model.name()));
        group
            .sample_size(10)
            .warm_up_time(Duration::from_secs(1))
            .measurement_time(Duration::from_secs(2));
        for lanes in LANE_COUNTS {
            let mut batch = Batch::new(lanes, config(valve_model), Autoreset::NextStep)
                .expect("default config is valid");
            let seeds: Vec<Option<u64>> = (0..lanes as u64).map(Some).collect();
            batch.reset(&seeds, None).expect("reset");
            let rows: Vec<Vec<Valves>> = (0..ACTION_ROWS as u64)
                .map(|row| random_valves(lanes, row))
                .collect();
            let mut index = 0;
            group.throughput(Throughput::Elements(lanes as u64));
            group.bench_with_input(BenchmarkId::from_parameter(lanes), &lanes, |b, _| {
                b.iter(|| {
                    batch.step(&rows[index % ACTION_ROWS]).expect("step");
                    index += 1;
                    black_box(batch.observations[0])
                })
            });
        }
        group.finish();
    }
}

criterion_group!(benches, env_step, batch_step);
criterion_main!(benches);
