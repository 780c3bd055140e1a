//! Controllers that leave the simulator: a trained policy or a PID exported to one plain JSON
//! file (`artefact`, written by `mckibben export`), run on a rig by a [`Controller`] that turns
//! raw readings and the targets ahead into four valve states, with no Python or torch. The
//! observation is built by the env's own pipeline (`task::pipeline`), so the controller sees on
//! a rig what the policy saw in training.
//!
//! - [`artefact`]: the file's layout and its checks;
//! - [`network`]: the policy network (normalisation, layers, action decoding);
//! - [`controller`]: one controller stepping one rig.

pub mod artefact;
pub mod controller;
pub mod network;

pub use artefact::Artefact;
pub use controller::Controller;
