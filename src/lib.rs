//! # mckibben-env
//!
//! A simulator of a pair of opposed McKibben pneumatic artificial muscles on a pulley,
//! switched by four on/off solenoid valves, after A. G. Arcus, "Modeling of a Dynamic
//! McKibben Style Muscle System Using Material Properties" (RIT, 2018). The equations,
//! parameter names and defaults follow `MODEL.md` (thesis equation numbers are cited).
//!
//! Conventions:
//! - SI units everywhere; pressures are gauge [Pa] unless a name says otherwise.
//! - The joint angle theta [rad] is positive when muscle 1 shortens.
//! - Valve order: inlet 1, exhaust 1, inlet 2, exhaust 2; `true` = open.
//!
//! Determinism: every environment owns one ChaCha8 generator, seeded only through
//! `reset(seed)`. The same seed gives bit-identical trajectories whatever the batch size,
//! the lane, or the number of threads.
//!
//! Layers, from the physics up (each uses only those before it):
//! - [`physics`]: the plant (muscles, rig, gas, valves, lanes, integrator, sensors, simulator,
//!   replay of recorded pressures);
//! - [`task`]: targets, reward, domain randomisation, one RL environment and batches of them;
//! - [`control`]: the thesis's bang-bang and two-PID controllers;
//! - [`deploy`]: a trained policy or a PID exported to a file and run on a rig;
//! - `python` (feature `python`): the pyo3 bindings, which only convert.

pub mod control;
pub mod deploy;
pub mod error;
pub mod physics;
pub mod task;

#[cfg(feature = "python")]
mod python;

pub use error::{Error, Result};

/// Checks and fixtures the crate's unit tests share.
#[cfg(test)]
pub(crate) mod testing;
