//! The launch-file parser and the `--set` overrides, fuzzed from the repository's own
//! `launch.toml`: values swapped for values of any kind, lines dropped, repeated or
//! garbled. Whatever the text, parsing returns, and an error names the file.

use std::path::Path;

use proptest::prelude::*;

use super::{load, overrides, parse};

/// Mutated files tried, and override lists tried.
const CASES: u32 = 1500;

const DEFAULT: &str = include_str!("../../../../launch.toml");

fn toml_value() -> impl Strategy<Value = String> {
    prop_oneof![
        (-1e6..1e6f64).prop_map(|v| format!("{v}")),
        any::<i64>().prop_map(|v| v.to_string()),
        prop::sample::select(vec!["nan", "inf", "-0.0", "0", "1e400", "true", "[]", "{}"])
            .prop_map(str::to_string),
        "[a-z\\-]{0,10}".prop_map(|s| format!("{s:?}")),
        prop::collection::vec(-100.0..100.0f64, 0..5).prop_map(|v| format!("{v:?}")),
        Just("{ seed = -1, index = 99999999, split = \"nope\" }".to_string()),
        Just("[\"physics\", \"physics\", \"nobody\"]".to_string()),
        Just("4294967295".to_string()),
        Just("[[1e308, 0.0, 10.0], [nan, 1.0, 2.0]]".to_string()),
        Just("\"/dev/zero\"".to_string()),
    ]
}

/// What one mutation does to the line it picks.
#[derive(Debug, Clone)]
enum Mutation {
    NewValue(String),
    Drop,
    Repeat,
    Garble(String),
}

fn mutation() -> impl Strategy<Value = (prop::sample::Index, Mutation)> {
    let m = prop_oneof![
        6 => toml_value().prop_map(Mutation::NewValue),
        1 => Just(Mutation::Drop),
        1 => Just(Mutation::Repeat),
        1 => "\\PC{0,20}".prop_map(Mutation::Garble),
    ];
    (any::<prop::sample::Index>(), m)
}

fn mutate(text: &str, edits: &[(prop::sample::Index, Mutation)]) -> String {
    let mut lines: Vec<String> = text.lines().map(str::to_string).collect();
    for (at, m) in edits {
        if lines.is_empty() {
            break;
        }
        let i = at.index(lines.len());
        match m {
            Mutation::NewValue(v) => {
                if let Some((key, _)) = lines[i].split_once('=') {
                    lines[i] = format!("{key}= {v}");
                }
            }
            Mutation::Drop => {
                lines.remove(i);
            }
            Mutation::Repeat => {
                let l = lines[i].clone();
                lines.insert(i, l);
            }
            Mutation::Garble(g) => lines[i] = g.clone(),
        }
    }
    lines.join("\n")
}

/// `--set` keys: real ones and made-up ones.
fn set_key() -> impl Strategy<Value = String> {
    prop_oneof![
        prop::sample::select(vec![
            "run.ticks",
            "run.mode",
            "run.tick_s",
            "scenario.robots",
            "scenario.start",
            "physics.preset",
            "preference.fixed",
            "oracle.period_ticks",
            "oracle.sample.index",
            "oracle.sample.seed",
            "scenario.waypoints",
            "scenario.site",
            "learner.model",
            "learner.buffer",
            "services.physics.restart",
            "services.oracle.depends_on",
            "seed",
            "name",
        ])
        .prop_map(str::to_string),
        "[a-z]{1,6}(\\.[a-z]{1,6}){0,3}",
    ]
}

proptest! {
    #![proptest_config(ProptestConfig { cases: CASES, failure_persistence: None, ..ProptestConfig::default() })]

    #[test]
    fn mutated_launch_files_parse_or_fail_naming_the_file(
        edits in prop::collection::vec(mutation(), 1..4)
    ) {
        let text = mutate(DEFAULT, &edits);
        let path = Path::new("lab/launch.toml");
        if let Err(e) = parse(path, &text, Path::new(".")) {
            let shown = e.to_string();
            prop_assert!(shown.starts_with("lab/launch.toml"), "{shown}");
        }
    }

    #[test]
    fn arbitrary_bytes_on_disk_load_or_fail_naming_the_file(
        bytes in prop::collection::vec(any::<u8>(), 0..2048),
        keep in any::<prop::sample::Index>(),
    ) {
        // Raw bytes, or the default file cut at some point with the bytes after it.
        let mut data = DEFAULT.as_bytes()[..keep.index(DEFAULT.len() + 1)].to_vec();
        data.extend(&bytes);
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("launch.toml");
        std::fs::write(&path, &data).unwrap();
        if let Err(e) = load(&path, &[]) {
            prop_assert!(e.to_string().starts_with(&*path.to_string_lossy()), "{e}");
        }
    }

    #[test]
    fn random_overrides_apply_or_fail_naming_the_file(
        sets in prop::collection::vec((set_key(), toml_value(), any::<bool>()), 1..4)
    ) {
        let path = Path::new("lab/launch.toml");
        let sets: Vec<String> = sets
            .into_iter()
            .map(|(k, v, eq)| if eq { format!("{k}={v}") } else { k })
            .collect();
        match overrides::apply(path, DEFAULT, &sets) {
            Ok(text) => {
                if let Err(e) = parse(path, &text, Path::new(".")) {
                    prop_assert!(e.to_string().starts_with("lab/launch.toml"), "{e}");
                }
            }
            Err(e) => prop_assert!(e.to_string().starts_with("lab/launch.toml"), "{e}"),
        }
    }
}
