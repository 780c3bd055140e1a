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
    use crate::physics::random::generator;

    /// A state at angle `theta` [rad] and gauge pressures [Pa], at rest.
    fn at(theta: f64, pressure1: f64, pressure2: f64) -> State {
        State {
            theta,
            pressure1,
            pressure2,
            ..State::default()
        }
    }

    #[test]
    fn readings_saturate_at_the_sensor_ranges() {
        let state = at(4.0, 3e6, -2e5);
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

    #[test]
    fn readings_are_truth_plus_sigma_times_the_generators_normal_draws_and_a_noise_free_sensor_draws_none(
    ) {
        // MODEL.md 4: each reading is true + N(0, sigma^2), drawn in the order angle, P1, P2
        // from the env's generator; a sensor with sigma = 0 reads the truth and draws nothing,
        // so the other sensors' noise is the same stream as without it.
        let state = at(0.2, 3e5, 1.5e5);
        let draws = |count: usize| -> Vec<f64> {
            let mut rng = generator(Some(7));
            (0..count)
                .map(|_| rng.sample::<f64, _>(StandardNormal))
                .collect()
        };
        let noisy = Noise {
            angle_noise: 0.01,
            pressure_noise: 3e3,
            ..Noise::off()
        };
        let z = draws(3);
        let reading = measure(&state, &noisy, &mut generator(Some(7)));
        let expected = [0.2 + 0.01 * z[0], 3e5 + 3e3 * z[1], 1.5e5 + 3e3 * z[2]];
        assert_eq!(
            [reading.angle, reading.pressure1, reading.pressure2],
            expected,
            "noisy readings against truth + sigma z, z = {z:?}"
        );
        let pressures_only = Noise {
            angle_noise: 0.0,
            ..noisy
        };
        let z = draws(2);
        let reading = measure(&state, &pressures_only, &mut generator(Some(7)));
        let expected = [0.2, 3e5 + 3e3 * z[0], 1.5e5 + 3e3 * z[1]];
        assert_eq!(
            [reading.angle, reading.pressure1, reading.pressure2],
            expected,
            "angle noise off: the angle is the truth and the pressures take the first draws"
        );
    }

    #[test]
    fn quantised_readings_are_the_nearest_multiple_of_the_quantum() {
        // MODEL.md 4: "optionally quantised to a step": round(x / q) q, noise off.
        let state = at(0.1234, 123_456.0, -1_560.0);
        let quantised = Noise {
            angle_quantum: 0.01,
            pressure_quantum: 1_000.0,
            ..Noise::off()
        };
        let reading = measure(&state, &quantised, &mut generator(Some(1)));
        let expected = [12.0 * 0.01, 123.0 * 1_000.0, -2.0 * 1_000.0];
        assert_eq!(
            [reading.angle, reading.pressure1, reading.pressure2],
            expected
        );
    }
}
