//! Valve models (MODEL.md section 3): the thesis's steep pressure ramp, and ISO 6358
//! compressible flow through an orifice. Pure functions.

use crate::error::{Error, Result};
use crate::physics::gas::{REFERENCE_DENSITY, REFERENCE_TEMPERATURE};
use crate::physics::lanes::{gather_fields, Lanes, Real};
use serde::{Deserialize, Serialize};

/// Which valve model drives the muscle pressures.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum ValveModel {
    /// Section 3a: dP/dt = fill_rate * inlet - vent_rate * exhaust, clamped to [0, Ps].
    Ramp,
    /// Section 3b: ISO 6358 mass flow into a polytropic, variable-volume chamber.
    Orifice,
}

impl ValveModel {
    /// Every valve model, in the order their names are listed.
    pub const ALL: [ValveModel; 2] = [ValveModel::Ramp, ValveModel::Orifice];

    pub fn parse(name: &str) -> Result<Self> {
        Self::ALL
            .into_iter()
            .find(|model| model.name() == name)
            .ok_or_else(|| {
                let names: Vec<String> = Self::ALL
                    .iter()
                    .map(|model| format!("{:?}", model.name()))
                    .collect();
                Error::parameter(
                    "valve_model",
                    format!("{name:?}"),
                    format!("one of {}", names.join(", ")),
                )
            })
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
        self.0
            .iter()
            .zip(other.0.iter())
            .filter(|(a, b)| a != b)
            .count() as u32
    }
    /// Bit i = valve i, the `Discrete(16)` action encoding.
    pub fn from_bits(bits: u8) -> Valves {
        Valves([bits & 1 != 0, bits & 2 != 0, bits & 4 != 0, bits & 8 != 0])
    }
}

/// Ramp model: the pressure rate of one muscle [Pa/s].
#[inline]
pub fn ramp_rate(fill_rate: f64, vent_rate: f64, inlet: bool, exhaust: bool) -> f64 {
    let mut rate = 0.0;
    if inlet {
        rate += fill_rate;
    }
    if exhaust {
        rate -= vent_rate;
    }
    rate
}

/// Per-rig constants of `orifice_mass_flow`, so that a call costs one division and one root.
/// `T` is `f64` for one rig or `Lanes<L>` for `L` rigs in lockstep.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct OrificeConstants<T = f64> {
    choked_per_pascal: T,
    critical_ratio: T,
    inverse_subsonic_span: T,
    laminar_ratio: T,
    laminar_slope: T,
}

impl OrificeConstants {
    /// From the valve's sonic conductance C [m^3/(s Pa)], critical and laminar pressure
    /// ratios, and the air temperature [K] (the `Rig` fields of the same names).
    pub fn new(
        sonic_conductance: f64,
        critical_ratio: f64,
        laminar_ratio: f64,
        temperature: f64,
    ) -> Self {
        let inverse_subsonic_span = 1.0 / (1.0 - critical_ratio);
        let x = (laminar_ratio - critical_ratio) * inverse_subsonic_span;
        OrificeConstants {
            choked_per_pascal: sonic_conductance
                * REFERENCE_DENSITY
                * (REFERENCE_TEMPERATURE / temperature).sqrt(),
            critical_ratio,
            inverse_subsonic_span,
            laminar_ratio,
            laminar_slope: (1.0 - x * x).max(0.0).sqrt() / (1.0 - laminar_ratio),
        }
    }

    /// An upper bound of |d mdot / d P| [kg/(s Pa)] over every regime, for the downstream
    /// (inlet) or upstream (exhaust) pressure: the laminar end's slope, C rho0 sqrt(T0/T)
    /// x sqrt(1 - x_lam^2) / (1 - r_lam), is the steepest; against the upstream pressure the
    /// subsonic part adds at most C rho0 sqrt(T0/T) (the choked flow's slope).
    pub fn steepest_slope(&self) -> f64 {
        self.choked_per_pascal * (1.0 + self.laminar_slope)
    }

    /// The constants of `L` rigs side by side, lane j from `constants[j]`.
    pub fn gather<const L: usize>(constants: [&OrificeConstants; L]) -> OrificeConstants<Lanes<L>> {
        gather_fields!(OrificeConstants from constants:
            choked_per_pascal, critical_ratio, inverse_subsonic_span, laminar_ratio, laminar_slope
        )
    }
}

/// ISO 6358 mass flow [kg/s] from absolute upstream pressure `upstream` to `downstream` [Pa]:
/// choked below the critical ratio, elliptic (subsonic) above it, and linear in (1 - r) to
/// zero at r = 1 above `laminar_ratio`, continuous there. The linear end removes the ISO
/// curve's infinite slope at r = 1, which would make the chamber ODE stiff as the pressures
/// equalise. Zero when the downstream pressure is not lower (the chamber pressure never
/// exceeds the supply nor falls below the room, so no valve flows backwards).
///
/// Written with selects so that lanes need no branches (`select_lazy`: a single rig computes
/// only its regime); a NaN pressure gives NaN, as branches would.
#[inline(always)]
pub fn orifice_mass_flow<T: Real>(
    constants: &OrificeConstants<T>,
    upstream: T,
    downstream: T,
) -> T {
    // The closures are always inlined: an outlined one loses the caller's AVX2 (plant.rs).
    let blocked = downstream.greater_equal(upstream) | upstream.less_equal(T::splat(0.0));
    T::select_lazy(
        blocked,
        #[inline(always)]
        || T::splat(0.0),
        #[inline(always)]
        || {
            let one = T::splat(1.0);
            let choked = constants.choked_per_pascal * upstream;
            let ratio = downstream / upstream;
            T::select_lazy(
                ratio.less_equal(constants.critical_ratio),
                #[inline(always)]
                || choked,
                #[inline(always)]
                || {
                    T::select_lazy(
                        ratio.less(constants.laminar_ratio),
                        #[inline(always)]
                        || {
                            let x = (ratio - constants.critical_ratio)
                                * constants.inverse_subsonic_span;
                            choked * (one - x * x).max(T::splat(0.0)).sqrt()
                        },
                        #[inline(always)]
                        || choked * constants.laminar_slope * (one - ratio),
                    )
                },
            )
        },
    )
}
