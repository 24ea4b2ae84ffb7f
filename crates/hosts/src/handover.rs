//! The end of a run on several hosts: each host hands the files of its services (reports,
//! latency tables) to the owner as [`FileChunk`]s through the tunnel; the owner writes them
//! into its run directory and acknowledges, so that `summary.json` sees every service.

use std::collections::BTreeMap;
use std::path::{Component, Path};

use crate::note::{get, put, ChunkKind, FileChunk, CHUNK};

/// The chunks of one file: `name` (a path inside the run directory) and its bytes.
pub fn chunks(from: &str, to: &str, name: &str, bytes: &[u8]) -> Vec<FileChunk> {
    let parts = bytes.len().div_ceil(CHUNK).max(1);
    (0..parts)
        .map(|i| {
            let part = &bytes[(i * CHUNK).min(bytes.len())..((i + 1) * CHUNK).min(bytes.len())];
            let mut c = blank(ChunkKind::Part, from, to);
            put(&mut c.name, name);
            c.part = i as u32;
            c.parts = parts as u32;
            c.len = part.len() as u32;
            c.bytes[..part.len()].copy_from_slice(part);
            c
        })
        .collect()
}

/// A chunk of `kind` with no payload.
pub fn blank(kind: ChunkKind, from: &str, to: &str) -> FileChunk {
    let mut c = FileChunk {
        kind: kind as u32,
        part: 0,
        parts: 0,
        len: 0,
        host: [0; crate::note::HOST_LEN],
        to_host: [0; crate::note::HOST_LEN],
        name: [0; 96],
        bytes: [0; CHUNK],
    };
    put(&mut c.host, from);
    put(&mut c.to_host, to);
    c
}

/// True for a name a host may write into another's run directory: a relative path of plain
/// components under `services/` or `latency/`, a JSON file.
pub fn admissible(name: &str) -> bool {
    let p = Path::new(name);
    let plain = p.components().all(|c| matches!(c, Component::Normal(_)));
    plain
        && p.components().count() == 2
        && (name.starts_with("services/") || name.starts_with("latency/"))
        && name.ends_with(".json")
}

/// The files one host is handing over, as they arrive.
#[derive(Debug, Default)]
pub struct Incoming {
    files: BTreeMap<String, Vec<Option<Vec<u8>>>>,
    /// The number of files the sender said it sent, once it said so.
    pub announced: Option<u32>,
}

impl Incoming {
    /// Takes one chunk (parts in any order; a repeated part replaces the earlier).
    pub fn take(&mut self, c: &FileChunk) {
        match ChunkKind::from_u32(c.kind) {
            Some(ChunkKind::Done) => self.announced = Some(c.part),
            Some(ChunkKind::Part) => {
                let name = get(&c.name).to_string();
                if !admissible(&name) || c.parts == 0 || c.part >= c.parts {
                    return;
                }
                let slots = self
                    .files
                    .entry(name)
                    .or_insert_with(|| vec![None; c.parts as usize]);
                if slots.len() != c.parts as usize {
                    return;
                }
                let len = (c.len as usize).min(CHUNK);
                slots[c.part as usize] = Some(c.bytes[..len].to_vec());
            }
            _ => {}
        }
    }

    /// True once the sender said how many files it sent and all of them are whole.
    pub fn complete(&self) -> bool {
        self.announced
            .is_some_and(|n| self.whole().count() == n as usize && self.files.len() == n as usize)
    }

    /// The whole files so far: (name, bytes).
    pub fn whole(&self) -> impl Iterator<Item = (&str, Vec<u8>)> {
        self.files.iter().filter_map(|(n, parts)| {
            let mut out = Vec::new();
            for p in parts {
                out.extend_from_slice(p.as_ref()?);
            }
            Some((n.as_str(), out))
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_file_of_several_chunks_arrives_whole_in_any_order() {
        let bytes: Vec<u8> = (0..(CHUNK * 2 + 17)).map(|i| (i % 251) as u8).collect();
        let mut parts = chunks("ground", "robot", "services/oracle.json", &bytes);
        assert_eq!(parts.len(), 3);
        parts.reverse();
        let mut inc = Incoming::default();
        for c in &parts {
            inc.take(c);
        }
        assert!(!inc.complete(), "no Done yet");
        let mut done = blank(ChunkKind::Done, "ground", "robot");
        done.part = 1;
        inc.take(&done);
        assert!(inc.complete());
        let (name, got) = inc.whole().next().unwrap();
        assert_eq!(name, "services/oracle.json");
        assert_eq!(got, bytes);
    }

    #[test]
    fn names_outside_the_reports_are_refused() {
        assert!(admissible("services/oracle.json"));
        assert!(admissible("latency/planner.json"));
        for bad in [
            "../x.json",
            "services/../../etc/passwd",
            "/etc/x.json",
            "summary.json",
            "services/a/b.json",
            "services/x.txt",
        ] {
            assert!(!admissible(bad), "{bad}");
        }
        let mut inc = Incoming::default();
        inc.take(&chunks("g", "r", "../evil.json", b"{}")[0]);
        assert!(inc.whole().next().is_none());
    }

    #[test]
    fn an_empty_file_is_one_chunk() {
        let c = chunks("g", "r", "services/x.json", b"");
        assert_eq!(c.len(), 1);
        assert_eq!(c[0].len, 0);
    }
}
