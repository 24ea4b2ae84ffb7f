//! Behaviour R and the feature vector I (spec/mpl.md sections 1 and 2), measured from the
//! true state.

use nalgebra::Vector3;

use crate::point_mass::PointMass;

/// Physical ranges of the four behaviours: inner distance, height, speed, safety distance.
pub const BEHAVIOUR_RANGES: [(f64, f64); 4] = [(2.0, 5.0), (0.0, 30.0), (3.0, 8.0), (0.0, 3.0)];

/// (physical − low) / (high − low), clipped to [0, 1].
pub fn normalise(index: usize, physical: f64) -> f64 {
    let (lo, hi) = BEHAVIOUR_RANGES[index];
    ((physical - lo) / (hi - lo)).clamp(0.0, 1.0)
}

/// Mean over robots of the horizontal distance to the nearest other robot (0 for one robot).
pub fn mean_nearest_neighbour(robots: &[PointMass]) -> f64 {
    if robots.len() < 2 {
        return 0.0;
    }
    let mut sum = 0.0;
    for (i, a) in robots.iter().enumerate() {
        let mut best = f64::INFINITY;
        for (j, b) in robots.iter().enumerate() {
            if i != j {
                best = best.min((a.pos.xy() - b.pos.xy()).norm());
            }
        }
        sum += best;
    }
    sum / robots.len() as f64
}

/// Measured behaviour R and feature vector I of one tick, sharing the O(N²) nearest-neighbour
/// pass. `clearance` is the smallest distance of any robot to an obstacle surface (infinite
/// in open terrain).
pub fn sense(robots: &[PointMass], clearance: f64) -> ([f64; 4], [f64; 20]) {
    let spacing = mean_nearest_neighbour(robots);
    (
        behaviour(robots, spacing, clearance),
        features(robots, spacing),
    )
}

/// Measured behaviour R, normalised, given the mean nearest-neighbour distance `spacing`.
fn behaviour(robots: &[PointMass], spacing: f64, clearance: f64) -> [f64; 4] {
    let n = robots.len().max(1) as f64;
    let height = robots.iter().map(|r| r.pos.z).sum::<f64>() / n;
    let speed = robots.iter().map(|r| r.vel.xy().norm()).sum::<f64>() / n;
    [
        normalise(0, spacing),
        normalise(1, height),
        normalise(2, speed),
        normalise(3, clearance),
    ]
}

/// The 20-value feature vector I, each entry clipped to [-1, 1]. The scene-dependent entries
/// (density, obstacle and target geometry) read "nothing near" until the site lands.
fn features(robots: &[PointMass], spacing: f64) -> [f64; 20] {
    let n = robots.len().max(1) as f64;
    let mut f = [0.0; 20];
    let mean_vel: Vector3<f64> = robots.iter().map(|r| r.vel).sum::<Vector3<f64>>() / n;
    let speeds: Vec<f64> = robots.iter().map(|r| r.vel.norm()).collect();
    let mean_speed = speeds.iter().sum::<f64>() / n;
    let var = speeds.iter().map(|s| (s - mean_speed).powi(2)).sum::<f64>() / n;
    f[0] = robots.iter().map(|r| r.pos.z).sum::<f64>() / n / 30.0;
    f[1] = mean_speed / 8.0;
    f[2] = var.sqrt() / 8.0;
    f[3] = robots.iter().map(|r| r.acc.norm()).sum::<f64>() / n / 6.0;
    f[4] = (spacing - 2.0) / 3.0;
    let heading = mean_vel.xy();
    if heading.norm() > 1e-9 {
        f[5] = heading.x / heading.norm();
        f[6] = heading.y / heading.norm();
    } else {
        f[5] = 1.0;
    }
    // No obstacle or target known: distances read "far" (clipped to 1), flags and closing 0.
    f[11] = 1.0;
    f[15] = 1.0;
    for v in &mut f {
        *v = v.clamp(-1.0, 1.0);
    }
    f
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn normalisation_clips_and_scales() {
        assert_eq!(normalise(0, 3.5), 0.5);
        assert_eq!(normalise(2, 100.0), 1.0);
        assert_eq!(normalise(1, -3.0), 0.0);
    }

    #[test]
    fn nearest_neighbour_of_a_line() {
        let r: Vec<PointMass> = [0.0, 2.0, 5.0]
            .iter()
            .map(|x| PointMass::at(Vector3::new(*x, 0.0, 1.0)))
            .collect();
        assert!((mean_nearest_neighbour(&r) - (2.0 + 2.0 + 3.0) / 3.0).abs() < 1e-12);
    }
}
