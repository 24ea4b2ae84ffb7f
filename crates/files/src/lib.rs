//! Bounded reads of the files a user names, and atomic writes of the files the project makes.
//! A file (or a device such as `/dev/zero`, whose size the file system reports as 0) is read
//! up to a limit and refused past it, so a wrong path never grows memory until the kernel ends
//! the process; a file is written through a temporary file beside it and a rename, so no
//! reader sees half of it and a failed write (a full disk) leaves nothing behind. No other
//! `mpl-*` crate below it: every layer, the algorithm libraries included, may use it.

use std::fmt;
use std::fs::File;
use std::io::{self, Read, Write};
use std::os::unix::fs::OpenOptionsExt;
use std::path::{Path, PathBuf};

/// Largest launch file read, bytes (the default deployment is 3 KB).
pub const LAUNCH_FILE_LIMIT: u64 = 1 << 20;
/// Largest scene file read, bytes (1024 boxes and 64 targets, pretty-printed, are 0.3 MB).
pub const SCENE_FILE_LIMIT: u64 = 16 << 20;
/// Largest user file read, bytes (1,000,000 users, the most `mpl users sample` writes, are
/// about 190 MB; 20,000 are 3.8 MB).
pub const USER_FILE_LIMIT: u64 = 256 << 20;
/// Largest model file read, bytes (the default model is 47 KB).
pub const MODEL_FILE_LIMIT: u64 = 64 << 20;

/// A file past its limit; the `io::Error` payload of [`read_limited`] (kind `FileTooLarge`).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct TooLarge {
    /// The size the file system reports, when that is past the limit (a device reports 0).
    pub size: Option<u64>,
    /// The limit, bytes.
    pub limit: u64,
}

impl std::error::Error for TooLarge {}

impl fmt::Display for TooLarge {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self.size {
            Some(size) => write!(f, "the file is {}", bytes(size))?,
            None => write!(f, "the file goes on past the limit")?,
        }
        write!(
            f,
            "; allowed at most {} (is it the right file?)",
            bytes(self.limit)
        )
    }
}

/// `n` bytes, with MiB where that is shorter to read.
fn bytes(n: u64) -> String {
    if n >= 1 << 20 {
        format!("{n} bytes ({:.1} MiB)", n as f64 / (1u64 << 20) as f64)
    } else {
        format!("{n} bytes")
    }
}

/// The bytes of `path`, at most `limit` of them: a longer file (or an endless device) is an
/// error of kind `FileTooLarge` carrying [`TooLarge`], after reading no more than `limit + 1`.
pub fn read_limited(path: &Path, limit: u64) -> io::Result<Vec<u8>> {
    use std::os::unix::fs::FileTypeExt;
    // Opening a FIFO blocks until someone writes to it: refuse it (and a socket) before.
    let kind = std::fs::metadata(path)?.file_type();
    if kind.is_fifo() || kind.is_socket() {
        return Err(io::Error::new(
            io::ErrorKind::InvalidInput,
            "it is a FIFO or a socket, not a file (is it the right file?)",
        ));
    }
    let file = File::open(path)?;
    let size = file.metadata()?.len();
    let too_large =
        |size: Option<u64>| io::Error::new(io::ErrorKind::FileTooLarge, TooLarge { size, limit });
    if size > limit {
        return Err(too_large(Some(size)));
    }
    let mut out = Vec::with_capacity(size as usize);
    file.take(limit.saturating_add(1)).read_to_end(&mut out)?;
    if out.len() as u64 > limit {
        return Err(too_large(None));
    }
    Ok(out)
}

/// As [`read_limited`], as UTF-8 text (other bytes: an error of kind `InvalidData`).
pub fn read_text_limited(path: &Path, limit: u64) -> io::Result<String> {
    String::from_utf8(read_limited(path, limit)?).map_err(|_| {
        io::Error::new(
            io::ErrorKind::InvalidData,
            "the file is not UTF-8 text (is it the right file?)",
        )
    })
}

/// The temporary file [`write_atomic`] writes `path` through: `.NAME.tmp.PID` beside it.
pub fn temporary_for(path: &Path) -> PathBuf {
    let name = path
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_default();
    path.with_file_name(format!(".{name}.tmp.{}", std::process::id()))
}

/// Writes `bytes` to `path` through a temporary file beside it (created anew with the mode
/// the umask leaves, never through a link) and a rename; on failure the temporary file is
/// removed and the OS error returned.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> io::Result<()> {
    let mut file = AtomicFile::create(path)?;
    file.write_all(bytes)?;
    file.commit()
}

/// A file written as [`write_atomic`] writes one, for output too large to hold in memory:
/// the bytes go to the temporary file beside `path` ([`temporary_for`]), [`AtomicFile::commit`]
/// renames it onto `path`, and dropping it uncommitted (an error on the way) removes it, so
/// `path` is whole or untouched.
pub struct AtomicFile {
    path: PathBuf,
    tmp: PathBuf,
    file: Option<File>,
}

impl AtomicFile {
    /// Creates the temporary file for `path` (anew, with the mode the umask leaves, never
    /// through a link).
    pub fn create(path: &Path) -> io::Result<Self> {
        let tmp = temporary_for(path);
        // One left by an earlier process of the same id.
        let _ = std::fs::remove_file(&tmp);
        let file = std::fs::OpenOptions::new()
            .write(true)
            .create_new(true)
            .mode(0o666)
            .custom_flags(O_NOFOLLOW)
            .open(&tmp)?;
        Ok(Self {
            path: path.to_path_buf(),
            tmp,
            file: Some(file),
        })
    }

    /// The file that will appear.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// Renames the temporary file onto the path (on failure it is removed).
    pub fn commit(mut self) -> io::Result<()> {
        drop(self.file.take());
        std::fs::rename(&self.tmp, &self.path)
        // Drop removes the temporary file when the rename failed (and finds none otherwise).
    }

    fn file(&mut self) -> io::Result<&mut File> {
        self.file
            .as_mut()
            .ok_or_else(|| io::Error::other("the atomic file was already committed"))
    }
}

impl Write for AtomicFile {
    fn write(&mut self, buf: &[u8]) -> io::Result<usize> {
        self.file()?.write(buf)
    }
    fn flush(&mut self) -> io::Result<()> {
        self.file()?.flush()
    }
}

impl io::Seek for AtomicFile {
    fn seek(&mut self, pos: io::SeekFrom) -> io::Result<u64> {
        self.file()?.seek(pos)
    }
}

impl Drop for AtomicFile {
    fn drop(&mut self) {
        drop(self.file.take());
        let _ = std::fs::remove_file(&self.tmp);
    }
}

/// `O_NOFOLLOW` of Linux (the same on every architecture it runs on).
const O_NOFOLLOW: i32 = 0o400000;

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_failed_atomic_write_leaves_no_temporary_file_and_a_good_one_replaces_the_file() {
        let dir = tempfile::tempdir().unwrap();
        let f = dir.path().join("summary.json");
        write_atomic(&f, b"one").unwrap();
        write_atomic(&f, b"two").unwrap();
        assert_eq!(std::fs::read(&f).unwrap(), b"two");
        // A folder where the file should go: the rename fails, after the write succeeded.
        let target = dir.path().join("busy.json");
        std::fs::create_dir_all(target.join("inside")).unwrap();
        assert!(write_atomic(&target, b"{}").is_err());
        let mut left: Vec<_> = std::fs::read_dir(dir.path())
            .unwrap()
            .flatten()
            .map(|e| e.file_name())
            .collect();
        left.sort();
        assert_eq!(left, ["busy.json", "summary.json"]);
    }

    #[test]
    fn an_atomic_file_dropped_uncommitted_leaves_the_old_file_untouched() {
        let dir = tempfile::tempdir().unwrap();
        let f = dir.path().join("export.mcap");
        std::fs::write(&f, b"old").unwrap();
        let mut a = AtomicFile::create(&f).unwrap();
        a.write_all(b"half").unwrap();
        assert_eq!(
            std::fs::read(&f).unwrap(),
            b"old",
            "nothing seen before the commit"
        );
        drop(a);
        assert_eq!(std::fs::read(&f).unwrap(), b"old");
        let mut a = AtomicFile::create(&f).unwrap();
        a.write_all(b"new").unwrap();
        a.commit().unwrap();
        assert_eq!(std::fs::read(&f).unwrap(), b"new");
        let left: Vec<_> = std::fs::read_dir(dir.path()).unwrap().flatten().collect();
        assert_eq!(left.len(), 1, "no temporary file left");
    }

    #[test]
    fn a_fifo_is_refused_without_waiting_for_a_writer() {
        let dir = tempfile::tempdir().unwrap();
        let fifo = dir.path().join("fifo");
        let made = std::process::Command::new("mkfifo")
            .arg(&fifo)
            .status()
            .unwrap();
        assert!(made.success());
        let e = read_limited(&fifo, 1000).unwrap_err();
        assert_eq!(e.kind(), io::ErrorKind::InvalidInput, "{e}");
    }

    #[test]
    fn an_endless_device_is_refused_after_the_limit() {
        let e = read_limited(Path::new("/dev/zero"), 1000).unwrap_err();
        assert_eq!(e.kind(), io::ErrorKind::FileTooLarge);
        assert_eq!(
            e.to_string(),
            "the file goes on past the limit; allowed at most 1000 bytes (is it the right file?)"
        );
    }

    #[test]
    fn a_file_up_to_the_limit_is_read_and_one_past_it_refused_with_its_size() {
        let dir = tempfile::tempdir().unwrap();
        let f = dir.path().join("f");
        std::fs::write(&f, vec![b'x'; 3 << 20]).unwrap();
        assert_eq!(read_limited(&f, 3 << 20).unwrap().len(), 3 << 20);
        let e = read_limited(&f, (3 << 20) - 1).unwrap_err();
        assert!(
            e.to_string()
                .starts_with("the file is 3145728 bytes (3.0 MiB); allowed at most 3145727"),
            "{e}"
        );
        std::fs::write(&f, [0xff, 0xfe]).unwrap();
        let e = read_text_limited(&f, 10).unwrap_err();
        assert_eq!(e.kind(), io::ErrorKind::InvalidData);
    }
}
