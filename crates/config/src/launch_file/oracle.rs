//! `[oracle]`: which simulated supervisor watches the run and how.

use std::path::Path;

use mpl_oracle::{
    load_users, sample_user, Family, Split, SupervisorConfig, User, MAX_SAMPLE_INDEX,
};
use serde::Deserialize;
use toml::Spanned;

use super::ConfigError;

/// `[oracle]`.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct OracleSection {
    /// Task family of the true preference: `v1` (default) or `v0`.
    #[serde(default)]
    pub family: Family,
    /// Ticks per instruction period.
    #[serde(default = "default_period")]
    pub period_ticks: Spanned<u32>,
    /// Wait on behaviours still moving toward the last preference.
    #[serde(default = "default_true")]
    pub patience: bool,
    /// A user file (relative to the launch file).
    pub users: Option<Spanned<String>>,
    /// The id of the user in `users`.
    pub user: Option<Spanned<String>>,
    /// A sampled user instead: `{ seed, index, split }`.
    pub sample: Option<Spanned<SampleSpec>>,
    /// A silent shadow beside a person at the console: it publishes h* (`truth`) and writes
    /// what it would have instructed to its report, but no `instruction`.
    #[serde(default)]
    pub shadow: bool,
}

impl Default for OracleSection {
    fn default() -> Self {
        Self {
            family: Family::V1,
            period_ticks: default_period(),
            patience: true,
            users: None,
            user: None,
            sample: None,
            shadow: false,
        }
    }
}

fn default_period() -> Spanned<u32> {
    Spanned::new(0..0, 20)
}
fn default_true() -> bool {
    true
}

/// `sample = { seed = 0, index = 3, split = "test" }`.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SampleSpec {
    /// Sampler seed.
    #[serde(default)]
    pub seed: u64,
    /// Index of the user in the split.
    #[serde(default)]
    pub index: u32,
    /// `train`, `val` or `test` (default).
    #[serde(default)]
    pub split: SplitName,
}

/// Split names.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize, Default)]
#[serde(rename_all = "lowercase")]
pub enum SplitName {
    /// Training users.
    Train,
    /// Validation users.
    Val,
    /// Test users.
    #[default]
    Test,
}

impl SplitName {
    /// The sampler's split.
    pub fn split(self) -> Split {
        match self {
            SplitName::Train => Split::Train,
            SplitName::Val => Split::Val,
            SplitName::Test => Split::Test,
        }
    }
}

impl OracleSection {
    /// The supervisor settings.
    pub fn supervisor(&self) -> SupervisorConfig {
        SupervisorConfig {
            family: self.family,
            period_ticks: *self.period_ticks.get_ref(),
            patience: self.patience,
        }
    }
}

/// The user the section names: from the user file (`users` + `user`) or the sampler
/// (`sample`, the default being test user 0 of seed 0). `base` is the launch file's folder.
pub fn resolve_user(
    path: &Path,
    text: &str,
    o: &OracleSection,
    base: &Path,
) -> Result<User, ConfigError> {
    let err = |span: std::ops::Range<usize>, field: &str, msg: String| {
        ConfigError::at(path, text, span, field, msg)
    };
    let period = *o.period_ticks.get_ref();
    if !(1..=100_000).contains(&period) {
        return Err(err(
            o.period_ticks.span(),
            "oracle.period_ticks",
            format!("{period} is out of range; allowed 1..=100000"),
        ));
    }
    match (&o.users, &o.user, &o.sample) {
        (_, Some(_), Some(s)) => Err(err(
            s.span(),
            "oracle.sample",
            "give either `user` (with `users`) or `sample`, not both".into(),
        )),
        (None, Some(u), None) => Err(err(
            u.span(),
            "oracle.user",
            "names a user but no `users` file is given".into(),
        )),
        (Some(f), None, _) => Err(err(
            f.span(),
            "oracle.user",
            "a `users` file needs `user = \"<id>\"` to pick one".into(),
        )),
        (Some(file), Some(id), None) => {
            let users_path = base.join(file.get_ref());
            let users = load_users(&users_path)
                .map_err(|e| err(file.span(), "oracle.users", e.to_string()))?;
            users
                .iter()
                .find(|u| u.id == *id.get_ref())
                .cloned()
                .ok_or_else(|| {
                    let ids: Vec<&str> = users.iter().take(10).map(|u| u.id.as_str()).collect();
                    err(
                        id.span(),
                        "oracle.user",
                        format!(
                            "no user {:?} in {}; ids there: {}{}",
                            id.get_ref(),
                            users_path.display(),
                            ids.join(", "),
                            if users.len() > 10 { ", ..." } else { "" }
                        ),
                    )
                })
        }
        (None, None, sample) => {
            let (seed, index, split) = sample
                .as_ref()
                .map(|s| (s.get_ref().seed, s.get_ref().index, s.get_ref().split))
                .unwrap_or((0, 0, SplitName::Test));
            sample_user(seed, split.split(), o.family, index).ok_or_else(|| {
                err(
                    sample.as_ref().map_or(0..0, |s| s.span()),
                    "oracle.sample.index",
                    format!("{index} is out of range; allowed 0..={MAX_SAMPLE_INDEX}"),
                )
            })
        }
    }
}
