//! The muscle pair's state and its evolution over one control step (MODEL.md sections 2-3, 5).
//!
//! Mechanics (theta, omega) are integrated by fixed-step RK4. With the ramp valve model the
//! pressures are exact piecewise-linear functions of time inside a control step and enter the
//! mechanics as known inputs; with the orifice model they are states of the same RK4.

use crate::physics::gas::AIR_GAS_CONSTANT;
use crate::physics::integrator::rk4_step;
use crate::physics::lanes::{LaneMask, Lanes, Real};
use crate::physics::muscle::MuscleGeometry;
use crate::physics::rig::{Joint, Rig, RigGeometry};
use crate::physics::valve::{orifice_mass_flow, ramp_rate, OrificeConstants, ValveModel, Valves};
use nalgebra::{Vector2, Vector5};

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

/// The constants of `L` rigs side by side (`Lanes<L>`, structure of arrays), as the kernels
/// read them. A rig changes only at a reset, so a simulator (one lane) or a batch's lane
/// group gathers them then and keeps them, rather than on every step: the gathering was about
/// 7 % of a batch step's instructions.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RigLanes<const L: usize> {
    joint: Joint<Lanes<L>>,
    /// Supply gauge pressure [Pa].
    supply: Lanes<L>,
    /// Ramp model: air mass per unit of volume and pressure rise, 1 / (R T) [kg/(m^3 Pa)].
    mass_per_pascal_volume: Lanes<L>,
    /// Ramp model: pressure rates with the inlet or the exhaust open [Pa/s].
    fill_rate: [f64; L],
    vent_rate: [f64; L],
    /// Orifice model: what the chambers need.
    chambers: Chambers<L>,
    /// Orifice model: dead time of the valves [s].
    valve_delay: [f64; L],
}

impl<const L: usize> RigLanes<L> {
    /// Lane j from `geometries[j]`; all must share one force model (a batch's lanes do:
    /// randomisation leaves it alone).
    pub fn gather(geometries: [&RigGeometry; L]) -> Self {
        let rigs = geometries.map(|geometry| &geometry.rig);
        let rig_lanes = |field: fn(&Rig) -> f64| Lanes::gather(rigs, field);
        RigLanes {
            joint: Joint::gather(geometries.map(|geometry| &geometry.joint)),
            supply: rig_lanes(|rig| rig.supply_pressure),
            mass_per_pascal_volume: rig_lanes(|rig| 1.0 / (AIR_GAS_CONSTANT * rig.temperature)),
            fill_rate: rigs.map(|rig| rig.fill_rate),
            vent_rate: rigs.map(|rig| rig.vent_rate),
            chambers: Chambers {
                orifice: OrificeConstants::gather(geometries.map(|geometry| &geometry.orifice)),
                atmosphere: rig_lanes(|rig| rig.atmosphere),
                supply_absolute: rig_lanes(|rig| rig.supply_pressure + rig.atmosphere),
                kappa: rig_lanes(|rig| rig.polytropic_index),
                gas: rig_lanes(|rig| AIR_GAS_CONSTANT * rig.temperature),
                dead_volume: rig_lanes(|rig| rig.dead_volume),
            },
            valve_delay: rigs.map(|rig| rig.valve_delay),
        }
    }
}

/// Advances `L` independent lanes (rigs) by one control step, in lockstep; `previous` are the
/// valve states of the last step, which hold until `command` reaches the valves:
/// `command_delay[j]` [s] after the step starts (`timing::Delays`), plus the orifice model's
/// `valve_delay`, on the sub-step grid.
///
/// The lanes' constants and states are laid out side by side (`Lanes<L>`, structure of
/// arrays), so each operation of the mechanics and the valves runs on all lanes at once: with
/// AVX, four lanes' square roots and divisions issue as one vector instruction each. Every
/// lane sees exactly the arithmetic it would see alone, so the results are bit-identical to
/// `L = 1` (tests below, and tests/determinism.rs against single envs). All lanes share one
/// `Stepping` and one force model.
pub fn advance_lanes<const L: usize>(
    rigs: &RigLanes<L>,
    stepping: &Stepping,
    states: &mut [State; L],
    previous: &[Valves; L],
    command: &[Valves; L],
    command_delay: &[f64; L],
) {
    #[cfg(target_arch = "x86_64")]
    if std::arch::is_x86_feature_detected!("avx2") {
        // SAFETY: the processor has AVX2, just checked.
        return unsafe {
            advance_lanes_avx2(rigs, stepping, states, previous, command, command_delay)
        };
    }
    advance_lanes_portable(rigs, stepping, states, previous, command, command_delay)
}

/// The same kernels compiled for AVX2 (4 lanes of f64 per register), chosen at run time so
/// the wheel still runs on any x86-64. AVX2 without FMA: no operation is fused, so the
/// results equal the baseline build's. A single lane takes it too: it measured faster than
/// the portable build (711 against 783 ns per env-step in a 1-lane batch, best of 2 runs each).
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
fn advance_lanes_avx2<const L: usize>(
    rigs: &RigLanes<L>,
    stepping: &Stepping,
    states: &mut [State; L],
    previous: &[Valves; L],
    command: &[Valves; L],
    command_delay: &[f64; L],
) {
    advance_lanes_portable(rigs, stepping, states, previous, command, command_delay)
}

#[inline(always)]
fn advance_lanes_portable<const L: usize>(
    rigs: &RigLanes<L>,
    stepping: &Stepping,
    states: &mut [State; L],
    previous: &[Valves; L],
    command: &[Valves; L],
    command_delay: &[f64; L],
) {
    match stepping.valve_model {
        ValveModel::Ramp => {
            advance_ramp_kernel(rigs, stepping, states, previous, command, command_delay)
        }
        ValveModel::Orifice => {
            advance_orifice_kernel(rigs, stepping, states, previous, command, command_delay)
        }
    }
}

/// Whether sub-step `k` (of length `h` [s]) runs under the previous valve states, for valves
/// that switch `switch_time` [s] after the step starts: the switch is rounded to the sub-step
/// grid, as the one expression both valve kernels use.
#[inline(always)]
fn before_switch(k: u32, h: f64, switch_time: f64) -> bool {
    k as f64 * h + 0.5 * h < switch_time
}

/// One muscle's pressure while its valves hold still, exact: P(t) = start + rate (t - origin),
/// clamped to [0, supply] [Pa].
#[derive(Clone, Copy)]
struct PressureRamp<T> {
    start: T,
    rate: T,
    /// When the ramp starts [s from the step's start]: 0 unless a command delay holds the
    /// previous valves first. 0 is exact (t - 0 = t) and compiles away.
    origin: T,
    supply: T,
}

impl<T: Real> PressureRamp<T> {
    #[inline(always)]
    fn at_times(&self, t: T) -> T {
        (self.start + self.rate * (t - self.origin)).clamp(T::splat(0.0), self.supply)
    }
    #[inline(always)]
    fn at(&self, t: f64) -> T {
        self.at_times(T::splat(t))
    }
}

/// Both muscles' pressure ramps and inlets over a stretch of a control step in which each
/// lane's valves hold still.
#[derive(Clone, Copy)]
struct RampStretch<const L: usize> {
    ramps: [PressureRamp<Lanes<L>>; 2],
    inlets: [LaneMask<L>; 2],
}

impl<const L: usize> RampStretch<L> {
    /// Muscle i's ramp from pressure `starts[i]` at `origin` under `valves`.
    #[inline(always)]
    fn new(
        rigs: &RigLanes<L>,
        starts: [Lanes<L>; 2],
        valves: &[Valves; L],
        origin: Lanes<L>,
    ) -> Self {
        let ramp = |muscle: usize| PressureRamp {
            start: starts[muscle],
            rate: Lanes::from_fn(|j| {
                ramp_rate(
                    rigs.fill_rate[j],
                    rigs.vent_rate[j],
                    valves[j].inlet(muscle),
                    valves[j].exhaust(muscle),
                )
            }),
            origin,
            supply: rigs.supply,
        };
        RampStretch {
            ramps: [ramp(0), ramp(1)],
            inlets: [
                LaneMask::from_fn(|j| valves[j].inlet(0)),
                LaneMask::from_fn(|j| valves[j].inlet(1)),
            ],
        }
    }

    /// Lane by lane: `first`'s where `mask` holds, else `second`'s (no branch).
    #[inline(always)]
    fn select(mask: LaneMask<L>, first: &Self, second: &Self) -> Self {
        let ramp = |i: usize| {
            let (a, b) = (&first.ramps[i], &second.ramps[i]);
            PressureRamp {
                start: Lanes::select(mask, a.start, b.start),
                rate: Lanes::select(mask, a.rate, b.rate),
                origin: Lanes::select(mask, a.origin, b.origin),
                supply: a.supply,
            }
        };
        let inlet = |i: usize| {
            LaneMask::from_fn(|j| {
                if mask.0[j] {
                    first.inlets[i].0[j]
                } else {
                    second.inlets[i].0[j]
                }
            })
        };
        RampStretch {
            ramps: [ramp(0), ramp(1)],
            inlets: [inlet(0), inlet(1)],
        }
    }
}

/// The ramp model: the pressures are exact ramps, under the previous valves until the
/// command delay has passed (on the sub-step grid) and under the command after.
#[inline(always)]
fn advance_ramp_kernel<const L: usize>(
    rigs: &RigLanes<L>,
    stepping: &Stepping,
    states: &mut [State; L],
    previous: &[Valves; L],
    command: &[Valves; L],
    command_delay: &[f64; L],
) {
    let starts = [
        Lanes::from_fn(|j| states[j].pressure1),
        Lanes::from_fn(|j| states[j].pressure2),
    ];
    let commanded = RampStretch::new(rigs, starts, command, Lanes::splat(0.0));
    if command_delay.iter().all(|&delay| delay == 0.0) {
        // The command holds the whole step: one stretch, chosen once, so a step without a
        // command delay makes no per-sub-step choice.
        return ramp_substeps(rigs, stepping, states, |_| commanded);
    }
    let h = stepping.substep();
    let held = RampStretch::new(rigs, starts, previous, Lanes::splat(0.0));
    // Where each lane's valves switch, on the grid: the start of its first sub-step under the
    // command; its ramps start there from the held ramps' pressures.
    let switched_at = Lanes::from_fn(|j| {
        let held_substeps = (0..stepping.substeps)
            .take_while(|&k| before_switch(k, h, command_delay[j]))
            .count();
        held_substeps as f64 * h
    });
    let mut switched = commanded;
    for (ramp, held_ramp) in switched.ramps.iter_mut().zip(&held.ramps) {
        ramp.start = held_ramp.at_times(switched_at);
        ramp.origin = switched_at;
    }
    ramp_substeps(rigs, stepping, states, |k| {
        let holding = LaneMask::from_fn(|j| before_switch(k, h, command_delay[j]));
        RampStretch::select(holding, &held, &switched)
    })
}

/// The ramp model's sub-steps: `stretch(k)` gives the ramps and inlets of sub-step k.
#[inline(always)]
fn ramp_substeps<const L: usize>(
    rigs: &RigLanes<L>,
    stepping: &Stepping,
    states: &mut [State; L],
    stretch: impl Fn(u32) -> RampStretch<L>,
) {
    let h = stepping.substep();
    // A copy, not a reference: the single rig's kernel then ran 3 % fewer instructions
    // (callgrind), and the lanes' kernel as many.
    let joint = rigs.joint;
    let mass_per_pascal_volume = rigs.mass_per_pascal_volume;
    let mut theta = Lanes::from_fn(|j| states[j].theta);
    let mut omega = Lanes::from_fn(|j| states[j].omega);
    let mut air_mass = Lanes::from_fn(|j| states[j].air_mass);
    for k in 0..stepping.substeps {
        let RampStretch {
            ramps: [ramp1, ramp2],
            inlets: [inlet1, inlet2],
        } = stretch(k);
        let pressures = |t: f64| (ramp1.at(t), ramp2.at(t));
        let t = k as f64 * h;
        let next = rk4_step(
            t,
            &Vector2::new(theta, omega),
            h,
            #[inline(always)]
            |time, s| {
                let (pressure1, pressure2) = pressures(time);
                Vector2::new(
                    s[1],
                    joint.angular_acceleration(s[0], s[1], pressure1, pressure2),
                )
            },
        );
        let (theta_next, omega_next) = (next[0], next[1]);
        // Air used (MODEL.md 3a): V(L) / (R T) times the pressure rise while the inlet is
        // open, with V at the mean length over the sub-step.
        let (before, after) = (pressures(t), pressures(t + h));
        let theta_mean =
            Lanes::splat(0.5) * (theta + theta_next.clamp(joint.theta_min, joint.theta_max));
        let (length1, length2) = joint.lengths(theta_mean);
        // (Skipped when no lane's inlet is open, which for a single env is half the time.)
        if inlet1.any() {
            let drawn1 =
                joint.muscle1.volume(length1) * (after.0 - before.0) * mass_per_pascal_volume;
            air_mass = Lanes::select(
                inlet1 & after.0.greater(before.0),
                air_mass + drawn1,
                air_mass,
            );
        }
        if inlet2.any() {
            let drawn2 =
                joint.muscle2.volume(length2) * (after.1 - before.1) * mass_per_pascal_volume;
            air_mass = Lanes::select(
                inlet2 & after.1.greater(before.1),
                air_mass + drawn2,
                air_mass,
            );
        }
        (theta, omega) = joint.apply_stops(theta_next, omega_next);
    }
    let last = stretch(stepping.substeps - 1);
    let (pressure1, pressure2) = (
        last.ramps[0].at(stepping.control_dt),
        last.ramps[1].at(stepping.control_dt),
    );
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

/// What the orifice model's chambers need of each lane's rig.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Chambers<const L: usize> {
    orifice: OrificeConstants<Lanes<L>>,
    /// Room pressure [Pa absolute].
    atmosphere: Lanes<L>,
    /// Supply pressure [Pa absolute].
    supply_absolute: Lanes<L>,
    /// Polytropic index kappa.
    kappa: Lanes<L>,
    /// R T [J/kg].
    gas: Lanes<L>,
    /// Tubing volume per chamber [m^3].
    dead_volume: Lanes<L>,
}

/// Which valves are open in each lane.
#[derive(Clone, Copy)]
struct ValveLanes<const L: usize> {
    inlet: [LaneMask<L>; 2],
    exhaust: [LaneMask<L>; 2],
}

impl<const L: usize> ValveLanes<L> {
    #[inline(always)]
    fn new(valves: [Valves; L]) -> Self {
        ValveLanes {
            inlet: [
                LaneMask::from_fn(|j| valves[j].inlet(0)),
                LaneMask::from_fn(|j| valves[j].inlet(1)),
            ],
            exhaust: [
                LaneMask::from_fn(|j| valves[j].exhaust(0)),
                LaneMask::from_fn(|j| valves[j].exhaust(1)),
            ],
        }
    }
}

/// Mass flow through the valves of one chamber where they are open, else 0 [kg/s]; skipped
/// when closed in every lane (a single env's closed valves cost nothing).
#[inline(always)]
fn valve_flow<const L: usize>(
    open: LaneMask<L>,
    orifice: &OrificeConstants<Lanes<L>>,
    upstream: Lanes<L>,
    downstream: Lanes<L>,
) -> Lanes<L> {
    let zero = Lanes::splat(0.0);
    if open.any() {
        Lanes::select(open, orifice_mass_flow(orifice, upstream, downstream), zero)
    } else {
        zero
    }
}

/// Pressure rate of one chamber (polytropic, variable volume) and its inflow [Pa/s, kg/s].
#[inline(always)]
fn chamber_rates<const L: usize>(
    chambers: &Chambers<L>,
    muscle: &MuscleGeometry<Lanes<L>>,
    inlet: LaneMask<L>,
    exhaust: LaneMask<L>,
    length: Lanes<L>,
    length_rate: Lanes<L>,
    pressure: Lanes<L>,
) -> (Lanes<L>, Lanes<L>) {
    let volume = muscle.volume(length) + chambers.dead_volume;
    let volume_rate = muscle.volume_slope(length) * length_rate;
    let inflow = valve_flow(inlet, &chambers.orifice, chambers.supply_absolute, pressure);
    let outflow = valve_flow(exhaust, &chambers.orifice, pressure, chambers.atmosphere);
    let pressure_rate =
        chambers.kappa / volume * (chambers.gas * (inflow - outflow) - pressure * volume_rate);
    (pressure_rate, inflow)
}

/// Right-hand side of the orifice model: y = [theta, omega, P1_abs, P2_abs, air_mass].
#[inline(always)]
fn orifice_derivative<const L: usize>(
    joint: &Joint<Lanes<L>>,
    chambers: &Chambers<L>,
    valves: &ValveLanes<L>,
    y: &Vector5<Lanes<L>>,
) -> Vector5<Lanes<L>> {
    let (theta, omega) = (y[0], y[1]);
    let (length1, length2) = joint.lengths(theta);
    let travel_rate = joint.pulley_radius * omega;
    let (rate1, inflow1) = chamber_rates(
        chambers,
        &joint.muscle1,
        valves.inlet[0],
        valves.exhaust[0],
        length1,
        -travel_rate,
        y[2],
    );
    let (rate2, inflow2) = chamber_rates(
        chambers,
        &joint.muscle2,
        valves.inlet[1],
        valves.exhaust[1],
        length2,
        travel_rate,
        y[3],
    );
    let atmosphere = chambers.atmosphere;
    let acceleration =
        joint.angular_acceleration(theta, omega, y[2] - atmosphere, y[3] - atmosphere);
    Vector5::new(omega, acceleration, rate1, rate2, inflow1 + inflow2)
}

/// Orifice model: pressures are states of the RK4, with the valves switching `valve_delay`
/// plus the command delay after the step starts (rounded to the sub-step grid, per lane).
#[inline(always)]
fn advance_orifice_kernel<const L: usize>(
    rigs: &RigLanes<L>,
    stepping: &Stepping,
    states: &mut [State; L],
    previous: &[Valves; L],
    command: &[Valves; L],
    command_delay: &[f64; L],
) {
    let h = stepping.substep();
    // The valves' dead time and the command's delay add up (a zero delay adds exactly 0).
    let switch_time: [f64; L] = std::array::from_fn(|j| rigs.valve_delay[j] + command_delay[j]);
    // Copies, as in the ramp kernel.
    let (joint, chambers) = (rigs.joint, rigs.chambers);
    let (atmosphere, supply_absolute) = (chambers.atmosphere, chambers.supply_absolute);
    let mut y = Vector5::new(
        Lanes::from_fn(|j| states[j].theta),
        Lanes::from_fn(|j| states[j].omega),
        Lanes::from_fn(|j| states[j].pressure1) + atmosphere,
        Lanes::from_fn(|j| states[j].pressure2) + atmosphere,
        Lanes::from_fn(|j| states[j].air_mass),
    );
    for k in 0..stepping.substeps {
        let t = k as f64 * h;
        let valves = ValveLanes::new(std::array::from_fn(|j| {
            if before_switch(k, h, switch_time[j]) {
                previous[j]
            } else {
                command[j]
            }
        }));
        y = rk4_step(
            t,
            &y,
            h,
            #[inline(always)]
            |_, s| orifice_derivative(&joint, &chambers, &valves, s),
        );
        (y[0], y[1]) = joint.apply_stops(y[0], y[1]);
        y[2] = y[2].clamp(atmosphere, supply_absolute);
        y[3] = y[3].clamp(atmosphere, supply_absolute);
    }
    // Clamped again as gauge values: subtracting the atmosphere can round 1 ulp past the supply.
    let zero = Lanes::splat(0.0);
    let supply = rigs.supply;
    let (pressure1, pressure2) = (
        (y[2] - atmosphere).clamp(zero, supply),
        (y[3] - atmosphere).clamp(zero, supply),
    );
    for (j, state) in states.iter_mut().enumerate() {
        *state = State {
            theta: y[0].0[j],
            omega: y[1].0[j],
            pressure1: pressure1.0[j],
            pressure2: pressure2.0[j],
            air_mass: y[4].0[j],
        };
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::physics::random::generator;
    use crate::physics::rig::{Noise, Rig};
    use crate::task::randomize::Randomization;
    use rand::Rng;

    type Kernel<'a> = &'a dyn Fn(
        [&RigGeometry; 4],
        &Stepping,
        &mut [State; 4],
        &[Valves; 4],
        &[Valves; 4],
        &[f64; 4],
    );

    /// A kernel over four lanes' gathered constants (`advance_lanes` and its builds).
    type LanesKernel =
        fn(&RigLanes<4>, &Stepping, &mut [State; 4], &[Valves; 4], &[Valves; 4], &[f64; 4]);

    /// `trajectories` of the four lanes stepped together by `kernel`.
    fn in_lockstep(
        valve_model: ValveModel,
        longest_delay: f64,
        kernel: LanesKernel,
    ) -> Vec<[u64; 20]> {
        trajectories(
            valve_model,
            longest_delay,
            &|g, stepping, states, previous, command, delays| {
                kernel(
                    &RigLanes::gather(g),
                    stepping,
                    states,
                    previous,
                    command,
                    delays,
                )
            },
        )
    }

    /// Four randomised rigs (with valve delays) from random states, stepped with random
    /// valves for 300 control steps, with random command delays in [0, `longest_delay`) [s]
    /// where it is > 0; returns each lane's state after every step, as bits.
    fn trajectories(
        valve_model: ValveModel,
        longest_delay: f64,
        step: Kernel<'_>,
    ) -> Vec<[u64; 20]> {
        let mut rng = generator(Some(11));
        let geometries: Vec<RigGeometry> = (0..4)
            .map(|j| {
                let (rig, _) = Randomization::default()
                    .sample(&Rig::default(), &Noise::default(), &mut rng)
                    .expect("valid");
                Rig {
                    valve_delay: [0.0, 0.002, 0.0045, 0.01][j],
                    ..rig
                }
                .geometry()
                .expect("valid")
            })
            .collect();
        let geometries: [&RigGeometry; 4] = std::array::from_fn(|j| &geometries[j]);
        let stepping = Stepping {
            valve_model,
            control_dt: 0.01,
            substeps: 10,
        };
        let mut states = geometries.map(|g| State {
            theta: rng.random_range(g.joint.theta_min..g.joint.theta_max),
            ..State::at_rest(g)
        });
        let mut previous = [Valves::default(); 4];
        (0..300)
            .map(|_| {
                let command = std::array::from_fn(|_| Valves::from_bits(rng.random_range(0..16)));
                let delays = std::array::from_fn(|_| {
                    if longest_delay > 0.0 {
                        rng.random_range(0.0..longest_delay)
                    } else {
                        0.0
                    }
                });
                step(
                    geometries,
                    &stepping,
                    &mut states,
                    &previous,
                    &command,
                    &delays,
                );
                previous = command;
                let mut bits = [0; 20];
                for (j, s) in states.iter().enumerate() {
                    bits[5 * j..5 * j + 5].copy_from_slice(
                        &[s.theta, s.omega, s.pressure1, s.pressure2, s.air_mass].map(f64::to_bits),
                    );
                }
                bits
            })
            .collect()
    }

    #[test]
    fn lockstep_lanes_equal_single_lanes_and_the_portable_build_bit_for_bit() {
        // Without command delays, and with random per-lane ones (where one and a lane's valve
        // delay pass the period, that lane holds its previous valves the whole step).
        for (valve_model, longest_delay) in [
            (ValveModel::Ramp, 0.0),
            (ValveModel::Orifice, 0.0),
            (ValveModel::Ramp, 0.0095),
            (ValveModel::Orifice, 0.0045),
        ] {
            let case = format!("{valve_model:?}, command delays < {longest_delay} s");
            let single = trajectories(
                valve_model,
                longest_delay,
                &|geometries, stepping, states, previous, command, delays| {
                    for j in 0..4 {
                        advance_lanes_portable(
                            &RigLanes::gather([geometries[j]]),
                            stepping,
                            std::array::from_mut(&mut states[j]),
                            &[previous[j]],
                            &[command[j]],
                            &[delays[j]],
                        );
                    }
                },
            );
            let portable = in_lockstep(valve_model, longest_delay, advance_lanes_portable::<4>);
            let dispatched = in_lockstep(valve_model, longest_delay, advance_lanes::<4>);
            assert!(single.last() != single.first(), "{case}: the lanes move");
            assert_eq!(
                portable, single,
                "{case}: 4 lanes in lockstep (portable build) differ from one lane at a time"
            );
            assert_eq!(
                dispatched, single,
                "{case}: the run-time dispatched kernel (AVX2 where available) differs"
            );
            #[cfg(target_arch = "x86_64")]
            if std::arch::is_x86_feature_detected!("avx2") {
                // SAFETY: AVX2 is present.
                let avx2 = in_lockstep(
                    valve_model,
                    longest_delay,
                    |rigs, stepping, states, previous, command, delays| unsafe {
                        advance_lanes_avx2(rigs, stepping, states, previous, command, delays)
                    },
                );
                assert_eq!(
                    avx2, single,
                    "{case}: the AVX2 build differs from the portable one"
                );
            }
        }
    }
}
