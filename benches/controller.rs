//! Time of one exported controller step (`deploy::Controller::step`): readings and targets in,
//! valve states out, through the env's observation pipeline and the network.
//!
//! - `controller_step/mlp`: the committed benchmark policy's shape (85 observation entries:
//!   a preview of 10, the error integral, averages over 0.1, 0.3 and 1 s and the rig entries;
//!   two hidden layers of 64, tanh; four valve logits), weights drawn from a seeded generator
//!   (the time does not depend on their values);
//! - `controller_step/pid`: the two PIDs with PWM and a preview of 10 steps.
//!
//! `cargo bench --bench controller`; issue 36 asks for under 20 us a step.

use criterion::{criterion_group, criterion_main, Criterion};
use mckibben_env::control::settings::ControllerSettings;
use mckibben_env::deploy::artefact::{
    Activation, Artefact, ControllerSpec, Layer, MlpSpec, Normalization, PidGains, PidSpec, FORMAT,
    VERSION,
};
use mckibben_env::deploy::Controller;
use mckibben_env::physics::sensor::Measurement;
use mckibben_env::physics::simulator::generator;
use mckibben_env::task::config::EnvConfig;
use rand::Rng;
use std::hint::black_box;
use std::time::Duration;

const HIDDEN: usize = 64;

fn observation_config() -> EnvConfig {
    EnvConfig {
        preview_steps: 10,
        error_integral_seconds: 2.0,
        average_seconds: vec![0.1, 0.3, 1.0],
        observe_rig: true,
        ..EnvConfig::default()
    }
}

fn random_layer(inputs: usize, outputs: usize, rng: &mut impl Rng) -> Layer {
    Layer {
        weight: (0..outputs)
            .map(|_| (0..inputs).map(|_| rng.random_range(-0.3..0.3)).collect())
            .collect(),
        bias: (0..outputs).map(|_| rng.random_range(-0.1..0.1)).collect(),
    }
}

fn mlp_controller() -> Controller {
    let env = observation_config();
    let size = env.observation_size();
    let mut rng = generator(Some(0));
    let spec = MlpSpec {
        normalization: Normalization {
            mean: vec![0.1; size],
            var: vec![2.0; size],
            epsilon: 1e-8,
            clip: 10.0,
        },
        activation: Activation::Tanh,
        lstm: None,
        layers: vec![
            random_layer(size, HIDDEN, &mut rng),
            random_layer(HIDDEN, HIDDEN, &mut rng),
        ],
        action_head: random_layer(HIDDEN, 4, &mut rng),
    };
    Controller::new(Artefact {
        format: FORMAT.into(),
        version: VERSION,
        env,
        controller: ControllerSpec::Mlp(spec),
    })
    .expect("a valid artefact")
}

fn pid_controller() -> Controller {
    Controller::new(Artefact {
        format: FORMAT.into(),
        version: VERSION,
        env: observation_config(),
        controller: ControllerSpec::Pid(PidSpec {
            gains: PidGains::from_array([1.5, 0.2, 0.12, 0.9, 0.23, 0.09]),
            settings: ControllerSettings {
                pwm_period: 10,
                preview_steps: 10,
                ..ControllerSettings::default()
            },
        }),
    })
    .expect("a valid artefact")
}

fn bench_controller(c: &mut Criterion) {
    let mut group = c.benchmark_group("controller_step");
    group.sample_size(20);
    group.measurement_time(Duration::from_secs(2));
    let targets = [0.2; 11];
    for (name, mut controller) in [("mlp", mlp_controller()), ("pid", pid_controller())] {
        let mut angle = 0.0;
        group.bench_function(name, |b| {
            b.iter(|| {
                // A reading that changes each step, so nothing is folded away.
                angle = (angle + 0.001) % 0.3;
                let reading = Measurement {
                    angle,
                    pressure1: 250e3,
                    pressure2: 240e3,
                };
                black_box(controller.step(black_box(&reading), &targets))
            })
        });
    }
    group.finish();
}

criterion_group!(benches, bench_controller);
criterion_main!(benches);
