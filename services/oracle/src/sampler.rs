//! A seeded sampler of users with separate streams for training, validation and test users.
//!
//! The distribution is that of `mpl-synth-1` (type uniform, a = clip(A_TYPE + 0.15 N(0,1)),
//! c ~ U(-1, 1) in v1, b ~ N(0, 0.04² I)); the random stream is ChaCha8 keyed by
//! (seed, split, family), not numpy's PCG64, so the users differ from the peer's files (read
//! those with the `.npz` reader when both must see the same users).

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::StandardNormal;

use crate::synth::Family;
use crate::user::{User, UserType};

/// Spread of the aggressiveness latent around its type centre.
pub const A_SD: f64 = 0.15;
/// Spread of the constant offset b.
pub const B_SD: f64 = 0.04;

/// Which population a user is drawn for.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Split {
    /// Meta-training users.
    Train = 0,
    /// Validation users (early stopping, step-size tuning).
    Val = 1,
    /// Test users (evaluation).
    Test = 2,
}

impl Split {
    /// Name as on the command line and in user ids.
    pub fn name(self) -> &'static str {
        match self {
            Split::Train => "train",
            Split::Val => "val",
            Split::Test => "test",
        }
    }

    /// The split with this name.
    pub fn from_name(name: &str) -> Option<Self> {
        [Split::Train, Split::Val, Split::Test]
            .into_iter()
            .find(|s| s.name() == name)
    }
}

fn stream(seed: u64, split: Split, family: Family) -> ChaCha8Rng {
    let mut key = [0u8; 32];
    key[..8].copy_from_slice(&seed.to_le_bytes());
    key[8] = split as u8;
    key[9] = family as u8;
    key[10..16].copy_from_slice(b"mplusr");
    ChaCha8Rng::from_seed(key)
}

/// Largest index [`sample_user`] accepts: user i follows the draws of users 0..i in one
/// stream (a normal draw takes a varying number of words), so reaching it takes i draws
/// (about 0.1 s per million).
pub const MAX_SAMPLE_INDEX: u32 = 9_999_999;

/// The next user of a stream, without its id.
fn draw(rng: &mut ChaCha8Rng, family: Family) -> User {
    let user_type = UserType::from_index(rng.random_range(0..3)).unwrap_or(UserType::Medium);
    let a = (user_type.a_centre() + A_SD * rng.sample::<f64, _>(StandardNormal)).clamp(-1.0, 1.0);
    let c = rng.random_range(-1.0..1.0);
    let b = [0; 4].map(|_| B_SD * rng.sample::<f64, _>(StandardNormal));
    let c = if family == Family::V1 { c } else { 0.0 };
    User {
        id: String::new(),
        user_type,
        a,
        c,
        b,
    }
}

/// Users `0..count` of a split: the same (seed, split, family) always gives the same users,
/// and user i does not depend on `count`.
pub fn sample_users(seed: u64, split: Split, family: Family, count: usize) -> Vec<User> {
    let mut rng = stream(seed, split, family);
    (0..count)
        .map(|i| User {
            id: id(seed, split, i),
            ..draw(&mut rng, family)
        })
        .collect()
}

/// User `index` of a split, the same as `sample_users(..)[index]`, in constant memory; `None`
/// past [`MAX_SAMPLE_INDEX`].
pub fn sample_user(seed: u64, split: Split, family: Family, index: u32) -> Option<User> {
    if index > MAX_SAMPLE_INDEX {
        return None;
    }
    let mut rng = stream(seed, split, family);
    for _ in 0..index {
        draw(&mut rng, family);
    }
    Some(User {
        id: id(seed, split, index as usize),
        ..draw(&mut rng, family)
    })
}

/// The id of user `i`: `{split}-{seed}-{i:05}`.
fn id(seed: u64, split: Split, i: usize) -> String {
    format!("{}-{seed}-{i:05}", split.name())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn streams_are_reproducible_and_separate() {
        let a = sample_users(3, Split::Train, Family::V1, 50);
        assert_eq!(a, sample_users(3, Split::Train, Family::V1, 50));
        assert_eq!(a[..10], sample_users(3, Split::Train, Family::V1, 10)[..]);
        let t = sample_users(3, Split::Test, Family::V1, 50);
        assert!(a.iter().zip(&t).all(|(x, y)| x.a != y.a));
        assert!(a.iter().all(|u| u.validate().is_ok()));
        for i in [0, 7, 49] {
            assert_eq!(
                sample_user(3, Split::Train, Family::V1, i).unwrap(),
                a[i as usize]
            );
        }
        assert_eq!(
            sample_user(3, Split::Train, Family::V1, MAX_SAMPLE_INDEX + 1),
            None
        );
    }

    #[test]
    fn the_population_has_the_spec_distribution() {
        let users = sample_users(0, Split::Train, Family::V1, 20_000);
        for t in UserType::ALL {
            let of: Vec<&User> = users.iter().filter(|u| u.user_type == t).collect();
            let share = of.len() as f64 / users.len() as f64;
            assert!((share - 1.0 / 3.0).abs() < 0.02, "{t:?} share {share}");
            let mean_a = of.iter().map(|u| u.a).sum::<f64>() / of.len() as f64;
            assert!(
                (mean_a - t.a_centre()).abs() < 0.02,
                "{t:?} mean a {mean_a}"
            );
        }
        let mean_c = users.iter().map(|u| u.c).sum::<f64>() / users.len() as f64;
        assert!(mean_c.abs() < 0.03);
        let sd_b = (users.iter().map(|u| u.b[0] * u.b[0]).sum::<f64>() / users.len() as f64).sqrt();
        assert!((sd_b - B_SD).abs() < 0.002, "sd b {sd_b}");
        assert!(sample_users(0, Split::Train, Family::V0, 10)
            .iter()
            .all(|u| u.c == 0.0));
    }
}
