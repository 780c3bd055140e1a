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
//! Modules, from the physics up:
//! - [`muscle`]: braid geometry and force laws of one muscle;
//! - [`rig`]: the pair's parameters and derived constants, and sensor noise parameters;
//! - [`valve`]: the ramp and ISO 6358 orifice valve models;
//! - [`lanes`]: one formula for one rig (`f64`) or several in lockstep (SIMD lanes);
//! - [`integrator`]: fixed-step RK4;
//! - [`plant`]: the state and its evolution over a control step, with the joint stops;
//! - [`sensor`]: noisy, quantised measurements;
//! - [`simulator`]: one apparatus with its clock and generator;
//! - [`task`]: targets and reward terms; [`env`]: one RL environment; [`batch`]: N of them;
//! - [`control`]: the thesis's bang-bang and two-PID controllers;
//! - [`randomize`]: domain randomisation of rigs;
//! - [`replay`]: the mechanics driven by recorded pressure traces.

pub mod batch;
pub mod control;
pub mod env;
pub mod error;
pub mod integrator;
pub mod lanes;
pub mod muscle;
pub mod plant;
pub mod randomize;
pub mod replay;
pub mod rig;
pub mod sensor;
pub mod simulator;
pub mod task;
pub mod valve;

#[cfg(feature = "python")]
mod python;

pub use error::{Error, Result};
