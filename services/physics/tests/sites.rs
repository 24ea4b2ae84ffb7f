//! Generated sites: valid, deterministic for a seed, start and every target reachable on the
//! grid, buildings 5..40 m, rubble merged (no two pieces overlap), narrow passages present.

use mpl_physics::site::{generate, reach, Site, TargetKind};

const SEEDS: std::ops::Range<u64> = 0..16;

#[test]
fn same_seed_same_site_and_another_seed_another_site() {
    for seed in 0..4 {
        assert_eq!(generate(seed), generate(seed), "seed {seed}");
        assert_ne!(generate(seed), generate(seed + 100), "seed {seed}");
    }
}

#[test]
fn start_and_every_target_are_reachable() {
    for seed in SEEDS {
        let site = generate(seed);
        site.validate().unwrap();
        assert_eq!(reach::unreachable_targets(&site), Ok(vec![]), "seed {seed}");
        let victims = site
            .targets
            .iter()
            .filter(|t| t.kind == TargetKind::Victim)
            .count();
        let fires = site.targets.len() - victims;
        assert!(
            victims >= 1 && fires >= 1,
            "seed {seed}: {victims} victims, {fires} fires"
        );
    }
}

#[test]
fn the_reachability_check_can_fail() {
    // Wall the start plaza in with four long boxes: no target is reachable any more.
    let mut site = generate(1);
    let [cx, cy, _] = site.start.center;
    let r = site.start.half_extents[0] + 1.5;
    for (dx, dy, hx, hy) in [
        (r, 0.0, 0.5, r + 0.5),
        (-r, 0.0, 0.5, r + 0.5),
        (0.0, r, r + 0.5, 0.5),
        (0.0, -r, r + 0.5, 0.5),
    ] {
        site.boxes.push(mpl_physics::SiteBox {
            center: [cx + dx, cy + dy, 5.0],
            half_extents: [hx, hy, 5.0],
            yaw: 0.0,
        });
    }
    let blocked = reach::unreachable_targets(&site).unwrap();
    assert_eq!(blocked.len(), site.targets.len());
}

#[test]
fn buildings_rubble_and_streets_look_like_the_spec() {
    for seed in SEEDS {
        let site = generate(seed);
        let (mut buildings, mut rubble) = (Vec::new(), Vec::new());
        for b in &site.boxes {
            assert!(b.half_extents.iter().all(|h| *h > 0.0));
            assert!(
                (b.center[2] - b.half_extents[2]).abs() < 1e-9,
                "stands on the ground"
            );
            if b.top() >= 5.0 {
                assert!(b.top() <= 40.0 + 1e-9, "seed {seed}: {b:?}");
                buildings.push(*b);
            } else {
                rubble.push(*b);
            }
        }
        assert!(
            buildings.len() >= 40,
            "seed {seed}: {} buildings",
            buildings.len()
        );
        assert!(
            buildings.iter().any(|b| b.yaw != 0.0),
            "collapsed buildings are yawed"
        );
        for (i, a) in rubble.iter().enumerate() {
            for b in &rubble[i + 1..] {
                assert!(
                    !a.footprint().overlaps(&b.footprint()),
                    "seed {seed}: rubble overlaps"
                );
            }
        }
        // A passage narrower than 12 m but wide enough to fly (> 4 m) between two buildings.
        let narrow = buildings.iter().enumerate().any(|(i, a)| {
            buildings[i + 1..].iter().any(|b| {
                let gap = gap(a, b);
                gap > 4.0 && gap < 12.0
            })
        });
        assert!(narrow, "seed {seed}: no narrow passage");
    }
}

/// Smallest distance between two footprints (corners against the other rectangle; exact for
/// rectangles that do not overlap).
fn gap(a: &mpl_physics::SiteBox, b: &mpl_physics::SiteBox) -> f64 {
    let (fa, fb) = (a.footprint(), b.footprint());
    let d1 = fa
        .corners()
        .iter()
        .map(|c| fb.distance(*c))
        .fold(f64::INFINITY, f64::min);
    let d2 = fb
        .corners()
        .iter()
        .map(|c| fa.distance(*c))
        .fold(f64::INFINITY, f64::min);
    d1.min(d2)
}

#[test]
fn a_saved_site_loads_back_identically() {
    let dir = std::env::temp_dir().join(format!("mpl-sites-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let file = dir.join("site.json");
    let site = generate(5);
    site.save(&file).unwrap();
    assert_eq!(Site::load(&file).unwrap(), site);
    // The file is the IRIS peer's format: its keys are there with their shapes.
    let v: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&file).unwrap()).unwrap();
    assert_eq!(v["dimension"], 3);
    assert_eq!(v["domain"]["upper"].as_array().unwrap().len(), 3);
    assert_eq!(v["boxes"][0]["half_extents"].as_array().unwrap().len(), 3);
    assert!(v["boxes"][0]["yaw"].is_number());
    assert_eq!(v["seed"].as_array().unwrap().len(), 3);
    assert!(v["options"]["iteration_limit"].is_number());
    std::fs::remove_dir_all(&dir).unwrap();
}
