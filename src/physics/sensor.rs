//! Sensors (MODEL.md section 4): what a controller sees is truth plus Gaussian noise,
//! optionally quantised like an ADC reading.

use crate::physics::plant::State;
use crate::physics::rig::Noise;
use rand::Rng;
use rand_distr::StandardNormal;

/// One reading of the potentiometer and the two pressure sensors.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Measurement {
    /// Measured joint angle [rad].
    pub angle: f64,
    /// Measured gauge pressures [Pa].
    pub pressure1: f64,
    pub pressure2: f64,
}

#[inline]
fn read(truth: f64, deviation: f64, quantum: f64, rng: &mut impl Rng) -> f64 {
    // No draw when the deviation is zero, so noise-free readings equal the truth exactly.
    let noisy = if deviation > 0.0 {
        truth + deviation * rng.sample::<f64, _>(StandardNormal)
    } else {
        truth
    };
    if quantum > 0.0 {
        (noisy / quantum).round() * quantum
    } else {
        noisy
    }
}

pub fn measure(state: &State, noise: &Noise, rng: &mut impl Rng) -> Measurement {
    Measurement {
        angle: read(state.theta, noise.angle_noise, noise.angle_quantum, rng),
        pressure1: read(
            state.pressure1,
            noise.pressure_noise,
            noise.pressure_quantum,
            rng,
        ),
        pressure2: read(
            state.pressure2,
            noise.pressure_noise,
            noise.pressure_quantum,
            rng,
        ),
    }
}
