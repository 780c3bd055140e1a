//! Fixed-step classical Runge-Kutta (RK4) over a fixed-size state, allocation-free.

/// One RK4 step of `dy/dt = f(t, y)` from `(t, y)` over `h`.
#[inline]
pub fn rk4_step<const N: usize>(t: f64, y: &[f64; N], h: f64, f: impl Fn(f64, &[f64; N]) -> [f64; N]) -> [f64; N] {
    let shifted = |base: &[f64; N], slope: &[f64; N], scale: f64| {
        let mut out = *base;
        for i in 0..N {
            out[i] += scale * slope[i];
        }
        out
    };
    let k1 = f(t, y);
    let k2 = f(t + 0.5 * h, &shifted(y, &k1, 0.5 * h));
    let k3 = f(t + 0.5 * h, &shifted(y, &k2, 0.5 * h));
    let k4 = f(t + h, &shifted(y, &k3, h));
    let mut out = *y;
    for i in 0..N {
        out[i] += h / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i]);
    }
    out
}
