//! Laws of the reference trajectories: the triangle wave's shape and the tracking family's
//! bounds, speed limit, variety and reproducibility.

use mckibben_env::physics::simulator::generator;
use mckibben_env::task::target::{Target, TrackingRanges, TrackingShape, TRACKING_SHAPES};

const CONTROL_DT: f64 = 0.01;
const STOP_ANGLE: f64 = 0.55;

fn angles(target: &Target, count: usize, seed: u64) -> Vec<f64> {
    let mut rng = generator(Some(seed));
    let mut out = Vec::new();
    target.generate(count, CONTROL_DT, STOP_ANGLE, &mut rng, &mut out);
    out
}

#[test]
fn triangle_rises_and_falls_at_four_amplitudes_per_period() {
    let target = Target::named(
        "triangle",
        &[("amplitude".into(), 0.3), ("frequency".into(), 0.5)],
        None,
    )
    .unwrap();
    let values = angles(&target, 400, 0);
    // Period 2 s: 0 at t = 0, the peak at 0.5 s, the trough at 1.5 s, 0 again at 2 s.
    for (step, expected) in [
        (0, 0.0),
        (50, 0.3),
        (100, 0.0),
        (150, -0.3),
        (200, 0.0),
        (25, 0.15),
    ] {
        assert!(
            (values[step] - expected).abs() < 1e-9,
            "t = {} s: {} rad, expected {expected}",
            step as f64 * CONTROL_DT,
            values[step]
        );
    }
    // Straight sides: the speed is 4 amplitude frequency = 0.6 rad/s everywhere but the corners.
    let slope = (values[10] - values[9]) / CONTROL_DT;
    assert!((slope - 0.6).abs() < 1e-9, "slope {slope} rad/s");
}

#[test]
fn tracking_stays_within_its_bound_and_speed_limit() {
    let target = Target::named("tracking", &[], None).unwrap();
    let Target::Tracking(TrackingRanges {
        fraction,
        max_speed,
        ..
    }) = target
    else {
        unreachable!()
    };
    let bound = fraction * STOP_ANGLE;
    let mut fast_steps = 0usize;
    let mut all = 0usize;
    for seed in 0..200 {
        let values = angles(&target, 1011, seed);
        assert_eq!(values.len(), 1011);
        for pair in values.windows(2) {
            assert!(
                pair[0].abs() <= bound + 1e-12,
                "seed {seed}: {} beyond {bound}",
                pair[0]
            );
            let speed = (pair[1] - pair[0]).abs() / CONTROL_DT;
            all += 1;
            // Jumps (steps, segment boundaries) are allowed; moves in between obey the limit.
            if speed > max_speed * 1.000_001 {
                fast_steps += 1;
            }
        }
    }
    // Jumps are rare: a level change every 0.3-2 s at most, a new segment every 2-5 s.
    let jump_fraction = fast_steps as f64 / all as f64;
    assert!(
        jump_fraction < 0.02,
        "{jump_fraction} of the steps move faster than {max_speed} rad/s"
    );
}

#[test]
fn tracking_draws_every_shape_with_its_weight() {
    let mut rng = generator(Some(11));
    let count = 20_000;
    let mut seen = vec![0usize; TRACKING_SHAPES.len()];
    for _ in 0..count {
        let shape = TrackingShape::draw(&mut rng);
        let index = TRACKING_SHAPES
            .iter()
            .position(|(s, _)| *s == shape)
            .unwrap();
        seen[index] += 1;
    }
    let total: f64 = TRACKING_SHAPES.iter().map(|(_, weight)| weight).sum();
    assert!((total - 1.0).abs() < 1e-12, "weights sum to {total}");
    for ((shape, weight), seen) in TRACKING_SHAPES.iter().zip(seen) {
        let fraction = seen as f64 / count as f64;
        // Binomial standard deviation at most sqrt(0.25 / 20000) = 0.0035.
        assert!(
            (fraction - weight).abs() < 0.015,
            "{shape:?}: {fraction} against {weight}"
        );
    }
}

#[test]
fn tracking_is_reproducible_and_differs_between_episodes() {
    let target = Target::named("tracking", &[], None).unwrap();
    assert_eq!(angles(&target, 1000, 4), angles(&target, 1000, 4));
    assert_ne!(angles(&target, 1000, 4), angles(&target, 1000, 5));
    assert!(target.is_random());
}

#[test]
fn tracking_rejects_inverted_or_empty_ranges_by_name() {
    for (key, value, field) in [
        ("fraction", 0.0, "target.fraction"),
        ("fraction", 1.5, "target.fraction"),
        ("min_segment", 0.0, "target.min_segment"),
        ("max_segment", 1.0, "target.max_segment"),
        ("min_frequency", 0.0, "target.min_frequency"),
        ("max_frequency", 0.01, "target.max_frequency"),
        ("max_speed", -1.0, "target.max_speed"),
    ] {
        let error = Target::named("tracking", &[(key.into(), value)], None).unwrap_err();
        assert!(
            error.to_string().contains(field),
            "{key} = {value}: {error}"
        );
    }
    // Above the Nyquist rate of a 10 ms control period.
    let fast = Target::named("tracking", &[("max_frequency".into(), 60.0)], None).unwrap();
    let error = fast.check_resolved_by(CONTROL_DT).unwrap_err();
    assert!(
        error.to_string().contains("target.max_frequency"),
        "{error}"
    );
}
