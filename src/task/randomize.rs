//! Domain randomisation (MODEL.md section 8): distributions of rigs and sensor noise.

use crate::error::{Error, Result};
use crate::physics::muscle::Muscle;
use crate::physics::rig::{Noise, Rig, RigGeometry};
use crate::physics::simulator::generator;
use crate::physics::stability::{largest_substep, resolves};
use crate::physics::valve::ValveModel;
use rand::Rng;
use serde::{Deserialize, Serialize};

/// A closed interval `[low, high]` sampled uniformly.
pub type Range = (f64, f64);

/// Ranges of the randomised parameters; every sample passes `Rig::geometry` (re-drawn until it does).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Randomization {
    /// Rest length L0 [m], drawn per pair.
    pub rest_length: Range,
    /// Rest radius R0 [m].
    pub rest_radius: Range,
    /// Rest braid angle [rad].
    pub rest_braid_angle: Range,
    /// Bladder wall thickness [m]; samples at or above the radius are re-drawn.
    pub wall_thickness: Range,
    /// Bladder modulus [Pa].
    pub bladder_modulus: Range,
    /// Manufacturing spread: each muscle's fields are scaled by 1 + U(-mismatch, mismatch), independently.
    pub mismatch: f64,
    /// Precontraction e0 [-].
    pub precontraction: Range,
    /// Stop angle theta_max [rad]; sets pulley_radius = e0 min(L0_1, L0_2) / theta_max.
    pub stop_angle: Range,
    /// Inertia J [kg m^2].
    pub inertia: Range,
    /// Damping B [N m s/rad].
    pub damping: Range,
    /// Supply pressure [Pa]; initial_pressure is half of it.
    pub supply_pressure: Range,
    /// fill_rate and vent_rate, drawn independently [Pa/s].
    pub valve_rate: Range,
    /// Sonic conductance [m^3/(s Pa)].
    pub sonic_conductance: Range,
    /// Factor on both noise standard deviations of the base noise [-].
    pub noise_scale: Range,
    /// Probability [0, 1] that a draw is the base rig and noise unchanged (an env's configured
    /// `rig`, the nominal one by default) instead of a draw from the ranges: training can
    /// mix the rig a controller is tuned for into the spread it must survive. At 0 (the
    /// default) no extra number is drawn, so the sequence of rigs is the one without it.
    pub base_probability: f64,
    /// Probability [0, 1] that an episode's valves follow the orifice model (MODEL.md 3b)
    /// instead of the env's `valve_model`: a controller trained on both cannot lean on one
    /// valve model, as a builder does not know which describes a real valve best. Drawn
    /// before the rig, and not observed. At 0 (the default) no number is drawn.
    pub orifice_probability: f64,
}

impl Default for Randomization {
    fn default() -> Self {
        Randomization {
            rest_length: (0.10, 0.25),
            rest_radius: (0.004, 0.020),
            rest_braid_angle: (18.0_f64.to_radians(), 32.0_f64.to_radians()),
            wall_thickness: (0.0005, 0.002),
            bladder_modulus: (0.5e6, 3.0e6),
            mismatch: 0.03,
            precontraction: (0.06, 0.10),
            stop_angle: (0.45, 0.70),
            inertia: (0.05, 0.2),
            damping: (0.4, 1.2),
            supply_pressure: (400e3, 600e3),
            valve_rate: (0.6e6, 1.5e6),
            sonic_conductance: (0.5e-9, 2.0e-9),
            noise_scale: (0.5, 2.0),
            base_probability: 0.0,
            orifice_probability: 0.0,
        }
    }
}

/// Draws beyond this many invalid rigs in a row mean the ranges admit (almost) no valid rig.
const MAX_DRAWS: usize = 10_000;

fn draw(rng: &mut impl Rng, range: Range) -> f64 {
    if range.0 == range.1 {
        range.0
    } else {
        rng.random_range(range.0..=range.1)
    }
}

impl Randomization {
    fn ranges(&self) -> [(&'static str, Range); 13] {
        [
            ("rest_length", self.rest_length),
            ("rest_radius", self.rest_radius),
            ("rest_braid_angle", self.rest_braid_angle),
            ("wall_thickness", self.wall_thickness),
            ("bladder_modulus", self.bladder_modulus),
            ("precontraction", self.precontraction),
            ("stop_angle", self.stop_angle),
            ("inertia", self.inertia),
            ("damping", self.damping),
            ("supply_pressure", self.supply_pressure),
            ("valve_rate", self.valve_rate),
            ("sonic_conductance", self.sonic_conductance),
            ("noise_scale", self.noise_scale),
        ]
    }

    pub fn validate(&self) -> Result<()> {
        for (name, (low, high)) in self.ranges() {
            if !(low.is_finite() && high.is_finite()) {
                return Err(Error::parameter(
                    format!("Randomization.{name}"),
                    format!("({low}, {high})"),
                    "finite bounds",
                ));
            }
            if low > high {
                return Err(Error::parameter(
                    format!("Randomization.{name}"),
                    format!("({low}, {high})"),
                    "low <= high",
                ));
            }
            let allows_zero = matches!(name, "damping" | "noise_scale");
            if low < 0.0 || (low == 0.0 && !allows_zero) {
                return Err(Error::parameter(
                    format!("Randomization.{name}"),
                    format!("({low}, {high})"),
                    if allows_zero {
                        "bounds >= 0"
                    } else {
                        "bounds > 0"
                    },
                ));
            }
        }
        if !(self.mismatch.is_finite() && (0.0..0.5).contains(&self.mismatch)) {
            return Err(Error::parameter(
                "Randomization.mismatch",
                self.mismatch,
                "in [0, 0.5)",
            ));
        }
        for (name, probability) in [
            ("base_probability", self.base_probability),
            ("orifice_probability", self.orifice_probability),
        ] {
            if !(0.0..=1.0).contains(&probability) {
                return Err(Error::parameter(
                    format!("Randomization.{name}"),
                    probability,
                    "in [0, 1]",
                ));
            }
        }
        super::reachable::check_reaches_valid_rigs(self)
    }

    /// Checks that every noise the ranges draw over `base_noise` is a valid `Noise`: its
    /// deviations times the largest `noise_scale` within `Noise`'s bounds. Why here: a drawn
    /// noise is never validated again, and an env would otherwise measure with it.
    pub fn check_noise(&self, base_noise: &Noise) -> Result<()> {
        let (low, high) = self.noise_scale;
        let largest = Noise {
            angle_noise: base_noise.angle_noise * high,
            pressure_noise: base_noise.pressure_noise * high,
            ..*base_noise
        };
        largest.validate().map_err(|error| {
            Error::parameter(
                "Randomization.noise_scale",
                format!("({low}, {high})"),
                format!("a range whose largest draw keeps the base noise valid ({error})"),
            )
        })
    }

    /// The valve models an episode can have with the env's `configured` one.
    pub fn valve_models(&self, configured: ValveModel) -> Vec<ValveModel> {
        if self.orifice_probability > 0.0 && configured != ValveModel::Orifice {
            vec![configured, ValveModel::Orifice]
        } else {
            vec![configured]
        }
    }

    /// An episode's valve model: the orifice one with `orifice_probability`, else `configured`.
    pub fn draw_valve_model(&self, configured: ValveModel, rng: &mut impl Rng) -> ValveModel {
        if self.orifice_probability > 0.0 && rng.random::<f64>() < self.orifice_probability {
            ValveModel::Orifice
        } else {
            configured
        }
    }

    /// One rig and noise; `base` supplies every field not randomised (force model, orifice constants...).
    pub fn sample(
        &self,
        base: &Rig,
        base_noise: &Noise,
        rng: &mut impl Rng,
    ) -> Result<(Rig, Noise)> {
        self.check_noise(base_noise)?;
        let (geometry, noise) = self.sample_where(base, base_noise, rng, |_| true)?;
        Ok((geometry.rig, noise))
    }

    /// One rig (with its geometry, computed once) and noise that RK4 at `substep` [s] resolves under `valve_model` (an env's
    /// reset): a draw it cannot resolve is re-drawn like an invalid one (MODEL.md sections 8
    /// and 9), so a drawn rig never blows up silently. For ranges `check_resolved` accepted,
    /// such draws are rare; with the default ranges and sub-step there are none, so the
    /// sequence of rigs is the same as `sample`'s.
    pub fn sample_resolved(
        &self,
        base: &Rig,
        base_noise: &Noise,
        valve_model: ValveModel,
        substep: f64,
        rng: &mut impl Rng,
    ) -> Result<(RigGeometry, Noise)> {
        self.sample_where(base, base_noise, rng, |geometry| {
            resolves(geometry, valve_model, substep)
        })
    }

    /// Rigs drawn by `check_resolved` (from a fixed seed, so the check is reproducible).
    pub const PROBE_DRAWS: usize = 64;

    /// Checks at construction that RK4 at `substep` resolves the ranges' rigs: `PROBE_DRAWS`
    /// rigs from a fixed seed must each pass, else the error names the largest sub-step that
    /// resolves them all. The whole range cannot be bounded in closed form (the pulley and
    /// the stiffness depend on several draws together), so this is a sample; a later draw
    /// the sub-step cannot resolve is re-drawn at reset (`sample_resolved`).
    pub fn check_resolved(
        &self,
        base: &Rig,
        base_noise: &Noise,
        valve_model: ValveModel,
        substep: f64,
    ) -> Result<()> {
        let mut rng = generator(Some(0));
        let mut largest = f64::INFINITY;
        for _ in 0..Self::PROBE_DRAWS {
            let (geometry, _) = self.sample_where(base, base_noise, &mut rng, |_| true)?;
            largest = largest.min(largest_substep(&geometry, valve_model));
        }
        if substep < largest {
            return Ok(());
        }
        Err(Error::parameter(
            "substep",
            format!("{substep:?}"),
            format!(
                "below {largest:.3e} s for these randomised rigs (of {} drawn from seed 0, the \
                 stiffest needs it for RK4 to resolve its fastest rate); or narrow the \
                 Randomization ranges",
                Self::PROBE_DRAWS
            ),
        ))
    }

    fn sample_where(
        &self,
        base: &Rig,
        base_noise: &Noise,
        rng: &mut impl Rng,
        accept: impl Fn(&RigGeometry) -> bool,
    ) -> Result<(RigGeometry, Noise)> {
        for _ in 0..MAX_DRAWS {
            let (rig, noise) =
                if self.base_probability > 0.0 && rng.random::<f64>() < self.base_probability {
                    (*base, *base_noise)
                } else {
                    let rig = self.draw_rig(base, rng);
                    let scale = draw(rng, self.noise_scale);
                    let noise = Noise {
                        angle_noise: base_noise.angle_noise * scale,
                        pressure_noise: base_noise.pressure_noise * scale,
                        ..*base_noise
                    };
                    (rig, noise)
                };
            if let Ok(geometry) = rig.geometry() {
                if accept(&geometry) {
                    return Ok((geometry, noise));
                }
            }
        }
        Err(Error::parameter(
            "Randomization",
            "these ranges",
            format!("ranges that give a valid rig (none in {MAX_DRAWS} draws)"),
        ))
    }

    fn draw_rig(&self, base: &Rig, rng: &mut impl Rng) -> Rig {
        let pair = Muscle {
            rest_length: draw(rng, self.rest_length),
            rest_radius: draw(rng, self.rest_radius),
            rest_braid_angle: draw(rng, self.rest_braid_angle),
            wall_thickness: draw(rng, self.wall_thickness),
            bladder_modulus: draw(rng, self.bladder_modulus),
        };
        let mut spread = |value: f64| value * (1.0 + draw(rng, (-self.mismatch, self.mismatch)));
        let mut mismatched = |m: &Muscle| Muscle {
            rest_length: spread(m.rest_length),
            rest_radius: spread(m.rest_radius),
            rest_braid_angle: spread(m.rest_braid_angle),
            wall_thickness: spread(m.wall_thickness),
            bladder_modulus: spread(m.bladder_modulus),
        };
        let muscle1 = mismatched(&pair);
        let muscle2 = mismatched(&pair);
        let precontraction = draw(rng, self.precontraction);
        let stop_angle = draw(rng, self.stop_angle);
        let supply_pressure = draw(rng, self.supply_pressure);
        Rig {
            muscle1,
            muscle2,
            pulley_radius: precontraction * muscle1.rest_length.min(muscle2.rest_length)
                / stop_angle,
            inertia: draw(rng, self.inertia),
            damping: draw(rng, self.damping),
            precontraction,
            supply_pressure,
            initial_pressure: 0.5 * supply_pressure,
            fill_rate: draw(rng, self.valve_rate),
            vent_rate: draw(rng, self.valve_rate),
            sonic_conductance: draw(rng, self.sonic_conductance),
            ..*base
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn draws(randomization: &Randomization, count: usize) -> Vec<(Rig, Noise)> {
        let mut rng = generator(Some(7));
        (0..count)
            .map(|_| {
                randomization
                    .sample(&Rig::default(), &Noise::default(), &mut rng)
                    .unwrap()
            })
            .collect()
    }

    #[test]
    fn base_probability_zero_keeps_the_sequence_of_rigs() {
        let plain = draws(&Randomization::default(), 50);
        let zero = draws(
            &Randomization {
                base_probability: 0.0,
                ..Randomization::default()
            },
            50,
        );
        assert_eq!(plain, zero);
        assert!(plain.iter().all(|(rig, _)| *rig != Rig::default()));
    }

    #[test]
    fn base_probability_one_gives_the_base_rig_and_noise() {
        let base = Randomization {
            base_probability: 1.0,
            ..Randomization::default()
        };
        for (rig, noise) in draws(&base, 20) {
            assert_eq!(rig, Rig::default());
            assert_eq!(noise, Noise::default());
        }
    }

    #[test]
    fn base_probability_is_the_fraction_of_base_rigs() {
        let mixed = Randomization {
            base_probability: 0.25,
            ..Randomization::default()
        };
        let count = 4000;
        let base = draws(&mixed, count)
            .iter()
            .filter(|(rig, _)| *rig == Rig::default())
            .count();
        // Binomial standard deviation sqrt(0.25 * 0.75 / 4000) = 0.0068: 0.03 is over 4 of them.
        let fraction = base as f64 / count as f64;
        assert!((fraction - 0.25).abs() < 0.03, "fraction {fraction}");
    }

    #[test]
    fn orifice_probability_is_the_fraction_of_orifice_episodes() {
        let mixed = Randomization {
            orifice_probability: 0.4,
            ..Randomization::default()
        };
        let mut rng = generator(Some(3));
        let count = 4000;
        let orifice = (0..count)
            .filter(|_| mixed.draw_valve_model(ValveModel::Ramp, &mut rng) == ValveModel::Orifice)
            .count();
        // Binomial standard deviation sqrt(0.4 * 0.6 / 4000) = 0.0077: 0.03 is about 4 of them.
        let fraction = orifice as f64 / count as f64;
        assert!((fraction - 0.4).abs() < 0.03, "fraction {fraction}");
        assert_eq!(
            mixed.valve_models(ValveModel::Ramp),
            vec![ValveModel::Ramp, ValveModel::Orifice]
        );
    }

    #[test]
    fn a_noise_scale_beyond_the_noise_bounds_is_refused_by_name() {
        let loud = Randomization {
            noise_scale: (1.0, 100.0),
            ..Randomization::default()
        };
        // 100 x the default 0.003 rad is 0.3 rad, beyond Noise.angle_noise's 0.1.
        let error = loud.check_noise(&Noise::default()).unwrap_err().to_string();
        assert!(
            error.contains("Randomization.noise_scale") && error.contains("Noise.angle_noise"),
            "{error}"
        );
        let mut rng = generator(Some(1));
        assert!(loud
            .sample(&Rig::default(), &Noise::default(), &mut rng)
            .is_err());
        assert!(Randomization::default()
            .check_noise(&Noise::default())
            .is_ok());
    }

    #[test]
    fn orifice_probability_zero_draws_nothing() {
        let mut drawn = generator(Some(5));
        let mut untouched = generator(Some(5));
        let model = Randomization::default().draw_valve_model(ValveModel::Ramp, &mut drawn);
        assert_eq!(model, ValveModel::Ramp);
        assert_eq!(drawn.random::<u64>(), untouched.random::<u64>());
    }
}
