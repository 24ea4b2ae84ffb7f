//! A stage's input journal: one fixed-size record of f64 per tick, appended before the tick's
//! effect, so a restarted process replays its inputs and resumes in exactly the state its
//! predecessor reached (physics: the held commands; the oracle: what it judged).
//!
//! File layout: the 8-byte magic `MPLJRNL1`, the record length in f64 (u64, little endian),
//! then whole records of little-endian f64. A record cut short by a kill is dropped on open.

use std::fs::{File, OpenOptions};
use std::io::{Read, Seek, SeekFrom, Write};
use std::path::{Path, PathBuf};

use anyhow::{bail, Context};

const MAGIC: &[u8; 8] = b"MPLJRNL1";
const HEADER: u64 = 16;

/// An open journal, positioned for appending.
pub struct Journal {
    file: File,
    path: PathBuf,
    record_len: usize,
    buf: Vec<u8>,
}

/// The journal of service `name` in the run directory.
pub fn path(run_dir: &Path, name: &str) -> PathBuf {
    run_dir.join("services").join(format!("{name}-journal.bin"))
}

/// True when service `name` keeps a journal: its policy can restart it, and the run is not a
/// series (where every mission starts anew).
pub fn kept(loaded: &mpl_config::launch_file::Loaded, name: &str) -> bool {
    let restartable = loaded
        .service(name)
        .is_some_and(|s| s.restart != mpl_config::launch_file::Restart::Never);
    restartable && !*loaded.file.run.series.get_ref()
}

impl Journal {
    /// Opens (or creates) the journal at `path` for records of `record_len` f64; returns it
    /// with the whole records a predecessor wrote, oldest first.
    pub fn open(path: &Path, record_len: usize) -> anyhow::Result<(Self, Vec<Vec<f64>>)> {
        let mut file = OpenOptions::new()
            .read(true)
            .write(true)
            .create(true)
            .truncate(false)
            .open(path)
            .with_context(|| format!("opening the journal {}", path.display()))?;
        let len = file.metadata()?.len();
        let mut records = Vec::new();
        if len < HEADER {
            file.set_len(0)?;
            file.write_all(MAGIC)?;
            file.write_all(&(record_len as u64).to_le_bytes())?;
        } else {
            let mut head = [0u8; HEADER as usize];
            file.read_exact(&mut head)?;
            let stored = u64::from_le_bytes(head[8..].try_into().unwrap_or_default());
            if &head[..8] != MAGIC || stored != record_len as u64 {
                bail!(
                    "{} is not a journal of this service (magic {:?}, records of {stored} values, \
                     expected {record_len}); remove it to start the service afresh",
                    path.display(),
                    String::from_utf8_lossy(&head[..8])
                );
            }
            let bytes = 8 * record_len as u64;
            let whole = (len - HEADER) / bytes;
            let mut raw = vec![0u8; (whole * bytes) as usize];
            file.read_exact(&mut raw)?;
            records = raw
                .chunks_exact(bytes as usize)
                .map(|r| {
                    r.chunks_exact(8)
                        .map(|b| f64::from_le_bytes(b.try_into().unwrap_or_default()))
                        .collect()
                })
                .collect();
            // Drop a record cut short by a kill.
            file.set_len(HEADER + whole * bytes)?;
        }
        file.seek(SeekFrom::End(0))?;
        let journal = Self {
            file,
            path: path.to_path_buf(),
            record_len,
            buf: Vec::with_capacity(8 * record_len),
        };
        Ok((journal, records))
    }

    /// Appends one record (one write: the page cache keeps it if the process is killed).
    pub fn append(&mut self, record: &[f64]) -> anyhow::Result<()> {
        debug_assert_eq!(record.len(), self.record_len);
        self.buf.clear();
        for v in record {
            self.buf.extend_from_slice(&v.to_le_bytes());
        }
        self.file
            .write_all(&self.buf)
            .with_context(|| format!("appending to {}", self.path.display()))
    }

    /// Forgets every record (a new episode starts from scratch).
    pub fn clear(&mut self) -> anyhow::Result<()> {
        self.file.set_len(HEADER)?;
        self.file.seek(SeekFrom::End(0))?;
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A fresh file path of this test process.
    fn scratch(name: &str) -> PathBuf {
        let dir = std::env::temp_dir().join(format!("mpl-journal-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let p = dir.join(name);
        let _ = std::fs::remove_file(&p);
        p
    }

    #[test]
    fn records_survive_a_reopen_and_a_torn_tail_is_dropped() {
        let p = scratch("torn.bin");
        {
            let (mut j, old) = Journal::open(&p, 3).unwrap();
            assert!(old.is_empty());
            j.append(&[1.0, 2.0, 3.0]).unwrap();
            j.append(&[4.0, 5.0, 6.5]).unwrap();
        }
        // A kill in the middle of a write leaves part of a record.
        let mut f = OpenOptions::new().append(true).open(&p).unwrap();
        f.write_all(&7.0f64.to_le_bytes()).unwrap();
        drop(f);
        let (mut j, old) = Journal::open(&p, 3).unwrap();
        assert_eq!(old, vec![vec![1.0, 2.0, 3.0], vec![4.0, 5.0, 6.5]]);
        j.append(&[8.0, 9.0, 10.0]).unwrap();
        drop(j);
        let (mut j, old) = Journal::open(&p, 3).unwrap();
        assert_eq!(old.len(), 3);
        assert_eq!(old[2], vec![8.0, 9.0, 10.0]);
        j.clear().unwrap();
        drop(j);
        assert!(Journal::open(&p, 3).unwrap().1.is_empty());
        let _ = std::fs::remove_file(&p);
    }

    #[test]
    fn a_journal_of_another_record_length_is_refused_with_its_path() {
        let p = scratch("j.bin");
        drop(Journal::open(&p, 3).unwrap());
        let err = Journal::open(&p, 4).err().unwrap().to_string();
        assert!(err.contains("j.bin") && err.contains("expected 4"), "{err}");
        let _ = std::fs::remove_file(&p);
    }
}
