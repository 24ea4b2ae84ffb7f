//! `[learner]`: the preference model the learner service adapts online.

use std::path::{Path, PathBuf};

use serde::Deserialize;
use toml::Spanned;

use super::ConfigError;

/// `[learner]`.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LearnerSection {
    /// The weights file (relative to the launch file); trained on first use when missing.
    #[serde(default = "default_model")]
    pub model: Spanned<String>,
    /// Algorithm used when the model must be trained: maml, fomaml, reptile, pooled, scratch.
    #[serde(default = "default_algo")]
    pub algo: Spanned<String>,
    /// Online SGD step α (default: the α the model was trained with).
    pub alpha: Option<Spanned<f64>>,
    /// SGD steps after each instruction.
    #[serde(default = "one")]
    pub inner_steps: Spanned<u32>,
    /// Labelled states kept per user (K).
    #[serde(default = "ten")]
    pub buffer: Spanned<u32>,
    /// Which states the buffer keeps: `last` (the last K) or `per-situation` (the last K of
    /// each situation).
    #[serde(default = "last")]
    pub buffer_policy: Spanned<String>,
    /// Outer steps when the model must be trained.
    #[serde(default = "steps")]
    pub train_steps: Spanned<u32>,
    /// Sampled training users when the model must be trained.
    #[serde(default = "steps")]
    pub train_users: Spanned<u32>,
    /// Seed of that training.
    #[serde(default)]
    pub train_seed: u64,
}

impl Default for LearnerSection {
    fn default() -> Self {
        Self {
            model: default_model(),
            algo: default_algo(),
            alpha: None,
            inner_steps: one(),
            buffer: ten(),
            buffer_policy: last(),
            train_steps: steps(),
            train_users: steps(),
            train_seed: 0,
        }
    }
}

fn default_model() -> Spanned<String> {
    Spanned::new(0..0, "models/maml.safetensors".into())
}
fn default_algo() -> Spanned<String> {
    Spanned::new(0..0, "maml".into())
}
fn one() -> Spanned<u32> {
    Spanned::new(0..0, 1)
}
fn ten() -> Spanned<u32> {
    Spanned::new(0..0, 10)
}
fn last() -> Spanned<String> {
    Spanned::new(0..0, "last".into())
}
fn steps() -> Spanned<u32> {
    Spanned::new(0..0, 20_000)
}

impl LearnerSection {
    /// The model file, resolved against the launch file's folder.
    pub fn model_path(&self, base: &Path) -> PathBuf {
        base.join(self.model.get_ref())
    }

    /// The buffer policy (validated).
    pub fn policy(&self) -> mpl_learner::online::BufferPolicy {
        mpl_learner::online::BufferPolicy::from_name(self.buffer_policy.get_ref())
            .unwrap_or_default()
    }

    /// Checks the values; errors point at the offending key.
    pub fn validate(&self, path: &Path, text: &str) -> Result<(), ConfigError> {
        let err = |span: std::ops::Range<usize>, field: &str, msg: String| {
            ConfigError::at(path, text, span, field, msg)
        };
        if mpl_learner::Algo::from_name(self.algo.get_ref()).is_none() {
            return Err(err(
                self.algo.span(),
                "learner.algo",
                format!(
                    "{:?} is not allowed; allowed: maml, fomaml, reptile, metasgd, pooled, scratch",
                    self.algo.get_ref()
                ),
            ));
        }
        if mpl_learner::online::BufferPolicy::from_name(self.buffer_policy.get_ref()).is_none() {
            return Err(err(
                self.buffer_policy.span(),
                "learner.buffer_policy",
                format!(
                    "{:?} is not allowed; allowed: last, per-situation",
                    self.buffer_policy.get_ref()
                ),
            ));
        }
        if let Some(a) = &self.alpha {
            let v = *a.get_ref();
            if !(v.is_finite() && v > 0.0 && v <= 10.0) {
                return Err(err(
                    a.span(),
                    "learner.alpha",
                    format!("{v} is out of range; allowed (0, 10]"),
                ));
            }
        }
        for (v, field, hi) in [
            (&self.inner_steps, "learner.inner_steps", 20),
            (&self.buffer, "learner.buffer", 100),
        ] {
            if !(1..=hi).contains(v.get_ref()) {
                return Err(err(
                    v.span(),
                    field,
                    format!("{} is out of range; allowed 1..={hi}", v.get_ref()),
                ));
            }
        }
        for (v, field) in [
            (&self.train_steps, "learner.train_steps"),
            (&self.train_users, "learner.train_users"),
        ] {
            if !(1..=1_000_000).contains(v.get_ref()) {
                return Err(err(
                    v.span(),
                    field,
                    format!("{} is out of range; allowed 1..=1000000", v.get_ref()),
                ));
            }
        }
        Ok(())
    }
}
