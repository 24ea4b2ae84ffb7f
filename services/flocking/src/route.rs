//! Waypoint following: the current waypoint w advances when the flock centroid is within r_wp.

use nalgebra::Vector3;

/// Switching radius r_wp, m (spec/flocking.md section 3.1).
pub const R_WAYPOINT: f64 = 10.0;

/// A list of waypoints and the index of the current one.
#[derive(Debug, Clone, PartialEq)]
pub struct Route {
    waypoints: Vec<Vector3<f64>>,
    current: usize,
}

impl Route {
    /// A route over `waypoints` (may be empty: no goal).
    pub fn new(waypoints: Vec<[f64; 3]>) -> Self {
        Self {
            waypoints: waypoints.into_iter().map(Vector3::from).collect(),
            current: 0,
        }
    }

    /// Advances past every waypoint within r_wp of `centroid` (horizontally); returns the
    /// current waypoint, or the last one once the route is done.
    pub fn update(&mut self, centroid: &Vector3<f64>) -> Option<Vector3<f64>> {
        while self.current + 1 < self.waypoints.len()
            && (self.waypoints[self.current].xy() - centroid.xy()).norm() < R_WAYPOINT
        {
            self.current += 1;
        }
        self.waypoints.get(self.current).copied()
    }

    /// Makes waypoint `index` current (clamped to the route), e.g. when resuming a route.
    pub fn skip_to(&mut self, index: usize) {
        self.current = index.min(self.waypoints.len().saturating_sub(1));
    }

    /// True when the current waypoint is the last one.
    pub fn at_last(&self) -> bool {
        self.current + 1 >= self.waypoints.len()
    }

    /// Index of the current waypoint.
    pub fn index(&self) -> usize {
        self.current
    }

    /// True when the last waypoint is current and within r_wp of `centroid`.
    pub fn finished(&self, centroid: &Vector3<f64>) -> bool {
        match self.waypoints.last() {
            Some(last) => {
                self.current + 1 == self.waypoints.len()
                    && (last.xy() - centroid.xy()).norm() < R_WAYPOINT
            }
            None => true,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn switches_within_the_radius() {
        let mut r = Route::new(vec![[10.0, 0.0, 5.0], [100.0, 0.0, 5.0]]);
        assert_eq!(r.update(&Vector3::new(-5.0, 0.0, 5.0)).unwrap().x, 10.0);
        assert_eq!(r.update(&Vector3::new(2.0, 0.0, 5.0)).unwrap().x, 100.0);
        assert!(!r.finished(&Vector3::new(2.0, 0.0, 5.0)));
        assert!(r.finished(&Vector3::new(95.0, 0.0, 5.0)));
    }
}
