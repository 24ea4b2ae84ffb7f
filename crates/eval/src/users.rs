//! The eval's plan and its test users: checked before anything runs (methods, counts, the
//! user file, the base launch file), sampled evenly over the three types or read from a file.

use std::path::{Path, PathBuf};

use anyhow::{bail, Context};
use mpl_oracle::{load_users, sample_users, save_users, Family, Split, User, UserType};

use super::EvalArgs;

/// What the eval will do, checked.
#[derive(Debug, Clone)]
pub struct Plan {
    /// The methods, in the order given.
    pub methods: Vec<String>,
    /// The users, before they are written to the eval's user file.
    pub users: Vec<User>,
    /// Where they came from.
    pub users_source: String,
    /// The base launch file's text.
    pub base_text: String,
    /// The base launch file.
    pub base_path: PathBuf,
    /// The task family of the base launch file's oracle.
    pub family: Family,
    /// Ticks per instruction period.
    pub period_ticks: u32,
    /// Control period, s.
    pub tick_s: f64,
}

impl Plan {
    /// Checks the arguments, the user file and the base launch file; nothing has run yet.
    pub fn check(a: &EvalArgs) -> anyhow::Result<Self> {
        let mut methods: Vec<String> = Vec::new();
        for m in a.methods.iter().map(|m| m.trim()).filter(|m| !m.is_empty()) {
            if !super::METHODS.contains(&m) {
                bail!(
                    "--methods: unknown method {m:?}; allowed: {}",
                    super::METHODS.join(", ")
                );
            }
            if methods.iter().any(|x| x == m) {
                bail!("--methods: {m:?} is listed twice");
            }
            methods.push(m.to_string());
        }
        if methods.is_empty() {
            bail!(
                "--methods: no method given; allowed: {}",
                super::METHODS.join(", ")
            );
        }
        if !(100..=1_000_000).contains(&a.ticks) {
            bail!("--ticks {} is out of range; allowed 100..=1000000", a.ticks);
        }
        if !(1..=50_000).contains(&a.train_users) || !(1..=1_000_000).contains(&a.train_steps) {
            bail!(
                "--train-users {} / --train-steps {}: allowed 1..=50000 users and 1..=1000000 steps",
                a.train_users,
                a.train_steps
            );
        }
        // Read once, within the launch file's size limit; without overrides its text is the
        // file's.
        let base = mpl_config::launch_file::load(&a.launch, &[]).context("--launch")?;
        let base_text = base.text.clone();
        let family = base.file.oracle.family;
        let (users, users_source) = match &a.users {
            Some(file) => {
                let users = load_users(file).map_err(anyhow::Error::from)?;
                if users.is_empty() {
                    bail!("{}: no [[user]] entry", file.display());
                }
                (users, format!("user file {}", file.display()))
            }
            None => {
                if a.skip_users > 10_000 {
                    bail!(
                        "--skip-users {} is out of range; allowed 0..=10000",
                        a.skip_users
                    );
                }
                if !(1..=3000).contains(&a.test_users) {
                    bail!(
                        "--test-users {} is out of range; allowed 1..=3000",
                        a.test_users
                    );
                }
                (
                    sample_even(a.seed, family, a.test_users, a.skip_users),
                    match a.skip_users {
                        0 => format!(
                            "sampled: test split, seed {}, family {family:?}, first users of each type",
                            a.seed
                        ),
                        k => format!(
                            "sampled: test split, seed {}, family {family:?}, users of each type after its first {k}",
                            a.seed
                        ),
                    },
                )
            }
        };
        if a.sites == 0 || a.sites > users.len() {
            bail!(
                "--sites {} is out of range; allowed 1..={} (one user at least per site)",
                a.sites,
                users.len()
            );
        }
        Ok(Self {
            methods,
            users,
            users_source,
            base_text,
            base_path: a.launch.clone(),
            family,
            period_ticks: *base.file.oracle.period_ticks.get_ref(),
            tick_s: *base.file.run.tick_s.get_ref(),
        })
    }

    /// Writes the users to `<out>/users.toml` and reads them back: every mission, in process
    /// or not, sees exactly the users of that file.
    pub fn write_users(&self, out: &Path) -> anyhow::Result<Vec<User>> {
        let path = users_file(out);
        save_users(&path, &self.users)?;
        Ok(load_users(&path)?)
    }
}

/// The eval's user file.
pub fn users_file(out: &Path) -> PathBuf {
    out.join("users.toml")
}

/// `count` test users, the first of each type of the sampler's test stream in turn
/// (aggressive, medium, reserved), so that the types differ in size by one at most, passing over the first `skip` users of each type first (a user set
/// disjoint from every set of at most `skip` users per type sampled with `skip` 0).
pub fn sample_even(seed: u64, family: Family, count: usize, skip: usize) -> Vec<User> {
    let quota = |t: usize| count / 3 + usize::from(t < count % 3);
    let mut out = Vec::with_capacity(count);
    // Each type has probability 1/3: 40 draws per user are plenty; grow if ever short.
    let mut pool = 40 * (count + 3 * skip).max(1);
    loop {
        let (mut taken, mut passed) = ([0usize; 3], [0usize; 3]);
        out.clear();
        for u in sample_users(seed, Split::Test, family, pool) {
            let t = UserType::ALL
                .iter()
                .position(|x| *x == u.user_type)
                .unwrap_or(1);
            if passed[t] < skip {
                passed[t] += 1;
            } else if taken[t] < quota(t) && !out.iter().any(|x: &User| x.id == u.id) {
                taken[t] += 1;
                out.push(u);
            }
        }
        if out.len() == count {
            return out;
        }
        pool *= 2;
    }
}

/// "10 aggressive, 10 medium, 10 reserved".
pub fn by_type(users: &[User]) -> String {
    UserType::ALL
        .iter()
        .map(|t| {
            format!(
                "{} {}",
                users.iter().filter(|u| u.user_type == *t).count(),
                t.name()
            )
        })
        .collect::<Vec<_>>()
        .join(", ")
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sampled_users_are_spread_evenly_over_the_types() {
        let users = sample_even(0, Family::V1, 30, 0);
        assert_eq!(users.len(), 30);
        assert_eq!(by_type(&users), "10 aggressive, 10 medium, 10 reserved");
        let again = sample_even(0, Family::V1, 30, 0);
        assert_eq!(users, again);
        let four = sample_even(0, Family::V1, 4, 0);
        assert_eq!(by_type(&four), "2 aggressive, 1 medium, 1 reserved");
        // The 30 are the first 10 of each type of the 300; skipping 100 per type gives others.
        let many = sample_even(0, Family::V1, 300, 0);
        assert!(users.iter().all(|u| many.contains(u)));
        let other = sample_even(0, Family::V1, 300, 100);
        assert_eq!(by_type(&other), "100 aggressive, 100 medium, 100 reserved");
        assert!(other.iter().all(|u| !many.iter().any(|m| m.id == u.id)));
    }
}
