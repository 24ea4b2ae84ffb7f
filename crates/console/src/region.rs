//! The IRIS region `{p : A p ≤ b}` seen from above: its slice at one height, clipped to the
//! site's bounds (Sutherland–Hodgman against each half-plane).

/// The outline of `{(x, y) : a_i · (x, y, z) ≤ b_i for all i}` inside `bounds` (`[x_min,
/// y_min, x_max, y_max]`), counter-clockwise; empty when the slice is empty.
pub fn slice(a: &[[f64; 3]], b: &[f64], z: f64, bounds: [f64; 4]) -> Vec<[f64; 2]> {
    let [x0, y0, x1, y1] = bounds;
    let mut poly = vec![[x0, y0], [x1, y0], [x1, y1], [x0, y1]];
    for (ai, bi) in a.iter().zip(b) {
        let (nx, ny, c) = (ai[0], ai[1], bi - ai[2] * z);
        if nx == 0.0 && ny == 0.0 {
            if c < 0.0 {
                return Vec::new();
            }
            continue;
        }
        let inside = |p: &[f64; 2]| nx * p[0] + ny * p[1] - c;
        let mut out = Vec::with_capacity(poly.len() + 1);
        for i in 0..poly.len() {
            let (p, q) = (poly[i], poly[(i + 1) % poly.len()]);
            let (dp, dq) = (inside(&p), inside(&q));
            if dp <= 0.0 {
                out.push(p);
            }
            if (dp <= 0.0) != (dq <= 0.0) {
                let t = dp / (dp - dq);
                out.push([p[0] + t * (q[0] - p[0]), p[1] + t * (q[1] - p[1])]);
            }
        }
        poly = out;
        if poly.is_empty() {
            break;
        }
    }
    poly
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_box_sliced_between_its_floor_and_ceiling_is_its_square() {
        // |x| ≤ 1, |y| ≤ 2, 0 ≤ z ≤ 10, and a tilted face x + z ≤ 5.
        let a = [
            [1.0, 0.0, 0.0],
            [-1.0, 0.0, 0.0],
            [0.0, 1.0, 0.0],
            [0.0, -1.0, 0.0],
            [0.0, 0.0, 1.0],
            [0.0, 0.0, -1.0],
            [1.0, 0.0, 1.0],
        ];
        let b = [1.0, 1.0, 2.0, 2.0, 10.0, 0.0, 5.0];
        let area = |p: &[[f64; 2]]| {
            (0..p.len())
                .map(|i| {
                    let (u, v) = (p[i], p[(i + 1) % p.len()]);
                    u[0] * v[1] - v[0] * u[1]
                })
                .sum::<f64>()
                / 2.0
        };
        let s = slice(&a, &b, 3.0, [-50.0, -50.0, 50.0, 50.0]);
        assert!((area(&s) - 8.0).abs() < 1e-9, "{s:?}");
        // At z = 4.5 the tilted face cuts x ≤ 0.5: area 1.5 × 4.
        let s = slice(&a, &b, 4.5, [-50.0, -50.0, 50.0, 50.0]);
        assert!((area(&s) - 6.0).abs() < 1e-9, "{s:?}");
        assert!(slice(&a, &b, 11.0, [-50.0, -50.0, 50.0, 50.0]).is_empty());
    }
}
