//! Behaviour R and the feature vector I (spec/mpl.md sections 1 and 2), measured from the
//! true state and the site.

use nalgebra::Vector3;

use crate::obstacles::ObstacleField;
use crate::point_mass::PointMass;

/// Physical ranges of the four behaviours: inner distance, height, speed, safety distance.
pub const BEHAVIOUR_RANGES: [(f64, f64); 4] = [(2.0, 5.0), (0.0, 30.0), (3.0, 8.0), (0.0, 3.0)];

/// Radius around the centroid c in which the building density I[7] is measured, m.
pub const DENSITY_RADIUS: f64 = 30.0;
/// Spacing of the ground lattice the density is sampled on, m.
pub const DENSITY_LATTICE: f64 = 3.0;
/// Scale of the obstacle entries I[8..=11], m.
pub const OBSTACLE_SCALE: f64 = 30.0;
/// Scale of the target entries I[12..=15], m.
pub const TARGET_SCALE: f64 = 50.0;

/// (physical − low) / (high − low), clipped to [0, 1].
pub fn normalise(index: usize, physical: f64) -> f64 {
    let (lo, hi) = BEHAVIOUR_RANGES[index];
    ((physical - lo) / (hi - lo)).clamp(0.0, 1.0)
}

/// What the team has around it, for the scene-dependent entries of I.
#[derive(Debug, Clone, Copy)]
pub struct Surroundings<'a> {
    /// The site's obstacle pieces (empty in open terrain).
    pub field: &'a ObstacleField,
    /// The nearest unvisited target to the centroid, if any is left, m.
    pub target: Option<Vector3<f64>>,
}

/// Team measurements shared by R and I.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TeamMeasures {
    /// Mean horizontal nearest-neighbour distance, m.
    pub spacing: f64,
    /// Smallest clearance of any robot's body to an obstacle surface, m (infinite without
    /// obstacles).
    pub clearance: f64,
}

/// Measured behaviour R (normalised) and feature vector I of one tick.
pub fn sense(
    robots: &[PointMass],
    m: &TeamMeasures,
    around: &Surroundings,
) -> ([f64; 4], [f64; 20]) {
    (behaviour(robots, m), features(robots, m.spacing, around))
}

/// Measured behaviour R, normalised: mean nearest-neighbour distance, mean altitude, mean
/// horizontal speed, min clearance to any obstacle surface.
pub fn behaviour(robots: &[PointMass], m: &TeamMeasures) -> [f64; 4] {
    let n = robots.len().max(1) as f64;
    let height = robots.iter().map(|r| r.pos.z).sum::<f64>() / n;
    let speed = robots.iter().map(|r| r.vel.xy().norm()).sum::<f64>() / n;
    [
        normalise(0, m.spacing),
        normalise(1, height),
        normalise(2, speed),
        normalise(3, m.clearance),
    ]
}

/// Fraction of the ground within [`DENSITY_RADIUS`] of `(x, y)` under an obstacle, sampled on
/// a lattice of [`DENSITY_LATTICE`].
pub fn density(field: &ObstacleField, x: f64, y: f64) -> f64 {
    if field.is_empty() {
        return 0.0;
    }
    let points = density_lattice(x, y);
    field.count_covered(&points) as f64 / points.len() as f64
}

/// The ground points the density at `(x, y)` is sampled on: the lattice of
/// [`DENSITY_LATTICE`] within [`DENSITY_RADIUS`].
fn density_lattice(x: f64, y: f64) -> Vec<[f64; 2]> {
    let k = (DENSITY_RADIUS / DENSITY_LATTICE) as i32;
    let mut points = Vec::with_capacity(((2 * k + 1) * (2 * k + 1)) as usize);
    for i in -k..=k {
        for j in -k..=k {
            let (dx, dy) = (i as f64 * DENSITY_LATTICE, j as f64 * DENSITY_LATTICE);
            if dx * dx + dy * dy <= DENSITY_RADIUS * DENSITY_RADIUS {
                points.push([x + dx, y + dy]);
            }
        }
    }
    points
}

/// The 20-value feature vector I of spec/mpl.md section 2, each entry clipped to [-1, 1].
/// `spacing` is the mean nearest-neighbour distance; the obstacle entries use the surface
/// nearest to the centroid c, the target entries the nearest unvisited target (horizontal
/// distance, the same one that marks a target visited).
pub fn features(robots: &[PointMass], spacing: f64, around: &Surroundings) -> [f64; 20] {
    let n = robots.len().max(1) as f64;
    let mut f = [0.0; 20];
    let c: Vector3<f64> = robots.iter().map(|r| r.pos).sum::<Vector3<f64>>() / n;
    let mean_vel: Vector3<f64> = robots.iter().map(|r| r.vel).sum::<Vector3<f64>>() / n;
    let mean_speed = robots.iter().map(|r| r.vel.norm()).sum::<f64>() / n;
    let var = robots
        .iter()
        .map(|r| (r.vel.norm() - mean_speed).powi(2))
        .sum::<f64>()
        / n;
    f[0] = c.z / 30.0;
    f[1] = mean_speed / 8.0;
    f[2] = var.sqrt() / 8.0;
    f[3] = robots.iter().map(|r| r.acc.norm()).sum::<f64>() / n / 6.0;
    f[4] = (spacing - 2.0) / 3.0;
    let heading = mean_vel.xy();
    let dir = if heading.norm() > 1e-9 {
        heading / heading.norm()
    } else {
        nalgebra::Vector2::new(1.0, 0.0)
    };
    f[5] = dir.x;
    f[6] = dir.y;
    let v = f[1].clamp(-1.0, 1.0);
    let closing = |rel: &Vector3<f64>| {
        let xy = rel.xy();
        if xy.norm() > 1e-9 {
            v * dir.dot(&(xy / xy.norm()))
        } else {
            0.0
        }
    };
    f[7] = density(around.field, c.x, c.y);
    match around.field.nearest(&c) {
        Some(o) => {
            let rel = o.point - c;
            f[8] = rel.x / OBSTACLE_SCALE;
            f[9] = rel.y / OBSTACLE_SCALE;
            f[10] = rel.z / OBSTACLE_SCALE;
            let d = o.distance.max(0.0);
            f[11] = (d / OBSTACLE_SCALE).min(1.0);
            f[16] = f64::from(u8::from(f[11] < 0.3));
            f[18] = closing(&rel);
        }
        None => f[11] = 1.0,
    }
    match around.target {
        Some(t) => {
            let rel = t - c;
            f[12] = rel.x / TARGET_SCALE;
            f[13] = rel.y / TARGET_SCALE;
            f[14] = rel.z / TARGET_SCALE;
            f[15] = (rel.xy().norm() / TARGET_SCALE).min(1.0);
            f[17] = f64::from(u8::from(f[15] < 0.3));
            f[19] = closing(&rel);
        }
        None => f[15] = 1.0,
    }
    for x in &mut f {
        *x = x.clamp(-1.0, 1.0);
    }
    f
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::site::{Site, SiteBox};

    #[test]
    fn normalisation_clips_and_scales() {
        assert_eq!(normalise(0, 3.5), 0.5);
        assert_eq!(normalise(2, 100.0), 1.0);
        assert_eq!(normalise(1, -3.0), 0.0);
    }

    fn team(x: f64, vx: f64) -> Vec<PointMass> {
        (0..3)
            .map(|k| PointMass {
                pos: Vector3::new(x, 50.0 + 3.0 * (k as f64 - 1.0), 10.0),
                vel: Vector3::new(vx, 0.0, 0.0),
                acc: Vector3::zeros(),
            })
            .collect()
    }

    #[test]
    fn a_team_flying_at_a_wall_reads_near_obstacle_and_closing() {
        let mut site = Site::open(200.0, [10.0, 10.0, 10.0]);
        // A wall whose face is at x = 100, taller than the team.
        site.boxes.push(SiteBox {
            center: [105.0, 50.0, 10.0],
            half_extents: [5.0, 40.0, 10.0],
            yaw: 0.0,
        });
        let field = ObstacleField::new(&site);
        let around = Surroundings {
            field: &field,
            target: Some(Vector3::new(94.0, 50.0, 0.0)),
        };
        let f = features(&team(94.0, 4.0), 3.0, &around);
        assert!((f[8] - 6.0 / 30.0).abs() < 1e-12 && f[9].abs() < 1e-12);
        assert!((f[11] - 0.2).abs() < 1e-12);
        assert_eq!(f[16], 1.0);
        assert!((f[18] - 0.5).abs() < 1e-12, "closing at v = 4/8 head-on");
        // The wall covers x >= 100 of the 30 m disc around x = 94.
        assert!(f[7] > 0.2 && f[7] < 0.5, "density {}", f[7]);
        assert_eq!((f[15], f[17]), (0.0, 1.0));
        assert!((f[14] + 10.0 / 50.0).abs() < 1e-12);
        // Far in open terrain: "far", no flags.
        let f = features(
            &team(20.0, 4.0),
            3.0,
            &Surroundings {
                target: None,
                ..around
            },
        );
        assert_eq!(
            (f[7], f[11], f[15], f[16], f[17]),
            (0.0, 1.0, 1.0, 0.0, 0.0)
        );
    }

    /// The density equals the share of lattice points `covers` finds under a piece, point by
    /// point, at random centres of a generated site (and a few off it).
    #[test]
    fn density_counts_the_lattice_points_under_pieces() {
        use rand::{Rng, SeedableRng};
        let site = crate::site::generate(4);
        let field = ObstacleField::new(&site);
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(2);
        let mut seen_partial = 0;
        for _ in 0..300 {
            let (x, y) = (
                rng.random_range(-40.0..440.0),
                rng.random_range(-40.0..440.0),
            );
            let (mut inside, mut covered) = (0u32, 0u32);
            for i in -10..=10 {
                for j in -10..=10 {
                    let (dx, dy) = (f64::from(i) * 3.0, f64::from(j) * 3.0);
                    if dx * dx + dy * dy <= 900.0 {
                        inside += 1;
                        covered += u32::from(field.covers(x + dx, y + dy));
                    }
                }
            }
            let want = f64::from(covered) / f64::from(inside);
            assert_eq!(density(&field, x, y), want, "at ({x}, {y})");
            seen_partial += usize::from(want > 0.0 && want < 1.0);
        }
        assert!(
            seen_partial > 50,
            "only {seen_partial} centres near a piece"
        );
    }
}
