//! The hosts' own messages, beside the run's topics: each tunnel's note (who it is, which run,
//! which build, and a clock echo) and the files a host hands to the run's owner at the end.
//!
//! Their layouts are fixed for good (`PROTOCOL` only grows by new kinds): a host built with
//! another schema must still read the note that says so.

use iceoryx2::prelude::*;

/// Version of these layouts; a note of another version is refused with both numbers.
pub const PROTOCOL: u32 = 1;

/// Service name of the tunnels' notes.
pub const NOTE_SERVICE: &str = "mpl-hosts/note";
/// Service name of the files hosts hand to the owner.
pub const FILE_SERVICE: &str = "mpl-hosts/file";

/// Bytes of a host name.
pub const HOST_LEN: usize = 32;
/// Bytes of a run id.
pub const RUN_LEN: usize = 64;
/// Bytes of a file chunk's payload.
pub const CHUNK: usize = 32 * 1024;

/// What a [`Note`] says.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[repr(u32)]
pub enum NoteKind {
    /// Periodic: this host, its run and build, and the echo of another host's last note.
    Hello = 1,
    /// This host refuses the addressee (`echo_host`): `reason` says why.
    Refuse = 2,
}

impl NoteKind {
    /// The kind with this wire value.
    pub fn from_u32(v: u32) -> Option<Self> {
        [Self::Hello, Self::Refuse]
            .into_iter()
            .find(|k| *k as u32 == v)
    }
}

/// One tunnel's note, published ten times a second.
#[derive(Debug, Clone, Copy, ZeroCopySend)]
#[type_name("mpl_hosts::Note")]
#[repr(C)]
pub struct Note {
    /// CLOCK_MONOTONIC of the sender when it published this note, ns.
    pub sent_ns: u64,
    /// `sent_ns` of the last note received from `echo_host` (0: none yet).
    pub echo_sent_ns: u64,
    /// How long the sender held that note before this one went out, ns.
    pub echo_held_ns: u64,
    /// FNV-1a of the launch file's text as used (overrides applied).
    pub launch_hash: u64,
    /// [`PROTOCOL`].
    pub protocol: u32,
    /// A [`NoteKind`] code.
    pub kind: u32,
    /// 1 when the sender runs physics (owns the run's end and summary), else 0.
    pub owner: u32,
    /// Zero.
    pub reserved: u32,
    /// The sender's host name (launch file `[hosts.NAME]`), UTF-8, NUL padded.
    pub host: [u8; HOST_LEN],
    /// The host whose note is echoed (or refused), NUL padded.
    pub echo_host: [u8; HOST_LEN],
    /// The sender's local run id (its iceoryx2 system).
    pub run_id: [u8; RUN_LEN],
    /// The sender's schema hash (16 hex digits).
    pub schema_hash: [u8; 16],
    /// The sender's /proc/sys/kernel/random/boot_id: equal ids share CLOCK_MONOTONIC.
    pub boot_id: [u8; 40],
    /// Why the addressee is refused (kind Refuse), UTF-8, NUL padded.
    pub reason: [u8; 256],
}

/// What a [`FileChunk`] carries.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[repr(u32)]
pub enum ChunkKind {
    /// A part of a file.
    Part = 1,
    /// The sender has sent all its files: `parts` of them.
    Done = 2,
    /// The owner has all files of `to_host`.
    Ack = 3,
}

impl ChunkKind {
    /// The kind with this wire value.
    pub fn from_u32(v: u32) -> Option<Self> {
        [Self::Part, Self::Done, Self::Ack]
            .into_iter()
            .find(|k| *k as u32 == v)
    }
}

/// A part of a file one host hands to another (its services' reports and latency tables).
#[derive(Debug, Clone, Copy, ZeroCopySend)]
#[type_name("mpl_hosts::FileChunk")]
#[repr(C)]
pub struct FileChunk {
    /// A [`ChunkKind`] code.
    pub kind: u32,
    /// This part's index (0-based); for Done: the number of files sent.
    pub part: u32,
    /// Parts of the file.
    pub parts: u32,
    /// Bytes used of `bytes`.
    pub len: u32,
    /// The sender's host name.
    pub host: [u8; HOST_LEN],
    /// The addressee's host name.
    pub to_host: [u8; HOST_LEN],
    /// The file's path inside the run directory (`services/oracle.json`), NUL padded.
    pub name: [u8; 96],
    /// The part's bytes.
    pub bytes: [u8; CHUNK],
}

/// Copies `text` into a NUL-padded field (cut at a character boundary when too long).
pub fn put(field: &mut [u8], text: &str) {
    field.fill(0);
    let mut end = text.len().min(field.len());
    while !text.is_char_boundary(end) {
        end -= 1;
    }
    field[..end].copy_from_slice(&text.as_bytes()[..end]);
}

/// The text of a NUL-padded field ("?" when it is not UTF-8).
pub fn get(field: &[u8]) -> &str {
    let end = field.iter().position(|b| *b == 0).unwrap_or(field.len());
    core::str::from_utf8(&field[..end]).unwrap_or("?")
}

/// This machine's boot id (equal on two "hosts" that share one kernel, hence one
/// CLOCK_MONOTONIC); empty when it cannot be read.
pub fn boot_id() -> String {
    std::fs::read_to_string("/proc/sys/kernel/random/boot_id")
        .map(|s| s.trim().to_string())
        .unwrap_or_default()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn fields_round_trip_and_cut_at_a_character() {
        let mut f = [0u8; 5];
        put(&mut f, "ab");
        assert_eq!(get(&f), "ab");
        put(&mut f, "aaaaé");
        assert_eq!(get(&f), "aaaa");
        assert_eq!(ChunkKind::from_u32(3), Some(ChunkKind::Ack));
        assert_eq!(NoteKind::from_u32(9), None);
    }
}
