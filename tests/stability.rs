//! The sub-step stability rule and the speed bound (MODEL.md section 9, `physics::stability`),
//! each rate recomputed here from its definition on a grid 30 times finer than the code's.
//!
//! The torques, lengths, volumes and orifice slope come from the model's functions, which
//! tests/physics.rs checks against MODEL.md 1-3; what is checked here is what the stability
//! rule builds from them: which pressures, which maximum, which formula.

use mckibben_env::physics::muscle::Muscle;
use mckibben_env::physics::rig::{Rig, RigGeometry};
use mckibben_env::physics::stability::{
    air_spring_stiffness, chamber_rate, check_substep, fastest_rate, largest_substep,
    mechanical_stiffness, resolves, speed_bound, stepping_rate, RK4_STABLE_PRODUCT,
};
use mckibben_env::physics::valve::ValveModel;

/// MODEL.md 3b: R_air [J/(kg K)].
const AIR_GAS_CONSTANT: f64 = 287.05;
/// Angles on the dense grid between the stops.
const SAMPLES: usize = 2000;

mod common;
use common::assert_relative;

/// Two unequal muscles (tests/common), a lower supply and a small inertia: no two quantities
/// coincide by symmetry.
fn asymmetric_rig() -> Rig {
    Rig {
        supply_pressure: 450e3,
        inertia: 0.02,
        ..common::asymmetric_rig()
    }
}

/// The default rig, the asymmetric one (its steepest point at the lower stop) and its mirror
/// (the muscles swapped: the steepest point at the upper stop), so that a search over only
/// part of the range cannot pass.
fn rigs() -> [(&'static str, RigGeometry); 3] {
    let asymmetric = asymmetric_rig();
    let mirrored = Rig {
        muscle1: asymmetric.muscle2,
        muscle2: asymmetric.muscle1,
        ..asymmetric
    };
    [
        ("default rig", Rig::default().geometry().expect("valid")),
        ("asymmetric rig", asymmetric.geometry().expect("valid")),
        ("mirrored rig", mirrored.geometry().expect("valid")),
    ]
}

fn angles(geometry: &RigGeometry) -> impl Iterator<Item = f64> + '_ {
    let (low, high) = (geometry.joint.theta_min, geometry.joint.theta_max);
    (0..=SAMPLES).map(move |k| low + (high - low) * k as f64 / SAMPLES as f64)
}

/// max over the stops' range of |d torque / d theta| at the pressure pairs the valves can
/// hold: both at supply, one at supply and the other vented.
fn stiffness_from_definition(geometry: &RigGeometry) -> f64 {
    let supply = geometry.rig.supply_pressure;
    let joint = &geometry.joint;
    let delta = 1e-6;
    angles(geometry)
        .flat_map(|theta| {
            [(supply, supply), (supply, 0.0), (0.0, supply)].map(|(p1, p2)| {
                ((joint.muscle_torque(theta + delta, p1, p2)
                    - joint.muscle_torque(theta - delta, p1, p2))
                    / (2.0 * delta))
                    .abs()
            })
        })
        .filter(|slope| slope.is_finite())
        .fold(0.0, f64::max)
}

#[test]
fn mechanical_stiffness_is_the_steepest_torque_slope_at_the_valves_pressure_pairs() {
    for (name, geometry) in rigs() {
        let expected = stiffness_from_definition(&geometry);
        assert!(expected > 0.0, "{name}: no stiffness");
        // The code samples 64 angles; the largest slope sits at or near a stop, which both
        // grids contain, so they agree to the finite difference's accuracy.
        assert_relative(
            &format!("{name}: stiffness [N m/rad]"),
            mechanical_stiffness(&geometry),
            expected,
            1e-3,
        );
    }
}

#[test]
fn fastest_mechanical_rate_is_the_larger_of_the_natural_frequency_and_the_damping_rate() {
    // MODEL.md 9: max(sqrt(k / J), B / J). The default rig is stiffness-bound; a heavily
    // damped light arm is damping-bound.
    let damped = Rig {
        inertia: 1e-4,
        damping: 5.0,
        ..Rig::default()
    }
    .geometry()
    .expect("valid");
    let [default, asymmetric, mirrored] = rigs();
    for (name, geometry) in [default, asymmetric, mirrored, ("damped rig", damped)] {
        let rig = &geometry.rig;
        let natural = (stiffness_from_definition(&geometry) / rig.inertia).sqrt();
        let decay = rig.damping / rig.inertia;
        assert_relative(
            &format!("{name}: fastest rate [1/s]"),
            fastest_rate(&geometry),
            natural.max(decay),
            1e-3,
        );
        // Both branches of the max are exercised.
        match name {
            "damped rig" => assert!(decay > natural, "the damped rig is damping-bound"),
            "default rig" => assert!(natural > decay, "the default rig is stiffness-bound"),
            _ => {}
        }
    }
}

#[test]
fn chamber_rate_is_the_polytropic_law_over_the_smallest_chamber_with_both_valves_open() {
    // MODEL.md 3b/9: kappa R T / V_min x 2 |d mdot / d P|max, V_min the smallest braid volume
    // of either muscle between the stops plus the dead volume.
    for (name, geometry) in rigs() {
        let rig = &geometry.rig;
        let joint = &geometry.joint;
        let smallest = angles(&geometry)
            .flat_map(|theta| {
                let (length1, length2) = joint.lengths(theta);
                [joint.muscle1.volume(length1), joint.muscle2.volume(length2)]
            })
            .fold(f64::INFINITY, f64::min);
        let expected = rig.polytropic_index
            * AIR_GAS_CONSTANT
            * rig.temperature
            * 2.0
            * geometry.orifice.steepest_slope()
            / (smallest + rig.dead_volume);
        assert_relative(
            &format!("{name}: chamber rate [1/s]"),
            chamber_rate(&geometry),
            expected,
            1e-4,
        );
    }
}

#[test]
fn air_spring_is_the_largest_sum_of_kappa_p_over_v_dv_dl_squared_rp_squared() {
    // MODEL.md 9: each closed chamber stiffens the joint by kappa P_abs / V (dV/dL)^2 Rp^2,
    // at the supply's absolute pressure, V the braid volume plus the dead volume.
    for (name, geometry) in rigs() {
        let rig = &geometry.rig;
        let joint = &geometry.joint;
        let pressure = rig.supply_pressure + rig.atmosphere;
        let spring = |volume: f64, slope: f64| {
            rig.polytropic_index * pressure / (volume + rig.dead_volume)
                * slope
                * slope
                * rig.pulley_radius
                * rig.pulley_radius
        };
        let expected = angles(&geometry)
            .map(|theta| {
                let (length1, length2) = joint.lengths(theta);
                spring(
                    joint.muscle1.volume(length1),
                    joint.muscle1.volume_slope(length1),
                ) + spring(
                    joint.muscle2.volume(length2),
                    joint.muscle2.volume_slope(length2),
                )
            })
            .fold(0.0, f64::max);
        assert_relative(
            &format!("{name}: air spring [N m/rad]"),
            air_spring_stiffness(&geometry),
            expected,
            1e-3,
        );
    }
}

#[test]
fn stepping_rate_adds_the_air_spring_and_the_chambers_only_under_the_orifice_model() {
    // Large muscles on a small pulley: the air spring is the fastest rate (48 1/s against
    // the chambers' 18 and the mechanics' 23), so its formula shows in the maximum.
    let muscle = Muscle {
        rest_length: 0.25,
        rest_radius: 0.03,
        ..Muscle::default()
    };
    let spring_bound = Rig {
        muscle1: muscle,
        muscle2: muscle,
        pulley_radius: 0.01,
        ..Rig::default()
    }
    .geometry()
    .expect("valid");
    let [default, asymmetric, mirrored] = rigs();
    for (name, geometry) in [
        default,
        asymmetric,
        mirrored,
        ("spring-bound rig", spring_bound),
    ] {
        let inertia = geometry.rig.inertia;
        let mechanics = fastest_rate(&geometry);
        assert_eq!(
            stepping_rate(&geometry, ValveModel::Ramp),
            mechanics,
            "{name}: ramp"
        );
        let spring =
            ((mechanical_stiffness(&geometry) + air_spring_stiffness(&geometry)) / inertia).sqrt();
        let orifice = mechanics.max(spring).max(chamber_rate(&geometry));
        assert_eq!(
            stepping_rate(&geometry, ValveModel::Orifice),
            orifice,
            "{name}: orifice"
        );
        assert!(orifice > mechanics, "{name}: the orifice model is faster");
        if name == "spring-bound rig" {
            assert_eq!(
                orifice, spring,
                "{name}: the air spring is the fastest rate"
            );
        }
    }
}

#[test]
fn a_substep_resolves_the_rig_exactly_below_rk4s_bound_over_the_fastest_rate() {
    assert!((2.78..2.79).contains(&RK4_STABLE_PRODUCT));
    for (name, geometry) in rigs() {
        for model in [ValveModel::Ramp, ValveModel::Orifice] {
            let rate = stepping_rate(&geometry, model);
            let largest = largest_substep(&geometry, model);
            assert_relative(
                &format!("{name}, {model:?}: largest sub-step [s]"),
                largest,
                RK4_STABLE_PRODUCT / rate,
                1e-15,
            );
            let below = 0.99 * largest;
            let above = 1.01 * largest;
            assert!(
                resolves(&geometry, model, below),
                "{name}, {model:?}: 0.99x"
            );
            assert!(
                !resolves(&geometry, model, above),
                "{name}, {model:?}: 1.01x"
            );
            assert!(check_substep(&geometry, model, below).is_ok());
            let message = check_substep(&geometry, model, above)
                .expect_err("1.01x the largest sub-step")
                .to_string();
            let named = format!("{largest:.3e}");
            assert!(
                message.contains("substep") && message.contains(&named),
                "{name}, {model:?}: {message:?} should name the field and {named}"
            );
        }
    }
}

#[test]
fn speed_bound_is_the_kinetic_energy_of_the_largest_torque_over_the_whole_range() {
    // J omega^2 / 2 <= tau_max (theta_max - theta_min), tau_max the largest |torque| with one
    // muscle at supply and the other vented.
    for (name, geometry) in rigs() {
        let supply = geometry.rig.supply_pressure;
        let joint = &geometry.joint;
        let torque = angles(&geometry)
            .flat_map(|theta| {
                [(supply, 0.0), (0.0, supply)]
                    .map(|(p1, p2)| joint.muscle_torque(theta, p1, p2).abs())
            })
            .fold(0.0, f64::max);
        let range = joint.theta_max - joint.theta_min;
        let expected = (2.0 * torque * range / geometry.rig.inertia).sqrt();
        assert_relative(
            &format!("{name}: speed bound [rad/s]"),
            speed_bound(&geometry),
            expected,
            1e-3,
        );
    }
}
