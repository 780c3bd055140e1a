//! Whether RK4 at a given sub-step resolves a rig's fastest time scale (MODEL.md section 9).
//!
//! Linearised about an angle, the pair is a damped oscillator: natural frequency
//! sqrt(k / J) from the stiffness k = |d torque / d theta| and decay rate B / J from the
//! damping. Fixed-step RK4 on it stays bounded only while the sub-step h times the faster of
//! the two stays below about 2.8; beyond it a rig such as inertia 1e-6 kg m^2 with damping
//! 10 N m s/rad blows up within a control step.

use crate::error::{Error, Result};
use crate::physics::gas::AIR_GAS_CONSTANT;
use crate::physics::rig::RigGeometry;
use crate::physics::valve::ValveModel;

/// RK4's stability bound on h times the fastest rate (the real-axis limit, about 2.785).
pub const RK4_STABLE_PRODUCT: f64 = 2.78;
/// Angles sampled between the stops when searching the stiffest point.
const ANGLE_SAMPLES: usize = 64;

/// The fastest rate of the rig's linearised mechanics [1/s]: the larger of sqrt(k / J),
/// with k the largest |d torque / d theta| between the stops at the pressure pairs that
/// the valves can make (both at supply, one at supply and one vented), and B / J.
pub fn fastest_rate(geometry: &RigGeometry) -> f64 {
    let inertia = geometry.rig.inertia;
    (mechanical_stiffness(geometry) / inertia)
        .sqrt()
        .max(geometry.rig.damping / inertia)
}

/// The largest |d torque / d theta| [N m/rad] between the stops at the pressure pairs the
/// valves can make (both at supply, one at supply and one vented).
pub fn mechanical_stiffness(geometry: &RigGeometry) -> f64 {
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
    stiffness
}

/// The fastest rate of the orifice model's chamber pressures [1/s]: section 3b's chamber law
/// linearised in the pressure, kappa R T / V_min x |d mdot / d P| with both valves of the
/// smallest chamber open. The flow's steepest slope is its laminar end's (the linear part
/// near r = 1, `OrificeConstants::steepest_slope`); V_min is the smallest chamber volume
/// between the stops (braid volume plus dead volume). The volume-change term
/// (kappa P / V dV/dt) couples to the mechanics and is left to their rate.
pub fn chamber_rate(geometry: &RigGeometry) -> f64 {
    let rig = &geometry.rig;
    let joint = &geometry.joint;
    let (low, high) = (joint.theta_min, joint.theta_max);
    let mut smallest = f64::INFINITY;
    for sample in 0..=ANGLE_SAMPLES {
        let theta = low + (high - low) * sample as f64 / ANGLE_SAMPLES as f64;
        let (length1, length2) = joint.lengths(theta);
        smallest = smallest
            .min(joint.muscle1.volume(length1))
            .min(joint.muscle2.volume(length2));
    }
    let volume = smallest + rig.dead_volume;
    // Inlet and exhaust of one muscle open together: their slopes add.
    let slope = 2.0 * geometry.orifice.steepest_slope();
    rig.polytropic_index * AIR_GAS_CONSTANT * rig.temperature * slope / volume
}

/// The orifice model's air spring [N m/rad]: a closed chamber's pressure rises as its
/// muscle shortens (section 3b's kappa P / V dV/dt term), which stiffens the joint by
/// kappa P_abs / V (dV/dL)^2 Rp^2 per muscle; the largest sum between the stops, at the
/// supply's absolute pressure. A large muscle on a small pulley makes this the fastest rate
/// (a 10 cm radius muscle at 50 kPa: about 460 rad/s, against 0.03 rad/s of motion).
pub fn air_spring_stiffness(geometry: &RigGeometry) -> f64 {
    let rig = &geometry.rig;
    let joint = &geometry.joint;
    let pressure = rig.supply_pressure + rig.atmosphere;
    let (low, high) = (joint.theta_min, joint.theta_max);
    let radius_squared = joint.pulley_radius * joint.pulley_radius;
    let mut stiffness: f64 = 0.0;
    for sample in 0..=ANGLE_SAMPLES {
        let theta = low + (high - low) * sample as f64 / ANGLE_SAMPLES as f64;
        let (length1, length2) = joint.lengths(theta);
        let mut total = 0.0;
        for (muscle, length) in [(&joint.muscle1, length1), (&joint.muscle2, length2)] {
            let volume = muscle.volume(length) + rig.dead_volume;
            let slope = muscle.volume_slope(length);
            total += rig.polytropic_index * pressure / volume * slope * slope * radius_squared;
        }
        if total.is_finite() {
            stiffness = stiffness.max(total);
        }
    }
    stiffness
}

/// The fastest rate RK4 has to resolve under `valve_model` [1/s]: the mechanics' and, for
/// the orifice model, the mechanics stiffened by the air spring and the chambers' rate.
pub fn stepping_rate(geometry: &RigGeometry, valve_model: ValveModel) -> f64 {
    let mechanics = fastest_rate(geometry);
    match valve_model {
        ValveModel::Ramp => mechanics,
        ValveModel::Orifice => {
            let stiffness = mechanical_stiffness(geometry) + air_spring_stiffness(geometry);
            let spring = (stiffness / geometry.rig.inertia).sqrt();
            mechanics.max(spring).max(chamber_rate(geometry))
        }
    }
}

/// The largest sub-step [s] RK4 resolves the rig with under `valve_model`.
pub fn largest_substep(geometry: &RigGeometry, valve_model: ValveModel) -> f64 {
    RK4_STABLE_PRODUCT / stepping_rate(geometry, valve_model)
}

/// Whether RK4 at `substep` [s] resolves the rig under `valve_model`.
pub fn resolves(geometry: &RigGeometry, valve_model: ValveModel, substep: f64) -> bool {
    substep * stepping_rate(geometry, valve_model) < RK4_STABLE_PRODUCT
}

/// Checks that RK4 at `substep` [s] resolves the rig under `valve_model`; the error names
/// the largest sub-step that would.
pub fn check_substep(geometry: &RigGeometry, valve_model: ValveModel, substep: f64) -> Result<()> {
    let rate = stepping_rate(geometry, valve_model);
    if substep * rate < RK4_STABLE_PRODUCT {
        return Ok(());
    }
    let which = match valve_model {
        ValveModel::Ramp => "the larger of sqrt(stiffness / inertia) and damping / inertia",
        ValveModel::Orifice => {
            "the largest of sqrt((stiffness + air spring) / inertia), damping / inertia and the \
             chambers' pressure rate"
        }
    };
    Err(Error::parameter(
        "substep",
        format!("{substep:?}"),
        format!(
            "below {:.3e} s for this rig: RK4 needs substep x {rate:.3e} 1/s (its fastest rate, \
             {which}) below {RK4_STABLE_PRODUCT}",
            RK4_STABLE_PRODUCT / rate
        ),
    ))
}

/// How far past `speed_bound` a state may go before it counts as a numerical error.
pub const SPEED_MARGIN: f64 = 2.0;

/// The largest |omega| [rad/s] the rig's mechanics can reach: between two moments at rest
/// (the start, a turning point or a stop, which is inelastic) omega keeps its sign, so the
/// kinetic energy J omega^2 / 2 is at most the work of the largest cord torque over the whole
/// range of motion (damping only removes energy); pressures stay in [0, supply] and a
/// muscle's tension grows with its pressure, so the largest torque is one muscle at supply
/// and the other vented. MODEL.md section 9: a state past `SPEED_MARGIN` times this bound has
/// left the physics and ends the episode as a numerical error.
pub fn speed_bound(geometry: &RigGeometry) -> f64 {
    let joint = &geometry.joint;
    let supply = geometry.rig.supply_pressure;
    let (low, high) = (joint.theta_min, joint.theta_max);
    let mut torque: f64 = 0.0;
    for sample in 0..=ANGLE_SAMPLES {
        let theta = low + (high - low) * sample as f64 / ANGLE_SAMPLES as f64;
        for (pressure1, pressure2) in [(supply, 0.0), (0.0, supply)] {
            let value = joint.muscle_torque(theta, pressure1, pressure2).abs();
            if value.is_finite() {
                torque = torque.max(value);
            }
        }
    }
    (2.0 * torque * (high - low) / geometry.rig.inertia).sqrt()
}
