//! The run directory is private and taken by one launch at a time: folders 0700, files 0600
//! (a mask of 077 while the run lasts, inherited by the services), and an exclusive lock
//! (`flock` on `RUN_DIR/run.lock`) held by the launcher until the run has ended.

use std::fs::{File, OpenOptions};
use std::io::{Read, Seek, Write};
use std::os::unix::fs::OpenOptionsExt;
use std::path::{Path, PathBuf};

use anyhow::Context;

/// The lock file of a run directory.
pub fn lock_path(run_dir: &Path) -> PathBuf {
    run_dir.join("run.lock")
}

/// Sets the process's file mode mask to 077; the old one comes back on drop.
pub struct PrivateUmask {
    old: libc::mode_t,
}

impl PrivateUmask {
    /// Makes every file and folder created from now on private to the user.
    pub fn set() -> Self {
        // SAFETY: umask only changes this process's mask; it cannot fail.
        let old = unsafe { libc::umask(0o077) };
        Self { old }
    }
}

impl Drop for PrivateUmask {
    fn drop(&mut self) {
        // SAFETY: as in `set`.
        unsafe {
            libc::umask(self.old);
        }
    }
}

/// Creates the run directory with its `logs/` and `services/` folders, each one it creates
/// 0700; a folder that exists keeps its mode (a `--run-dir` such as `/tmp` or `.` is the
/// user's, not the run's: its files are still 0600 by the mask).
pub fn private_dirs(run_dir: &Path) -> anyhow::Result<()> {
    use std::os::unix::fs::DirBuilderExt;
    if let Some(parent) = run_dir.parent().filter(|p| !p.as_os_str().is_empty()) {
        std::fs::create_dir_all(parent)
            .with_context(|| format!("creating {}", parent.display()))?;
    }
    for dir in [
        run_dir.to_path_buf(),
        run_dir.join("logs"),
        run_dir.join("services"),
    ] {
        match std::fs::DirBuilder::new().mode(0o700).create(&dir) {
            Ok(()) => {}
            Err(e) if e.kind() == std::io::ErrorKind::AlreadyExists && dir.is_dir() => {}
            Err(e) => return Err(e).with_context(|| format!("creating {}", dir.display())),
        }
    }
    Ok(())
}

/// The exclusive lock of one run directory, held while this value lives.
#[derive(Debug)]
pub struct RunLock {
    _file: File,
}

impl RunLock {
    /// Takes the lock of `run_dir` for run `run_id`, writing the holder (pid and run id) into
    /// the lock file; fails, naming the holder, when another launch holds it.
    pub fn take(run_dir: &Path, run_id: &str) -> anyhow::Result<Self> {
        let path = lock_path(run_dir);
        let mut file = OpenOptions::new()
            .read(true)
            .write(true)
            .create(true)
            .truncate(false)
            .mode(0o600)
            .custom_flags(libc::O_NOFOLLOW)
            .open(&path)
            .with_context(|| format!("opening the run directory's lock {}", path.display()))?;
        match file.try_lock() {
            Ok(()) => {}
            Err(std::fs::TryLockError::WouldBlock) => {
                let mut holder = String::new();
                let _ = file.read_to_string(&mut holder);
                let holder = holder.trim();
                anyhow::bail!(
                    "run directory {} is in use by another launch ({}); choose another \
                     --run-dir or wait until that run has ended",
                    run_dir.display(),
                    match holder.is_empty() {
                        true => "holder unknown".to_string(),
                        false => holder.to_string(),
                    }
                );
            }
            Err(std::fs::TryLockError::Error(e)) => {
                return Err(e).with_context(|| format!("locking {}", path.display()));
            }
        }
        let holder = format!("pid {}, run {run_id}\n", std::process::id());
        file.set_len(0)
            .and_then(|()| file.rewind())
            .and_then(|()| file.write_all(holder.as_bytes()))
            .with_context(|| format!("writing {}", path.display()))?;
        Ok(Self { _file: file })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_second_lock_of_the_same_directory_is_refused_naming_the_holder() {
        let dir = std::env::temp_dir().join(format!("mpl-run-lock-{}", std::process::id()));
        private_dirs(&dir).unwrap();
        let first = RunLock::take(&dir, "run-a").unwrap();
        let err = RunLock::take(&dir, "run-b").unwrap_err().to_string();
        assert!(err.contains("in use by another launch"), "{err}");
        assert!(err.contains("run run-a"), "{err}");
        assert!(
            err.contains(&format!("pid {}", std::process::id())),
            "{err}"
        );
        drop(first);
        RunLock::take(&dir, "run-c").expect("free again once the holder is gone");
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
