//! Classical fixed-step fourth-order Runge–Kutta on a fixed-size state (no heap allocation).

/// A state that RK4 can integrate: its derivative has the same shape (`Copy`, stack-only).
pub trait OdeState: Copy {
    /// `self + h * d`, component-wise.
    fn add_scaled(&self, d: &Self, h: f64) -> Self;
}

/// One RK4 step of length `h` of `dy/dt = f(y)` (autonomous: inputs are held over the step).
pub fn rk4_step<S: OdeState>(y: &S, h: f64, f: impl Fn(&S) -> S) -> S {
    let k1 = f(y);
    let k2 = f(&y.add_scaled(&k1, 0.5 * h));
    let k3 = f(&y.add_scaled(&k2, 0.5 * h));
    let k4 = f(&y.add_scaled(&k3, h));
    y.add_scaled(&k1, h / 6.0)
        .add_scaled(&k2, h / 3.0)
        .add_scaled(&k3, h / 3.0)
        .add_scaled(&k4, h / 6.0)
}

impl OdeState for [f64; 2] {
    fn add_scaled(&self, d: &Self, h: f64) -> Self {
        [self[0] + h * d[0], self[1] + h * d[1]]
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Harmonic oscillator x'' = -x from (1, 0): exact x(t) = cos t.
    fn error_at(h: f64, t_end: f64) -> f64 {
        let steps = (t_end / h).round() as usize;
        let mut y = [1.0, 0.0];
        for _ in 0..steps {
            y = rk4_step(&y, h, |s| [s[1], -s[0]]);
        }
        (y[0] - t_end.cos()).abs() + (y[1] + t_end.sin()).abs()
    }

    #[test]
    fn global_error_is_fourth_order() {
        let (e1, e2, e3) = (
            error_at(0.1, 5.0),
            error_at(0.05, 5.0),
            error_at(0.025, 5.0),
        );
        for ratio in [e1 / e2, e2 / e3] {
            assert!((ratio - 16.0).abs() < 1.0, "ratio {ratio}");
        }
    }

    #[test]
    fn constant_acceleration_is_exact() {
        // y = (z, v_z), z'' = -9.81: a quadratic, which RK4 integrates exactly.
        let mut y = [100.0, 0.0];
        for _ in 0..1000 {
            y = rk4_step(&y, 0.001, |s| [s[1], -9.81]);
        }
        assert!((y[0] - (100.0 - 0.5 * 9.81)).abs() < 1e-10);
        assert!((y[1] + 9.81).abs() < 1e-10);
    }
}
