//! The muscle pair's state and its evolution over one control step (MODEL.md sections 2-3, 5).
//!
//! Mechanics (theta, omega) are integrated by fixed-step RK4. With the ramp valve model the
//! pressures are exact piecewise-linear functions of time inside a control step and enter the
//! mechanics as known inputs; with the orifice model they are states of the same RK4.

use crate::integrator::rk4_step;
use crate::rig::{RigGeometry, AIR_GAS_CONSTANT};
use crate::valve::{orifice_mass_flow, ramp_rate, ValveModel, Valves};

/// True state of the plant. Pressures are gauge [Pa].
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct State {
    /// Joint angle [rad], > 0 when muscle 1 shortens.
    pub theta: f64,
    /// Joint angular velocity [rad/s].
    pub omega: f64,
    /// Gauge pressure of muscle 1 [Pa].
    pub pressure1: f64,
    /// Gauge pressure of muscle 2 [Pa].
    pub pressure2: f64,
    /// Air mass drawn from the supply since reset [kg].
    pub air_mass: f64,
}

impl State {
    pub fn at_rest(geometry: &RigGeometry) -> State {
        State {
            theta: 0.0,
            omega: 0.0,
            pressure1: geometry.rig.initial_pressure,
            pressure2: geometry.rig.initial_pressure,
            air_mass: 0.0,
        }
    }
    pub fn is_finite(&self) -> bool {
        self.theta.is_finite()
            && self.omega.is_finite()
            && self.pressure1.is_finite()
            && self.pressure2.is_finite()
            && self.air_mass.is_finite()
    }
}

/// How one control step is integrated.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Stepping {
    pub valve_model: ValveModel,
    /// Control period [s].
    pub control_dt: f64,
    /// RK4 sub-steps per control step (control_dt / substep).
    pub substeps: u32,
}

impl Stepping {
    pub fn substep(&self) -> f64 {
        self.control_dt / self.substeps as f64
    }
}

/// Inelastic joint stops: clamp theta and zero the velocity component into the stop.
#[inline]
fn apply_stops<const N: usize>(geometry: &RigGeometry, y: &mut [f64; N]) {
    // y[0] = theta, y[1] = omega
    if y[0] >= geometry.theta_max {
        y[0] = geometry.theta_max;
        y[1] = y[1].min(0.0);
    } else if y[0] <= geometry.theta_min {
        y[0] = geometry.theta_min;
        y[1] = y[1].max(0.0);
    }
}

/// Advances `state` by one control step with `command` applied; `previous` are the valve
/// states of the last step (used only for the orifice model's `valve_delay`).
pub fn advance(geometry: &RigGeometry, stepping: &Stepping, state: &mut State, previous: Valves, command: Valves) {
    match stepping.valve_model {
        ValveModel::Ramp => advance_ramp_lanes::<2>(&[geometry], stepping, std::slice::from_mut(state), &[command]),
        ValveModel::Orifice => advance_orifice(geometry, stepping, state, previous, command),
    }
}

/// Ramp model: advances `N / 2` independent lanes by one control step, in lockstep.
///
/// Each RK4 stage is evaluated for every lane before the next stage, so the lanes' long
/// dependency chains (a square root and a division per force) overlap in the processor
/// instead of waiting on each other; a batch steps four lanes at a time this way (+36%
/// batch throughput measured at 64 lanes; eight at a time gave only 5% more). Every lane sees exactly the arithmetic it would
/// see alone, so the results are bit-identical to `N = 2`. The RK4 state interleaves the
/// lanes: `y[2j] = theta_j`, `y[2j + 1] = omega_j`.
pub fn advance_ramp_lanes<const N: usize>(geometries: &[&RigGeometry], stepping: &Stepping, states: &mut [State], valves: &[Valves]) {
    let lanes = N / 2;
    debug_assert!(N.is_multiple_of(2) && geometries.len() == lanes && states.len() == lanes && valves.len() == lanes);
    let h = stepping.substep();
    let mut rates = [[0.0; 2]; N];
    let mut starts = [[0.0; 2]; N];
    let mut y = [0.0; N];
    // Air mass per unit of volume and pressure rise, 1 / (R T) [kg/(m^3 Pa)], per lane.
    let mut mass_per_pascal_volume = [0.0; N];
    for j in 0..lanes {
        let rig = &geometries[j].rig;
        mass_per_pascal_volume[j] = 1.0 / (AIR_GAS_CONSTANT * rig.temperature);
        rates[j] = [ramp_rate(rig, valves[j].inlet(0), valves[j].exhaust(0)), ramp_rate(rig, valves[j].inlet(1), valves[j].exhaust(1))];
        starts[j] = [states[j].pressure1, states[j].pressure2];
        y[2 * j] = states[j].theta;
        y[2 * j + 1] = states[j].omega;
    }
    // Exact pressures of lane j at time t after the start of the control step.
    let pressures = |j: usize, t: f64| {
        let supply = geometries[j].rig.supply_pressure;
        (
            (starts[j][0] + rates[j][0] * t).clamp(0.0, supply),
            (starts[j][1] + rates[j][1] * t).clamp(0.0, supply),
        )
    };
    for k in 0..stepping.substeps {
        let t = k as f64 * h;
        let next = rk4_step(t, &y, h, #[inline(always)] |time, s| {
            let mut slope = [0.0; N];
            for j in 0..lanes {
                let (p1, p2) = pressures(j, time);
                slope[2 * j] = s[2 * j + 1];
                slope[2 * j + 1] = geometries[j].angular_acceleration(s[2 * j], s[2 * j + 1], p1, p2);
            }
            slope
        });
        for j in 0..lanes {
            let geometry = geometries[j];
            let (theta_before, theta_after) = (y[2 * j], next[2 * j]);
            let mut lane = [next[2 * j], next[2 * j + 1]];
            apply_stops(geometry, &mut lane);
            (y[2 * j], y[2 * j + 1]) = (lane[0], lane[1]);
            // Air used (MODEL.md 3a): V(L) / (R T) times the pressure rise while the inlet is
            // open, with V at the mean length over the sub-step.
            let (before, after) = (pressures(j, t), pressures(j, t + h));
            let theta_mean = 0.5 * (theta_before + theta_after.clamp(geometry.theta_min, geometry.theta_max));
            let (length1, length2) = geometry.lengths(theta_mean);
            if valves[j].inlet(0) && after.0 > before.0 {
                states[j].air_mass += geometry.muscle1.volume(length1) * (after.0 - before.0) * mass_per_pascal_volume[j];
            }
            if valves[j].inlet(1) && after.1 > before.1 {
                states[j].air_mass += geometry.muscle2.volume(length2) * (after.1 - before.1) * mass_per_pascal_volume[j];
            }
        }
    }
    for j in 0..lanes {
        let (p1, p2) = pressures(j, stepping.control_dt);
        states[j] = State {
            theta: y[2 * j],
            omega: y[2 * j + 1],
            pressure1: p1,
            pressure2: p2,
            air_mass: states[j].air_mass,
        };
    }
}

/// Right-hand side of the orifice model: y = [theta, omega, P1_abs, P2_abs, air_mass].
/// Always inlined: outlined, it cost a third of the orifice step.
#[inline(always)]
fn orifice_derivative(geometry: &RigGeometry, valves: Valves, y: &[f64; 5]) -> [f64; 5] {
    let rig = &geometry.rig;
    let atmosphere = rig.atmosphere;
    let supply_absolute = rig.supply_pressure + atmosphere;
    let (theta, omega) = (y[0], y[1]);
    let (length1, length2) = geometry.lengths(theta);
    let travel_rate = rig.pulley_radius * omega;
    let kappa = rig.polytropic_index;
    let gas = AIR_GAS_CONSTANT * rig.temperature;
    let chamber = |muscle: &crate::muscle::MuscleGeometry, index: usize, length: f64, length_rate: f64, pressure: f64| {
        let volume = muscle.volume(length) + rig.dead_volume;
        let volume_rate = muscle.volume_slope(length) * length_rate;
        let inflow = if valves.inlet(index) { orifice_mass_flow(&geometry.orifice, supply_absolute, pressure) } else { 0.0 };
        let outflow = if valves.exhaust(index) { orifice_mass_flow(&geometry.orifice, pressure, atmosphere) } else { 0.0 };
        let pressure_rate = kappa / volume * (gas * (inflow - outflow) - pressure * volume_rate);
        (pressure_rate, inflow)
    };
    let (rate1, inflow1) = chamber(&geometry.muscle1, 0, length1, -travel_rate, y[2]);
    let (rate2, inflow2) = chamber(&geometry.muscle2, 1, length2, travel_rate, y[3]);
    let acceleration = geometry.angular_acceleration(theta, omega, y[2] - atmosphere, y[3] - atmosphere);
    [omega, acceleration, rate1, rate2, inflow1 + inflow2]
}

fn advance_orifice(geometry: &RigGeometry, stepping: &Stepping, state: &mut State, previous: Valves, command: Valves) {
    let rig = &geometry.rig;
    let h = stepping.substep();
    let atmosphere = rig.atmosphere;
    let supply_absolute = rig.supply_pressure + atmosphere;
    let mut y = [
        state.theta,
        state.omega,
        state.pressure1 + atmosphere,
        state.pressure2 + atmosphere,
        state.air_mass,
    ];
    for k in 0..stepping.substeps {
        // The valve moves `valve_delay` after the command, rounded to the sub-step grid.
        let t = k as f64 * h;
        let valves = if t + 0.5 * h < rig.valve_delay { previous } else { command };
        y = rk4_step(t, &y, h, #[inline(always)] |_, s| orifice_derivative(geometry, valves, s));
        apply_stops(geometry, &mut y);
        y[2] = y[2].clamp(atmosphere, supply_absolute);
        y[3] = y[3].clamp(atmosphere, supply_absolute);
    }
    *state = State {
        theta: y[0],
        omega: y[1],
        // Clamped again as gauge values: subtracting the atmosphere can round 1 ulp past the supply.
        pressure1: (y[2] - atmosphere).clamp(0.0, rig.supply_pressure),
        pressure2: (y[3] - atmosphere).clamp(0.0, rig.supply_pressure),
        air_mass: y[4],
    };
}
