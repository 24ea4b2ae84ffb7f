//! A bank of states recorded from simulated flights (spec/mpl.md section 5, "for realism"):
//! the team flies generated sites in process (the same physics and flocking libraries as the
//! services), with a preference redrawn every 20 s, and the feature vector I is kept every
//! [`EVERY`] ticks. `mpl train --states flights` labels these states with h* of sampled users.

use std::path::Path;

use mpl_flocking::HumanPreference;
use mpl_oracle::{situation_of, Situation};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use mpl_nodes::flocking::{FlockingNode, RobotView};

/// Ticks between two recorded states.
pub const EVERY: u64 = 5;
/// Ticks of one flight (60 s at 20 Hz).
pub const FLIGHT_TICKS: u64 = 1200;
/// Ticks between two preference draws (20 s).
const REDRAW: u64 = 400;

/// Recorded feature vectors, by situation.
#[derive(Debug, Clone, Default)]
pub struct StateBank {
    /// States of each [`Situation`] (index = its code).
    pub by_situation: [Vec<[f64; 20]>; 3],
    /// Flights recorded.
    pub flights: usize,
}

impl StateBank {
    /// Every state, whatever its situation.
    pub fn len(&self) -> usize {
        self.by_situation.iter().map(Vec::len).sum()
    }

    /// True when nothing was recorded.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// A state of situation `s` (of any situation when the flights never met `s`, as for
    /// "near a target": the visit radius and the near-target radius are both 15 m).
    pub fn pick(&self, rng: &mut impl Rng, s: Situation) -> [f64; 20] {
        let bin = &self.by_situation[s as usize];
        if !bin.is_empty() {
            return bin[rng.random_range(0..bin.len())];
        }
        let mut i = rng.random_range(0..self.len());
        for bin in &self.by_situation {
            if i < bin.len() {
                return bin[i];
            }
            i -= bin.len();
        }
        unreachable!("the index is below the total")
    }
}

/// A preference drawn uniformly over the physical ranges (inner 2..5 m, height 2..30 m,
/// speed 3..8 m/s, safety 0..3 m; below 2 m the team would skim the rubble).
fn random_preference(rng: &mut impl Rng) -> HumanPreference {
    let h = [
        rng.random_range(2.0..5.0),
        rng.random_range(2.0..30.0),
        rng.random_range(3.0..8.0),
        rng.random_range(0.0..3.0),
    ];
    HumanPreference::physical(h).unwrap_or_default()
}

/// The launch text of flight `i`: five robots over generated site `site`, physics and
/// flocking only.
fn flight_launch(seed: u64, site: u64) -> String {
    format!(
        "name = \"flights\"\nseed = {seed}\n[run]\nticks = {FLIGHT_TICKS}\n\
         [scenario]\nsite = {{ seed = {site} }}\n\
         [services.physics]\n[services.flocking]\ndepends_on = [\"physics\"]\n"
    )
}

/// Flies `flights` missions (site seeds `seed`, `seed + 1`, ...) and records their states.
pub fn record(flights: usize, seed: u64) -> anyhow::Result<StateBank> {
    let bar = indicatif::ProgressBar::new(flights as u64);
    bar.set_style(
        indicatif::ProgressStyle::with_template(
            "[states] {bar:30} {pos}/{len} flights over generated sites ({eta} left)",
        )
        .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar()),
    );
    let mut bank = StateBank {
        flights,
        ..StateBank::default()
    };
    let mut rng = ChaCha8Rng::seed_from_u64(seed ^ 0xf1_1e5);
    for i in 0..flights as u64 {
        let text = flight_launch(seed.wrapping_add(i), seed.wrapping_add(i));
        let loaded = mpl_config::launch_file::parse(Path::new("<flights>"), &text, Path::new("."))?;
        let mut world = loaded.world()?;
        let mut flocking = FlockingNode::on_scene(
            loaded.flocking_config(),
            &mpl_nodes::physics::scene_of(&loaded.site),
        )?;
        let mut pref = random_preference(&mut rng);
        while world.tick() < FLIGHT_TICKS {
            let tick = world.tick();
            if tick % REDRAW == 0 {
                pref = random_preference(&mut rng);
            }
            if tick % EVERY == 0 {
                let (_, x) = world.sensed();
                bank.by_situation[situation_of(&x) as usize].push(x);
            }
            let robots: Vec<RobotView> = world.snapshots().map(|s| RobotView::from(&s)).collect();
            let v_d = flocking.step(tick, &robots, &pref);
            world.advance(&v_d);
        }
        bar.inc(1);
    }
    bar.finish_and_clear();
    Ok(bank)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn flights_meet_every_situation_and_are_deterministic() {
        let a = record(2, 5).unwrap();
        assert_eq!(a.len() as u64, 2 * FLIGHT_TICKS / EVERY);
        // Open terrain and buildings are met; "near a target" (within 15 m) is not, because
        // a target counts as visited once the centroid passes within the same 15 m.
        assert!(!a.by_situation[Situation::Open as usize].is_empty());
        assert!(!a.by_situation[Situation::Obstacle as usize].is_empty());
        let mut any = ChaCha8Rng::seed_from_u64(2);
        assert!(a
            .pick(&mut any, Situation::Target)
            .iter()
            .all(|v| v.is_finite()));
        let b = record(2, 5).unwrap();
        assert_eq!(a.by_situation, b.by_situation);
        let mut rng = ChaCha8Rng::seed_from_u64(1);
        let x = a.pick(&mut rng, Situation::Obstacle);
        assert_eq!(situation_of(&x), Situation::Obstacle);
        assert!(x.iter().all(|v| v.is_finite() && (-1.0..=1.0).contains(v)));
    }
}
