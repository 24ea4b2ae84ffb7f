//! Order parameters (spec/flocking.md section 6): evaluated on true states every metric step
//! and time-averaged over the steady part t ≥ t_0.

use std::collections::BTreeSet;

use nalgebra::Vector3;
use serde::Serialize;

use crate::airspace::Airspace;
use crate::braking_curve::stopping_distance;
use crate::cluster;
use crate::grid::NeighbourGrid;
use crate::law::Params;
use crate::mapping::Setpoints;
use crate::preference::{HumanPreference, RANGES};

/// Settings of the evaluation.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct OrderConfig {
    /// Start of the steady state t_0, s.
    pub t0: f64,
    /// Collision distance r_coll between robot centres, m.
    pub r_coll: f64,
    /// Centre-to-surface distance of the nearest robot below which a sample counts as near an
    /// obstacle for the safety compliance, m (9 m, the distance of the oracle's near_obs,
    /// which physics measures from the team's centroid).
    pub near_obstacle: f64,
}

impl Default for OrderConfig {
    fn default() -> Self {
        Self {
            t0: 10.0,
            r_coll: 1.0,
            near_obstacle: 9.0,
        }
    }
}

/// The time averages and extremes of a run (JSON block `order` of the flocking report).
#[derive(Debug, Clone, Default, PartialEq, Serialize)]
pub struct OrderReport {
    /// Metric steps averaged (t_0 ≤ t ≤ mission time).
    pub samples: u64,
    /// φ_vel: mean speed, m/s.
    pub speed: f64,
    /// φ_vel / h_v.
    pub speed_ratio: f64,
    /// φ_corr, per-agent variant (mean over agents in non-singleton clusters).
    pub velocity_correlation: f64,
    /// φ_coll: fraction of pairs closer than r_coll.
    pub collision_ratio: f64,
    /// Pairs entering the collision zone (whole run, from the first sample).
    pub collision_events: u64,
    /// φ_wall: mean distance outside the site walls, m.
    pub wall_violation: f64,
    /// φ_obs: mean penetration of the vehicle body into obstacles, max(0, r_body − c_i), m.
    pub obstacle_violation: f64,
    /// φ_safe: fraction of robot-samples whose body clearance c_i − r_body is below h_s.
    pub safety_violation: f64,
    /// N_disc: mean number of robots alone in their cluster.
    pub disconnected: f64,
    /// N_min: mean smallest non-singleton cluster size (samples with one).
    pub cluster_min: f64,
    /// N_max: mean largest cluster size.
    pub cluster_max: f64,
    /// Mean number of clusters.
    pub clusters: f64,
    /// e_in: mean |nn_i − h_in|, m.
    pub spacing_error: f64,
    /// e_z: mean |z_i − z_t|, m.
    pub height_error: f64,
    /// Fraction of robot-samples with |v_i| ≤ 1.05 h_v.
    pub speed_compliance: f64,
    /// Preference compliance |R − H| (normalised, spec/mpl.md section 1) per behaviour,
    /// averaged: inner distance, height, speed; safety (the smallest body clearance, as
    /// physics' R[3]) over samples near an obstacle.
    pub compliance: [f64; 4],
    /// Samples near an obstacle (safety compliance).
    pub near_obstacle_samples: u64,
    /// Smallest pair distance over the run, m (whole run).
    pub min_pair_distance: f64,
    /// Smallest clearance c_i (robot centre to obstacle surface) over the run, m (whole run;
    /// infinite: none; below r_body is contact).
    pub min_clearance: f64,
    /// Simulated time when the last waypoint was reached, s (None: never).
    pub mission_time: Option<f64>,
}

/// Accumulates the order parameters of a run.
#[derive(Debug, Clone)]
pub struct OrderAccumulator {
    cfg: OrderConfig,
    sums: OrderReport,
    near_sum: f64,
    min_count: u64,
    /// Pairs (i < j) closer than r_coll at the last step.
    in_contact: BTreeSet<(usize, usize)>,
}

fn norm(i: usize, x: f64) -> f64 {
    let (lo, hi) = RANGES[i];
    ((x - lo) / (hi - lo)).clamp(0.0, 1.0)
}

impl OrderAccumulator {
    /// An empty accumulator.
    pub fn new(cfg: OrderConfig) -> Self {
        Self {
            cfg,
            sums: OrderReport {
                min_pair_distance: f64::INFINITY,
                min_clearance: f64::INFINITY,
                ..Default::default()
            },
            near_sum: 0.0,
            min_count: 0,
            in_contact: BTreeSet::new(),
        }
    }

    /// Records that the last waypoint was reached at time `t` (first time only).
    pub fn mission_done(&mut self, t: f64) {
        self.sums.mission_time.get_or_insert(t);
    }

    /// Evaluates one metric step at time `t` on true positions and velocities.
    pub fn observe(
        &mut self,
        t: f64,
        pos: &[Vector3<f64>],
        vel: &[Vector3<f64>],
        pref: &HumanPreference,
        site: &Airspace,
        params: &Params,
    ) {
        let n = pos.len();
        if n == 0 {
            return;
        }
        let nf = n as f64;
        let set = Setpoints::of(pref, params);
        // Pairs: collisions, nearest neighbours, cluster graph.
        let r_cl = params.r_c.min(
            set.r0_rep
                + params.alignment.r0_fr
                + stopping_distance(set.v_flock, params.alignment.a_fr, params.alignment.p_fr),
        );
        // Nearest neighbours, contacts and the closest pair: only pairs within a horizontal
        // radius R = max(r_coll, d_0) matter, with d_0 the 3-D distance of some agent to its
        // horizontal nearest neighbour (no closer pair lies further apart horizontally).
        let grid = NeighbourGrid::new(pos, self.cfg.r_coll.max(1.0));
        let span = bounding_span(pos) + 1.0;
        let mut near = Vec::new();
        let mut nn = vec![f64::INFINITY; n];
        let mut d0 = f64::INFINITY;
        for i in 0..n {
            grid.nearest(i, &pos[i], pos, 1, span, &mut near);
            if let Some(m) = near.first() {
                nn[i] = m.distance;
                d0 = d0.min((pos[i] - pos[m.index]).norm());
            }
        }
        let radius = self.cfg.r_coll.max(if d0.is_finite() { d0 } else { 0.0 });
        let mut touching = BTreeSet::new();
        for i in 0..n {
            grid.within(i, &pos[i], pos, radius, &mut near);
            for j in near.iter().map(|m| m.index).filter(|&j| j > i) {
                let d = (pos[i] - pos[j]).norm();
                self.sums.min_pair_distance = self.sums.min_pair_distance.min(d);
                if d < self.cfg.r_coll {
                    touching.insert((i, j));
                }
            }
        }
        self.sums.collision_events += touching.difference(&self.in_contact).count() as u64;
        let colliding = touching.len() as u64;
        self.in_contact = touching;
        let roots = cluster::roots(pos, r_cl);
        let mut size = vec![0usize; n];
        for &r in &roots {
            size[r] += 1;
        }
        let clearance: Vec<f64> = pos.iter().map(|p| site.clearance(p)).collect();
        let min_c = clearance.iter().copied().fold(f64::INFINITY, f64::min);
        self.sums.min_clearance = self.sums.min_clearance.min(min_c);
        // Steady part: from t_0 until the mission is done (hovering at the last waypoint
        // is not cruise).
        if t < self.cfg.t0 || self.sums.mission_time.is_some_and(|m| t > m) {
            return;
        }
        let s = &mut self.sums;
        s.samples += 1;
        let speeds: Vec<f64> = vel.iter().map(|v| v.norm()).collect();
        s.speed += speeds.iter().sum::<f64>() / nf;
        s.collision_ratio += if n > 1 {
            colliding as f64 * 2.0 / (nf * (nf - 1.0))
        } else {
            0.0
        };
        // Velocity correlation inside clusters, per agent: the mean of û_i . û_j over the
        // others j of its cluster (û = 0 for an agent at rest), from the cluster's sum of û.
        let unit: Vec<Vector3<f64>> = vel
            .iter()
            .zip(&speeds)
            .map(|(v, s)| if *s > 0.0 { v / *s } else { Vector3::zeros() })
            .collect();
        let mut unit_sum = vec![Vector3::zeros(); n];
        for i in 0..n {
            unit_sum[roots[i]] += unit[i];
        }
        let (mut corr, mut counted) = (0.0, 0usize);
        for i in 0..n {
            let k = size[roots[i]];
            if k < 2 {
                continue;
            }
            let c = unit[i].dot(&(unit_sum[roots[i]] - unit[i]));
            corr += c / (k - 1) as f64;
            counted += 1;
        }
        if counted > 0 {
            s.velocity_correlation += corr / counted as f64;
        }
        s.wall_violation += pos.iter().map(|p| site.outside(p)).sum::<f64>() / nf;
        s.obstacle_violation += clearance
            .iter()
            .map(|c| (params.r_body - c).max(0.0))
            .sum::<f64>()
            / nf;
        // h_s and physics' R[3] are body clearances: centre distance less r_body.
        s.safety_violation += clearance
            .iter()
            .filter(|c| **c - params.r_body < pref.safety)
            .count() as f64
            / nf;
        let sizes: Vec<usize> = (0..n).filter(|&i| roots[i] == i).map(|i| size[i]).collect();
        s.disconnected += sizes.iter().filter(|k| **k == 1).count() as f64;
        s.cluster_max += *sizes.iter().max().unwrap_or(&0) as f64;
        s.clusters += sizes.len() as f64;
        if let Some(m) = sizes.iter().filter(|k| **k > 1).min() {
            s.cluster_min += *m as f64;
            self.min_count += 1;
        }
        let z_t = set.z_t;
        if n > 1 {
            s.spacing_error += nn.iter().map(|d| (d - pref.inner).abs()).sum::<f64>() / nf;
        }
        s.height_error += pos.iter().map(|p| (p.z - z_t).abs()).sum::<f64>() / nf;
        s.speed_compliance +=
            speeds.iter().filter(|v| **v <= 1.05 * pref.speed).count() as f64 / nf;
        // Behaviour R as physics senses it, against H.
        let h = pref.normalised();
        let r_in = if n > 1 {
            nn.iter().sum::<f64>() / nf
        } else {
            0.0
        };
        let r_z = pos.iter().map(|p| p.z).sum::<f64>() / nf;
        let r_v = vel.iter().map(|v| v.xy().norm()).sum::<f64>() / nf;
        s.compliance[0] += (norm(0, r_in) - h[0]).abs();
        s.compliance[1] += (norm(1, r_z) - h[1]).abs();
        s.compliance[2] += (norm(2, r_v) - h[2]).abs();
        if min_c < self.cfg.near_obstacle {
            self.near_sum += (norm(3, min_c - params.r_body) - h[3]).abs();
            s.near_obstacle_samples += 1;
        }
    }

    /// The averages so far.
    pub fn report(&self, h_v: f64) -> OrderReport {
        let mut r = self.sums.clone();
        let k = r.samples.max(1) as f64;
        for v in [
            &mut r.speed,
            &mut r.velocity_correlation,
            &mut r.collision_ratio,
            &mut r.wall_violation,
            &mut r.obstacle_violation,
            &mut r.safety_violation,
            &mut r.disconnected,
            &mut r.cluster_max,
            &mut r.clusters,
            &mut r.spacing_error,
            &mut r.height_error,
            &mut r.speed_compliance,
        ] {
            *v /= k;
        }
        for c in &mut r.compliance[..3] {
            *c /= k;
        }
        r.compliance[3] = self.near_sum / r.near_obstacle_samples.max(1) as f64;
        r.cluster_min /= self.min_count.max(1) as f64;
        r.speed_ratio = if h_v > 0.0 { r.speed / h_v } else { 0.0 };
        r
    }
}

/// The diagonal of the agents' horizontal bounding box: no two are further apart.
fn bounding_span(pos: &[Vector3<f64>]) -> f64 {
    let (mut lo, mut hi) = (
        Vector3::repeat(f64::INFINITY),
        Vector3::repeat(f64::NEG_INFINITY),
    );
    for p in pos {
        lo = lo.inf(p);
        hi = hi.sup(p);
    }
    (hi.xy() - lo.xy()).norm()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::airspace::ConvexObstacle;

    #[test]
    fn a_line_of_three_and_a_straggler() {
        let pref = HumanPreference {
            inner: 3.0,
            height: 10.0,
            speed: 4.0,
            safety: 1.0,
        };
        let params = Params::default();
        let site = Airspace::new(
            &[ConvexObstacle::cuboid(
                [0.0, -5.0, 10.0],
                [100.0, 1.0, 10.0],
                0.0,
            )],
            Some([-50.0, -50.0, 50.0, 500.0]),
        )
        .unwrap();
        let pos = vec![
            Vector3::new(0.0, 0.0, 10.0),
            Vector3::new(3.0, 0.0, 10.0),
            Vector3::new(6.0, 0.0, 12.0),
            Vector3::new(0.0, 400.0, 10.0),
        ];
        let vel = vec![
            Vector3::new(4.0, 0.0, 0.0),
            Vector3::new(4.0, 0.0, 0.0),
            Vector3::new(0.0, 4.0, 0.0),
            Vector3::new(2.0, 0.0, 0.0),
        ];
        let mut acc = OrderAccumulator::new(OrderConfig::default());
        acc.observe(5.0, &pos, &vel, &pref, &site, &params);
        assert_eq!(acc.report(4.0).samples, 0, "before t_0 only extremes");
        acc.observe(10.0, &pos, &vel, &pref, &site, &params);
        let r = acc.report(4.0);
        assert_eq!(r.samples, 1);
        assert!((r.speed - 3.5).abs() < 1e-12 && (r.speed_ratio - 0.875).abs() < 1e-12);
        assert_eq!((r.clusters, r.cluster_max, r.cluster_min), (2.0, 3.0, 3.0));
        assert_eq!(r.disconnected, 1.0);
        // Agents 0, 1 correlate 1 with each other and 0 with 2: (0.5 + 0.5 + 0) / 3.
        assert!((r.velocity_correlation - 1.0 / 3.0).abs() < 1e-12);
        assert_eq!(r.collision_ratio, 0.0);
        assert!((r.height_error - 0.5).abs() < 1e-12);
        // Clearance 4 m for the three, 404 m for the straggler: none closer than h_s.
        assert_eq!(r.safety_violation, 0.0);
        assert!((r.min_clearance - 4.0).abs() < 1e-9);
        assert!((r.min_pair_distance - 3.0).abs() < 1e-12);
        assert!((r.wall_violation).abs() < 1e-12);
        assert!((r.speed_compliance - 1.0).abs() < 1e-12);
        // nn = 3, 3, 3, 400 (horizontal): e_in = 397 / 4.
        assert!((r.spacing_error - 397.0 / 4.0).abs() < 1e-9);
        assert_eq!(r.near_obstacle_samples, 1);
        // Safety is judged on the body clearance, 4 − r_body = 3.5 m, as physics' R[3]:
        // h_s = 3.2 m is kept, h_s = 3.7 m is violated by the three near the building.
        for (safety, violation) in [(3.2, 0.0), (3.7, 0.75)] {
            let pref = HumanPreference { safety, ..pref };
            let mut acc = OrderAccumulator::new(OrderConfig::default());
            acc.observe(10.0, &pos, &vel, &pref, &site, &params);
            let r = acc.report(4.0);
            assert!(
                (r.safety_violation - violation).abs() < 1e-12,
                "h_s {safety}"
            );
        }
    }

    #[test]
    fn safety_compliance_reads_the_body_clearance_as_physics_does() {
        let params = Params::default();
        // One robot 2 m from the +y face (y = 0) of a long building: body clearance 1.5 m.
        let site = Airspace::new(
            &[ConvexObstacle::cuboid(
                [0.0, -5.0, 10.0],
                [100.0, 5.0, 10.0],
                0.0,
            )],
            None,
        )
        .unwrap();
        let pos = vec![Vector3::new(0.0, 2.0, 5.0)];
        let vel = vec![Vector3::new(1.0, 0.0, 0.0)];
        for (safety, error) in [(1.5, 0.0), (2.1, 0.2)] {
            let pref = HumanPreference {
                safety,
                ..HumanPreference::default()
            };
            let mut acc = OrderAccumulator::new(OrderConfig::default());
            acc.observe(10.0, &pos, &vel, &pref, &site, &params);
            let r = acc.report(4.0);
            assert!(
                (r.compliance[3] - error).abs() < 1e-9,
                "h_s {safety}: {r:?}"
            );
            assert_eq!(r.safety_violation, if error > 0.0 { 1.0 } else { 0.0 });
        }
    }

    #[test]
    fn collision_events_count_entries() {
        let pref = HumanPreference::default();
        let params = Params::default();
        let mut acc = OrderAccumulator::new(OrderConfig::default());
        let v = vec![Vector3::zeros(); 2];
        for gap in [2.0, 0.5, 0.4, 2.0, 0.5] {
            let p = vec![Vector3::zeros(), Vector3::new(gap, 0.0, 0.0)];
            acc.observe(20.0, &p, &v, &pref, &Airspace::open(), &params);
        }
        let r = acc.report(5.5);
        assert_eq!(r.collision_events, 2);
        assert!((r.collision_ratio - 0.6).abs() < 1e-12);
        assert!((r.min_pair_distance - 0.4).abs() < 1e-12);
    }
}
