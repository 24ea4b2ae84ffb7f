//! `mpl iris`: the peer scenes give Drake's iterations and faces, the region dump is complete
//! and written atomically, malformed files exit 2 with a message that names the problem.

mod common;

use std::path::{Path, PathBuf};

use common::*;

fn peer_scene(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../../shared/peers/iris")
        .join(name)
}

fn iris(args: &[&str]) -> std::process::Output {
    mpl().arg("iris").args(args).output().unwrap()
}

#[test]
fn peer_scenes_print_drakes_iterations_and_faces() {
    // shared/peers/iris/README.md, reference results of drake 1.58.0.
    for (name, iterations, faces, log_volume) in [
        ("scene_small_20.json", 6, 15, 13.85797),
        ("scene_large_200.json", 4, 11, 10.62943),
    ] {
        let scene = peer_scene(name);
        if !scene.exists() {
            eprintln!("{} missing; skipped", scene.display());
            continue;
        }
        let out = iris(&[scene.to_str().unwrap(), "--repeat", "3"]);
        assert_exit(&out, 0);
        let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
        assert_eq!(v["iterations"], iterations, "{name}: {v}");
        assert_eq!(v["faces"], faces, "{name}: {v}");
        assert!(
            (v["log_volume"].as_f64().unwrap() - log_volume).abs() < 1e-4,
            "{v}"
        );
        assert!(v["seconds"].as_f64().unwrap() > 0.0);
    }
}

#[test]
fn the_region_dump_holds_the_polytope_the_ellipsoid_and_the_seed() {
    let scene = peer_scene("scene_small_20.json");
    if !scene.exists() {
        return;
    }
    let dir = temp_dir("iris-dump");
    let file = dir.join("region.json");
    let out = iris(&[
        scene.to_str().unwrap(),
        "--dump-region",
        file.to_str().unwrap(),
        "--iteration-limit",
        "2",
    ]);
    assert_exit(&out, 0);
    let line: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(line["iterations"], 2);
    let d = json(&file);
    let faces = line["faces"].as_u64().unwrap() as usize;
    assert_eq!(d["A"].as_array().unwrap().len(), faces);
    assert_eq!(d["b"].as_array().unwrap().len(), faces);
    assert_eq!(d["C"].as_array().unwrap().len(), 3);
    assert_eq!(d["ellipsoid_A"].as_array().unwrap().len(), 3);
    assert_eq!(d["d"], d["ellipsoid_center"]);
    assert_eq!(d["seed"].as_array().unwrap().len(), 3);
    let names: Vec<_> = std::fs::read_dir(&dir)
        .unwrap()
        .map(|e| e.unwrap().file_name())
        .collect();
    assert_eq!(names.len(), 1, "no temporary file is left: {names:?}");
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn malformed_scenes_exit_2_with_the_field() {
    let dir = temp_dir("iris-bad");
    let good = r#"{"domain": {"lower": [0, 0], "upper": [10, 10]},
        "boxes": [{"center": [5, 5], "half_extents": [1, 1]}], "seed": [1, 1]}"#;
    let path = dir.join("good.json");
    std::fs::write(&path, good).unwrap();
    let out = iris(&[path.to_str().unwrap()]);
    assert_exit(&out, 0);
    for (name, text, words) in [
        ("syntax.json", "{\"domain\": [", "line 1"),
        (
            "inside.json",
            &good.replace("[1, 1]}", "[5, 5]}") as &str,
            "seed: [5.0, 5.0] lies inside",
        ),
        (
            "negative.json",
            &good.replace("[1, 1]}]", "[1, -1]}]"),
            "boxes[0].half_extents[1]",
        ),
        (
            "dimension.json",
            &good.replace("[5, 5]", "[5, 5, 5]"),
            "boxes[0].center",
        ),
    ] {
        let path = dir.join(name);
        std::fs::write(&path, text).unwrap();
        let out = iris(&[path.to_str().unwrap()]);
        assert_exit(&out, 2);
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(err.contains(name) && err.contains(words), "{name}: {err}");
        assert!(!err.contains("panicked"), "{err}");
    }
    let out = iris(&[dir.join("missing.json").to_str().unwrap()]);
    assert_exit(&out, 2);
    assert!(String::from_utf8_lossy(&out.stderr).contains("missing.json"));
    let _ = std::fs::remove_dir_all(&dir);
}

/// A 10 m x 10 m 2-D scene with one box, written to `dir/good.json`.
fn small_scene(dir: &Path) -> PathBuf {
    let path = dir.join("good.json");
    std::fs::write(
        &path,
        r#"{"domain": {"lower": [0, 0], "upper": [10, 10]},
        "boxes": [{"center": [5, 5], "half_extents": [1, 1]}], "seed": [1, 1]}"#,
    )
    .unwrap();
    path
}

#[test]
fn bad_thresholds_and_limits_on_the_command_line_exit_2_naming_the_flag() {
    let dir = temp_dir("iris-flags");
    let path = small_scene(&dir);
    let scene = path.to_str().unwrap();
    for (flag, value, words) in [
        ("--relative-threshold", "-1", "finite number >= 0"),
        ("--relative-threshold", "NaN", "finite number >= 0"),
        ("--absolute-threshold", "inf", "finite number >= 0"),
        ("--iteration-limit", "0", "allowed 1..=10000"),
        ("--repeat", "1000000000", "allowed 1..=1000"),
    ] {
        let out = iris(&[scene, &format!("{flag}={value}")]);
        assert_exit(&out, 2);
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(
            err.contains(flag) && err.contains(words),
            "{flag}={value}: {err}"
        );
    }
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn a_dump_that_cannot_be_written_leaves_no_temporary_file() {
    let dir = temp_dir("iris-dump-fail");
    let path = small_scene(&dir);
    // The dump's path is a folder: the rename onto it fails.
    let target = dir.join("region.json");
    std::fs::create_dir(&target).unwrap();
    let out = iris(&[
        path.to_str().unwrap(),
        "--dump-region",
        target.to_str().unwrap(),
    ]);
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("region.json"), "{err}");
    let mut names: Vec<String> = std::fs::read_dir(&dir)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    names.sort();
    assert_eq!(names, ["good.json", "region.json"]);
    let _ = std::fs::remove_dir_all(&dir);
}
