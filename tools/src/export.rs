//! `mpl export RECORDING.mcap --out FILE.mcap`: the recording with a standard encoding (JSON
//! messages, JSON Schemas) for Foxglove and other MCAP tools.

use std::path::Path;

use mpl_record::Recording;
use mpl_schema::Topic;

/// Checks the paths, exports with a progress bar (over the recorded states, on a terminal)
/// and says what it wrote. Exit code 2 for bad input (nothing is written), 1 when the
/// recording is damaged (its readable part is exported) or the export cannot be written
/// (nothing is), else 0.
pub fn run(file: &Path, out: &Path) -> anyhow::Result<i32> {
    let rec = match check(file, out) {
        Ok(rec) => rec,
        Err(msg) => {
            eprintln!("error: {msg}");
            return Ok(2);
        }
    };
    let shown = file.display();
    let end = rec.end().clone();
    let bar = indicatif::ProgressBar::new(end.states);
    bar.set_style(
        indicatif::ProgressStyle::with_template(
            "[mpl] exporting {bar:30} {pos}/{len} states ({per_sec}, {eta} left)",
        )
        .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar()),
    );
    let started = std::time::Instant::now();
    let done = mpl_record::export(&rec, out, |t| {
        if t == Topic::State {
            bar.inc(1);
        }
    });
    bar.finish_and_clear();
    let done = match done {
        Ok(d) => d,
        Err(e) => {
            eprintln!("error: cannot export {shown}: {e}; nothing was written");
            return Ok(1);
        }
    };
    let total: u64 = done.messages.values().sum();
    eprintln!(
        "[mpl] exported {total} messages ({} states) of {shown} to {} ({} bytes, JSON with JSON \
         Schemas) in {:.2} s",
        done.messages.get(&Topic::State).copied().unwrap_or(0),
        out.display(),
        done.bytes,
        started.elapsed().as_secs_f64()
    );
    if done.not_finite > 0 {
        eprintln!(
            "[mpl] warning: {} numbers were NaN or infinite (JSON has neither): written as null",
            done.not_finite
        );
    }
    if let Some(d) = &end.damage {
        eprintln!(
            "error: {shown} ends at tick {}: {} ({}); exported up to there",
            end.last_state_tick.unwrap_or(0),
            d.kind.name(),
            d.detail
        );
        return Ok(1);
    }
    Ok(0)
}

/// The recording, read, once `file` and `out` are usable; else the message naming what is
/// wrong.
fn check(file: &Path, out: &Path) -> Result<Recording, String> {
    if out.as_os_str().is_empty() {
        return Err("--out is empty; name the file to write (e.g. export.mcap)".to_string());
    }
    if out.is_dir() {
        return Err(format!(
            "--out {}: is a directory; name the file to write (e.g. {}/export.mcap)",
            out.display(),
            out.display()
        ));
    }
    let parent = match out.parent() {
        Some(p) if !p.as_os_str().is_empty() => p,
        _ => Path::new("."),
    };
    if !parent.is_dir() {
        return Err(format!(
            "--out {}: the folder {} does not exist",
            out.display(),
            parent.display()
        ));
    }
    if let (Ok(a), Ok(b)) = (file.canonicalize(), out.canonicalize()) {
        if a == b {
            return Err(format!(
                "--out {} is the recording itself; write the export to another file",
                out.display()
            ));
        }
    }
    Recording::open(file).map_err(|e| format!("cannot export {e}"))
}
