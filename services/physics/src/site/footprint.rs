//! Ground-plane rectangles with yaw (the footprints of obstacle pieces): containment, overlap,
//! distance, and the minimum-area rectangle around a point set (merging rubble into one convex
//! piece).

/// A rectangle {center + R(yaw) diag(half) w : w in [-1, 1]^2}.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Rect {
    /// Centre `[x, y]`, m.
    pub center: [f64; 2],
    /// Half extents along the local axes, m.
    pub half: [f64; 2],
    /// Rotation, rad, counter-clockwise.
    pub yaw: f64,
}

impl Rect {
    /// The point `p` in the rectangle's local frame.
    pub fn local(&self, p: [f64; 2]) -> [f64; 2] {
        let (s, c) = self.yaw.sin_cos();
        let (dx, dy) = (p[0] - self.center[0], p[1] - self.center[1]);
        [c * dx + s * dy, -s * dx + c * dy]
    }

    /// True when `p` lies inside or on the rectangle.
    pub fn contains(&self, p: [f64; 2]) -> bool {
        let l = self.local(p);
        l[0].abs() <= self.half[0] && l[1].abs() <= self.half[1]
    }

    /// Distance from `p` to the rectangle (0 inside), m.
    pub fn distance(&self, p: [f64; 2]) -> f64 {
        let l = self.local(p);
        let dx = (l[0].abs() - self.half[0]).max(0.0);
        let dy = (l[1].abs() - self.half[1]).max(0.0);
        dx.hypot(dy)
    }

    /// The four corners, counter-clockwise.
    pub fn corners(&self) -> [[f64; 2]; 4] {
        let (s, c) = self.yaw.sin_cos();
        let [hx, hy] = self.half;
        [[-hx, -hy], [hx, -hy], [hx, hy], [-hx, hy]].map(|[x, y]| {
            [
                self.center[0] + c * x - s * y,
                self.center[1] + s * x + c * y,
            ]
        })
    }

    /// Axis-aligned bounds `[x_min, y_min, x_max, y_max]`.
    pub fn aabb(&self) -> [f64; 4] {
        let (s, c) = self.yaw.sin_cos();
        let ex = c.abs() * self.half[0] + s.abs() * self.half[1];
        let ey = s.abs() * self.half[0] + c.abs() * self.half[1];
        [
            self.center[0] - ex,
            self.center[1] - ey,
            self.center[0] + ex,
            self.center[1] + ey,
        ]
    }

    /// True when the two rectangles share a point (separating-axis test).
    pub fn overlaps(&self, other: &Rect) -> bool {
        let (a, b) = (self.corners(), other.corners());
        for r in [self, other] {
            let (s, c) = r.yaw.sin_cos();
            for axis in [[c, s], [-s, c]] {
                let proj = |pts: &[[f64; 2]; 4]| {
                    pts.iter()
                        .map(|p| p[0] * axis[0] + p[1] * axis[1])
                        .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), v| {
                            (lo.min(v), hi.max(v))
                        })
                };
                let (a0, a1) = proj(&a);
                let (b0, b1) = proj(&b);
                if a1 < b0 || b1 < a0 {
                    return false;
                }
            }
        }
        true
    }

    /// The smallest-area rectangle containing every point (rotating over the convex hull's
    /// edges). `None` for fewer than three points not all on a line.
    pub fn enclosing(points: &[[f64; 2]]) -> Option<Rect> {
        let hull = convex_hull(points);
        if hull.len() < 3 {
            return None;
        }
        let mut best: Option<(f64, Rect)> = None;
        for i in 0..hull.len() {
            let (p, q) = (hull[i], hull[(i + 1) % hull.len()]);
            let yaw = (q[1] - p[1]).atan2(q[0] - p[0]);
            let probe = Rect {
                center: [0.0, 0.0],
                half: [0.0, 0.0],
                yaw,
            };
            let (mut lo, mut hi) = ([f64::INFINITY; 2], [f64::NEG_INFINITY; 2]);
            for h in &hull {
                let l = probe.local(*h);
                for k in 0..2 {
                    lo[k] = lo[k].min(l[k]);
                    hi[k] = hi[k].max(l[k]);
                }
            }
            let area = (hi[0] - lo[0]) * (hi[1] - lo[1]);
            if best.as_ref().is_none_or(|(a, _)| area < *a) {
                let (s, c) = yaw.sin_cos();
                let (mx, my) = ((lo[0] + hi[0]) / 2.0, (lo[1] + hi[1]) / 2.0);
                best = Some((
                    area,
                    Rect {
                        center: [c * mx - s * my, s * mx + c * my],
                        half: [(hi[0] - lo[0]) / 2.0, (hi[1] - lo[1]) / 2.0],
                        yaw,
                    },
                ));
            }
        }
        best.map(|(_, r)| r)
            .filter(|r| r.half[0] > 0.0 && r.half[1] > 0.0)
    }
}

/// Convex hull (Andrew's monotone chain), counter-clockwise, without collinear points.
pub fn convex_hull(points: &[[f64; 2]]) -> Vec<[f64; 2]> {
    let mut pts = points.to_vec();
    pts.sort_by(|a, b| a[0].total_cmp(&b[0]).then(a[1].total_cmp(&b[1])));
    pts.dedup();
    if pts.len() < 3 {
        return pts;
    }
    let cross = |o: [f64; 2], a: [f64; 2], b: [f64; 2]| {
        (a[0] - o[0]) * (b[1] - o[1]) - (a[1] - o[1]) * (b[0] - o[0])
    };
    let mut hull: Vec<[f64; 2]> = Vec::with_capacity(2 * pts.len());
    for pass in 0..2 {
        let start = hull.len();
        let iter: Box<dyn Iterator<Item = &[f64; 2]>> = if pass == 0 {
            Box::new(pts.iter())
        } else {
            Box::new(pts.iter().rev())
        };
        for p in iter {
            while hull.len() >= start + 2
                && cross(hull[hull.len() - 2], hull[hull.len() - 1], *p) <= 0.0
            {
                hull.pop();
            }
            hull.push(*p);
        }
        hull.pop();
    }
    hull
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rotated_rectangles_overlap_only_when_they_touch() {
        let a = Rect {
            center: [0.0, 0.0],
            half: [2.0, 1.0],
            yaw: 0.0,
        };
        let mut b = Rect {
            center: [3.5, 0.0],
            half: [1.0, 1.0],
            yaw: std::f64::consts::FRAC_PI_4,
        };
        // b's corner reaches 3.5 - sqrt(2) = 2.09 > 2: apart.
        assert!(!a.overlaps(&b));
        b.center[0] = 3.3;
        assert!(a.overlaps(&b));
        assert!(a.contains([1.9, 0.9]) && !a.contains([2.1, 0.0]));
        assert!((a.distance([5.0, 5.0]) - 3.0f64.hypot(4.0)).abs() < 1e-12);
    }

    #[test]
    fn enclosing_rectangle_of_a_rotated_rectangle_is_itself() {
        let r = Rect {
            center: [10.0, -3.0],
            half: [4.0, 1.5],
            yaw: 0.4,
        };
        let e = Rect::enclosing(&r.corners()).unwrap();
        assert!((e.half[0] * e.half[1] - 6.0).abs() < 1e-9);
        for c in r.corners() {
            assert!(e.distance(c) < 1e-9);
        }
    }
}
