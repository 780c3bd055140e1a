//! The apparatus: two muscles on a pulley, the joint, the air supply and the valves
//! (MODEL.md sections 2-3), plus sensor noise (section 4). Parameters are validated
//! once here; the derived constants in `RigGeometry` are what the integrator uses.

use crate::error::{check_open_interval, check_range, Error, Result};
use crate::physics::lanes::{gather_fields, Lanes, Real};
use crate::physics::muscle::{ForceModel, Muscle, MuscleGeometry};
use serde::{Deserialize, Serialize};

/// Plausible bench rigs (MODEL.md section 9), checked by `Rig::geometry`; the observation's
/// rig entries (`EnvConfig::observe_rig`) take their bounds from here too.
pub const PULLEY_RADIUS_RANGE: (f64, f64) = (1e-3, 0.2); // [m]
pub const INERTIA_RANGE: (f64, f64) = (1e-5, 10.0); // [kg m^2]
pub const DAMPING_RANGE: (f64, f64) = (0.0, 100.0); // [N m s/rad]
pub const PRECONTRACTION_RANGE: (f64, f64) = (0.01, 0.3); // [-]
pub const SUPPLY_PRESSURE_RANGE: (f64, f64) = (5e4, 2e6); // [Pa gauge]
/// Both ramp rates, fill and vent [Pa/s].
pub const VALVE_RATE_RANGE: (f64, f64) = (1e3, 1e9);
pub const SONIC_CONDUCTANCE_RANGE: (f64, f64) = (1e-12, 1e-6); // [m^3/(s Pa)]

/// Parameters of the muscle pair on its pulley, the supply and the valves.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Rig {
    pub muscle1: Muscle,
    pub muscle2: Muscle,
    /// Pulley radius Rp [m]; > 0 (assumed 0.02).
    pub pulley_radius: f64,
    /// Moment of inertia J of pulley and arm [kg m^2]; > 0 (thesis: 0.1).
    pub inertia: f64,
    /// Viscous joint damping B [N m s/rad]; >= 0 (assumed 0.8).
    pub damping: f64,
    /// Contraction e0 of both muscles at theta = 0; 0 < e0 < 1 (assumed 0.08).
    pub precontraction: f64,
    /// Tank gauge pressure Ps [Pa]; > 0 (assumed 500 kPa).
    pub supply_pressure: f64,
    /// Gauge pressure of both muscles at reset [Pa]; in [0, supply_pressure] (assumed 250 kPa).
    pub initial_pressure: f64,
    pub force_model: ForceModel,
    /// Ramp valve model: pressure rise rate with the inlet open [Pa/s]; > 0.
    pub fill_rate: f64,
    /// Ramp valve model: pressure fall rate with the exhaust open [Pa/s]; > 0.
    pub vent_rate: f64,
    /// Orifice model: ISO 6358 sonic conductance C [m^3/(s Pa)]; > 0.
    pub sonic_conductance: f64,
    /// Orifice model: critical pressure ratio b_c; 0 < b_c < laminar_ratio.
    pub critical_ratio: f64,
    /// Orifice model: pressure ratio above which flow is laminar (linear in 1 - r); b_c < r_lam < 1.
    pub laminar_ratio: f64,
    /// Orifice model: polytropic index kappa of the chamber air; 1 <= kappa <= 1.4.
    pub polytropic_index: f64,
    /// Orifice model: tubing volume added to each muscle's chamber [m^3]; >= 0.
    pub dead_volume: f64,
    /// Orifice model: air temperature T [K]; > 0.
    pub temperature: f64,
    /// Orifice model: atmospheric pressure [Pa absolute]; > 0.
    pub atmosphere: f64,
    /// Orifice model: dead time between a valve command and the valve moving [s]; 0 <= delay <= control_dt.
    pub valve_delay: f64,
}

impl Default for Rig {
    fn default() -> Self {
        Rig {
            muscle1: Muscle::default(),
            muscle2: Muscle::default(),
            pulley_radius: 0.02,
            inertia: 0.1,
            damping: 0.8,
            precontraction: 0.08,
            supply_pressure: 500e3,
            initial_pressure: 250e3,
            force_model: ForceModel::Thesis,
            fill_rate: 1.0e6,
            vent_rate: 1.0e6,
            sonic_conductance: 1.0e-9,
            critical_ratio: 0.3,
            laminar_ratio: 0.999,
            polytropic_index: 1.2,
            dead_volume: 10e-6,
            temperature: 293.15,
            atmosphere: 101_325.0,
            valve_delay: 0.0,
        }
    }
}

/// Constants derived from a validated `Rig`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RigGeometry {
    pub rig: Rig,
    pub joint: Joint,
    pub orifice: crate::physics::valve::OrificeConstants,
}

/// What the joint's mechanics need: the pulley, its stops and the two muscles. `T` is `f64`
/// for one rig or `Lanes<L>` for `L` rigs stepped in lockstep; the laws are written once.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Joint<T = f64> {
    pub muscle1: MuscleGeometry<T>,
    pub muscle2: MuscleGeometry<T>,
    /// Pulley radius Rp [m].
    pub pulley_radius: T,
    /// Viscous damping B [N m s/rad].
    pub damping: T,
    /// 1 / J [1/(kg m^2)].
    pub inverse_inertia: T,
    /// Joint stop where muscle 1 reaches its rest length, -e0 L0_1 / Rp [rad].
    pub theta_min: T,
    /// Joint stop where muscle 2 reaches its rest length, +e0 L0_2 / Rp [rad].
    pub theta_max: T,
    /// Length of each muscle at theta = 0: L0 (1 - e0) [m].
    pub neutral_length1: T,
    pub neutral_length2: T,
    /// The same for every lane.
    pub force_model: ForceModel,
}

impl Rig {
    /// Validates every field and the range of motion, and derives the constants.
    pub fn geometry(&self) -> Result<RigGeometry> {
        self.muscle1.validate("Rig.muscle1")?;
        self.muscle2.validate("Rig.muscle2")?;
        // MODEL.md section 9: what a bench rig can be.
        check_range(
            "Rig.pulley_radius",
            self.pulley_radius,
            PULLEY_RADIUS_RANGE.0,
            PULLEY_RADIUS_RANGE.1,
            "m",
        )?;
        check_range(
            "Rig.inertia",
            self.inertia,
            INERTIA_RANGE.0,
            INERTIA_RANGE.1,
            "kg m^2",
        )?;
        check_range(
            "Rig.damping",
            self.damping,
            DAMPING_RANGE.0,
            DAMPING_RANGE.1,
            "N m s/rad",
        )?;
        check_range(
            "Rig.precontraction",
            self.precontraction,
            PRECONTRACTION_RANGE.0,
            PRECONTRACTION_RANGE.1,
            "",
        )?;
        check_range(
            "Rig.supply_pressure",
            self.supply_pressure,
            SUPPLY_PRESSURE_RANGE.0,
            SUPPLY_PRESSURE_RANGE.1,
            "Pa gauge",
        )?;
        if !(self.initial_pressure.is_finite()
            && self.initial_pressure >= 0.0
            && self.initial_pressure <= self.supply_pressure)
        {
            return Err(Error::parameter(
                "Rig.initial_pressure",
                self.initial_pressure,
                format!("in [0, supply_pressure = {}]", self.supply_pressure),
            ));
        }
        check_range(
            "Rig.fill_rate",
            self.fill_rate,
            VALVE_RATE_RANGE.0,
            VALVE_RATE_RANGE.1,
            "Pa/s",
        )?;
        check_range(
            "Rig.vent_rate",
            self.vent_rate,
            VALVE_RATE_RANGE.0,
            VALVE_RATE_RANGE.1,
            "Pa/s",
        )?;
        check_range(
            "Rig.sonic_conductance",
            self.sonic_conductance,
            SONIC_CONDUCTANCE_RANGE.0,
            SONIC_CONDUCTANCE_RANGE.1,
            "m^3/(s Pa)",
        )?;
        check_range("Rig.critical_ratio", self.critical_ratio, 0.0, 0.99, "")?;
        check_open_interval(
            "Rig.laminar_ratio",
            self.laminar_ratio,
            self.critical_ratio,
            1.0,
        )?;
        if !(self.polytropic_index.is_finite() && (1.0..=1.4).contains(&self.polytropic_index)) {
            return Err(Error::parameter(
                "Rig.polytropic_index",
                self.polytropic_index,
                "in [1.0, 1.4]",
            ));
        }
        check_range("Rig.dead_volume", self.dead_volume, 0.0, 0.01, "m^3")?;
        check_range("Rig.temperature", self.temperature, 200.0, 400.0, "K")?;
        check_range("Rig.atmosphere", self.atmosphere, 5e4, 1.2e5, "Pa absolute")?;
        check_range("Rig.valve_delay", self.valve_delay, 0.0, 1.0, "s")?;

        let geometry = RigGeometry {
            rig: *self,
            joint: Joint {
                muscle1: self.muscle1.geometry(),
                muscle2: self.muscle2.geometry(),
                pulley_radius: self.pulley_radius,
                damping: self.damping,
                inverse_inertia: 1.0 / self.inertia,
                theta_min: -self.precontraction * self.muscle1.rest_length / self.pulley_radius,
                theta_max: self.precontraction * self.muscle2.rest_length / self.pulley_radius,
                neutral_length1: self.muscle1.rest_length * (1.0 - self.precontraction),
                neutral_length2: self.muscle2.rest_length * (1.0 - self.precontraction),
                force_model: self.force_model,
            },
            orifice: crate::physics::valve::OrificeConstants::new(
                self.sonic_conductance,
                self.critical_ratio,
                self.laminar_ratio,
                self.temperature,
            ),
        };
        let joint = &geometry.joint;
        // Lengths are monotonic in theta, so the extremes of the stop range bound them.
        for (name, muscle, theta) in [
            ("muscle1", &joint.muscle1, joint.theta_max),
            ("muscle2", &joint.muscle2, joint.theta_min),
        ] {
            let (length1, length2) = joint.lengths(theta);
            let length = if name == "muscle1" { length1 } else { length2 };
            if length <= muscle.min_length() {
                return Err(Error::parameter(
                    format!("Rig.{name} length at the stop (theta = {theta:.4} rad)"),
                    format!("{length:.6} m"),
                    format!(
                        "> b/sqrt(3) = {:.6} m (reduce precontraction or pulley_radius, or the braid angle)",
                        muscle.min_length()
                    ),
                ));
            }
        }
        Ok(geometry)
    }
}

impl Joint {
    /// The joints of `L` rigs side by side, lane j from `joints[j]`; all must share one
    /// force model (a batch's lanes do: randomisation leaves it alone).
    pub fn gather<const L: usize>(joints: [&Joint; L]) -> Joint<Lanes<L>> {
        debug_assert!(joints
            .iter()
            .all(|joint| joint.force_model == joints[0].force_model));
        gather_fields!(Joint from joints:
            pulley_radius, damping, inverse_inertia, theta_min, theta_max, neutral_length1,
            neutral_length2;
            muscle1: MuscleGeometry::gather(joints.map(|joint| &joint.muscle1)),
            muscle2: MuscleGeometry::gather(joints.map(|joint| &joint.muscle2)),
            force_model: joints[0].force_model
        )
    }
}

impl Joint {
    /// Each muscle's slack pressure at joint angle `theta` [Pa, gauge]: the pressure below
    /// which its tension (Eq. 10 or Eq. 1) is negative, so its cord is slack. Tension is
    /// linear in the pressure, F(P) = F(0) + P (F(1 Pa) - F(0)), so the pressure is
    /// -F(0) / (F(1 Pa) - F(0)); negative where the stretched bladder pulls by itself.
    pub fn slack_pressures(&self, theta: f64) -> (f64, f64) {
        let (length1, length2) = self.lengths(theta);
        let slack = |muscle: &MuscleGeometry, length: f64| {
            let unpressurised = muscle.force(self.force_model, 0.0, length);
            let per_pascal = muscle.force(self.force_model, 1.0, length) - unpressurised;
            -unpressurised / per_pascal
        };
        (slack(&self.muscle1, length1), slack(&self.muscle2, length2))
    }
}

impl<T: Real> Joint<T> {
    /// Muscle lengths at joint angle theta (Eqs. 22-23) [m].
    #[inline(always)]
    pub fn lengths(&self, theta: T) -> (T, T) {
        let travel = self.pulley_radius * theta;
        (self.neutral_length1 - travel, self.neutral_length2 + travel)
    }

    /// Net joint torque from the two cords, Rp (max(F1,0) - max(F2,0)) [N m] (Eq. 24).
    #[inline(always)]
    pub fn muscle_torque(&self, theta: T, pressure1: T, pressure2: T) -> T {
        let (length1, length2) = self.lengths(theta);
        let model = self.force_model;
        self.pulley_radius
            * (self.muscle1.cord_force(model, pressure1, length1)
                - self.muscle2.cord_force(model, pressure2, length2))
    }

    /// Angular acceleration J^-1 (torque - B omega) [rad/s^2].
    #[inline(always)]
    pub fn angular_acceleration(&self, theta: T, omega: T, pressure1: T, pressure2: T) -> T {
        (self.muscle_torque(theta, pressure1, pressure2) - self.damping * omega)
            * self.inverse_inertia
    }

    /// Inelastic joint stops: theta clamped to [theta_min, theta_max], and the velocity
    /// component into a stop it rests on set to zero. Returns (theta, omega).
    #[inline(always)]
    pub fn apply_stops(&self, theta: T, omega: T) -> (T, T) {
        let zero = T::splat(0.0);
        let upper = theta.greater_equal(self.theta_max);
        let lower = theta.less_equal(self.theta_min);
        (
            T::select(
                upper,
                self.theta_max,
                T::select(lower, self.theta_min, theta),
            ),
            T::select(
                upper,
                omega.min(zero),
                T::select(lower, omega.max(zero), omega),
            ),
        )
    }
}

/// Sensor noise (MODEL.md section 4): Gaussian standard deviations and optional quantisation.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Noise {
    /// Standard deviation of the angle measurement [rad]; >= 0.
    pub angle_noise: f64,
    /// Standard deviation of each pressure measurement [Pa]; >= 0.
    pub pressure_noise: f64,
    /// Quantisation step of the angle reading [rad]; 0 = off.
    pub angle_quantum: f64,
    /// Quantisation step of the pressure readings [Pa]; 0 = off.
    pub pressure_quantum: f64,
}

impl Default for Noise {
    fn default() -> Self {
        Noise {
            angle_noise: 0.003,
            pressure_noise: 2e3,
            angle_quantum: 0.0,
            pressure_quantum: 0.0,
        }
    }
}

impl Noise {
    pub fn off() -> Self {
        Noise {
            angle_noise: 0.0,
            pressure_noise: 0.0,
            angle_quantum: 0.0,
            pressure_quantum: 0.0,
        }
    }
    pub fn validate(&self) -> Result<()> {
        // MODEL.md section 9: up to 0.1 rad and 100 kPa.
        check_range("Noise.angle_noise", self.angle_noise, 0.0, 0.1, "rad")?;
        check_range("Noise.pressure_noise", self.pressure_noise, 0.0, 1e5, "Pa")?;
        check_range("Noise.angle_quantum", self.angle_quantum, 0.0, 0.1, "rad")?;
        check_range(
            "Noise.pressure_quantum",
            self.pressure_quantum,
            0.0,
            1e5,
            "Pa",
        )?;
        Ok(())
    }
}
