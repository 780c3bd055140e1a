//! One McKibben muscle: braid geometry and force laws (thesis Eqs. 1, 10, 13-15, 18).
//!
//! Pure functions of the muscle's parameters, its length L [m] and gauge pressure P [Pa].
//! Braid strands are inextensible, so the braid length `b` and number of turns `n`
//! are constants of the muscle; everything else follows from them.

use crate::error::{check_open_interval, check_range, Error, Result};
use crate::physics::lanes::{gather_fields, Lanes, Real};
use serde::{Deserialize, Serialize};
use std::f64::consts::PI;

/// The largest braid angle a McKibben muscle can reach, arctan(sqrt 2) [rad] (54.7356 deg):
/// at this angle the ideal force vanishes (Eq. 18).
pub const MAX_BRAID_ANGLE: f64 = 0.955_316_618_124_509_3;
/// Plausible rest braid angles (MODEL.md section 9): 5 to 50 degrees, below the neutral angle.
pub const MIN_BRAID_ANGLE: f64 = 5.0 * PI / 180.0;
pub const MAX_PLAUSIBLE_BRAID_ANGLE: f64 = 50.0 * PI / 180.0;
/// The same bounds as a range [rad], as `Muscle::validate` checks them.
pub const BRAID_ANGLE_RANGE: (f64, f64) = (MIN_BRAID_ANGLE, MAX_PLAUSIBLE_BRAID_ANGLE);
/// Plausible rest lengths [m] (MODEL.md section 9).
pub const REST_LENGTH_RANGE: (f64, f64) = (0.01, 2.0);
/// Plausible rest radii [m] (MODEL.md section 9).
pub const REST_RADIUS_RANGE: (f64, f64) = (1e-3, 0.1);
/// Plausible bladder wall thicknesses [m] (MODEL.md section 9; also below the radius).
pub const WALL_THICKNESS_RANGE: (f64, f64) = (1e-4, 0.1);
/// Plausible bladder moduli [Pa] (MODEL.md section 9).
pub const BLADDER_MODULUS_RANGE: (f64, f64) = (1e4, 1e8);

/// Which force law to use for the muscle tension.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum ForceModel {
    /// Eq. 10: ideal force plus the bladder's hoop and axial elasticity (Kothera et al.).
    Thesis,
    /// Eq. 1: the ideal, lossless braid.
    Ideal,
}

impl ForceModel {
    pub fn parse(name: &str) -> Result<Self> {
        match name {
            "thesis" => Ok(ForceModel::Thesis),
            "ideal" => Ok(ForceModel::Ideal),
            other => Err(Error::parameter(
                "Rig.force_model",
                format!("{other:?}"),
                "\"thesis\" or \"ideal\"",
            )),
        }
    }
    pub fn name(self) -> &'static str {
        match self {
            ForceModel::Thesis => "thesis",
            ForceModel::Ideal => "ideal",
        }
    }
}

/// Parameters of one muscle (thesis Table 1 defaults).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Muscle {
    /// Unpressurised length L0 [m]; > 0.
    pub rest_length: f64,
    /// Unpressurised radius R0 [m]; > 0.
    pub rest_radius: f64,
    /// Bladder wall thickness t [m]; 0 < t < rest_radius.
    pub wall_thickness: f64,
    /// Braid angle at rest, measured from the muscle axis [rad]; 0 < a0 < 54.7356 deg.
    pub rest_braid_angle: f64,
    /// Young's modulus of the bladder E_R [Pa]; > 0.
    pub bladder_modulus: f64,
}

impl Default for Muscle {
    fn default() -> Self {
        Muscle {
            rest_length: 0.14,
            rest_radius: 0.005,
            wall_thickness: 0.001,
            rest_braid_angle: 20.0_f64.to_radians(),
            bladder_modulus: 1.0e6,
        }
    }
}

/// Constants derived once from a `Muscle`, so the force law costs a handful of flops.
/// `T` is `f64` for one muscle, or `Lanes<L>` for the same muscle of `L` rigs in lockstep
/// (see `lanes.rs`); the force laws below are written once for both.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MuscleGeometry<T = f64> {
    pub rest_length: T,
    pub rest_radius: T,
    /// Braid length b = L0 / cos(a0) [m].
    pub braid_length: T,
    /// Braid turns n = b sin(a0) / (2 pi R0).
    pub turns: T,
    /// Bladder volume V_b = pi R0^2 L0 [m^3], held constant (thesis).
    pub bladder_volume: T,
    /// b^2 [m^2].
    braid_length_squared: T,
    /// 1 / (4 pi n^2) [1/1], shared by Eq. 1 and the volume law.
    inverse_four_pi_n2: T,
    /// E_R t / (2 pi n^2) [N/m^2]: coefficient of the hoop term of Eq. 10.
    hoop_coefficient: T,
    /// E_R V_b [N m]: coefficient of the axial term of Eq. 10.
    axial_coefficient: T,
    bladder_modulus: T,
    inverse_rest_radius: T,
    inverse_rest_length: T,
    two_pi_turns: T,
}

impl Muscle {
    /// Validates every field; the error names the field, the value and the range.
    pub fn validate(&self, name: &str) -> Result<()> {
        // MODEL.md section 9: what a bench muscle can be.
        check_range(
            &format!("{name}.rest_length"),
            self.rest_length,
            REST_LENGTH_RANGE.0,
            REST_LENGTH_RANGE.1,
            "m",
        )?;
        check_range(
            &format!("{name}.rest_radius"),
            self.rest_radius,
            REST_RADIUS_RANGE.0,
            REST_RADIUS_RANGE.1,
            "m",
        )?;
        // Below the radius, not section 9's half of it: the randomisation ranges were drawn
        // against this limit, and a stricter one would change every randomised rig.
        check_open_interval(
            &format!("{name}.wall_thickness"),
            self.wall_thickness,
            0.0,
            self.rest_radius,
        )?;
        check_range(
            &format!("{name}.wall_thickness"),
            self.wall_thickness,
            WALL_THICKNESS_RANGE.0,
            WALL_THICKNESS_RANGE.1,
            "m",
        )?;
        check_range(
            &format!("{name}.rest_braid_angle"),
            self.rest_braid_angle,
            BRAID_ANGLE_RANGE.0,
            BRAID_ANGLE_RANGE.1,
            "rad (5 to 50 degrees)",
        )?;
        check_range(
            &format!("{name}.bladder_modulus"),
            self.bladder_modulus,
            BLADDER_MODULUS_RANGE.0,
            BLADDER_MODULUS_RANGE.1,
            "Pa",
        )?;
        Ok(())
    }

    pub fn geometry(&self) -> MuscleGeometry {
        let braid_length = self.rest_length / self.rest_braid_angle.cos();
        let turns = braid_length * self.rest_braid_angle.sin() / (2.0 * PI * self.rest_radius);
        let bladder_volume = PI * self.rest_radius * self.rest_radius * self.rest_length;
        MuscleGeometry {
            rest_length: self.rest_length,
            rest_radius: self.rest_radius,
            braid_length,
            turns,
            bladder_volume,
            braid_length_squared: braid_length * braid_length,
            inverse_four_pi_n2: 1.0 / (4.0 * PI * turns * turns),
            hoop_coefficient: self.bladder_modulus * self.wall_thickness
                / (2.0 * PI * turns * turns),
            axial_coefficient: self.bladder_modulus * bladder_volume,
            bladder_modulus: self.bladder_modulus,
            inverse_rest_radius: 1.0 / self.rest_radius,
            inverse_rest_length: 1.0 / self.rest_length,
            two_pi_turns: 2.0 * PI * turns,
        }
    }
}

impl MuscleGeometry {
    /// Shortest admissible length, b / sqrt(3), where the ideal force vanishes (Eq. 18) [m].
    pub fn min_length(&self) -> f64 {
        self.braid_length / 3.0_f64.sqrt()
    }

    /// Radius at length L, sqrt(b^2 - L^2) / (2 pi n) (Eqs. 14-15) [m].
    pub fn radius(&self, length: f64) -> f64 {
        (self.braid_length * self.braid_length - length * length).sqrt() / (2.0 * PI * self.turns)
    }

    pub fn bladder_modulus(&self) -> f64 {
        self.bladder_modulus
    }

    /// The same muscle of `L` rigs side by side, lane j from `muscles[j]`.
    pub fn gather<const L: usize>(muscles: [&MuscleGeometry; L]) -> MuscleGeometry<Lanes<L>> {
        gather_fields!(MuscleGeometry from muscles:
            rest_length, rest_radius, braid_length, turns, bladder_volume, braid_length_squared,
            inverse_four_pi_n2, hoop_coefficient, axial_coefficient, bladder_modulus,
            inverse_rest_radius, inverse_rest_length, two_pi_turns
        )
    }
}

impl<T: Real> MuscleGeometry<T> {
    /// Enclosed volume V(L) = L (b^2 - L^2) / (4 pi n^2) [m^3].
    #[inline(always)]
    pub fn volume(&self, length: T) -> T {
        length * (self.braid_length_squared - length * length) * self.inverse_four_pi_n2
    }

    /// dV/dL = (b^2 - 3 L^2) / (4 pi n^2) [m^2].
    #[inline(always)]
    pub fn volume_slope(&self, length: T) -> T {
        (self.braid_length_squared - T::splat(3.0) * length * length) * self.inverse_four_pi_n2
    }

    /// Ideal tension, Eq. 1: P (3 L^2 - b^2) / (4 pi n^2) [N].
    #[inline(always)]
    pub fn ideal_force(&self, pressure: T, length: T) -> T {
        pressure
            * (T::splat(3.0) * length * length - self.braid_length_squared)
            * self.inverse_four_pi_n2
    }

    /// Tension of the thesis model, Eq. 10 [N]; may be negative (the muscle would push).
    #[inline(always)]
    pub fn thesis_force(&self, pressure: T, length: T) -> T {
        // One square root and one division: with s = sqrt(b^2 - L^2) and r = 1 / (L s),
        // 1/R(L) = 2 pi n / s = 2 pi n L r and 1/L = s r.
        let root = (self.braid_length_squared - length * length).sqrt();
        let reciprocal = T::splat(1.0) / (length * root);
        let inverse_radius = self.two_pi_turns * length * reciprocal;
        let inverse_length = root * reciprocal;
        let hoop =
            self.hoop_coefficient * length * length * (self.inverse_rest_radius - inverse_radius);
        let axial = self.axial_coefficient * (self.inverse_rest_length - inverse_length);
        self.ideal_force(pressure, length) - hoop + axial
    }

    /// Tension of the chosen model, unclamped [N].
    #[inline(always)]
    pub fn force(&self, model: ForceModel, pressure: T, length: T) -> T {
        match model {
            ForceModel::Thesis => self.thesis_force(pressure, length),
            ForceModel::Ideal => self.ideal_force(pressure, length),
        }
    }

    /// Force on the cord: a muscle pulls and cannot push, so max(F, 0) [N].
    #[inline(always)]
    pub fn cord_force(&self, model: ForceModel, pressure: T, length: T) -> T {
        self.force(model, pressure, length).max(T::splat(0.0))
    }
}
