//! The braking curve D(r; a, p) and its inverse, the stopping distance S(v; a, p)
//! (spec/flocking.md section 2).

/// D(r; a, p): the largest speed from which an agent still stops within distance `r`, braking
/// with deceleration `a` and finishing with an exponential approach of rate `p`.
pub fn braking_speed(r: f64, a: f64, p: f64) -> f64 {
    if r <= 0.0 {
        0.0
    } else if r <= a / (p * p) {
        p * r
    } else {
        (2.0 * a * r - a * a / (p * p)).sqrt()
    }
}

/// S(v; a, p): the distance needed to stop from speed `v` (inverse of [`braking_speed`]).
pub fn stopping_distance(v: f64, a: f64, p: f64) -> f64 {
    if v <= a / p {
        v / p
    } else {
        (v * v + a * a / (p * p)) / (2.0 * a)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const A: f64 = 1.0;
    const P: f64 = 0.5;

    #[test]
    fn both_branches_meet_at_the_joint() {
        let r = A / (P * P);
        let lin = P * r;
        let sq = (2.0 * A * r - A * A / (P * P)).sqrt();
        assert!((lin - A / P).abs() < 1e-12 && (sq - A / P).abs() < 1e-12);
        assert!((braking_speed(r, A, P) - A / P).abs() < 1e-12);
        assert!((braking_speed(r + 1e-9, A, P) - A / P).abs() < 1e-6);
    }

    #[test]
    fn stopping_distance_inverts_the_curve() {
        for r in [0.01, 0.5, 3.9, 4.0, 4.1, 10.0, 250.0] {
            let v = braking_speed(r, A, P);
            assert!(
                (stopping_distance(v, A, P) - r).abs() < 1e-9 * r.max(1.0),
                "r = {r}"
            );
        }
    }

    #[test]
    fn non_decreasing_and_zero_at_or_below_zero() {
        assert_eq!(braking_speed(0.0, A, P), 0.0);
        assert_eq!(braking_speed(-3.0, A, P), 0.0);
        let mut last = 0.0;
        for i in 0..2000 {
            let v = braking_speed(i as f64 * 0.05, A, P);
            assert!(v >= last);
            last = v;
        }
    }
}
