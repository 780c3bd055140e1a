//! Replay of recorded pressures (thesis Figs. 17-18): the mechanics driven by measured
//! P1/P2 traces instead of valves, the pressures linearly interpolated between samples.

use crate::error::{Error, Result};
use crate::physics::integrator::rk4_step;
use crate::physics::rig::RigGeometry;
use crate::physics::simulator::MIN_SUBSTEP;
use nalgebra::Vector2;

/// Most RK4 sub-steps one replay may take (about a minute of work on one core).
pub const MAX_REPLAY_SUBSTEPS: f64 = 1e9;

/// Joint angle [rad] and velocity [rad/s] at each sample time, starting at rest (theta = 0)
/// at `times[0]`. Each interval is split into equal RK4 sub-steps of at most `max_substep` [s].
pub fn replay_pressures(
    geometry: &RigGeometry,
    times: &[f64],
    pressure1: &[f64],
    pressure2: &[f64],
    max_substep: f64,
) -> Result<Vec<(f64, f64)>> {
    if !(max_substep.is_finite() && max_substep >= MIN_SUBSTEP) {
        return Err(Error::parameter(
            "substep",
            format!("{max_substep:?}"),
            format!("finite and >= {MIN_SUBSTEP:e} s"),
        ));
    }
    if times.len() != pressure1.len() || times.len() != pressure2.len() {
        return Err(Error::parameter(
            "replay lengths",
            format!(
                "time {}, p1 {}, p2 {}",
                times.len(),
                pressure1.len(),
                pressure2.len()
            ),
            "equal lengths",
        ));
    }
    if times.is_empty() {
        return Err(Error::parameter(
            "replay time",
            "an empty trace",
            "at least one sample",
        ));
    }
    for (index, ((t, p), q)) in times.iter().zip(pressure1).zip(pressure2).enumerate() {
        if !(t.is_finite() && p.is_finite() && q.is_finite()) {
            return Err(Error::parameter(
                format!("replay sample {index}"),
                format!("(t={t}, p1={p}, p2={q})"),
                "finite values",
            ));
        }
        if index > 0 && *t <= times[index - 1] {
            return Err(Error::parameter(
                format!("replay time[{index}]"),
                t,
                format!(
                    "> time[{}] = {} (strictly increasing)",
                    index - 1,
                    times[index - 1]
                ),
            ));
        }
    }
    // Bound the work before doing it: a long recording at a tiny sub-step would run for hours
    // with the GIL released and no way to interrupt it.
    let substeps = (times[times.len() - 1] - times[0]) / max_substep + times.len() as f64;
    if substeps > MAX_REPLAY_SUBSTEPS {
        return Err(Error::parameter(
            "substep",
            format!("{max_substep:?}"),
            format!(
                "large enough that the replay takes at most {MAX_REPLAY_SUBSTEPS:e} RK4 sub-steps \
                 (this recording of {} s needs >= {} s)",
                times[times.len() - 1] - times[0],
                (times[times.len() - 1] - times[0]) / MAX_REPLAY_SUBSTEPS
            ),
        ));
    }
    let mut y = Vector2::new(0.0, 0.0);
    let mut out = Vec::with_capacity(times.len());
    out.push((y[0], y[1]));
    for k in 1..times.len() {
        let (start, end) = (times[k - 1], times[k]);
        let span = end - start;
        let substeps = (span / max_substep).ceil().max(1.0) as usize;
        let h = span / substeps as f64;
        let interpolate = |values: &[f64], t: f64| {
            values[k - 1] + (values[k] - values[k - 1]) * (t - start) / span
        };
        for s in 0..substeps {
            let t = start + s as f64 * h;
            y = rk4_step(t, &y, h, |time, state| {
                Vector2::new(
                    state[1],
                    geometry.joint.angular_acceleration(
                        state[0],
                        state[1],
                        interpolate(pressure1, time),
                        interpolate(pressure2, time),
                    ),
                )
            });
            (y[0], y[1]) = geometry.joint.apply_stops(y[0], y[1]);
        }
        out.push((y[0], y[1]));
    }
    Ok(out)
}
