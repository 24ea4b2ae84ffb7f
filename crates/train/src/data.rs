//! Task sets for the learner: read from the peer's `.npz` files, or sampled here from the
//! oracle's user model over states of the `mpl-synth-1` sampler.

use std::path::Path;

use anyhow::{bail, Context};
use mpl_learner::{Split as Tasks, TaskSet};
use mpl_oracle::states::{sample_situation, sample_state};
use mpl_oracle::{h_star, sample_users, Family, Situation, Split};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};

/// Where the states of sampled users come from.
#[derive(Debug, Clone)]
pub enum States {
    /// The `mpl-synth-1` sampler.
    Synth,
    /// A bank recorded from simulated flights.
    Flights(super::flights::StateBank),
}

impl States {
    /// One state of situation `s`.
    fn draw(&self, rng: &mut ChaCha8Rng, s: Situation) -> [f64; 20] {
        match self {
            States::Synth => sample_state(rng, s),
            States::Flights(bank) => bank.pick(rng, s),
        }
    }

    /// What the states are, for the task set's description.
    fn describe(&self) -> String {
        match self {
            States::Synth => "mpl-synth-1 states".into(),
            States::Flights(b) => format!(
                "{} states of {} recorded flights over generated sites",
                b.len(),
                b.flights
            ),
        }
    }
}

/// Label noise of `mpl-synth-1`.
const NOISE_SD: f64 = 0.02;

/// Reads every split of a peer `.npz` (float32 arrays, as `mpl_data.py` writes them).
pub fn load_npz(path: &Path) -> anyhow::Result<TaskSet> {
    let mut npz =
        npyz::npz::NpzArchive::open(path).with_context(|| format!("opening {}", path.display()))?;
    let mut read = |name: &str| -> anyhow::Result<(Vec<u64>, Vec<f64>)> {
        let npy = npz
            .by_name(name)
            .with_context(|| format!("{}: reading {name}", path.display()))?
            .with_context(|| format!("{}: no array {name}", path.display()))?;
        let shape = npy.shape().to_vec();
        let data = npy
            .into_vec::<f32>()
            .with_context(|| format!("{}: {name} is not float32", path.display()))?;
        Ok((shape, data.into_iter().map(f64::from).collect()))
    };
    let mut split = |tag: &str, single: bool| -> anyhow::Result<Tasks> {
        let (sx, xs) = read(&format!("{tag}_xs"))?;
        let (_, ys) = read(&format!("{tag}_ys"))?;
        let (_, hs) = read(&format!("{tag}_hs"))?;
        let (sq, xq) = read(&format!("{tag}_xq"))?;
        let (_, yq) = read(&format!("{tag}_yq"))?;
        let (_, hq) = read(&format!("{tag}_hq"))?;
        if sx.len() != 3 || sx[2] != 20 || sq.len() != 3 {
            bail!(
                "{}: {tag}_xs has shape {sx:?}, expected [users, k, 20]",
                path.display()
            );
        }
        let (xs1, ys1, hs1) = if single {
            (
                read(&format!("{tag}_xs1"))?.1,
                read(&format!("{tag}_ys1"))?.1,
                read(&format!("{tag}_hs1"))?.1,
            )
        } else {
            Default::default()
        };
        Ok(Tasks {
            users: sx[0] as usize,
            k: sx[1] as usize,
            q: sq[1] as usize,
            xs,
            ys,
            hs,
            xq,
            yq,
            hq,
            xs1,
            ys1,
            hs1,
        })
    };
    Ok(TaskSet {
        d_in: 20,
        d_out: 4,
        train: split("train", false)?,
        val: split("val", true)?,
        test: split("test", true)?,
        source: format!("npz:{}", path.display()),
    })
}

/// `n` states of `user` with noisy labels and h*, as flat (x, y, h); `situation` fixed or
/// drawn per state.
fn draw(
    rng: &mut ChaCha8Rng,
    family: Family,
    user: &mpl_oracle::User,
    n: usize,
    situation: Option<Situation>,
    states: &States,
) -> (Vec<f64>, Vec<f64>, Vec<f64>) {
    let noise = Normal::new(0.0, NOISE_SD).expect("valid sd");
    let (mut x, mut y, mut h) = (
        Vec::with_capacity(n * 20),
        Vec::with_capacity(n * 4),
        Vec::with_capacity(n * 4),
    );
    for _ in 0..n {
        let s = situation.unwrap_or_else(|| sample_situation(rng));
        let state = states.draw(rng, s);
        let hs = h_star(family, user, &state);
        x.extend_from_slice(&state);
        h.extend_from_slice(&hs);
        y.extend(hs.iter().map(|v| (v + noise.sample(rng)).clamp(0.0, 1.0)));
    }
    (x, y, h)
}

/// Tasks of `people`: K support and Q query states each (and K single-situation ones).
#[allow(clippy::too_many_arguments)]
fn tasks_of(
    people: &[mpl_oracle::User],
    seed: u64,
    split: Split,
    family: Family,
    k: usize,
    q: usize,
    single: bool,
    states: &States,
) -> Tasks {
    let users = people.len();
    let mut rng =
        ChaCha8Rng::seed_from_u64(seed.wrapping_mul(31).wrapping_add(split as u64 + 1) ^ 0xda7a);
    let mut t = Tasks {
        users,
        k,
        q,
        ..Default::default()
    };
    for u in people {
        let (x, y, h) = draw(&mut rng, family, u, k, None, states);
        t.xs.extend(x);
        t.ys.extend(y);
        t.hs.extend(h);
        let (x, y, h) = draw(&mut rng, family, u, q, None, states);
        t.xq.extend(x);
        t.yq.extend(y);
        t.hq.extend(h);
        if single {
            let s = sample_situation(&mut rng);
            let (x, y, h) = draw(&mut rng, family, u, k, Some(s), states);
            t.xs1.extend(x);
            t.ys1.extend(y);
            t.hs1.extend(h);
        }
    }
    t
}

/// A task set sampled from the oracle's users over synthetic states: `train_users` users with
/// 10 + 10 samples, 200 validation and 30 test users with 10 + 200 samples.
pub fn sample(
    seed: u64,
    family: Family,
    train_users: usize,
    val_users: usize,
    test_users: usize,
    states: &States,
) -> TaskSet {
    TaskSet {
        d_in: 20,
        d_out: 4,
        train: tasks_of(
            &sample_users(seed, Split::Train, family, train_users),
            seed,
            Split::Train,
            family,
            10,
            10,
            false,
            states,
        ),
        val: tasks_of(
            &sample_users(seed, Split::Val, family, val_users),
            seed,
            Split::Val,
            family,
            10,
            200,
            true,
            states,
        ),
        test: tasks_of(
            &sample_users(seed, Split::Test, family, test_users),
            seed,
            Split::Test,
            family,
            10,
            200,
            true,
            states,
        ),
        source: format!(
            "sampled: mpl-synth-1 {family:?} users, seed {seed}, {train_users} training users, {}",
            states.describe()
        ),
    }
}

/// Adds the online-protocol support sets (`Split::xs1`, `hs1`; `ys1` holds h* too) to the
/// training users of `set`, which `sample(seed, family, ..)` made: per user K = 10 states in
/// sequence, all from one situation (half the users) or a run from one situation followed by
/// a run from another (issue 24: what the learner's buffer holds in a mission). Their own
/// random stream: the iid data, and so the paper's models, do not change.
pub fn add_online_support(set: &mut TaskSet, seed: u64, family: Family, states: &States) {
    let t = &mut set.train;
    let people = sample_users(seed, Split::Train, family, t.users);
    let mut rng = ChaCha8Rng::seed_from_u64(seed.wrapping_mul(31) ^ 0x05e9_5a9d);
    let k = t.k;
    let (mut xs1, mut hs1) = (Vec::with_capacity(t.users * k * 20), Vec::new());
    for u in &people {
        let first = sample_situation(&mut rng);
        let (run, second) = if rng.random_bool(0.5) {
            (k, first)
        } else {
            let others: Vec<Situation> = [Situation::Open, Situation::Obstacle, Situation::Target]
                .into_iter()
                .filter(|s| *s != first)
                .collect();
            (
                rng.random_range(2..k.max(3) - 1),
                others[rng.random_range(0..others.len())],
            )
        };
        for j in 0..k {
            let s = if j < run { first } else { second };
            let state = states.draw(&mut rng, s);
            xs1.extend_from_slice(&state);
            hs1.extend(h_star(family, u, &state));
        }
    }
    t.ys1 = hs1.clone();
    (t.xs1, t.hs1) = (xs1, hs1);
    set.source = format!("{}; online-protocol support", set.source);
}

/// Replaces the test users of `set` by `people` (a lab's user file), each with freshly
/// sampled states (10 support, 200 query, 10 single-situation).
pub fn with_test_users(
    mut set: TaskSet,
    people: &[mpl_oracle::User],
    seed: u64,
    family: Family,
    states: &States,
) -> TaskSet {
    set.test = tasks_of(people, seed, Split::Test, family, 10, 200, true, states);
    set.source = format!(
        "{}; test users from a user file ({})",
        set.source,
        people.len()
    );
    set
}
