//! Helpers shared by several test binaries (`mod common;` in each).
// Each binary uses only some of them.
#![allow(dead_code)]

use mckibben_env::physics::muscle::Muscle;
use mckibben_env::physics::plant::{advance_lanes, RigLanes, State, Stepping};
use mckibben_env::physics::rig::Rig;
use mckibben_env::physics::valve::Valves;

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

/// A reproducible, well-mixed valve schedule of `length` steps (a multiplicative hash of the
/// step number), different for each `salt`.
pub fn valve_sequence(length: usize, salt: u32) -> Vec<Valves> {
    (0..length as u32)
        .map(|k| Valves::from_bits(((k ^ salt).wrapping_mul(2_654_435_761) >> 9) as u8 & 0x0f))
        .collect()
}

/// One control step of `rig` under `stepping` from rest: `previous` valves, then `command`
/// after `command_delay` [s] (on top of the orifice model's valve delay).
pub fn step_from_rest(
    rig: &Rig,
    stepping: Stepping,
    previous: Valves,
    command: Valves,
    command_delay: f64,
) -> State {
    let geometry = rig.geometry().expect("valid rig");
    let mut state = [State::at_rest(&geometry)];
    advance_lanes(
        &RigLanes::gather([&geometry]),
        &stepping,
        &mut state,
        &[previous],
        &[command],
        &[command_delay],
    );
    state[0]
}
