//! Contacts of the team: robot-robot (centres closer than r_coll), robot-obstacle (body
//! within r_body of a surface), robot-ground (z <= 0), outside the site; flagged per robot
//! each tick and counted as events when a pair or a robot enters contact.

use serde::Serialize;

use crate::neighbours::NeighbourGrid;
use crate::point_mass::PointMass;
use crate::site::Domain;
use crate::world::flags;

/// Contact events so far, by kind.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize)]
pub struct CollisionCounts {
    /// A pair of robots entering contact.
    pub robot_robot: u64,
    /// A robot's body entering contact with an obstacle piece.
    pub robot_obstacle: u64,
    /// A robot reaching the ground.
    pub robot_ground: u64,
}

impl CollisionCounts {
    /// All kinds together.
    pub fn total(&self) -> u64 {
        self.robot_robot + self.robot_obstacle + self.robot_ground
    }
}

/// The contact state carried from tick to tick.
#[derive(Debug, Clone)]
pub struct Contacts {
    flags: Vec<u32>,
    pairs: Vec<(u32, u32)>,
    next: Vec<(u32, u32)>,
    counts: CollisionCounts,
}

impl Contacts {
    /// No contact yet for `n` robots.
    pub fn new(n: usize) -> Self {
        Self {
            flags: vec![0; n],
            pairs: Vec::new(),
            next: Vec::new(),
            counts: CollisionCounts::default(),
        }
    }

    /// Flags of the current tick, per robot.
    pub fn flags(&self) -> &[u32] {
        &self.flags
    }

    /// Events so far.
    pub fn counts(&self) -> CollisionCounts {
        self.counts
    }

    /// Pairs in contact now (i < j, sorted).
    pub fn pairs(&self) -> &[(u32, u32)] {
        &self.pairs
    }

    /// Re-evaluates every contact from the robots, the body clearance of each robot to the
    /// nearest obstacle surface, the site bounds and the pairs closer than r_coll that
    /// `close_pairs` writes (any order); returns the smallest clearance.
    pub fn update(
        &mut self,
        robots: &[PointMass],
        clearances: impl Iterator<Item = f64>,
        domain: Option<&Domain>,
        close_pairs: impl FnOnce(&mut Vec<(u32, u32)>),
    ) -> f64 {
        let mut min_clearance = f64::INFINITY;
        for ((f, r), clearance) in self.flags.iter_mut().zip(robots).zip(clearances) {
            let before = *f;
            let mut now = 0;
            min_clearance = min_clearance.min(clearance);
            if clearance < 0.0 {
                now |= flags::OBSTACLE_CONTACT;
            }
            if r.pos.z <= 0.0 {
                now |= flags::GROUND_CONTACT;
            }
            if domain.is_some_and(|d| !d.contains([r.pos.x, r.pos.y, r.pos.z])) {
                now |= flags::OUTSIDE_SITE;
            }
            let rising = now & !before;
            self.counts.robot_obstacle += u64::from(rising & flags::OBSTACLE_CONTACT != 0);
            self.counts.robot_ground += u64::from(rising & flags::GROUND_CONTACT != 0);
            *f = now;
        }
        self.next.clear();
        close_pairs(&mut self.next);
        self.next.sort_unstable();
        // Pairs in `next` but not in the previous tick's sorted list are new contacts.
        let mut old = self.pairs.iter().peekable();
        for p in &self.next {
            while old.peek().is_some_and(|o| *o < p) {
                old.next();
            }
            if old.peek() != Some(&p) {
                self.counts.robot_robot += 1;
            }
            self.flags[p.0 as usize] |= flags::ROBOT_CONTACT;
            self.flags[p.1 as usize] |= flags::ROBOT_CONTACT;
        }
        std::mem::swap(&mut self.pairs, &mut self.next);
        min_clearance
    }
}

/// Appends the pairs i < j of robots whose centres are closer than `r_coll`, visiting only
/// the candidates the grid (built over the same robots) offers.
pub fn pairs_grid(
    robots: &[PointMass],
    grid: &NeighbourGrid,
    r_coll: f64,
    out: &mut Vec<(u32, u32)>,
) {
    grid.pairs_within(r_coll, |i, j| {
        if (robots[i].pos - robots[j].pos).norm() < r_coll {
            out.push((i as u32, j as u32));
        }
    });
}

/// Appends the pairs i < j of robots whose centres are closer than `r_coll`, checking every
/// pair (the O(N²) reference).
pub fn pairs_brute(robots: &[PointMass], r_coll: f64, out: &mut Vec<(u32, u32)>) {
    for i in 0..robots.len() {
        for j in (i + 1)..robots.len() {
            if (robots[i].pos - robots[j].pos).norm() < r_coll {
                out.push((i as u32, j as u32));
            }
        }
    }
}
