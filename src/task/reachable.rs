//! Randomisation ranges that can never give a valid rig, refused when a `Randomization` is
//! validated (not found only at the first reset, when `sample` gives up after its draws).

use super::randomize::{Randomization, Range};
use crate::error::{Error, Result};
use crate::physics::muscle::{
    BLADDER_MODULUS_RANGE, BRAID_ANGLE_RANGE, REST_LENGTH_RANGE, REST_RADIUS_RANGE,
    WALL_THICKNESS_RANGE,
};
use crate::physics::rig::{
    DAMPING_RANGE, INERTIA_RANGE, PRECONTRACTION_RANGE, PULLEY_RADIUS_RANGE,
    SONIC_CONDUCTANCE_RANGE, SUPPLY_PRESSURE_RANGE, VALVE_RATE_RANGE,
};

/// One randomised field against the plausible range (MODEL.md section 9) of the rig field
/// it sets.
struct Reach {
    /// The `Randomization` field and its range as given.
    field: &'static str,
    given: Range,
    /// The values of the rig field the range can give (widened by the mismatch, or through
    /// the pulley radius the stop angle sets).
    reached: Range,
    /// The rig field, its plausible range and unit.
    bounded: &'static str,
    plausible: (f64, f64),
    unit: &'static str,
}

/// Checks that every range can give a field `Rig::geometry` accepts: a range lying wholly
/// beyond a plausible bound would make every draw invalid. The error names the field and the
/// bound every draw crosses. Muscle fields are widened by the mismatch, and the stop angle is
/// checked through the pulley radius it sets, `precontraction * rest_length / stop_angle`.
pub(crate) fn check_reaches_valid_rigs(ranges: &Randomization) -> Result<()> {
    let spread = (1.0 - ranges.mismatch, 1.0 + ranges.mismatch);
    let widened = |(low, high): Range| (low * spread.0, high * spread.1);
    let pulley = (
        ranges.precontraction.0 * widened(ranges.rest_length).0 / ranges.stop_angle.1,
        ranges.precontraction.1 * widened(ranges.rest_length).1 / ranges.stop_angle.0,
    );
    let muscle = |field, given, bounded, plausible, unit| Reach {
        field,
        given,
        reached: widened(given),
        bounded,
        plausible,
        unit,
    };
    let rig = |field, given, bounded, plausible, unit| Reach {
        field,
        given,
        reached: given,
        bounded,
        plausible,
        unit,
    };
    let reaches = [
        muscle(
            "rest_length",
            ranges.rest_length,
            "Muscle.rest_length",
            REST_LENGTH_RANGE,
            "m",
        ),
        muscle(
            "rest_radius",
            ranges.rest_radius,
            "Muscle.rest_radius",
            REST_RADIUS_RANGE,
            "m",
        ),
        muscle(
            "rest_braid_angle",
            ranges.rest_braid_angle,
            "Muscle.rest_braid_angle",
            BRAID_ANGLE_RANGE,
            "rad",
        ),
        muscle(
            "wall_thickness",
            ranges.wall_thickness,
            "Muscle.wall_thickness",
            WALL_THICKNESS_RANGE,
            "m",
        ),
        muscle(
            "bladder_modulus",
            ranges.bladder_modulus,
            "Muscle.bladder_modulus",
            BLADDER_MODULUS_RANGE,
            "Pa",
        ),
        rig(
            "precontraction",
            ranges.precontraction,
            "Rig.precontraction",
            PRECONTRACTION_RANGE,
            "",
        ),
        Reach {
            field: "stop_angle",
            given: ranges.stop_angle,
            reached: pulley,
            bounded: "Rig.pulley_radius (precontraction * rest_length / stop_angle)",
            plausible: PULLEY_RADIUS_RANGE,
            unit: "m",
        },
        rig(
            "inertia",
            ranges.inertia,
            "Rig.inertia",
            INERTIA_RANGE,
            "kg m^2",
        ),
        rig(
            "damping",
            ranges.damping,
            "Rig.damping",
            DAMPING_RANGE,
            "N m s/rad",
        ),
        rig(
            "supply_pressure",
            ranges.supply_pressure,
            "Rig.supply_pressure",
            SUPPLY_PRESSURE_RANGE,
            "Pa gauge",
        ),
        rig(
            "valve_rate",
            ranges.valve_rate,
            "Rig.fill_rate and Rig.vent_rate",
            VALVE_RATE_RANGE,
            "Pa/s",
        ),
        rig(
            "sonic_conductance",
            ranges.sonic_conductance,
            "Rig.sonic_conductance",
            SONIC_CONDUCTANCE_RANGE,
            "m^3/(s Pa)",
        ),
    ];
    for reach in reaches {
        let (low, high) = reach.reached;
        let (lowest, highest) = reach.plausible;
        let unit = reach.unit;
        let crossed = if low > highest {
            format!("its upper bound {highest} {unit}")
        } else if high < lowest {
            format!("its lower bound {lowest} {unit}")
        } else {
            continue;
        };
        return Err(Error::parameter(
            format!("Randomization.{}", reach.field),
            format!("({}, {})", reach.given.0, reach.given.1),
            format!(
                "a range that meets {}'s plausible [{lowest}, {highest}] {unit}: every draw \
                 would cross {crossed}",
                reach.bounded
            ),
        ));
    }
    // A bladder wall must be thinner than the muscle's radius.
    if widened(ranges.wall_thickness).0 >= widened(ranges.rest_radius).1 {
        return Err(Error::parameter(
            "Randomization.wall_thickness",
            format!("({}, {})", ranges.wall_thickness.0, ranges.wall_thickness.1),
            format!(
                "a range with walls thinner than the largest rest_radius drawn ({} m)",
                widened(ranges.rest_radius).1
            ),
        ));
    }
    Ok(())
}
