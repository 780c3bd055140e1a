//! Fixed-step classical Runge-Kutta (RK4) over a fixed-size state, allocation-free.
//! The state's entries are `f64`, or `Lanes` to step several systems in lockstep.

use crate::physics::lanes::Real;

/// One RK4 step of `dy/dt = f(t, y)` from `(t, y)` over `h`.
/// Always inlined so that it takes on the caller's instruction set (see plant.rs).
#[inline(always)]
pub fn rk4_step<T: Real, const N: usize>(
    t: f64,
    y: &[T; N],
    h: f64,
    f: impl Fn(f64, &[T; N]) -> [T; N],
) -> [T; N] {
    let k1 = f(t, y);
    let k2 = f(t + 0.5 * h, &shifted(y, &k1, 0.5 * h));
    let k3 = f(t + 0.5 * h, &shifted(y, &k2, 0.5 * h));
    let k4 = f(t + h, &shifted(y, &k3, h));
    let (sixth, two) = (T::splat(h / 6.0), T::splat(2.0));
    let mut out = *y;
    for i in 0..N {
        out[i] = out[i] + sixth * (k1[i] + two * k2[i] + two * k3[i] + k4[i]);
    }
    out
}

/// base + scale * slope, entry by entry.
#[inline(always)]
fn shifted<T: Real, const N: usize>(base: &[T; N], slope: &[T; N], scale: f64) -> [T; N] {
    let scale = T::splat(scale);
    let mut out = *base;
    for i in 0..N {
        out[i] = out[i] + scale * slope[i];
    }
    out
}
