//! The IRIS problem: a box domain, box obstacles with yaw and a seed point, plus Drake's
//! `IrisOptions` (the termination rule and the iteration cap).

use super::IrisError;

/// One box obstacle: {center + R(yaw) diag(half_extents) w : w in [-1, 1]^dim}.
#[derive(Debug, Clone, PartialEq)]
pub struct BoxObstacle {
    /// Centre c (length dim).
    pub center: Vec<f64>,
    /// Half extents h along the box's own axes (length dim, each > 0).
    pub half_extents: Vec<f64>,
    /// Rotation about +z (3-D) or in the plane (2-D), rad, counter-clockwise.
    pub yaw: f64,
}

/// One IRIS problem: grow a convex obstacle-free region around `seed` inside the domain box.
#[derive(Debug, Clone, PartialEq)]
pub struct Problem {
    /// Lower corner of the domain (dim = its length, 2 or 3).
    pub lower: Vec<f64>,
    /// Upper corner of the domain.
    pub upper: Vec<f64>,
    /// The obstacles.
    pub boxes: Vec<BoxObstacle>,
    /// The seed point the region grows from (free space, inside the domain).
    pub seed: Vec<f64>,
}

/// Drake's `IrisOptions` as this implementation reads them.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Options {
    /// Stop when the ellipsoid volume grows by at most this fraction of the previous volume.
    pub relative_termination_threshold: f64,
    /// Stop when the ellipsoid volume grows by at most this much (units^dim).
    pub termination_threshold: f64,
    /// Most IRIS passes (0 behaves like 1, as in Drake).
    pub iteration_limit: u32,
    /// Keep the seed strictly inside: stop, and return the previous polytope, when a pass
    /// would cut it off (Drake's `require_sample_point_is_contained`).
    pub keep_seed: bool,
}

impl Default for Options {
    fn default() -> Self {
        Self {
            relative_termination_threshold: 0.02,
            termination_threshold: 0.0,
            iteration_limit: 100,
            keep_seed: false,
        }
    }
}

impl Options {
    /// Checks that both thresholds are numbers (any sign is allowed, as in Drake).
    pub fn validate(&self) -> Result<(), IrisError> {
        if self.relative_termination_threshold.is_nan() {
            return Err(invalid(
                "options.relative_termination_threshold",
                "NaN is not allowed; give a number",
            ));
        }
        if self.termination_threshold.is_nan() {
            return Err(invalid(
                "options.termination_threshold",
                "NaN is not allowed; give a number",
            ));
        }
        Ok(())
    }
}

/// Shorthand for [`IrisError::Invalid`].
pub(crate) fn invalid(field: impl Into<String>, problem: impl Into<String>) -> IrisError {
    IrisError::Invalid {
        field: field.into(),
        problem: problem.into(),
    }
}

fn finite(field: &str, v: &[f64]) -> Result<(), IrisError> {
    match v.iter().position(|x| !x.is_finite()) {
        Some(i) => Err(invalid(
            format!("{field}[{i}]"),
            format!("{} is not allowed; give a finite number", v[i]),
        )),
        None => Ok(()),
    }
}

fn length(field: &str, v: &[f64], dim: usize) -> Result<(), IrisError> {
    if v.len() == dim {
        Ok(())
    } else {
        Err(invalid(
            field,
            format!(
                "{} numbers given; allowed: {dim} (the dimension of the domain)",
                v.len()
            ),
        ))
    }
}

impl BoxObstacle {
    /// The rotation R(yaw) as a row-major 3x3 array (the top-left dim x dim block is used).
    pub(crate) fn rotation(&self) -> [[f64; 3]; 3] {
        let (s, c) = self.yaw.sin_cos();
        [[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]]
    }

    /// The box's coordinates w = diag(h)^-1 R^T (x - c) of a point x (inside when |w|_inf <= 1).
    pub(crate) fn local(&self, x: &[f64]) -> [f64; 3] {
        let r = self.rotation();
        let dim = self.center.len();
        let mut w = [0.0; 3];
        for (k, wk) in w.iter_mut().enumerate().take(dim) {
            let along: f64 = (0..dim).map(|j| r[j][k] * (x[j] - self.center[j])).sum();
            *wk = along / self.half_extents[k];
        }
        w
    }

    /// True when `x` lies inside the box or on its boundary.
    pub fn contains(&self, x: &[f64]) -> bool {
        let dim = self.center.len();
        x.len() == dim && self.local(x).iter().take(dim).all(|w| w.abs() <= 1.0)
    }
}

impl Problem {
    /// The dimension (2 or 3).
    pub fn dim(&self) -> usize {
        self.lower.len()
    }

    /// Checks every rule a solvable problem obeys, naming the offending field: dimension 2 or
    /// 3, lengths that match it, finite numbers, lower < upper, positive half extents, the
    /// seed inside the domain and outside (and off) every box.
    pub fn validate(&self) -> Result<(), IrisError> {
        let dim = self.lower.len();
        if dim != 2 && dim != 3 {
            return Err(invalid(
                "domain.lower",
                format!("{dim} numbers given; allowed: 2 or 3 (the dimension)"),
            ));
        }
        length("domain.upper", &self.upper, dim)?;
        finite("domain.lower", &self.lower)?;
        finite("domain.upper", &self.upper)?;
        for k in 0..dim {
            if self.upper[k] <= self.lower[k] {
                return Err(invalid(
                    format!("domain.upper[{k}]"),
                    format!(
                        "{} is not above domain.lower[{k}] = {}; allowed: upper > lower on every axis",
                        self.upper[k], self.lower[k]
                    ),
                ));
            }
        }
        for (i, b) in self.boxes.iter().enumerate() {
            length(&format!("boxes[{i}].center"), &b.center, dim)?;
            length(&format!("boxes[{i}].half_extents"), &b.half_extents, dim)?;
            finite(&format!("boxes[{i}].center"), &b.center)?;
            finite(&format!("boxes[{i}].half_extents"), &b.half_extents)?;
            finite(&format!("boxes[{i}].yaw"), &[b.yaw])?;
            if let Some(k) = b.half_extents.iter().position(|h| *h <= 0.0) {
                return Err(invalid(
                    format!("boxes[{i}].half_extents[{k}]"),
                    format!(
                        "{} is not allowed; every half extent must be > 0",
                        b.half_extents[k]
                    ),
                ));
            }
        }
        length("seed", &self.seed, dim)?;
        finite("seed", &self.seed)?;
        if (0..dim).any(|k| self.seed[k] < self.lower[k] || self.seed[k] > self.upper[k]) {
            return Err(invalid(
                "seed",
                format!(
                    "{:?} lies outside the domain {:?}..{:?}; allowed: a point of the domain",
                    self.seed, self.lower, self.upper
                ),
            ));
        }
        if let Some(i) = self.boxes.iter().position(|b| b.contains(&self.seed)) {
            return Err(invalid(
                "seed",
                format!(
                    "{:?} lies inside (or on) boxes[{i}]; allowed: free space",
                    self.seed
                ),
            ));
        }
        Ok(())
    }
}
