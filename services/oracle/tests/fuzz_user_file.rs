//! The user-file parser, fuzzed with generated files: entries with keys missing, repeated,
//! unknown or of the wrong kind, values out of range or not finite, odd ids, and raw garbage.
//! It must always return (no panic); an error must name the file; a file it accepts must
//! hold only users that validate, with unique ids.

use std::collections::HashSet;
use std::path::Path;

use mpl_oracle::user_file::{load_users, parse_users};
use proptest::prelude::*;

/// Generated files tried.
const CASES: u32 = 1500;

/// A TOML value of any kind, biased toward the numbers a user entry holds.
fn value() -> impl Strategy<Value = String> {
    prop_oneof![
        4 => (-1.5..1.5f64).prop_map(|v| format!("{v}")),
        1 => Just("nan".to_string()),
        1 => Just("-inf".to_string()),
        1 => Just("1e400".to_string()),
        1 => any::<i64>().prop_map(|v| v.to_string()),
        1 => "[a-z\\- ]{0,12}".prop_map(|s| format!("{s:?}")),
        2 => prop::collection::vec(-1.5..1.5f64, 0..6)
            .prop_map(|v| format!("{v:?}")),
        1 => Just("[0.1, \"x\", 0.2, 0.3]".to_string()),
        1 => Just("true".to_string()),
        1 => Just("{ x = 1 }".to_string()),
    ]
}

fn key() -> impl Strategy<Value = String> {
    prop_oneof![
        Just("id".to_string()),
        Just("type".to_string()),
        Just("a".to_string()),
        Just("c".to_string()),
        Just("b".to_string()),
        "[a-z]{1,6}",
    ]
}

fn id() -> impl Strategy<Value = String> {
    prop_oneof![
        1 => Just("u1".to_string()),
        1 => Just(String::new()),
        6 => "[a-zA-Z0-9_\\-]{1,40}",
        1 => "\\PC{1,10}",
    ]
    .prop_map(|s| format!("{s:?}"))
}

fn user_type() -> impl Strategy<Value = String> {
    prop_oneof![
        3 => Just("\"aggressive\"".to_string()),
        3 => Just("\"medium\"".to_string()),
        3 => Just("\"reserved\"".to_string()),
        1 => Just("\"shy\"".to_string()),
        1 => Just("3".to_string()),
    ]
}

/// Mostly a valid value of the field, sometimes any value at all.
fn field(valid: BoxedStrategy<String>) -> impl Strategy<Value = String> {
    prop_oneof![6 => valid, 1 => value()]
}

/// One `[[user]]` entry: the five keys, mostly valid, some replaced, dropped or joined by
/// unknown ones.
fn entry() -> impl Strategy<Value = String> {
    let unit = || (-1.0..=1.0f64).prop_map(|v| format!("{v}")).boxed();
    (
        id(),
        user_type(),
        field(unit()),
        field(unit()),
        field(
            prop::collection::vec(-1.0..=1.0f64, 4)
                .prop_map(|v| format!("{v:?}"))
                .boxed(),
        ),
        prop::collection::vec((key(), value()), 0..2),
        prop::collection::vec(prop::bool::weighted(0.9), 5),
    )
        .prop_map(|(id, ty, a, c, b, extra, keep)| {
            let mut s = String::from("[[user]]\n");
            for (k, (name, v)) in [("id", id), ("type", ty), ("a", a), ("c", c), ("b", b)]
                .into_iter()
                .enumerate()
            {
                if keep[k] {
                    s += &format!("{name} = {v}\n");
                }
            }
            for (k, v) in extra.into_iter().take(usize::from(!keep[0])) {
                s += &format!("{k} = {v}\n");
            }
            s
        })
}

fn file() -> impl Strategy<Value = String> {
    prop_oneof![
        8 => prop::collection::vec(entry(), 0..4).prop_map(|e| e.concat()),
        1 => "\\PC{0,200}",
        1 => "(\\[\\[user\\]\\]|\\[user\\]|[a-z]+ = |[\\[\\]{}=\"\n0-9.,-]){0,40}",
    ]
}

proptest! {
    #![proptest_config(ProptestConfig { cases: CASES, failure_persistence: None, ..ProptestConfig::default() })]
    #[test]
    fn user_files_parse_or_fail_with_the_file_named(text in file()) {
        let path = Path::new("lab/users.toml");
        match parse_users(path, &text) {
            Ok(users) => {
                let mut ids = HashSet::new();
                for u in &users {
                    prop_assert!(u.validate().is_ok(), "accepted an invalid user {u:?}");
                    prop_assert!(ids.insert(u.id.clone()), "duplicate id {}", u.id);
                }
            }
            Err(e) => {
                let shown = e.to_string();
                prop_assert!(shown.starts_with("lab/users.toml"), "{shown}");
                prop_assert!(shown.len() > "lab/users.toml: ".len(), "{shown}");
            }
        }
    }

    #[test]
    fn arbitrary_bytes_on_disk_fail_naming_the_file_or_give_valid_users(
        text in file(),
        bytes in prop::collection::vec(any::<u8>(), 0..512),
    ) {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("users.toml");
        let mut data = text.into_bytes();
        data.extend(&bytes);
        std::fs::write(&path, &data).unwrap();
        match load_users(&path) {
            Ok(users) => prop_assert!(users.iter().all(|u| u.validate().is_ok())),
            Err(e) => {
                prop_assert_eq!(&e.path, &path);
                prop_assert!(e.to_string().starts_with(&*path.to_string_lossy()), "{}", e);
            }
        }
    }
}
