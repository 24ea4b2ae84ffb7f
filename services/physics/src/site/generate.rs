//! A seeded generator of 400 m x 400 m earthquake sites: a street grid of varied widths (at
//! least one street on each axis narrower than 12 m), city blocks split into lots, collapsed
//! buildings as yawed boxes 5..40 m tall, rubble piles merged into one convex piece each, a
//! free start plaza in a corner, victims near rubble and fire spots near tall buildings, all
//! reachable from the start. Same seed, same site.

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use super::footprint::Rect;
use super::reach::{ReachGrid, CLEARANCE};
use super::{Domain, IrisOptions, Site, SiteBox, StartArea, Target, TargetKind};

/// Side of a generated site, m.
pub const SIZE: f64 = 400.0;
/// Top of the domain, m (above the tallest building).
pub const CEILING: f64 = 50.0;
/// Building heights, m.
pub const HEIGHTS: (f64, f64) = (5.0, 40.0);
/// Half side of the start plaza, m.
pub const PLAZA_HALF: f64 = 25.0;
/// Altitude of the start formation, m.
pub const START_ALTITUDE: f64 = 10.0;
/// Narrow streets are narrower than this, m.
pub const NARROW: f64 = 12.0;
/// Targets keep at least this distance from each other and from the start, m.
const TARGET_SPACING: f64 = 30.0;

/// A block interval along one axis and the width of the street after it.
#[derive(Debug, Clone, Copy)]
struct Span {
    lo: f64,
    hi: f64,
}

/// Block intervals along one axis, streets of varied width between them; one street is
/// forced narrower than [`NARROW`].
fn spans(rng: &mut ChaCha8Rng) -> (Vec<Span>, Vec<f64>) {
    let margin = 6.0;
    let mut out = Vec::new();
    let mut streets = Vec::new();
    let mut pos = margin;
    while pos < SIZE - margin - 20.0 {
        let block = rng.random_range(35.0..70.0);
        let hi = (pos + block).min(SIZE - margin);
        out.push(Span { lo: pos, hi });
        let street = if rng.random_bool(0.35) {
            rng.random_range(7.0..11.5)
        } else {
            rng.random_range(12.0..24.0)
        };
        streets.push(street);
        pos = hi + street;
    }
    if !streets[..out.len() - 1].iter().any(|w| *w < NARROW) && out.len() > 1 {
        // Narrow one street: shift every later block toward it.
        let k = rng.random_range(0..out.len() - 1);
        let narrow = rng.random_range(7.0..11.5);
        let shift = streets[k] - narrow;
        streets[k] = narrow;
        for s in &mut out[k + 1..] {
            s.lo -= shift;
            s.hi -= shift;
        }
    }
    streets.truncate(out.len().saturating_sub(1));
    (out, streets)
}

/// The largest rectangle with yaw `yaw` and aspect of `half` that fits the axis-aligned lot
/// of half extents `lot` (both centred at the same point).
fn fit(half: [f64; 2], yaw: f64, lot: [f64; 2]) -> [f64; 2] {
    let (s, c) = yaw.sin_cos();
    let ex = c.abs() * half[0] + s.abs() * half[1];
    let ey = s.abs() * half[0] + c.abs() * half[1];
    let k = (lot[0] / ex).min(lot[1] / ey).min(1.0);
    [half[0] * k, half[1] * k]
}

/// Splits `[lo, hi]` into one or two lots with an alley between.
fn lots(rng: &mut ChaCha8Rng, span: Span) -> Vec<Span> {
    if span.hi - span.lo > 45.0 && rng.random_bool(0.7) {
        let alley = rng.random_range(3.0..6.0);
        let mid = rng.random_range(span.lo + 18.0..span.hi - 18.0);
        vec![
            Span {
                lo: span.lo,
                hi: mid - alley / 2.0,
            },
            Span {
                lo: mid + alley / 2.0,
                hi: span.hi,
            },
        ]
    } else {
        vec![span]
    }
}

/// A building on a lot: upright or collapsed (yawed, lower).
fn building(rng: &mut ChaCha8Rng, x: Span, y: Span) -> (SiteBox, bool) {
    let setback = rng.random_range(0.5..2.0);
    let lot = [
        ((x.hi - x.lo) / 2.0 - setback).max(2.0),
        ((y.hi - y.lo) / 2.0 - setback).max(2.0),
    ];
    let collapsed = rng.random_bool(0.5);
    let (yaw, height) = if collapsed {
        (
            rng.random_range(-0.4..0.4),
            rng.random_range(HEIGHTS.0..18.0),
        )
    } else {
        (0.0, rng.random_range(HEIGHTS.0..HEIGHTS.1))
    };
    let shape = [
        lot[0] * rng.random_range(0.85..1.0),
        lot[1] * rng.random_range(0.85..1.0),
    ];
    let half = fit(shape, yaw, lot);
    (
        SiteBox {
            center: [(x.lo + x.hi) / 2.0, (y.lo + y.hi) / 2.0, height / 2.0],
            half_extents: [half[0], half[1], height / 2.0],
            yaw,
        },
        collapsed,
    )
}

/// A rubble pile spilled from building `b` on one side: a scatter of debris merged into the
/// smallest enclosing rectangle (one convex piece), 1..4 m tall.
fn rubble(rng: &mut ChaCha8Rng, b: &SiteBox, spill: f64) -> Option<SiteBox> {
    let f = b.footprint();
    let side = rng.random_range(0..4);
    let (s, c) = b.yaw.sin_cos();
    // Local frame of the building: debris along one face, reaching up to `spill` beyond it.
    let mut points = Vec::new();
    for _ in 0..rng.random_range(8..20) {
        let along = rng.random_range(-0.8..0.8);
        let out = rng.random_range(-2.0..spill);
        let (lx, ly) = match side {
            0 => (f.half[0] + out, along * f.half[1]),
            1 => (-f.half[0] - out, along * f.half[1]),
            2 => (along * f.half[0], f.half[1] + out),
            _ => (along * f.half[0], -f.half[1] - out),
        };
        let r = rng.random_range(0.5..1.5);
        for (dx, dy) in [(-r, -r), (r, -r), (r, r), (-r, r)] {
            let (px, py) = (lx + dx, ly + dy);
            points.push([f.center[0] + c * px - s * py, f.center[1] + s * px + c * py]);
        }
    }
    let rect = Rect::enclosing(&points)?;
    let height = rng.random_range(1.0..4.0);
    Some(SiteBox {
        center: [rect.center[0], rect.center[1], height / 2.0],
        half_extents: [rect.half[0], rect.half[1], height / 2.0],
        yaw: rect.yaw,
    })
}

/// Merges rubble pieces whose footprints overlap into one enclosing piece, until none do.
fn merge_overlapping(mut pieces: Vec<SiteBox>) -> Vec<SiteBox> {
    loop {
        let mut merged = false;
        'outer: for i in 0..pieces.len() {
            for j in (i + 1)..pieces.len() {
                if pieces[i].footprint().overlaps(&pieces[j].footprint()) {
                    let mut pts = pieces[i].footprint().corners().to_vec();
                    pts.extend(pieces[j].footprint().corners());
                    if let Some(r) = Rect::enclosing(&pts) {
                        let h = pieces[i].top().max(pieces[j].top());
                        pieces[i] = SiteBox {
                            center: [r.center[0], r.center[1], h / 2.0],
                            half_extents: [r.half[0], r.half[1], h / 2.0],
                            yaw: r.yaw,
                        };
                    }
                    pieces.remove(j);
                    merged = true;
                    break 'outer;
                }
            }
        }
        if !merged {
            return pieces;
        }
    }
}

/// The site of `seed`.
pub fn generate(seed: u64) -> Site {
    let mut rng = ChaCha8Rng::seed_from_u64(seed ^ 0x5173_e000_0000_0001);
    let (xs, x_streets) = spans(&mut rng);
    let (ys, y_streets) = spans(&mut rng);
    let corner = rng.random_range(0..4);
    let cx = if corner % 2 == 0 {
        PLAZA_HALF + 2.0
    } else {
        SIZE - PLAZA_HALF - 2.0
    };
    let cy = if corner / 2 == 0 {
        PLAZA_HALF + 2.0
    } else {
        SIZE - PLAZA_HALF - 2.0
    };
    let start = StartArea {
        center: [cx, cy, START_ALTITUDE],
        half_extents: [PLAZA_HALF, PLAZA_HALF],
    };
    let plaza = start.footprint();
    let mut buildings = Vec::new();
    let mut rubble_pieces = Vec::new();
    let narrowest = x_streets
        .iter()
        .chain(&y_streets)
        .fold(f64::INFINITY, |a, b| a.min(*b));
    for x in &xs {
        for y in &ys {
            // Some blocks are open squares.
            if rng.random_bool(0.08) {
                continue;
            }
            for lx in lots(&mut rng, *x) {
                for ly in lots(&mut rng, *y) {
                    if rng.random_bool(0.1) {
                        continue;
                    }
                    let (b, collapsed) = building(&mut rng, lx, ly);
                    if b.footprint().overlaps(&plaza) {
                        continue;
                    }
                    if collapsed && rng.random_bool(0.6) {
                        // Spill at most a third of the narrowest street into it.
                        let spill = rng.random_range(1.0..(narrowest / 3.0).max(1.5));
                        if let Some(r) = rubble(&mut rng, &b, spill) {
                            if !r.footprint().overlaps(&plaza) {
                                rubble_pieces.push(r);
                            }
                        }
                    }
                    buildings.push(b);
                }
            }
        }
    }
    let mut boxes = buildings;
    boxes.extend(merge_overlapping(rubble_pieces));
    let mut site = Site {
        domain: Domain {
            lower: [0.0, 0.0, 0.0],
            upper: [SIZE, SIZE, CEILING],
        },
        boxes,
        start,
        targets: Vec::new(),
        seed: start.center,
        options: IrisOptions::default(),
    };
    place_targets(&mut rng, &mut site);
    site
}

/// Victims near rubble, fire spots near tall buildings, each on a reached cell of the grid,
/// apart from each other and from the start.
fn place_targets(rng: &mut ChaCha8Rng, site: &mut Site) {
    let grid = ReachGrid::new(site, CLEARANCE);
    let victims = rng.random_range(4..=8);
    let fires = rng.random_range(2..=4);
    let start = site.start.center;
    let anchors = |kind: TargetKind| -> Vec<SiteBox> {
        site.boxes
            .iter()
            .filter(|b| match kind {
                TargetKind::Victim => b.top() < HEIGHTS.0,
                TargetKind::Fire => b.top() >= 15.0,
            })
            .copied()
            .collect()
    };
    let mut targets: Vec<Target> = Vec::new();
    for (kind, count) in [(TargetKind::Victim, victims), (TargetKind::Fire, fires)] {
        let near = anchors(kind);
        let mut placed = 0;
        for attempt in 0..4000 {
            if placed == count {
                break;
            }
            // Near an anchor piece first; anywhere reachable after many failures.
            let p = if !near.is_empty() && attempt < 3000 {
                let b = near[rng.random_range(0..near.len())];
                let f = b.footprint();
                let ang = rng.random_range(0.0..std::f64::consts::TAU);
                let r = f.half[0].max(f.half[1]) + rng.random_range(3.0..10.0);
                [f.center[0] + r * ang.cos(), f.center[1] + r * ang.sin()]
            } else {
                [
                    rng.random_range(5.0..SIZE - 5.0),
                    rng.random_range(5.0..SIZE - 5.0),
                ]
            };
            let far_enough = |q: [f64; 3]| (q[0] - p[0]).hypot(q[1] - p[1]) >= TARGET_SPACING;
            if grid.is_reached(p)
                && site.domain.contains_xy(p)
                && far_enough(start)
                && targets.iter().all(|t| far_enough(t.pos))
            {
                targets.push(Target {
                    pos: [p[0], p[1], 0.0],
                    kind,
                });
                placed += 1;
            }
        }
    }
    site.targets = targets;
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn lots_fit_their_rotated_buildings() {
        let h = fit([10.0, 5.0], 0.4, [10.0, 5.0]);
        let r = Rect {
            center: [0.0, 0.0],
            half: h,
            yaw: 0.4,
        };
        let [x0, y0, x1, y1] = r.aabb();
        assert!(x0 >= -10.0 - 1e-9 && x1 <= 10.0 + 1e-9 && y0 >= -5.0 - 1e-9 && y1 <= 5.0 + 1e-9);
    }

    #[test]
    fn a_generated_site_is_valid() {
        let s = generate(3);
        s.validate().unwrap();
        assert!(s.boxes.len() > 40 && s.boxes.len() <= super::super::MAX_BOXES);
        assert!(s.targets.len() >= 6);
    }
}
