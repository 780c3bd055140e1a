//! The reinforcement-learning task over the plant: what to track, how it is scored, one
//! environment and batches of them.
//!
//! - [`config`]: `EnvConfig`, every setting of an environment, defined once;
//! - [`target`]: reference trajectories;
//! - [`reward`]: reward weights and terms;
//! - [`randomize`]: domain randomisation of rigs (`reachable`: ranges that give no valid rig);
//! - [`observation`]: the observation's layout;
//! - [`pipeline`]: the observation from readings and targets (the env's and a deployed controller's);
//! - [`env`]: one environment (observation, reward, episode end);
//! - [`batch`]: N environments stepped together.

pub mod batch;
pub mod config;
pub mod env;
pub mod observation;
pub mod pipeline;
pub mod randomize;
mod reachable;
pub mod reward;
pub mod target;
