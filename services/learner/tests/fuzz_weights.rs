//! The safetensors loader, fuzzed: a valid model file with bytes flipped, its header length
//! or header text changed, or cut short. Loading must return (no panic): either an error
//! naming the file or a model of the expected architecture with finite parameters.

use std::collections::HashMap;
use std::sync::OnceLock;

use mpl_learner::{Mlp, Model};
use proptest::prelude::*;

/// Corrupted files tried.
const CASES: u32 = 600;

/// What is done to the file's bytes.
#[derive(Debug, Clone)]
enum Damage {
    /// Overwrite one byte (position as a fraction of the file, or inside the header).
    Byte { at: f64, in_header: bool, value: u8 },
    /// Replace the 8-byte little-endian header length.
    HeaderLen(u64),
    /// Keep only the first fraction of the file.
    Truncate(f64),
    /// Replace a piece of the JSON header with other text.
    HeaderText { at: f64, text: String },
    /// Write a NaN over one parameter.
    NanParameter(f64),
}

fn damage() -> impl Strategy<Value = Damage> {
    prop_oneof![
        3 => (0.0..1.0f64, any::<bool>(), any::<u8>())
            .prop_map(|(at, in_header, value)| Damage::Byte { at, in_header, value }),
        1 => prop_oneof![any::<u64>(), 0u64..4096].prop_map(Damage::HeaderLen),
        1 => (0.0..1.0f64).prop_map(Damage::Truncate),
        2 => (0.0..1.0f64, "[\\[\\]{}:,\"a-z0-9_.\\-]{0,12}")
            .prop_map(|(at, text)| Damage::HeaderText { at, text }),
        1 => (0.0..1.0f64).prop_map(Damage::NanParameter),
    ]
}

fn apply(original: &[u8], damages: &[Damage]) -> Vec<u8> {
    let mut b = original.to_vec();
    let header_len = u64::from_le_bytes(original[..8].try_into().unwrap()) as usize;
    for d in damages {
        if b.len() < 9 {
            break;
        }
        match d {
            Damage::Byte {
                at,
                in_header,
                value,
            } => {
                let span = if *in_header {
                    (8 + header_len).min(b.len())
                } else {
                    b.len()
                };
                let i = ((at * span as f64) as usize).min(b.len() - 1);
                b[i] = *value;
            }
            Damage::HeaderLen(n) => b[..8].copy_from_slice(&n.to_le_bytes()),
            Damage::Truncate(f) => b.truncate((f * b.len() as f64) as usize),
            Damage::HeaderText { at, text } => {
                let end = (8 + header_len).min(b.len());
                let i = 8 + ((at * (end - 8) as f64) as usize);
                let j = (i + text.len()).min(end);
                b.splice(i..j, text.bytes().take(j - i));
            }
            Damage::NanParameter(at) => {
                let data = 8 + header_len;
                if b.len() >= data + 8 {
                    let n = (b.len() - data) / 8;
                    let i = data + 8 * ((at * n as f64) as usize).min(n - 1);
                    b[i..i + 8].copy_from_slice(&f64::NAN.to_le_bytes());
                }
            }
        }
    }
    b
}

/// The bytes of a valid model file of `m` (written once, read back, removed).
fn good_file(m: &Mlp) -> &'static [u8] {
    static GOOD: OnceLock<Vec<u8>> = OnceLock::new();
    GOOD.get_or_init(|| {
        let path =
            std::env::temp_dir().join(format!("mpl-fuzz-good-{}.safetensors", std::process::id()));
        Model {
            mlp: m.clone(),
            params: m.glorot(1),
            meta: HashMap::from([("algorithm".to_string(), "maml".to_string())]),
            step_sizes: None,
        }
        .save(&path)
        .unwrap();
        let bytes = std::fs::read(&path).unwrap();
        std::fs::remove_file(&path).ok();
        bytes
    })
}

proptest! {
    #![proptest_config(ProptestConfig { cases: CASES, failure_persistence: None, ..ProptestConfig::default() })]
    #[test]
    fn corrupted_model_files_load_or_fail_naming_the_file(
        damages in prop::collection::vec(damage(), 1..4)
    ) {
        let m = Mlp::new(&[20, 8, 4]);
        let bad = std::env::temp_dir().join(format!("mpl-fuzz-weights-{}.safetensors", std::process::id()));
        std::fs::write(&bad, apply(good_file(&m), &damages)).unwrap();
        let loaded = Model::load(&bad, &m);
        std::fs::remove_file(&bad).ok();
        match loaded {
            Ok(model) => {
                prop_assert_eq!(model.params.len(), m.n_params());
                prop_assert!(model.params.iter().all(|p| p.is_finite()));
            }
            Err(e) => prop_assert!(e.to_string().contains(&*bad.to_string_lossy()), "{}", e),
        }
    }

    #[test]
    fn arbitrary_bytes_fail_naming_the_file(
        bytes in prop::collection::vec(any::<u8>(), 0..4096),
        header_len in prop_oneof![any::<u64>(), 0u64..4096],
    ) {
        let m = Mlp::new(&[20, 8, 4]);
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("model.safetensors");
        let mut data = header_len.to_le_bytes().to_vec();
        data.extend(&bytes);
        std::fs::write(&path, &data).unwrap();
        match Model::load(&path, &m) {
            Ok(model) => prop_assert!(model.params.iter().all(|p| p.is_finite())),
            Err(e) => prop_assert!(e.to_string().starts_with(&*path.to_string_lossy()), "{}", e),
        }
    }
}
