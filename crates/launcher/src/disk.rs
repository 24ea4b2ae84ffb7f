//! A full disk, as the launcher names it when a service dies of one.

use std::ffi::CString;
use std::os::unix::ffi::OsStrExt;
use std::path::Path;
use std::process::ExitStatus;

use mpl_config::run_dir::EXIT_NO_SPACE;

/// Bytes free to this user and in all on the file system of `dir`.
pub fn space(dir: &Path) -> Option<(u64, u64)> {
    let c = CString::new(dir.as_os_str().as_bytes()).ok()?;
    // SAFETY: statvfs writes only into the zeroed struct we pass; `c` is NUL-terminated.
    let mut st: libc::statvfs = unsafe { std::mem::zeroed() };
    if unsafe { libc::statvfs(c.as_ptr(), &mut st) } != 0 {
        return None;
    }
    let unit = st.f_frsize as u64;
    Some((st.f_bavail as u64 * unit, st.f_blocks as u64 * unit))
}

/// What to add to a dead service's exit reason when the disk of the run directory is full:
/// the service said so (exit code [`EXIT_NO_SPACE`]) or the file system has no byte left.
pub fn note(status: &ExitStatus, run_dir: &Path) -> Option<String> {
    let space = space(run_dir);
    let said = status.code() == Some(EXIT_NO_SPACE);
    if !said && space.is_none_or(|(free, _)| free > 0) {
        return None;
    }
    let figures = space
        .map(|(free, total)| format!(" ({} KiB free of {} KiB)", free / 1024, total / 1024))
        .unwrap_or_default();
    Some(format!(
        "the disk is full: no space left on device writing the run directory {}{figures}",
        run_dir.display()
    ))
}
