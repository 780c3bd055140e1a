//! Sensors (MODEL.md section 4): what a controller sees is truth plus Gaussian noise,
//! optionally quantised like an ADC reading, within the sensor's range.

use crate::physics::plant::State;
use crate::physics::rig::Noise;
use rand::Rng;
use rand_distr::StandardNormal;

/// The potentiometer reads angles within +-this [rad] (half a turn of the pulley each way,
/// the range targets are validated to); a reading beyond it saturates.
pub const ANGLE_READ_LIMIT: f64 = std::f64::consts::PI;
/// The pressure sensors read gauge pressures within this range [Pa]: the largest supply of
/// MODEL.md section 9 (2 MPa) and the largest noise deviation (100 kPa) beyond both ends of
/// [0, supply]. Why a range at all: it bounds the observation, so that an observation space
/// can say what a valid observation is.
pub const PRESSURE_READ_RANGE: (f64, f64) = (-100e3, 2.1e6);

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
fn read(truth: f64, deviation: f64, quantum: f64, range: (f64, f64), rng: &mut impl Rng) -> f64 {
    // No draw when the deviation is zero, so noise-free readings equal the truth exactly.
    let noisy = if deviation > 0.0 {
        truth + deviation * rng.sample::<f64, _>(StandardNormal)
    } else {
        truth
    };
    let reading = if quantum > 0.0 {
        (noisy / quantum).round() * quantum
    } else {
        noisy
    };
    // clamp keeps NaN (a numerical error's state), which the env catches.
    reading.clamp(range.0, range.1)
}

pub fn measure(state: &State, noise: &Noise, rng: &mut impl Rng) -> Measurement {
    Measurement {
        angle: read(
            state.theta,
            noise.angle_noise,
            noise.angle_quantum,
            (-ANGLE_READ_LIMIT, ANGLE_READ_LIMIT),
            rng,
        ),
        pressure1: read(
            state.pressure1,
            noise.pressure_noise,
            noise.pressure_quantum,
            PRESSURE_READ_RANGE,
            rng,
        ),
        pressure2: read(
            state.pressure2,
            noise.pressure_noise,
            noise.pressure_quantum,
            PRESSURE_READ_RANGE,
            rng,
        ),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::physics::simulator::generator;

    #[test]
    fn readings_saturate_at_the_sensor_ranges() {
        let state = State {
            theta: 4.0,
            pressure1: 3e6,
            pressure2: -2e5,
            ..State::default()
        };
        let reading = measure(&state, &Noise::off(), &mut generator(Some(1)));
        assert_eq!(reading.angle, ANGLE_READ_LIMIT);
        assert_eq!(reading.pressure1, PRESSURE_READ_RANGE.1);
        assert_eq!(reading.pressure2, PRESSURE_READ_RANGE.0);
        let inside = State {
            theta: -0.3,
            pressure1: 4e5,
            ..State::default()
        };
        let reading = measure(&inside, &Noise::off(), &mut generator(Some(1)));
        assert_eq!((reading.angle, reading.pressure1), (-0.3, 4e5));
    }
}
