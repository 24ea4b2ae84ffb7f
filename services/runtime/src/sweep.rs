//! Stale runs: the iceoryx2 files a crashed launcher (SIGKILL, power loss) could not remove,
//! found and swept by the next `mpl launch` and reported by `mpl doctor`.
//!
//! A run is stale when no iceoryx2 node of it is alive and its root directory has not been
//! touched for [`MIN_AGE`] (so a run that is just starting, whose node files are being
//! written, is never mistaken for a dead one). Shared-memory files with the `mpl<hash>_`
//! prefix of no known run are orphans and are swept under the same age rule.

use std::os::unix::fs::MetadataExt;
use std::path::PathBuf;
use std::time::{Duration, SystemTime};

use crate::run::{live_runs, run_roots, RunSpec, Wakeup, SHM_DIR};

/// How long a run's files must have been left alone before they count as stale.
pub const MIN_AGE: Duration = Duration::from_secs(10);

/// What a sweep found (and, for [`sweep`], removed).
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct Stale {
    /// Run ids with files left and no live node.
    pub runs: Vec<String>,
    /// Their root directories.
    pub roots: Vec<PathBuf>,
    /// Their files, and orphaned shared-memory files.
    pub files: Vec<PathBuf>,
}

fn age(path: &std::path::Path) -> Duration {
    std::fs::metadata(path)
        .and_then(|m| m.modified())
        .ok()
        .and_then(|t| SystemTime::now().duration_since(t).ok())
        .unwrap_or_default()
}

/// True for a name of the form `mpl` + 8 hex digits + `_` + anything: an MPL run's file.
fn is_mpl_shm(name: &str) -> bool {
    let b = name.as_bytes();
    b.len() > 12
        && name.starts_with("mpl")
        && b[3..11].iter().all(u8::is_ascii_hexdigit)
        && b[11] == b'_'
}

/// Finds the stale runs and orphaned files, removing nothing.
pub fn find() -> Stale {
    let live = live_runs();
    let mut stale = Stale::default();
    let mut prefixes = Vec::new();
    for (dir, id) in run_roots() {
        if age(&dir) < MIN_AGE {
            if let Some(id) = &id {
                prefixes.extend(RunSpec::new(id, Wakeup::Event).map(|s| s.prefix()));
            }
            continue;
        }
        let Some(id) = id else {
            // A root left without its id (a crash while it was made): its shared memory has
            // a prefix of no known run and goes with the orphans below.
            stale
                .runs
                .push(dir.file_name().unwrap_or_default().to_string_lossy().into());
            stale.roots.push(dir);
            continue;
        };
        let Ok(spec) = RunSpec::new(&id, Wakeup::Event) else {
            continue;
        };
        prefixes.push(spec.prefix());
        if live.contains(&id) {
            continue;
        }
        stale.files.extend(spec.resources());
        stale.runs.push(id);
        stale.roots.push(dir);
    }
    for e in std::fs::read_dir(SHM_DIR).into_iter().flatten().flatten() {
        let name = e.file_name().to_string_lossy().into_owned();
        // Another user's files are theirs to sweep (the sticky /dev/shm would refuse anyway).
        let ours = e.metadata().is_ok_and(|m| m.uid() == crate::private::uid());
        if is_mpl_shm(&name)
            && ours
            && !prefixes.iter().any(|p| name.starts_with(p.as_str()))
            && age(&e.path()) >= MIN_AGE
        {
            stale.files.push(e.path());
        }
    }
    stale
}

/// Finds and removes the stale runs and orphaned files; returns what was removed.
pub fn sweep() -> Stale {
    let found = find();
    let mut removed = Stale {
        runs: found.runs.clone(),
        roots: found.roots.clone(),
        files: Vec::new(),
    };
    for f in found.files {
        if std::fs::remove_file(&f).is_ok() {
            removed.files.push(f);
        }
    }
    for dir in &found.roots {
        let _ = std::fs::remove_dir_all(dir);
    }
    removed
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn recognises_mpl_shared_memory_names() {
        assert!(is_mpl_shm("mpl0a1b2c3d_iox2_abc.dynamic"));
        assert!(!is_mpl_shm("mpl0a1b2c3_x"));
        assert!(!is_mpl_shm("iox2_0a1b2c3d_x"));
        assert!(!is_mpl_shm("mplzzzzzzzz_x"));
    }
}
