//! What IRIS returns: the polytope {x : A x <= b} and the ellipsoid {C u + d : |u| <= 1}.

use nalgebra::{DMatrix, DVector};

/// An ellipsoid E = {C u + d : |u| <= 1} (C symmetric positive definite).
#[derive(Debug, Clone, PartialEq)]
pub struct Ellipsoid {
    /// The shape matrix C (dim x dim, symmetric positive definite).
    pub c: DMatrix<f64>,
    /// The centre d.
    pub d: DVector<f64>,
}

/// Natural log of the volume of the unit ball in dimension `dim`.
pub(crate) fn log_unit_ball(dim: usize) -> f64 {
    // V_0 = 1, V_1 = 2, V_n = 2 pi / n V_(n-2).
    let (mut n, mut v) = if dim.is_multiple_of(2) {
        (0, 1.0)
    } else {
        (1, 2.0)
    };
    while n < dim {
        n += 2;
        v *= 2.0 * std::f64::consts::PI / n as f64;
    }
    v.ln()
}

impl Ellipsoid {
    /// A ball of `radius` around `center`.
    pub fn ball(center: &[f64], radius: f64) -> Self {
        let dim = center.len();
        Self {
            c: DMatrix::identity(dim, dim) * radius,
            d: DVector::from_column_slice(center),
        }
    }

    /// The dimension.
    pub fn dim(&self) -> usize {
        self.d.len()
    }

    /// Natural log of the volume, log(V_unit ball) + log det C.
    pub fn log_volume(&self) -> f64 {
        log_unit_ball(self.dim()) + self.c.determinant().abs().ln()
    }

    /// True when |C^-1 (x - d)| <= 1 (+ 1e-9 for rounding).
    pub fn contains(&self, x: &DVector<f64>) -> bool {
        if x.len() != self.dim() {
            return false;
        }
        match self.c.clone().lu().solve(&(x - &self.d)) {
            Some(u) => u.norm() <= 1.0 + 1e-9,
            None => false,
        }
    }

    /// Drake's form {x : |A (x - center)| <= 1}: A = C^-1 (None if C is singular).
    pub fn drake_a(&self) -> Option<DMatrix<f64>> {
        self.c.clone().try_inverse()
    }
}

/// A convex obstacle-free region {x : A x <= b} with its maximum-volume inscribed ellipsoid.
#[derive(Debug, Clone, PartialEq)]
pub struct Region {
    /// The face normals A (faces x dim), unit rows; the domain rows come first.
    pub a: DMatrix<f64>,
    /// The offsets b (one per face).
    pub b: DVector<f64>,
    /// The maximum-volume ellipsoid inscribed in the polytope.
    pub ellipsoid: Ellipsoid,
    /// IRIS passes made (hyperplane step plus ellipsoid step), as Drake counts them.
    pub iterations: u32,
}

impl Region {
    /// Number of inequalities, domain rows and redundant rows included (as Drake counts).
    pub fn faces(&self) -> usize {
        self.a.nrows()
    }

    /// True when A x <= b (+ 1e-9 for rounding).
    pub fn contains(&self, x: &DVector<f64>) -> bool {
        x.len() == self.a.ncols() && (&self.a * x - &self.b).iter().all(|v| *v <= 1e-9)
    }

    /// Natural log of the volume of the inscribed ellipsoid (the quantity IRIS maximises).
    pub fn log_volume(&self) -> f64 {
        self.ellipsoid.log_volume()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn unit_ball_volumes() {
        assert!((log_unit_ball(2) - std::f64::consts::PI.ln()).abs() < 1e-12);
        assert!((log_unit_ball(3) - (4.0 / 3.0 * std::f64::consts::PI).ln()).abs() < 1e-12);
    }

    #[test]
    fn ball_contains_its_points() {
        let e = Ellipsoid::ball(&[1.0, 2.0, 3.0], 2.0);
        assert!(e.contains(&DVector::from_vec(vec![1.0, 2.0, 5.0])));
        assert!(!e.contains(&DVector::from_vec(vec![1.0, 2.0, 5.1])));
        assert!(!e.contains(&DVector::from_vec(vec![1.0, 2.0])));
    }
}
