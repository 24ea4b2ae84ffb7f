//! The schema's self-description is complete, padding-free and mirrored exactly in Python.

use std::collections::BTreeMap;
use std::process::Command;

use mpl_schema::{all_types, python, schema_hash};

#[test]
fn every_struct_is_fully_described_without_implicit_padding() {
    for t in all_types() {
        let mut end = 0;
        for f in &t.fields {
            assert_eq!(
                f.offset, end,
                "{}.{} starts at {} but the previous field ends at {end}",
                t.name, f.name, f.offset
            );
            end = f.offset + f.size;
        }
        assert_eq!(
            end, t.size,
            "{}: fields cover {end} of {} bytes (missing field or tail padding)",
            t.name, t.size
        );
    }
}

#[test]
fn schema_hash_is_stable_hex() {
    let h = schema_hash();
    assert_eq!(h.len(), 16);
    assert!(h.chars().all(|c| c.is_ascii_hexdigit()));
    assert_eq!(h, schema_hash());
}

/// Runs the generated ctypes module in CPython and compares every size, alignment and field
/// offset with Rust's.
#[test]
fn python_mirror_matches_rust_layout() {
    let dir = std::env::temp_dir().join(format!("mpl-schema-test-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    std::fs::write(dir.join("mpl_schema.py"), python::mirror()).unwrap();
    let script = r#"
import ctypes, json, sys
sys.path.insert(0, sys.argv[1])
import mpl_schema as s
out = {}
for t in s.TYPES:
    out[t.__name__] = {
        "size": ctypes.sizeof(t),
        "align": ctypes.alignment(t),
        "type_name": t.type_name(),
        "fields": {name: getattr(t, name).offset for name, _ in t._fields_},
    }
print(json.dumps({"hash": s.SCHEMA_HASH, "types": out}))
"#;
    let output = Command::new("python3")
        .arg("-c")
        .arg(script)
        .arg(&dir)
        .output()
        .expect("python3 must be installed");
    std::fs::remove_dir_all(&dir).ok();
    assert!(
        output.status.success(),
        "python failed: {}",
        String::from_utf8_lossy(&output.stderr)
    );
    let got: serde_json::Value = serde_json::from_slice(&output.stdout).unwrap();
    assert_eq!(got["hash"], schema_hash());
    let types = got["types"].as_object().unwrap();
    assert_eq!(types.len(), all_types().len());
    for t in all_types() {
        let py = &types[t.name];
        assert_eq!(py["size"], t.size, "{} size", t.name);
        assert_eq!(py["align"], t.align, "{} alignment", t.name);
        assert_eq!(py["type_name"], t.type_name, "{} type name", t.name);
        let offsets: BTreeMap<String, usize> =
            serde_json::from_value(py["fields"].clone()).unwrap();
        assert_eq!(offsets.len(), t.fields.len(), "{} field count", t.name);
        for f in &t.fields {
            assert_eq!(offsets[f.name], f.offset, "{}.{} offset", t.name, f.name);
        }
    }
}

/// The mirror shipped with the logger is the one this schema generates.
#[test]
fn shipped_python_mirror_is_up_to_date() {
    let path = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../services/logger/mpl_schema.py"
    );
    let shipped = std::fs::read_to_string(path).expect("services/logger/mpl_schema.py exists");
    assert!(shipped == python::mirror(), "services/logger/mpl_schema.py is stale: run `mpl schema python --out services/logger/mpl_schema.py`");
}

/// The count fields of the layout: each on an array, naming a `u32` field of its own struct
/// that comes before it, and every array that is used only in part has one.
#[test]
fn every_partly_used_array_names_the_field_that_counts_it() {
    let mut counted = Vec::new();
    for t in all_types() {
        for (i, f) in t.fields.iter().enumerate() {
            let Some(c) = f.count else { continue };
            assert!(
                matches!(f.ty, mpl_schema::Ty::Array(..)),
                "{}.{}: a count on a field that is not an array",
                t.name,
                f.name
            );
            let counter = t.fields[..i].iter().find(|g| g.name == c);
            assert_eq!(
                counter.map(|g| &g.ty),
                Some(&mpl_schema::Ty::U32),
                "{}.{}: its count {c} is not a u32 field before it",
                t.name,
                f.name
            );
            counted.push(format!("{}.{}[{c}]", t.name, f.name));
        }
    }
    assert_eq!(
        counted,
        [
            "Scene.obstacles[n_obstacles]",
            "Scene.targets[n_targets]",
            "State.robots[n_robots]",
            "Plan.waypoints[n_waypoints]",
            "Plan.speed_limit[n_waypoints]",
            "Plan.region_a[n_faces]",
            "Plan.region_b[n_faces]",
            "Command.v_desired[n_robots]",
        ]
    );
}
