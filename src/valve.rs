//! Valve models (MODEL.md section 3): the thesis's steep pressure ramp, and ISO 6358
//! compressible flow through an orifice. Pure functions.

use crate::error::{Error, Result};
use crate::rig::{Rig, REFERENCE_DENSITY, REFERENCE_TEMPERATURE};

/// Which valve model drives the muscle pressures.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ValveModel {
    /// Section 3a: dP/dt = fill_rate * inlet - vent_rate * exhaust, clamped to [0, Ps].
    Ramp,
    /// Section 3b: ISO 6358 mass flow into a polytropic, variable-volume chamber.
    Orifice,
}

impl ValveModel {
    pub fn parse(name: &str) -> Result<Self> {
        match name {
            "ramp" => Ok(ValveModel::Ramp),
            "orifice" => Ok(ValveModel::Orifice),
            other => Err(Error::parameter("valve_model", format!("{other:?}"), "\"ramp\" or \"orifice\"")),
        }
    }
    pub fn name(self) -> &'static str {
        match self {
            ValveModel::Ramp => "ramp",
            ValveModel::Orifice => "orifice",
        }
    }
}

/// The four on/off valves, in action order: inlet 1, exhaust 1, inlet 2, exhaust 2.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct Valves(pub [bool; 4]);

impl Valves {
    pub const INLET1: usize = 0;
    pub const EXHAUST1: usize = 1;
    pub const INLET2: usize = 2;
    pub const EXHAUST2: usize = 3;

    pub fn inlet(&self, muscle: usize) -> bool {
        self.0[2 * muscle]
    }
    pub fn exhaust(&self, muscle: usize) -> bool {
        self.0[2 * muscle + 1]
    }
    /// Number of valves whose state differs from `other`.
    pub fn switches_from(&self, other: &Valves) -> u32 {
        self.0.iter().zip(other.0.iter()).filter(|(a, b)| a != b).count() as u32
    }
    /// Bit i = valve i, the `Discrete(16)` action encoding.
    pub fn from_bits(bits: u8) -> Valves {
        Valves([bits & 1 != 0, bits & 2 != 0, bits & 4 != 0, bits & 8 != 0])
    }
}

/// Ramp model: the pressure rate of one muscle [Pa/s].
#[inline]
pub fn ramp_rate(rig: &Rig, inlet: bool, exhaust: bool) -> f64 {
    let mut rate = 0.0;
    if inlet {
        rate += rig.fill_rate;
    }
    if exhaust {
        rate -= rig.vent_rate;
    }
    rate
}

/// ISO 6358 mass flow [kg/s] from absolute upstream pressure `upstream` to `downstream` [Pa].
/// Zero when the downstream pressure is not lower (the valves are not reversed here: the
/// chamber pressure never exceeds the supply, nor falls below the room).
#[inline]
pub fn orifice_mass_flow(rig: &Rig, upstream: f64, downstream: f64) -> f64 {
    if downstream >= upstream || upstream <= 0.0 {
        return 0.0;
    }
    let choked = rig.sonic_conductance * REFERENCE_DENSITY * upstream * (REFERENCE_TEMPERATURE / rig.temperature).sqrt();
    let ratio = downstream / upstream;
    let critical = rig.critical_ratio;
    let subsonic = |r: f64| {
        let x = (r - critical) / (1.0 - critical);
        (1.0 - x * x).max(0.0).sqrt()
    };
    if ratio <= critical {
        choked
    } else if ratio < rig.laminar_ratio {
        choked * subsonic(ratio)
    } else {
        // Linear in (1 - r) down to zero at r = 1, continuous with the subsonic law at r_lam;
        // this removes the infinite slope of the ISO curve at r = 1, which would make the
        // chamber ODE stiff as the pressures equalise.
        choked * subsonic(rig.laminar_ratio) * (1.0 - ratio) / (1.0 - rig.laminar_ratio)
    }
}
