//! Whether RK4 at a given sub-step resolves a rig's fastest time scale (MODEL.md section 9).
//!
//! Linearised about an angle, the pair is a damped oscillator: natural frequency
//! sqrt(k / J) from the stiffness k = |d torque / d theta| and decay rate B / J from the
//! damping. Fixed-step RK4 on it stays bounded only while the sub-step h times the faster of
//! the two stays below about 2.8; beyond it a rig such as inertia 1e-6 kg m^2 with damping
//! 10 N m s/rad blows up within a control step.

use crate::error::{Error, Result};
use crate::physics::rig::RigGeometry;

/// RK4's stability bound on h times the fastest rate (the real-axis limit, about 2.785).
pub const RK4_STABLE_PRODUCT: f64 = 2.78;
/// Angles sampled between the stops when searching the stiffest point.
const ANGLE_SAMPLES: usize = 64;

/// The fastest rate of the rig's linearised mechanics [1/s]: the larger of sqrt(k / J),
/// with k the largest |d torque / d theta| between the stops at the pressure pairs that
/// the valves can make (both at supply, one at supply and one vented), and B / J.
pub fn fastest_rate(geometry: &RigGeometry) -> f64 {
    let joint = &geometry.joint;
    let supply = geometry.rig.supply_pressure;
    let (low, high) = (joint.theta_min, joint.theta_max);
    let delta = (high - low) * 1e-4;
    let mut stiffness: f64 = 0.0;
    for sample in 0..=ANGLE_SAMPLES {
        let theta = low + (high - low) * sample as f64 / ANGLE_SAMPLES as f64;
        for (pressure1, pressure2) in [(supply, supply), (supply, 0.0), (0.0, supply)] {
            let slope = (joint.muscle_torque(theta + delta, pressure1, pressure2)
                - joint.muscle_torque(theta - delta, pressure1, pressure2))
                / (2.0 * delta);
            if slope.is_finite() {
                stiffness = stiffness.max(slope.abs());
            }
        }
    }
    let inertia = geometry.rig.inertia;
    (stiffness / inertia)
        .sqrt()
        .max(geometry.rig.damping / inertia)
}

/// Checks that RK4 at `substep` [s] resolves the rig; the error names the largest sub-step
/// that would.
pub fn check_substep(geometry: &RigGeometry, substep: f64) -> Result<()> {
    let rate = fastest_rate(geometry);
    if substep * rate < RK4_STABLE_PRODUCT {
        return Ok(());
    }
    Err(Error::parameter(
        "substep",
        format!("{substep:?}"),
        format!(
            "below {:.3e} s for this rig: RK4 needs substep x {rate:.3e} 1/s (its fastest rate, \
             the larger of sqrt(stiffness / inertia) and damping / inertia) below {RK4_STABLE_PRODUCT}",
            RK4_STABLE_PRODUCT / rate
        ),
    ))
}
