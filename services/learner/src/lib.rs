//! The learner library: the preference model M(θ) (20 → 64 → 64 → 4 MLP), exact MAML,
//! FOMAML, Reptile, the pooled baseline and online adaptation.
//!
//! Not implemented yet: this crate reserves its place in the workspace; the algorithms land
//! with the learner issue (#7). `mpl launch` refuses a launch file that starts a learner.
