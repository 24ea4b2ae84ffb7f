//! Clusters of the order parameters (spec/flocking.md section 6): the connected components of
//! the graph joining agents closer than r_cl, found without visiting every pair. Agents sharing
//! a cubic cell of side r_cl / 2 are always joined (the cell's diagonal is 0.87 r_cl); two
//! cells at most two cells apart are only searched for a joining pair while their agents still
//! lie in different components.

use std::collections::BTreeMap;

use nalgebra::Vector3;

/// The root of every agent's cluster: the lowest index of its component, so equal to what a
/// union-find over all pairs with d_ij < `r_cl` gives, in any order.
pub fn roots(pos: &[Vector3<f64>], r_cl: f64) -> Vec<usize> {
    let n = pos.len();
    let mut parent: Vec<usize> = (0..n).collect();
    if r_cl.is_nan() || r_cl <= 0.0 {
        return parent;
    }
    let side = r_cl / 2.0;
    let mut cells: BTreeMap<[i64; 3], Vec<usize>> = BTreeMap::new();
    for (i, p) in pos.iter().enumerate() {
        let key = [0, 1, 2].map(|k| (p[k] / side).floor() as i64);
        cells.entry(key).or_default().push(i);
    }
    // Inside a cell every pair is closer than r_cl.
    for members in cells.values() {
        for &j in &members[1..] {
            union(&mut parent, members[0], j);
        }
    }
    // A pair closer than r_cl lies in cells at most two apart on every axis.
    let keys: Vec<[i64; 3]> = cells.keys().copied().collect();
    for (ai, a) in keys.iter().enumerate() {
        for b in &keys[ai + 1..] {
            if (0..3).any(|k| (a[k] - b[k]).abs() > 2) {
                continue;
            }
            let (ma, mb) = (&cells[a], &cells[b]);
            'search: for &i in ma {
                for &j in mb {
                    if find(&mut parent, ma[0]) == find(&mut parent, mb[0]) {
                        break 'search;
                    }
                    if (pos[i] - pos[j]).norm() < r_cl {
                        union(&mut parent, i, j);
                        break 'search;
                    }
                }
            }
        }
    }
    (0..n).map(|i| find(&mut parent, i)).collect()
}

fn union(parent: &mut [usize], i: usize, j: usize) {
    let (a, b) = (find(parent, i), find(parent, j));
    parent[a.max(b)] = a.min(b);
}

fn find(parent: &mut [usize], mut i: usize) -> usize {
    while parent[i] != i {
        parent[i] = parent[parent[i]];
        i = parent[i];
    }
    i
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};

    /// Every pair joined with a union-find: the oracle.
    fn all_pairs(pos: &[Vector3<f64>], r_cl: f64) -> Vec<usize> {
        let n = pos.len();
        let mut parent: Vec<usize> = (0..n).collect();
        for i in 0..n {
            for j in (i + 1)..n {
                if (pos[i] - pos[j]).norm() < r_cl {
                    union(&mut parent, i, j);
                }
            }
        }
        (0..n).map(|i| find(&mut parent, i)).collect()
    }

    #[test]
    fn clusters_equal_those_of_every_pair() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(5);
        for (n, r_cl) in [
            (1usize, 5.0),
            (30, 4.0),
            (200, 9.0),
            (400, 25.0),
            (300, 92.0),
        ] {
            // Blobs: a few dense groups and stragglers, so components merge and stay apart.
            let centres: Vec<Vector3<f64>> = (0..5)
                .map(|_| {
                    Vector3::new(
                        rng.random_range(0.0..300.0),
                        rng.random_range(0.0..300.0),
                        rng.random_range(0.0..30.0),
                    )
                })
                .collect();
            let pos: Vec<Vector3<f64>> = (0..n)
                .map(|i| {
                    let c = centres[i % 5];
                    c + Vector3::new(
                        rng.random_range(-30.0..30.0),
                        rng.random_range(-30.0..30.0),
                        rng.random_range(-5.0..5.0),
                    )
                })
                .collect();
            assert_eq!(
                roots(&pos, r_cl),
                all_pairs(&pos, r_cl),
                "n {n} r_cl {r_cl}"
            );
        }
    }

    #[test]
    fn a_chain_of_near_agents_is_one_cluster_and_a_gap_splits_it() {
        let mut pos: Vec<Vector3<f64>> = (0..10)
            .map(|i| Vector3::new(i as f64 * 0.9, 0.0, 5.0))
            .collect();
        assert!(roots(&pos, 1.0).iter().all(|&r| r == 0));
        pos[5].x += 0.2;
        let r = roots(&pos, 1.0);
        assert_eq!(r, all_pairs(&pos, 1.0));
        // 1.1 m from agent 4, 0.7 m from agent 6: two clusters, rooted at 0 and 5.
        assert_eq!(r, [0, 0, 0, 0, 0, 5, 5, 5, 5, 5]);
    }
}
