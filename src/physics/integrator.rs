//! Fixed-step classical Runge-Kutta (RK4) over a fixed-size state (`nalgebra::SVector`),
//! allocation-free. The state's entries are `f64`, or `Lanes` to step several systems in
//! lockstep: one integrator for both, generic over the scalar.

use crate::physics::lanes::Real;
use nalgebra::SVector;

/// One RK4 step of `dy/dt = f(t, y)` from `(t, y)` over `h`.
///
/// Each entry sees the same IEEE operations in the same order as the scalar formula
/// y + h/6 (k1 + 2 k2 + 2 k3 + k4), with the stages at y + (h/2) k: a product with a
/// finite scalar is the same whichever operand comes first, and the sums associate left to
/// right as written, so lanes and single rigs agree bit for bit. Always inlined so that it
/// takes on the caller's instruction set (see plant.rs).
#[inline(always)]
pub fn rk4_step<T: Real, const N: usize>(
    t: f64,
    y: &SVector<T, N>,
    h: f64,
    f: impl Fn(f64, &SVector<T, N>) -> SVector<T, N>,
) -> SVector<T, N> {
    let half = T::splat(0.5 * h);
    let k1 = f(t, y);
    let k2 = f(t + 0.5 * h, &(y + k1 * half));
    let k3 = f(t + 0.5 * h, &(y + k2 * half));
    let k4 = f(t + h, &(y + k3 * T::splat(h)));
    let (sixth, two) = (T::splat(h / 6.0), T::splat(2.0));
    y + (k1 + k2 * two + k3 * two + k4) * sixth
}
