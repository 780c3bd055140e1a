//! The thesis's controllers (MODEL.md section 6), stepping whole batches. They see only what
//! a real controller sees: the measured angle and a setpoint, plus their own memory. The
//! setpoint is the next step's target, or with a [`Preview`] a target further ahead, read from
//! the same observation entries a learned policy gets.

pub mod settings;

use crate::error::{check_non_negative, check_positive, Error, Result};
use crate::physics::valve::Valves;
use crate::task::config::MAX_PREVIEW_STEPS;
use crate::task::observation::{index, ANGLE_SCALE, OBSERVATION_BASE_SIZE};

/// Which target a controller steers to: the one `steps` control steps after the next step's
/// target (0 = the next step's target itself, the thesis's controller). A controller that acts
/// on a setpoint ahead of the target starts moving early and makes up for its own lag.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct Preview {
    /// Control steps past the next step's target [control steps].
    pub steps: usize,
}

/// What an angle-feedback controller reads from one observation [rad].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AngleFeedback {
    pub measured_angle: f64,
    pub setpoint: f64,
}

impl Preview {
    /// A setpoint `steps` control steps ahead, at most the env's `MAX_PREVIEW_STEPS`.
    pub fn new(steps: usize) -> Result<Self> {
        if steps > MAX_PREVIEW_STEPS {
            return Err(Error::parameter(
                "preview_steps",
                steps,
                format!("in [0, {MAX_PREVIEW_STEPS}] control steps"),
            ));
        }
        Ok(Preview { steps })
    }

    /// The observation entry that holds the setpoint: `index::TARGET` without a preview,
    /// else the preview entry for `steps` steps after it.
    pub fn setpoint_index(self) -> usize {
        match self.steps {
            0 => index::TARGET,
            steps => index::PREVIEW + steps - 1,
        }
    }

    /// Checks that observations of `observation_size` entries carry the setpoint: an env with
    /// fewer preview entries than `steps` cannot feed this controller.
    pub fn check_fits(self, observation_size: usize) -> Result<()> {
        if observation_size < OBSERVATION_BASE_SIZE {
            return Err(Error::parameter(
                "observation size",
                observation_size,
                format!(">= {OBSERVATION_BASE_SIZE} entries (the env's layout)"),
            ));
        }
        let available = observation_size - OBSERVATION_BASE_SIZE;
        if self.steps > available {
            return Err(Error::parameter(
                "preview_steps",
                self.steps,
                format!(
                    "<= the observation's preview entries; these observations have {observation_size} entries, \
                     {available} of them preview (make the env with preview_steps >= {})",
                    self.steps
                ),
            ));
        }
        Ok(())
    }

    /// The measured angle and the setpoint from one observation row in the env's layout and
    /// scaling (the row must have passed `check_fits`). Generic over the element type so that
    /// the env's float32 and float64 copies of it read exactly alike.
    pub fn read<T: Copy + Into<f64>>(self, row: &[T]) -> AngleFeedback {
        AngleFeedback {
            measured_angle: row[index::MEASURED_ANGLE].into() * ANGLE_SCALE,
            setpoint: row[self.setpoint_index()].into() * ANGLE_SCALE,
        }
    }
}

/// Apparatus logic: outside a band around the target, inflate the muscle that moves the arm
/// toward the target and vent the other; inside the band, close every valve (hold).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BangBang {
    /// Half-width of the hold band [rad].
    pub band: f64,
}

impl BangBang {
    /// The default hold band [rad]: about the PWM controllers' limit cycle, so the apparatus
    /// logic holds where a tuned PID settles.
    pub const DEFAULT_BAND: f64 = 0.02;

    pub fn new(band: f64) -> Result<Self> {
        check_non_negative("band", band)?;
        Ok(BangBang { band })
    }
    pub fn act(&self, measured_angle: f64, target: f64) -> Valves {
        let error = target - measured_angle;
        if error > self.band {
            // theta grows when muscle 1 shortens: fill muscle 1, vent muscle 2.
            Valves([true, false, false, true])
        } else if error < -self.band {
            Valves([false, true, true, false])
        } else {
            Valves::default()
        }
    }
}

/// How duty cycles become on/off valve states.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Modulation {
    /// Each period of `period` control steps, valve j is open for the first round(U_j period) steps;
    /// duties are sampled at the start of each period (thesis).
    Pwm { period: u32 },
    /// First-order sigma-delta: a per-valve accumulator of duty opens the valve when it reaches one.
    SigmaDelta,
}

impl Modulation {
    pub fn parse(name: &str, period: usize) -> Result<Self> {
        match name {
            "pwm" => {
                let longest = u32::MAX as usize;
                if !(1..=longest).contains(&period) {
                    return Err(Error::parameter(
                        "pwm_period",
                        period,
                        format!("in [1, {longest}] control steps"),
                    ));
                }
                Ok(Modulation::Pwm {
                    period: period as u32,
                })
            }
            "sigma_delta" => Ok(Modulation::SigmaDelta),
            other => Err(Error::parameter(
                "modulation",
                format!("{other:?}"),
                "\"pwm\" or \"sigma_delta\"",
            )),
        }
    }
}

/// The six gains of the two PIDs, [kp_a, ki_a, kd_a, kp_b, ki_b, kd_b] in units of duty per
/// rad, per rad s and per rad/s.
pub type Gains = [f64; 6];

/// Shared settings of a bank of two-PID controllers.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PidSettings {
    /// Controller period [s] (the env's control_dt).
    pub control_dt: f64,
    pub modulation: Modulation,
    /// Time constant of the derivative's first-order low-pass [s]; 0 = unfiltered.
    pub derivative_filter: f64,
    /// Anti-windup: |integral of error| is held below this [rad s].
    pub integral_limit: f64,
    /// Errors smaller than this [rad] count as zero.
    pub dead_band: f64,
}

impl PidSettings {
    pub fn validate(&self) -> Result<()> {
        check_positive("control_dt", self.control_dt)?;
        check_non_negative("derivative_filter", self.derivative_filter)?;
        check_positive("integral_limit", self.integral_limit)?;
        check_non_negative("dead_band", self.dead_band)
    }
}

/// Memory of one two-PID controller.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct PidMemory {
    integral_a: f64,
    integral_b: f64,
    previous_angle: Option<f64>,
    derivative: f64,
    /// PWM: steps into the current period, and the duties latched at its start.
    phase: u32,
    latched: [f64; 4],
    /// Sigma-delta accumulators.
    accumulators: [f64; 4],
    /// Duty cycles U1..U4 computed on the last call.
    pub duties: [f64; 4],
}

/// Thesis Fig. 20 signal mixing: U = [clip(uA), clip(-uB), clip(-uA), clip(uB)] in action order.
pub fn mix(u_a: f64, u_b: f64) -> [f64; 4] {
    [
        u_a.clamp(0.0, 1.0),
        (-u_b).clamp(0.0, 1.0),
        (-u_a).clamp(0.0, 1.0),
        u_b.clamp(0.0, 1.0),
    ]
}

/// Checks a controller bank's size against the batch's lane limit, before its memory is
/// allocated (a bank of 2**40 controllers aborted the interpreter).
pub fn check_bank_size(num_envs: usize) -> Result<()> {
    let limit = crate::task::batch::MAX_LANES;
    if (1..=limit).contains(&num_envs) {
        Ok(())
    } else {
        Err(Error::parameter(
            "num_envs",
            num_envs,
            format!("in [1, {limit}]"),
        ))
    }
}

/// Validates gains: each finite and >= 0 (the mixing already assigns the signs).
pub fn validate_gains(gains: &Gains) -> Result<()> {
    const NAMES: [&str; 6] = ["kp_a", "ki_a", "kd_a", "kp_b", "ki_b", "kd_b"];
    for (name, value) in NAMES.iter().zip(gains) {
        check_non_negative(&format!("gains.{name}"), *value)?;
    }
    Ok(())
}

impl PidMemory {
    /// One controller period: the duties from the error, then the valve states.
    pub fn act(
        &mut self,
        gains: &Gains,
        settings: &PidSettings,
        measured_angle: f64,
        target: f64,
    ) -> Valves {
        let dt = settings.control_dt;
        let mut error = target - measured_angle;
        if error.abs() < settings.dead_band {
            error = 0.0;
        }
        // Derivative on the measurement (no kick when the target steps), low-pass filtered.
        let raw = match self.previous_angle {
            Some(previous) => -(measured_angle - previous) / dt,
            None => 0.0,
        };
        self.previous_angle = Some(measured_angle);
        let smoothing = dt / (settings.derivative_filter + dt);
        self.derivative += smoothing * (raw - self.derivative);

        let limit = settings.integral_limit;
        let output = |kp: f64, ki: f64, kd: f64, integral: f64| {
            kp * error + ki * integral + kd * self.derivative
        };
        let integrate = |integral: &mut f64, kp: f64, ki: f64, kd: f64| {
            let candidate = (*integral + error * dt).clamp(-limit, limit);
            // Conditional integration: do not wind further into a saturated output.
            let saturated = output(kp, ki, kd, candidate).abs() > 1.0
                && error * output(kp, ki, kd, candidate) > 0.0;
            if !saturated {
                *integral = candidate;
            }
        };
        let mut integral_a = self.integral_a;
        let mut integral_b = self.integral_b;
        integrate(&mut integral_a, gains[0], gains[1], gains[2]);
        integrate(&mut integral_b, gains[3], gains[4], gains[5]);
        self.integral_a = integral_a;
        self.integral_b = integral_b;
        let u_a = output(gains[0], gains[1], gains[2], integral_a);
        let u_b = output(gains[3], gains[4], gains[5], integral_b);
        self.duties = mix(u_a, u_b);
        self.modulate(settings.modulation)
    }

    fn modulate(&mut self, modulation: Modulation) -> Valves {
        let mut valves = Valves::default();
        match modulation {
            Modulation::Pwm { period } => {
                if self.phase == 0 {
                    self.latched = self.duties;
                }
                for (j, open) in valves.0.iter_mut().enumerate() {
                    let on_steps = (self.latched[j] * period as f64).round() as u32;
                    *open = self.phase < on_steps;
                }
                self.phase = (self.phase + 1) % period;
            }
            Modulation::SigmaDelta => {
                for (j, open) in valves.0.iter_mut().enumerate() {
                    self.accumulators[j] += self.duties[j];
                    *open = self.accumulators[j] >= 1.0;
                    if *open {
                        self.accumulators[j] -= 1.0;
                    }
                }
            }
        }
        valves
    }
}
