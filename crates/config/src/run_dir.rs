//! Files of a run directory: written atomically so that no reader ever sees half a file, and
//! no temporary file is left when a write fails (a full disk).

use std::path::{Path, PathBuf};

/// The exit code of a service that stopped because the disk of its run directory is full
/// (EX_IOERR of sysexits.h); the launcher says so.
pub const EXIT_NO_SPACE: i32 = 74;

/// A file of the run directory that could not be written.
#[derive(Debug, thiserror::Error)]
#[error("{} writing {}", describe_io(.cause), .path.display())]
pub struct WriteError {
    /// The file.
    pub path: PathBuf,
    /// The OS error.
    pub cause: std::io::Error,
}

impl WriteError {
    /// True when the file system is full (or the user's quota is used up).
    pub fn disk_full(&self) -> bool {
        is_disk_full(&self.cause)
    }
}

/// True when `e` says the file system is full (ENOSPC) or the quota used up (EDQUOT).
pub fn is_disk_full(e: &std::io::Error) -> bool {
    matches!(e.raw_os_error(), Some(libc::ENOSPC) | Some(libc::EDQUOT))
}

/// True when an error (or one of its causes) is a full disk.
pub fn error_is_disk_full(e: &anyhow::Error) -> bool {
    e.chain().any(|c| {
        c.downcast_ref::<WriteError>()
            .is_some_and(WriteError::disk_full)
            || c.downcast_ref::<std::io::Error>().is_some_and(is_disk_full)
    })
}

/// An OS error as the messages say it: "no space left on device", ...
pub fn describe_io(e: &std::io::Error) -> String {
    match e.raw_os_error() {
        Some(libc::ENOSPC) => "no space left on device".into(),
        Some(libc::EDQUOT) => "disk quota exceeded".into(),
        _ => e.to_string(),
    }
}

/// Writes `bytes` to `path` atomically ([`mpl_files::write_atomic`]: no temporary file left on
/// failure); the error names `path` and the cause.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> Result<(), WriteError> {
    mpl_files::write_atomic(path, bytes).map_err(|cause| WriteError {
        path: path.to_path_buf(),
        cause,
    })
}

/// Writes `value` as pretty JSON to `path`, atomically.
pub fn write_json(path: &Path, value: &serde_json::Value) -> anyhow::Result<()> {
    let mut text = serde_json::to_string_pretty(value)?;
    text.push('\n');
    Ok(write_atomic(path, text.as_bytes())?)
}

/// The launch file as used by the run.
pub fn launch_file(run_dir: &Path) -> PathBuf {
    run_dir.join("launch.toml")
}

/// Where service `name` leaves its exit report.
pub fn service_report(run_dir: &Path, name: &str) -> PathBuf {
    run_dir.join("services").join(format!("{name}.json"))
}

/// Where service `name` writes its log.
pub fn service_log(run_dir: &Path, name: &str) -> PathBuf {
    run_dir.join("logs").join(format!("{name}.log"))
}

/// A file under `services/` that serves a service's restarts within one run.
pub fn restart_file(run_dir: &Path, file: &str) -> PathBuf {
    run_dir.join("services").join(file)
}

/// Where physics leaves the reports of a series' missions (`run.series`).
pub fn missions_dir(run_dir: &Path) -> PathBuf {
    run_dir.join("services").join("missions")
}

/// The report of mission `n` (0-based) of a series.
pub fn mission_report(run_dir: &Path, n: usize) -> PathBuf {
    missions_dir(run_dir).join(format!("{n:04}.json"))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_failed_write_names_the_file_and_leaves_no_temporary_file() {
        let dir = std::env::temp_dir().join(format!("mpl-run-dir-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        // A folder where the file should go: the rename fails, after the write succeeded.
        let target = dir.join("summary.json");
        std::fs::create_dir_all(target.join("inside")).unwrap();
        let err = write_atomic(&target, b"{}").unwrap_err();
        assert!(err.to_string().contains("summary.json"), "{err}");
        let left: Vec<_> = std::fs::read_dir(&dir).unwrap().flatten().collect();
        assert_eq!(left.len(), 1, "only the folder is left: {left:?}");
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn a_full_disk_is_named_so() {
        let e = WriteError {
            path: "/run/x/summary.json".into(),
            cause: std::io::Error::from_raw_os_error(libc::ENOSPC),
        };
        assert!(e.disk_full());
        assert_eq!(
            e.to_string(),
            "no space left on device writing /run/x/summary.json"
        );
        assert!(error_is_disk_full(&anyhow::Error::new(e)));
    }
}
