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

/// Checks the crate's unit tests share.
#[cfg(test)]
pub(crate) mod testing {
    /// Asserts that `docs` names exactly the fields `value` serialises, in their order: a
    /// field added without its doc (or a doc left for a removed field) fails.
    pub fn assert_docs_name_every_field<T: serde::Serialize>(value: &T, docs: &[(&str, &str)]) {
        let json = serde_json::to_value(value).expect("serialises");
        let fields: Vec<&str> = json
            .as_object()
            .expect("a struct")
            .keys()
            .map(String::as_str)
            .collect();
        let documented: Vec<&str> = docs.iter().map(|(name, _)| *name).collect();
        assert_eq!(documented, fields);
    }

    /// `#[test] fn field_docs_name_exactly_the_fields_in_order`: `$docs` names exactly the
    /// fields of `$type::default()`, in order.
    macro_rules! field_docs_test {
        ($type:ty, $docs:expr) => {
            #[test]
            fn field_docs_name_exactly_the_fields_in_order() {
                $crate::testing::assert_docs_name_every_field(&<$type>::default(), &$docs);
            }
        };
    }
    pub(crate) use field_docs_test;

    /// An env config whose observation has every block: three preview entries, the error
    /// integral, moving averages of 0.1 s and 1 s, and the rig's entries.
    pub fn config_with_every_block() -> crate::task::env::EnvConfig {
        crate::task::env::EnvConfig {
            preview_steps: 3,
            error_integral_seconds: 2.0,
            average_seconds: vec![0.1, 1.0],
            observe_rig: true,
            ..Default::default()
        }
    }
}
