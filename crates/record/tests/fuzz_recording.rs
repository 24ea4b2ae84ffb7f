//! The recording reader fuzzed from a real small recording (written by [`Writer`]): cut at
//! any byte, bytes flipped or overwritten, spans dropped or repeated, and random bytes with
//! or without the MCAP magic. Whatever the bytes, the reader returns: a typed error naming
//! the file, or a recording whose messages all have their type's size and whose end (the last
//! readable state and any damage) agrees with what its messages give.

use std::path::Path;

use mpl_record::{DamageKind, RecordError, Recording, WallClock, Writer};
use mpl_schema::Topic;
use proptest::prelude::*;

/// Mutated recordings tried, and random files tried.
const CASES: u32 = 800;

/// Ticks in the base recording.
const TICKS: u64 = 40;

/// A real recording: the repository's launch file, a state and a command per tick.
fn base() -> &'static [u8] {
    static BASE: std::sync::OnceLock<Vec<u8>> = std::sync::OnceLock::new();
    BASE.get_or_init(|| {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("recording.mcap");
        let launch = include_str!("../../../launch.toml");
        let clock = WallClock::with_offset(0);
        let mut w =
            Writer::create(&path, "fuzz-run", launch, Path::new("/nowhere"), clock).unwrap();
        for tick in 0..=TICKS {
            for topic in [Topic::State, Topic::Command] {
                let mut msg = vec![0u8; mpl_record::topic_layout(topic).size];
                msg[..8].copy_from_slice(&tick.to_le_bytes());
                msg[8..16].copy_from_slice(&tick.to_le_bytes());
                // Something that compresses less than zeros.
                for (i, b) in msg.iter_mut().enumerate().skip(40) {
                    *b = (i as u64 ^ tick.wrapping_mul(2_654_435_761)) as u8;
                }
                w.write(topic, &msg, tick, tick * 50, tick * 50 + 1)
                    .unwrap();
            }
        }
        w.finish().unwrap();
        std::fs::read(&path).unwrap()
    })
}

/// One change to the file's bytes.
#[derive(Debug, Clone)]
enum Mutation {
    Cut(prop::sample::Index),
    Flip(prop::sample::Index, u8),
    Overwrite(prop::sample::Index, Vec<u8>),
    Drop(prop::sample::Index, usize),
    Repeat(prop::sample::Index, usize),
}

fn mutation() -> impl Strategy<Value = Mutation> {
    let at = any::<prop::sample::Index>;
    prop_oneof![
        3 => at().prop_map(Mutation::Cut),
        3 => (at(), 1..=255u8).prop_map(|(i, x)| Mutation::Flip(i, x)),
        2 => (at(), prop::collection::vec(any::<u8>(), 1..16)).prop_map(|(i, b)| Mutation::Overwrite(i, b)),
        1 => (at(), 1..64usize).prop_map(|(i, n)| Mutation::Drop(i, n)),
        1 => (at(), 1..64usize).prop_map(|(i, n)| Mutation::Repeat(i, n)),
    ]
}

fn mutate(bytes: &[u8], edits: &[Mutation]) -> Vec<u8> {
    let mut b = bytes.to_vec();
    for m in edits {
        if b.is_empty() {
            break;
        }
        match m {
            Mutation::Cut(i) => b.truncate(i.index(b.len())),
            Mutation::Flip(i, x) => {
                let i = i.index(b.len());
                b[i] ^= x;
            }
            Mutation::Overwrite(i, with) => {
                let i = i.index(b.len());
                for (k, x) in with.iter().enumerate() {
                    if let Some(y) = b.get_mut(i + k) {
                        *y = *x;
                    }
                }
            }
            Mutation::Drop(i, n) => {
                let i = i.index(b.len());
                b.drain(i..(i + n).min(b.len()));
            }
            Mutation::Repeat(i, n) => {
                let i = i.index(b.len());
                let span = b[i..(i + n).min(b.len())].to_vec();
                b.splice(i..i, span);
            }
        }
    }
    b
}

/// Opens `bytes`; checks the result is typed and consistent.
fn check(bytes: Vec<u8>) -> Result<(), TestCaseError> {
    let path = Path::new("lab/recording.mcap");
    match Recording::from_bytes(path, bytes) {
        Err(e) => {
            prop_assert!(e.to_string().starts_with("lab/recording.mcap: "), "{e}");
            prop_assert!(
                matches!(e, RecordError::Mcap { .. } | RecordError::Foreign { .. }),
                "{e:?}"
            );
        }
        Ok(rec) => {
            let mut states = 0;
            let mut last = None;
            for m in rec.messages() {
                prop_assert_eq!(m.data.len(), mpl_record::topic_layout(m.topic).size);
                if m.topic == Topic::State {
                    states += 1;
                    last = Some(m.tick);
                }
            }
            let end = rec.end();
            prop_assert_eq!(end.states, states);
            prop_assert_eq!(end.last_state_tick, last);
            let _ = (rec.launch_text(), rec.base_dir(), rec.run_id(), rec.gaps());
        }
    }
    Ok(())
}

#[test]
fn the_base_recording_is_read_whole() {
    let rec = Recording::from_bytes(Path::new("base.mcap"), base().to_vec()).unwrap();
    assert_eq!(rec.end().damage, None);
    assert_eq!(rec.end().last_state_tick, Some(TICKS));
    assert_eq!(rec.end().states, TICKS + 1);
    assert_eq!(rec.messages().count() as u64, 2 * (TICKS + 1));
}

#[test]
fn a_recording_cut_anywhere_after_its_metadata_is_truncated_at_its_last_whole_state() {
    let b = base();
    // About 300 cuts from just after the header to just before the end magic.
    let mut last_seen = None;
    for cut in (64..b.len() - 1).step_by((b.len() / 300).max(1)) {
        let Ok(rec) = Recording::from_bytes(Path::new("cut.mcap"), b[..cut].to_vec()) else {
            continue;
        };
        let end = rec.end();
        let damage = end.damage.as_ref().expect("a cut file is damaged");
        assert_eq!(
            damage.kind,
            DamageKind::Truncated,
            "cut at {cut}: {damage:?}"
        );
        // Never more than what the whole file holds, and never fewer as the cut moves on.
        assert!(end.last_state_tick <= Some(TICKS));
        assert!(end.last_state_tick >= last_seen, "cut at {cut}");
        last_seen = end.last_state_tick;
    }
}

proptest! {
    #![proptest_config(ProptestConfig { cases: CASES, failure_persistence: None, ..ProptestConfig::default() })]

    #[test]
    fn mutated_recordings_open_or_fail_with_a_typed_error(
        edits in prop::collection::vec(mutation(), 1..4)
    ) {
        check(mutate(base(), &edits))?;
    }

    #[test]
    fn random_bytes_open_or_fail_with_a_typed_error(
        magic in any::<bool>(),
        body in prop::collection::vec(any::<u8>(), 0..2048),
    ) {
        let mut bytes = if magic { mcap::MAGIC.to_vec() } else { Vec::new() };
        bytes.extend(body);
        check(bytes)?;
    }
}

#[test]
fn a_file_over_the_limit_is_refused_naming_the_file_and_the_limit() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("big.mcap");
    std::fs::write(&path, base()).unwrap();
    let e = Recording::open_limited(&path, 1000).err().expect("refused");
    assert!(
        matches!(e, RecordError::TooLarge { limit: 1000, .. }),
        "{e:?}"
    );
    let shown = e.to_string();
    assert!(
        shown.contains("big.mcap") && shown.contains("1000 bytes"),
        "{shown}"
    );
    // Not a regular file: refused without reading (a device would never end).
    let e = Recording::open(Path::new("/dev/zero"))
        .err()
        .expect("refused");
    assert!(e.to_string().contains("not a regular file"), "{e}");
    // A missing file names it.
    let e = Recording::open(&dir.path().join("none.mcap"))
        .err()
        .expect("refused");
    assert!(e.to_string().contains("none.mcap"), "{e}");
}
