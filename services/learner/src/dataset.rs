//! Users' tasks as flat arrays: per user K support and Q query samples, with noisy labels y
//! and (for evaluation) the noiseless preference h*.

/// One split of tasks (train, validation or test users).
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Split {
    /// Users U.
    pub users: usize,
    /// Support samples per user K.
    pub k: usize,
    /// Query samples per user Q.
    pub q: usize,
    /// Support inputs [U, K, d_in].
    pub xs: Vec<f64>,
    /// Support labels [U, K, d_out] (noisy).
    pub ys: Vec<f64>,
    /// Support noiseless preference [U, K, d_out].
    pub hs: Vec<f64>,
    /// Query inputs [U, Q, d_in].
    pub xq: Vec<f64>,
    /// Query labels [U, Q, d_out] (noisy).
    pub yq: Vec<f64>,
    /// Query noiseless preference [U, Q, d_out].
    pub hq: Vec<f64>,
    /// Single-situation support inputs [U, K, d_in] (validation/test; may be empty).
    pub xs1: Vec<f64>,
    /// Their labels.
    pub ys1: Vec<f64>,
    /// Their noiseless preference.
    pub hs1: Vec<f64>,
}

/// Train, validation and test splits of one task family.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct TaskSet {
    /// Input width (20 features).
    pub d_in: usize,
    /// Output width (4 behaviours).
    pub d_out: usize,
    /// Meta-training users.
    pub train: Split,
    /// Validation users.
    pub val: Split,
    /// Test users.
    pub test: Split,
    /// Where the data came from (file name or sampler description), for the weights file.
    pub source: String,
}

/// Which support set of a user.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Support {
    /// K i.i.d. states.
    Iid,
    /// K states from one situation.
    Single,
}

impl Split {
    /// Rows `[user*n .. (user+1)*n]` of a [U, n, width] array.
    fn rows(v: &[f64], user: usize, n: usize, width: usize) -> &[f64] {
        &v[user * n * width..(user + 1) * n * width]
    }

    /// (x, y, h) of user `u`'s support set.
    pub fn support(
        &self,
        u: usize,
        which: Support,
        d_in: usize,
        d_out: usize,
    ) -> (&[f64], &[f64], &[f64]) {
        let (x, y, h) = match which {
            Support::Iid => (&self.xs, &self.ys, &self.hs),
            Support::Single => (&self.xs1, &self.ys1, &self.hs1),
        };
        (
            Self::rows(x, u, self.k, d_in),
            Self::rows(y, u, self.k, d_out),
            Self::rows(h, u, self.k, d_out),
        )
    }

    /// (x, y, h) of user `u`'s query set.
    pub fn query(&self, u: usize, d_in: usize, d_out: usize) -> (&[f64], &[f64], &[f64]) {
        (
            Self::rows(&self.xq, u, self.q, d_in),
            Self::rows(&self.yq, u, self.q, d_out),
            Self::rows(&self.hq, u, self.q, d_out),
        )
    }

    /// True when the single-situation support sets are present.
    pub fn has_single(&self) -> bool {
        !self.xs1.is_empty()
    }
}
