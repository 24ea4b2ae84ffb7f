//! The `.spans` files of a run: `<run dir>/trace/<service>.<pid>.spans`, a flat list of
//! [`Span`] records (one file per process: a restarted service writes a new one).

use std::path::{Path, PathBuf};

use super::Span;

/// The span file of `service`'s process `pid` in the trace directory `dir`.
pub fn path(dir: &Path, service: &str, pid: u32) -> PathBuf {
    dir.join(format!("{service}.{pid}.spans"))
}

/// The trace directory of a run.
pub fn dir(run_dir: &Path) -> PathBuf {
    run_dir.join("trace")
}

/// Service name and pid of a span file's name, if it is one.
pub fn parse_name(path: &Path) -> Option<(String, u32)> {
    let name = path.file_name()?.to_str()?.strip_suffix(".spans")?;
    let (service, pid) = name.rsplit_once('.')?;
    Some((service.to_string(), pid.parse().ok()?))
}

/// Every span file in `dir` with its service and pid, sorted by service then pid.
pub fn list(dir: &Path) -> std::io::Result<Vec<(String, u32, PathBuf)>> {
    let mut out = Vec::new();
    let entries = match std::fs::read_dir(dir) {
        Ok(e) => e,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(out),
        Err(e) => return Err(e),
    };
    for entry in entries {
        let path = entry?.path();
        if let Some((service, pid)) = parse_name(&path) {
            out.push((service, pid, path));
        }
    }
    out.sort();
    Ok(out)
}

/// The spans of one file. A last record cut short (a process killed mid-write) is left out;
/// a record that is not a span is an error naming the file and its offset.
pub fn read(path: &Path) -> std::io::Result<Vec<Span>> {
    let bytes = std::fs::read(path)?;
    let mut out = Vec::with_capacity(bytes.len() / Span::BYTES);
    for (i, chunk) in bytes.chunks_exact(Span::BYTES).enumerate() {
        let record: &[u8; Span::BYTES] = chunk.try_into().expect("exact chunk");
        match Span::from_bytes(record) {
            Some(s) => out.push(s),
            None => {
                return Err(std::io::Error::new(
                    std::io::ErrorKind::InvalidData,
                    format!(
                        "{}: byte {} is not a span record (kind {}, topic {})",
                        path.display(),
                        i * Span::BYTES,
                        record[32],
                        record[33]
                    ),
                ))
            }
        }
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn file_names_carry_service_and_pid() {
        let p = path(Path::new("/r/trace"), "physics", 4242);
        assert_eq!(p, Path::new("/r/trace/physics.4242.spans"));
        assert_eq!(parse_name(&p), Some(("physics".to_string(), 4242)));
        assert_eq!(
            parse_name(Path::new("/r/trace/my.node.17.spans"))
                .unwrap()
                .0,
            "my.node"
        );
        assert_eq!(parse_name(Path::new("/r/trace/physics.spans")), None);
        assert_eq!(parse_name(Path::new("/r/trace/physics.1.json")), None);
    }
}
