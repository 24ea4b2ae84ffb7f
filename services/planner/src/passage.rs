//! How narrow the free space along a flight segment is, measured exactly against the obstacle
//! pieces that count at the flight altitude (top + margin above it) and the domain's sides:
//! the clearance (smallest distance from the segment to any of them) and the free width across
//! the segment (left plus right distance to the first surface, perpendicular to the segment,
//! at points at most [`SAMPLE_SPACING`] apart). A caller derives a per-segment speed limit
//! from the width, e.g. the largest v with r0_sh + S(v) <= width / 2 (spec/flocking.md 3.5).

use mpl_physics::site::footprint::Rect;

use crate::occupancy::{Obstacle, Occupancy};

/// Widths are measured at points along a segment at most this far apart, m.
pub const SAMPLE_SPACING: f64 = 1.0;
/// Farthest a side is looked at, m: wider passages report a width of at most twice this.
pub const REACH: f64 = 50.0;
/// Most width samples per segment (longer segments are sampled more coarsely).
const MAX_SAMPLES: usize = 2000;

/// The narrowness of one segment.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Passage {
    /// Smallest horizontal distance from the segment to a counting obstacle or the domain side,
    /// m (0 when it touches or crosses one).
    pub clearance: f64,
    /// Narrowest free width across the segment, m (at most 2 x [`REACH`]).
    pub width: f64,
}

/// True when obstacle `o` counts at `altitude` for a grid of margin `margin`.
fn counts(o: &Obstacle, altitude: f64, margin: f64) -> bool {
    o.top + margin > altitude
}

/// The segment `a`-`b` clipped to the rectangle `r` (local frame, Liang-Barsky): the parameter
/// range inside, if any.
fn clip(r: &Rect, a: [f64; 2], b: [f64; 2]) -> Option<(f64, f64)> {
    let (la, lb) = (r.local(a), r.local(b));
    let (mut t0, mut t1) = (0.0f64, 1.0f64);
    for k in 0..2 {
        let d = lb[k] - la[k];
        for (p, q) in [(-d, la[k] + r.half[k]), (d, r.half[k] - la[k])] {
            if p == 0.0 {
                if q < 0.0 {
                    return None;
                }
            } else {
                let t = q / p;
                if p < 0.0 {
                    t0 = t0.max(t);
                } else {
                    t1 = t1.min(t);
                }
            }
        }
    }
    (t0 <= t1).then_some((t0, t1))
}

/// Distance from point `p` to the segment `a`-`b`.
fn point_segment(p: [f64; 2], a: [f64; 2], b: [f64; 2]) -> f64 {
    let (dx, dy) = (b[0] - a[0], b[1] - a[1]);
    let len2 = dx * dx + dy * dy;
    let t = if len2 > 0.0 {
        (((p[0] - a[0]) * dx + (p[1] - a[1]) * dy) / len2).clamp(0.0, 1.0)
    } else {
        0.0
    };
    (p[0] - a[0] - t * dx).hypot(p[1] - a[1] - t * dy)
}

/// Smallest distance between the segment `a`-`b` and rectangle `r` (0 when they meet).
pub fn segment_rect_distance(r: &Rect, a: [f64; 2], b: [f64; 2]) -> f64 {
    if clip(r, a, b).is_some() {
        return 0.0;
    }
    let ends = r.distance(a).min(r.distance(b));
    r.corners()
        .iter()
        .map(|c| point_segment(*c, a, b))
        .fold(ends, f64::min)
}

/// Distance along the ray from `p` in unit direction `d` to the rectangle `r` (0 inside; None
/// when it misses within `reach`).
fn ray_rect(r: &Rect, p: [f64; 2], d: [f64; 2], reach: f64) -> Option<f64> {
    let q = [p[0] + reach * d[0], p[1] + reach * d[1]];
    clip(r, p, q).map(|(t0, _)| t0 * reach)
}

/// Distance along the ray from `p` in unit direction `d` to the domain's side.
fn ray_domain(lo: [f64; 2], hi: [f64; 2], p: [f64; 2], d: [f64; 2]) -> f64 {
    (0..2)
        .map(|k| {
            if d[k] > 0.0 {
                (hi[k] - p[k]) / d[k]
            } else if d[k] < 0.0 {
                (lo[k] - p[k]) / d[k]
            } else {
                f64::INFINITY
            }
        })
        .fold(f64::INFINITY, f64::min)
        .max(0.0)
}

/// Clearance and free width of the segment `a`-`b` at `altitude` on the site of `g`.
pub fn passage(g: &Occupancy, a: [f64; 2], b: [f64; 2], altitude: f64) -> Passage {
    let dom = g.domain();
    let (lo, hi) = ([dom.lower[0], dom.lower[1]], [dom.upper[0], dom.upper[1]]);
    let margin = g.margin();
    // Pieces that count at this altitude and lie within REACH of the segment's bounds.
    let bx = [
        a[0].min(b[0]) - REACH,
        a[1].min(b[1]) - REACH,
        a[0].max(b[0]) + REACH,
        a[1].max(b[1]) + REACH,
    ];
    let near: Vec<&Rect> = g
        .obstacles()
        .iter()
        .filter(|o| counts(o, altitude, margin))
        .map(|o| &o.footprint)
        .filter(|f| {
            let [x0, y0, x1, y1] = f.aabb();
            x1 >= bx[0] && x0 <= bx[2] && y1 >= bx[1] && y0 <= bx[3]
        })
        .collect();
    let wall = |p: [f64; 2]| {
        (p[0] - lo[0])
            .min(hi[0] - p[0])
            .min(p[1] - lo[1])
            .min(hi[1] - p[1])
            .max(0.0)
    };
    let clearance = near
        .iter()
        .map(|r| segment_rect_distance(r, a, b))
        .fold(wall(a).min(wall(b)), f64::min);
    let (dx, dy) = (b[0] - a[0], b[1] - a[1]);
    let len = dx.hypot(dy);
    let normal = if len > 0.0 {
        [-dy / len, dx / len]
    } else {
        [0.0, 1.0]
    };
    let samples = ((len / SAMPLE_SPACING).ceil() as usize).clamp(1, MAX_SAMPLES);
    let side = |p: [f64; 2], d: [f64; 2]| {
        near.iter()
            .filter_map(|r| ray_rect(r, p, d, REACH))
            .fold(ray_domain(lo, hi, p, d).min(REACH), f64::min)
    };
    let mut width = 2.0 * REACH;
    for s in 0..=samples {
        let t = s as f64 / samples as f64;
        let p = [a[0] + t * dx, a[1] + t * dy];
        let w = side(p, normal) + side(p, [-normal[0], -normal[1]]);
        width = width.min(w);
    }
    Passage { clearance, width }
}
