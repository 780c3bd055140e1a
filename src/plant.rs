//! The muscle pair's state and its evolution over one control step (MODEL.md sections 2-3, 5).
//!
//! Mechanics (theta, omega) are integrated by fixed-step RK4. With the ramp valve model the
//! pressures are exact piecewise-linear functions of time inside a control step and enter the
//! mechanics as known inputs; with the orifice model they are states of the same RK4.

use crate::integrator::rk4_step;
use crate::lanes::{LaneMask, Lanes, Real};
use crate::rig::{Joint, RigGeometry, AIR_GAS_CONSTANT};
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

/// Advances `state` by one control step with `command` applied; `previous` are the valve
/// states of the last step (used only for the orifice model's `valve_delay`).
pub fn advance(geometry: &RigGeometry, stepping: &Stepping, state: &mut State, previous: Valves, command: Valves) {
    match stepping.valve_model {
        ValveModel::Ramp => advance_ramp_lanes::<1>([geometry], stepping, std::array::from_mut(state), &[command]),
        ValveModel::Orifice => advance_orifice(geometry, stepping, state, previous, command),
    }
}

/// Ramp model: advances `L` independent lanes (rigs) by one control step, in lockstep.
///
/// The lanes' constants and states are laid out side by side (`Lanes<L>`, structure of
/// arrays), so each operation of the mechanics runs on all lanes at once: with AVX, four
/// lanes' square roots and divisions issue as one vector instruction each. Every lane sees
/// exactly the arithmetic it would see alone, so the results are bit-identical to `L = 1`
/// (tests/determinism.rs checks lanes against single envs). All lanes share one force model.
pub fn advance_ramp_lanes<const L: usize>(geometries: [&RigGeometry; L], stepping: &Stepping, states: &mut [State; L], valves: &[Valves; L]) {
    #[cfg(target_arch = "x86_64")]
    if std::arch::is_x86_feature_detected!("avx2") {
        // SAFETY: the processor has AVX2, just checked.
        return unsafe { advance_ramp_lanes_avx2(geometries, stepping, states, valves) };
    }
    advance_ramp_kernel(geometries, stepping, states, valves)
}

/// The same kernel compiled for AVX2 (4 lanes of f64 per register), chosen at run time so
/// the wheel still runs on any x86-64. AVX2 without FMA: no operation is fused, so the
/// results equal the baseline build's.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
fn advance_ramp_lanes_avx2<const L: usize>(geometries: [&RigGeometry; L], stepping: &Stepping, states: &mut [State; L], valves: &[Valves; L]) {
    advance_ramp_kernel(geometries, stepping, states, valves)
}

/// One muscle's pressure during a control step of the ramp model, exact: the valves hold
/// still, so P(t) = start + rate t, clamped to [0, supply] [Pa].
struct PressureRamp<T> {
    start: T,
    rate: T,
    supply: T,
}

impl<T: Real> PressureRamp<T> {
    #[inline(always)]
    fn at(&self, t: f64) -> T {
        (self.start + self.rate * T::splat(t)).clamp(T::splat(0.0), self.supply)
    }
}

#[inline(always)]
fn advance_ramp_kernel<const L: usize>(geometries: [&RigGeometry; L], stepping: &Stepping, states: &mut [State; L], valves: &[Valves; L]) {
    type Values<const L: usize> = Lanes<L>;
    let h = stepping.substep();
    let joint = Joint::gather(geometries.map(|geometry| &geometry.joint));
    let rigs = geometries.map(|geometry| &geometry.rig);
    let supply = Values::from_fn(|j| rigs[j].supply_pressure);
    // Air mass per unit of volume and pressure rise, 1 / (R T) [kg/(m^3 Pa)].
    let mass_per_pascal_volume = Values::from_fn(|j| 1.0 / (AIR_GAS_CONSTANT * rigs[j].temperature));
    let ramp1 = PressureRamp {
        start: Values::from_fn(|j| states[j].pressure1),
        rate: Values::from_fn(|j| ramp_rate(rigs[j], valves[j].inlet(0), valves[j].exhaust(0))),
        supply,
    };
    let ramp2 = PressureRamp {
        start: Values::from_fn(|j| states[j].pressure2),
        rate: Values::from_fn(|j| ramp_rate(rigs[j], valves[j].inlet(1), valves[j].exhaust(1))),
        supply,
    };
    let inlet1 = LaneMask::from_fn(|j| valves[j].inlet(0));
    let inlet2 = LaneMask::from_fn(|j| valves[j].inlet(1));
    let mut theta = Values::from_fn(|j| states[j].theta);
    let mut omega = Values::from_fn(|j| states[j].omega);
    let mut air_mass = Values::from_fn(|j| states[j].air_mass);
    let pressures = |t: f64| (ramp1.at(t), ramp2.at(t));
    for k in 0..stepping.substeps {
        let t = k as f64 * h;
        let [theta_next, omega_next] = rk4_step(t, &[theta, omega], h, #[inline(always)] |time, s| {
            let (pressure1, pressure2) = pressures(time);
            [s[1], joint.angular_acceleration(s[0], s[1], pressure1, pressure2)]
        });
        // Air used (MODEL.md 3a): V(L) / (R T) times the pressure rise while the inlet is
        // open, with V at the mean length over the sub-step.
        let (before, after) = (pressures(t), pressures(t + h));
        let theta_mean = Values::splat(0.5) * (theta + theta_next.clamp(joint.theta_min, joint.theta_max));
        let (length1, length2) = joint.lengths(theta_mean);
        // (Skipped when no lane's inlet is open: a single env's step is 3 % faster.)
        if inlet1.any() {
            let drawn1 = joint.muscle1.volume(length1) * (after.0 - before.0) * mass_per_pascal_volume;
            air_mass = Values::select(inlet1 & after.0.greater(before.0), air_mass + drawn1, air_mass);
        }
        if inlet2.any() {
            let drawn2 = joint.muscle2.volume(length2) * (after.1 - before.1) * mass_per_pascal_volume;
            air_mass = Values::select(inlet2 & after.1.greater(before.1), air_mass + drawn2, air_mass);
        }
        (theta, omega) = joint.apply_stops(theta_next, omega_next);
    }
    let (pressure1, pressure2) = pressures(stepping.control_dt);
    for (j, state) in states.iter_mut().enumerate() {
        *state = State {
            theta: theta.0[j],
            omega: omega.0[j],
            pressure1: pressure1.0[j],
            pressure2: pressure2.0[j],
            air_mass: air_mass.0[j],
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
    let (length1, length2) = geometry.joint.lengths(theta);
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
    let (rate1, inflow1) = chamber(&geometry.joint.muscle1, 0, length1, -travel_rate, y[2]);
    let (rate2, inflow2) = chamber(&geometry.joint.muscle2, 1, length2, travel_rate, y[3]);
    let acceleration = geometry.joint.angular_acceleration(theta, omega, y[2] - atmosphere, y[3] - atmosphere);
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
        (y[0], y[1]) = geometry.joint.apply_stops(y[0], y[1]);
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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::randomize::Randomization;
    use crate::rig::{Noise, Rig};
    use crate::simulator::generator;
    use rand::Rng;

    /// Four randomised rigs from random states, stepped with random valves for 300 control
    /// steps; returns each lane's state after every step, as bits.
    fn trajectories(step: impl Fn([&RigGeometry; 4], &Stepping, &mut [State; 4], &[Valves; 4])) -> Vec<[u64; 20]> {
        let mut rng = generator(Some(11));
        let geometries: Vec<RigGeometry> = (0..4)
            .map(|_| Randomization::default().sample(&Rig::default(), &Noise::default(), &mut rng).expect("valid").0.geometry().expect("valid"))
            .collect();
        let geometries: [&RigGeometry; 4] = std::array::from_fn(|j| &geometries[j]);
        let stepping = Stepping { valve_model: ValveModel::Ramp, control_dt: 0.01, substeps: 10 };
        let mut states = geometries.map(|g| State { theta: rng.random_range(g.joint.theta_min..g.joint.theta_max), ..State::at_rest(g) });
        (0..300)
            .map(|_| {
                let valves = std::array::from_fn(|_| Valves::from_bits(rng.random_range(0..16)));
                step(geometries, &stepping, &mut states, &valves);
                let mut bits = [0; 20];
                for (j, s) in states.iter().enumerate() {
                    bits[5 * j..5 * j + 5].copy_from_slice(&[s.theta, s.omega, s.pressure1, s.pressure2, s.air_mass].map(f64::to_bits));
                }
                bits
            })
            .collect()
    }

    #[test]
    fn lockstep_lanes_equal_single_lanes_and_the_portable_build_bit_for_bit() {
        let single = trajectories(|geometries, stepping, states, valves| {
            for j in 0..4 {
                advance_ramp_kernel([geometries[j]], stepping, std::array::from_mut(&mut states[j]), &[valves[j]]);
            }
        });
        let portable = trajectories(|g, stepping, states, valves| advance_ramp_kernel(g, stepping, states, valves));
        let dispatched = trajectories(|g, stepping, states, valves| advance_ramp_lanes(g, stepping, states, valves));
        assert!(single.last() != single.first(), "the lanes move");
        assert_eq!(portable, single, "4 lanes in lockstep (portable build) differ from one lane at a time");
        assert_eq!(dispatched, single, "the run-time dispatched kernel (AVX2 where available) differs");
        #[cfg(target_arch = "x86_64")]
        if std::arch::is_x86_feature_detected!("avx2") {
            // SAFETY: AVX2 is present.
            let avx2 = trajectories(|g, stepping, states, valves| unsafe { advance_ramp_lanes_avx2(g, stepping, states, valves) });
            assert_eq!(avx2, single, "the AVX2 build differs from the portable one");
        }
    }
}
