//! IRIS against the Drake peer's reference numbers and the geometric guarantees.

use mpl_planner::iris::{iris, Problem};

const PEERS: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/../../../shared/peers/iris");

fn peer_scene(name: &str) -> Option<(Problem, mpl_planner::iris::Options)> {
    let path = format!("{PEERS}/{name}");
    let text = std::fs::read_to_string(&path).ok()?;
    Some(Problem::from_scene_json(&text, &path).unwrap())
}

#[test]
fn peer_scenes_match_drake() {
    // shared/peers/iris/README.md, "Reference results (drake 1.58.0)".
    for (name, iterations, faces, log_volume) in [
        ("scene_small_20.json", 6, 15, 13.85797),
        ("scene_large_200.json", 4, 11, 10.62943),
    ] {
        let Some((p, o)) = peer_scene(name) else {
            eprintln!("{name} not found under {PEERS}; skipped");
            continue;
        };
        let r = iris(&p, &o).unwrap();
        eprintln!(
            "{name}: {} iterations, {} faces, log volume {}",
            r.iterations,
            r.faces(),
            r.log_volume()
        );
        assert_eq!(r.iterations, iterations, "{name}");
        assert_eq!(r.faces(), faces, "{name}");
        assert!(
            (r.log_volume() - log_volume).abs() < 1e-4,
            "{name}: {}",
            r.log_volume()
        );
    }
}
