//! h* of this library equals the JAX peer's `_hs`/`_hq` (noiseless preferences) for the test
//! users of a `.npz` written by `peers/meta/mpl_data.py`, read as the peer README advises.

use std::path::{Path, PathBuf};
use std::process::Command;

use mpl_oracle::{h_star, Family, User, UserType};

fn repo() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../..")
}

/// The Python that has numpy: `MPL_PEER_PYTHON`, else the repo's `.venv` (made by
/// `tools/test`), else `python3`.
fn python() -> PathBuf {
    if let Some(p) = std::env::var_os("MPL_PEER_PYTHON") {
        return p.into();
    }
    let venv = repo().join(".venv/bin/python3");
    if venv.exists() {
        venv
    } else {
        "python3".into()
    }
}

fn generate(family: &str, dir: &Path) -> PathBuf {
    let script = repo().join("../shared/peers/meta/mpl_data.py");
    assert!(script.exists(), "the peer is missing: {}", script.display());
    let out = dir.join(format!("data_{family}.npz"));
    let status = Command::new(python())
        .arg(&script)
        .args([
            "--family",
            family,
            "--seed",
            "5",
            "--train-users",
            "20",
            "--val-users",
            "5",
            "--test-users",
            "30",
            "--out",
        ])
        .arg(&out)
        .output()
        .expect("run the peer's data generator");
    assert!(
        status.status.success(),
        "mpl_data.py failed (is numpy installed? run tools/test): {}",
        String::from_utf8_lossy(&status.stderr)
    );
    out
}

struct Array {
    shape: Vec<u64>,
    data: Vec<f64>,
}

fn read(npz: &mut npyz::npz::NpzArchive<std::io::BufReader<std::fs::File>>, name: &str) -> Array {
    let npy = npz
        .by_name(name)
        .unwrap()
        .unwrap_or_else(|| panic!("{name} missing"));
    let shape = npy.shape().to_vec();
    let data = match npy.dtype() {
        npyz::DType::Plain(t) if t.type_char() == npyz::TypeChar::Int => npy
            .into_vec::<i8>()
            .unwrap()
            .into_iter()
            .map(f64::from)
            .collect(),
        _ => npy
            .into_vec::<f32>()
            .unwrap()
            .into_iter()
            .map(f64::from)
            .collect(),
    };
    Array { shape, data }
}

fn check(family: Family, name: &str) {
    let dir = std::env::temp_dir().join(format!("mpl-peer-{name}-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = generate(name, &dir);
    let mut npz = npyz::npz::NpzArchive::open(&path).unwrap();
    let types = read(&mut npz, "test_type");
    let a = read(&mut npz, "test_a");
    let c = read(&mut npz, "test_c");
    let b = read(&mut npz, "test_b");
    let users: Vec<User> = (0..types.data.len())
        .map(|u| User {
            id: format!("test-{u}"),
            user_type: UserType::from_index(types.data[u] as usize).unwrap(),
            a: a.data[u],
            c: c.data[u],
            b: [
                b.data[4 * u],
                b.data[4 * u + 1],
                b.data[4 * u + 2],
                b.data[4 * u + 3],
            ],
        })
        .collect();
    assert_eq!(users.len(), 30);
    let mut checked = 0;
    let mut worst: f64 = 0.0;
    for (xs, hs) in [
        ("test_xs", "test_hs"),
        ("test_xq", "test_hq"),
        ("test_xs1", "test_hs1"),
    ] {
        let x = read(&mut npz, xs);
        let h = read(&mut npz, hs);
        let per_user = x.shape[1] as usize;
        for (u, user) in users.iter().enumerate() {
            for s in 0..per_user {
                let row = (u * per_user + s) * 20;
                let feat: [f64; 20] = x.data[row..row + 20].try_into().unwrap();
                let got = h_star(family, user, &feat);
                let row = (u * per_user + s) * 4;
                for (j, (g, want)) in got.iter().zip(&h.data[row..row + 4]).enumerate() {
                    let err = (g - want).abs();
                    worst = worst.max(err);
                    assert!(
                        err < 1e-6,
                        "{name} {hs} user {u} sample {s} output {j}: {g} vs peer {want}"
                    );
                }
                checked += 1;
            }
        }
    }
    std::fs::remove_dir_all(&dir).ok();
    assert_eq!(checked, 30 * (10 + 200 + 10));
    eprintln!("{name}: {checked} states, max |h* - peer| = {worst:e}");
}

#[test]
fn h_star_matches_the_peer_family_v1() {
    check(Family::V1, "v1");
}

#[test]
fn h_star_matches_the_peer_family_v0() {
    check(Family::V0, "v0");
}
