//! The scene-file parser, fuzzed from a generated site's own JSON: values swapped for values
//! of any kind, keys dropped or added, the text cut or garbled. Whatever the text, parsing
//! returns; an error names the file; a scene it accepts is a valid site that writes back to
//! the same site.

use std::path::Path;

use mpl_physics::site::{generate, reach, SceneError, Site};
use proptest::prelude::*;
use serde_json::Value;

/// Mutated scene files tried per run.
const CASES: u32 = 1500;

/// A JSON value of any kind, out-of-range numbers and wrong types included.
fn json_value() -> impl Strategy<Value = Value> {
    prop_oneof![
        (-1e6..1e6f64).prop_map(|v| serde_json::json!(v)),
        any::<i64>().prop_map(|v| serde_json::json!(v)),
        prop::sample::select(vec![0.0, -0.0, 1e-300, -1.0, 1e300, f64::MAX, 4001.0, 1e9])
            .prop_map(|v| serde_json::json!(v)),
        Just(Value::Null),
        any::<bool>().prop_map(Value::Bool),
        "[a-z]{0,8}".prop_map(Value::String),
        prop::collection::vec(-500.0..500.0f64, 0..5).prop_map(|v| serde_json::json!(v)),
        Just(serde_json::json!({"pos": [1, 2, 3], "kind": "earthquake"})),
    ]
}

/// What one mutation does.
#[derive(Debug, Clone)]
enum Mutation {
    /// Replace the value at the picked node.
    Value(Value),
    /// Remove the picked node from its object or array.
    Remove,
    /// Add an unknown key to the picked object.
    Unknown(String),
}

fn mutation() -> impl Strategy<Value = (prop::sample::Index, Mutation)> {
    let m = prop_oneof![
        6 => json_value().prop_map(Mutation::Value),
        2 => Just(Mutation::Remove),
        1 => "[a-z_]{1,8}".prop_map(Mutation::Unknown),
    ];
    (any::<prop::sample::Index>(), m)
}

/// Every node of `v` as a path of object keys and array indexes.
fn paths(v: &Value, here: &mut Vec<Step>, out: &mut Vec<Vec<Step>>) {
    out.push(here.clone());
    match v {
        Value::Object(m) => {
            for (k, c) in m {
                here.push(Step::Key(k.clone()));
                paths(c, here, out);
                here.pop();
            }
        }
        Value::Array(a) => {
            for (i, c) in a.iter().enumerate() {
                here.push(Step::Index(i));
                paths(c, here, out);
                here.pop();
            }
        }
        _ => {}
    }
}

#[derive(Debug, Clone)]
enum Step {
    Key(String),
    Index(usize),
}

fn node<'a>(v: &'a mut Value, path: &[Step]) -> Option<&'a mut Value> {
    path.iter().try_fold(v, |v, s| match s {
        Step::Key(k) => v.get_mut(k.as_str()),
        Step::Index(i) => v.get_mut(*i),
    })
}

fn mutate(mut doc: Value, edits: &[(prop::sample::Index, Mutation)]) -> Value {
    for (at, m) in edits {
        let mut all = Vec::new();
        paths(&doc, &mut Vec::new(), &mut all);
        let path = &all[at.index(all.len())];
        match m {
            Mutation::Value(v) => {
                if let Some(n) = node(&mut doc, path) {
                    *n = v.clone();
                }
            }
            Mutation::Remove => {
                let Some((last, parent)) = path.split_last() else {
                    continue;
                };
                match (node(&mut doc, parent), last) {
                    (Some(Value::Object(o)), Step::Key(k)) => {
                        o.remove(k);
                    }
                    (Some(Value::Array(a)), Step::Index(i)) if *i < a.len() => {
                        a.remove(*i);
                    }
                    _ => {}
                }
            }
            Mutation::Unknown(k) => {
                if let Some(Value::Object(o)) = node(&mut doc, path) {
                    o.insert(format!("x_{k}"), Value::Null);
                }
            }
        }
    }
    doc
}

/// Parses `text`; checks the contract whatever the outcome.
fn check(text: &str) -> Result<(), TestCaseError> {
    let file = Path::new("fuzzed/scene.json");
    match Site::from_json(file, text) {
        Ok(site) => {
            prop_assert!(site.validate().is_ok(), "accepted an invalid site");
            let again = Site::from_json(file, &site.to_json());
            prop_assert!(again.is_ok(), "its own JSON is refused: {:?}", again.err());
            prop_assert_eq!(again.unwrap().to_json(), site.to_json());
            // What an accepted domain implies stays bounded: the reachability grid is built.
            let _ = reach::unreachable_targets(&site);
        }
        Err(e) => {
            let msg = e.to_string();
            prop_assert!(msg.starts_with("fuzzed/scene.json"), "{msg}");
        }
    }
    Ok(())
}

proptest! {
    #![proptest_config(ProptestConfig { cases: CASES, failure_persistence: None, ..ProptestConfig::default() })]

    #[test]
    fn mutated_scene_files_parse_to_valid_sites_or_fail_naming_the_file(
        seed in 0u64..4,
        edits in prop::collection::vec(mutation(), 1..6),
    ) {
        let doc: Value = serde_json::from_str(&generate(seed).to_json()).unwrap();
        check(&serde_json::to_string(&mutate(doc, &edits)).unwrap())?;
    }

    #[test]
    fn cut_or_garbled_scene_text_fails_naming_the_file(
        cut in any::<prop::sample::Index>(),
        garbage in "\\PC{0,12}",
    ) {
        let text = generate(0).to_json();
        let at = cut.index(text.len());
        let at = (0..=at).rev().find(|&i| text.is_char_boundary(i)).unwrap_or(0);
        check(&format!("{}{garbage}", &text[..at]))?;
    }

    #[test]
    fn arbitrary_bytes_on_disk_give_a_typed_error_naming_the_file(
        bytes in prop::collection::vec(any::<u8>(), 0..2048),
        keep in any::<prop::sample::Index>(),
    ) {
        let good = generate(1).to_json();
        let mut data = good.as_bytes()[..keep.index(good.len() + 1)].to_vec();
        data.extend(&bytes);
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("scene.json");
        std::fs::write(&path, &data).unwrap();
        match Site::load(&path) {
            Ok(site) => prop_assert!(site.validate().is_ok()),
            Err(e) => {
                let typed = matches!(
                    e,
                    SceneError::Io { .. } | SceneError::Json { .. } | SceneError::Invalid { .. }
                );
                prop_assert!(typed);
                prop_assert!(e.to_string().starts_with(&*path.to_string_lossy()), "{e}");
            }
        }
    }
}
