//! Helpers shared by several test binaries (`mod common;` in each).
// Each binary uses only some of them.
#![allow(dead_code)]

use mckibben_env::physics::muscle::Muscle;
use mckibben_env::physics::rig::Rig;

/// Two different muscles (length, radius, wall, braid angle, modulus) and a non-default
/// temperature: the stops are -0.56 rad (muscle 1 at rest length) and +0.72 rad.
pub fn asymmetric_rig() -> Rig {
    Rig {
        muscle1: Muscle {
            rest_length: 0.14,
            rest_radius: 0.005,
            ..Muscle::default()
        },
        muscle2: Muscle {
            rest_length: 0.18,
            rest_radius: 0.008,
            wall_thickness: 0.0012,
            rest_braid_angle: 25.0_f64.to_radians(),
            bladder_modulus: 1.5e6,
        },
        temperature: 310.0,
        ..Rig::default()
    }
}

/// Asserts |measured - expected| / |expected| <= tolerance, naming the quantity.
pub fn assert_relative(name: &str, measured: f64, expected: f64, tolerance: f64) {
    let error = (measured - expected).abs() / expected.abs();
    assert!(
        error <= tolerance,
        "{name}: measured {measured}, expected {expected}, relative error {error:e} > {tolerance:e}"
    );
}
