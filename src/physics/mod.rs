//! The plant: muscles, the rig, air, valves and the integration of the pair's motion. Nothing
//! here knows about targets, rewards or episodes.
//!
//! - [`muscle`]: braid geometry and force laws of one muscle;
//! - [`rig`]: the pair's parameters and derived constants, and sensor noise parameters;
//! - [`gas`]: constants of air and the standard litre;
//! - [`valve`]: the ramp and ISO 6358 orifice valve models;
//! - [`lanes`]: one formula for one rig (`f64`) or several in lockstep (SIMD lanes);
//! - [`integrator`]: fixed-step RK4;
//! - [`plant`]: the state and its evolution over a control step, with the joint stops;
//! - [`sensor`]: noisy, quantised measurements;
//! - [`random`]: the seeded random-number generator;
//! - [`simulator`]: one apparatus with its clock and generator;
//! - [`timing`]: sensor latency and command delay (opt-in sim-to-real effects);
//! - [`stability`]: whether RK4 at a sub-step resolves a rig's fastest time scale;
//! - [`replay`]: the mechanics driven by recorded pressure traces.

pub mod gas;
pub mod integrator;
pub mod lanes;
pub mod muscle;
pub mod plant;
pub mod random;
pub mod replay;
pub mod rig;
pub mod sensor;
pub mod simulator;
pub mod stability;
pub mod timing;
pub mod valve;
