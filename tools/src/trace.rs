//! `mpl trace RUN_DIR [--ticks A..B] [--out FILE]`: writes a run's timeline from its span files
//! again, all of it or the ticks A to B (a long run's `trace.json` holds its first million
//! spans; a window of ticks shows any part of it), in the Chrome trace-event format.

use std::ops::RangeInclusive;
use std::path::{Path, PathBuf};

use anyhow::{bail, Context};
use mpl_launcher::trace::{chrome, load, Publishes};

/// Parses `A..B` (inclusive, A ≤ B).
pub fn parse_ticks(text: &str) -> anyhow::Result<RangeInclusive<u64>> {
    let bad = || {
        anyhow::anyhow!("--ticks {text:?}: give the first and last tick as A..B (e.g. 100..200)")
    };
    let (a, b) = text.split_once("..").ok_or_else(bad)?;
    let (a, b): (u64, u64) = (
        a.trim().parse().map_err(|_| bad())?,
        b.trim().parse().map_err(|_| bad())?,
    );
    if a > b {
        bail!("--ticks {text:?}: the first tick {a} is after the last {b}");
    }
    Ok(a..=b)
}

/// The run's id: from its latency.json or summary.json, else the folder's name.
fn run_id(run_dir: &Path) -> String {
    ["latency.json", "summary.json"]
        .iter()
        .filter_map(|f| std::fs::read_to_string(run_dir.join(f)).ok())
        .filter_map(|t| serde_json::from_str::<serde_json::Value>(&t).ok())
        .find_map(|v| v["run_id"].as_str().map(str::to_string))
        .unwrap_or_else(|| {
            run_dir
                .file_name()
                .map_or("run".into(), |n| n.to_string_lossy().into_owned())
        })
}

/// Runs `mpl trace`.
pub fn run(run_dir: &Path, ticks: Option<&str>, out: Option<PathBuf>) -> anyhow::Result<i32> {
    let window = ticks.map(parse_ticks).transpose()?;
    let mut tracks = load(run_dir)?;
    if tracks.is_empty() {
        bail!(
            "{} holds no span files: the run was not traced (run.trace = false) or is not a run directory",
            mpl_runtime::trace::file::dir(run_dir).display()
        );
    }
    if let Some(w) = &window {
        for t in &mut tracks {
            t.spans.retain(|s| w.contains(&s.tick));
        }
        tracks.retain(|t| !t.spans.is_empty());
        if tracks.is_empty() {
            bail!("no span of the run is in ticks {}..{}", w.start(), w.end());
        }
    }
    let out = out.unwrap_or_else(|| match &window {
        Some(w) => run_dir.join(format!("trace-{}-{}.json", w.start(), w.end())),
        None => run_dir.join("trace.json"),
    });
    let text = chrome::render(&tracks, &Publishes::of(&tracks), &run_id(run_dir));
    mpl_config::run_dir::write_atomic(&out, text.as_bytes())
        .with_context(|| format!("writing {}", out.display()))?;
    let spans: usize = tracks.iter().map(|t| t.spans.len()).sum();
    println!(
        "{} spans of {} services{} written to {} (open it in Perfetto UI or chrome://tracing)",
        spans,
        chrome::services(&tracks).len(),
        window.map_or(String::new(), |w| format!(
            ", ticks {}..{}",
            w.start(),
            w.end()
        )),
        out.display()
    );
    Ok(0)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_window_of_ticks_is_a_to_b() {
        assert_eq!(parse_ticks("100..200").unwrap(), 100..=200);
        assert_eq!(parse_ticks(" 5 .. 5").unwrap(), 5..=5);
        for bad in ["100", "a..b", "-1..3", "..4"] {
            let e = parse_ticks(bad).unwrap_err().to_string();
            assert!(e.contains("A..B"), "{bad}: {e}");
        }
        assert!(parse_ticks("9..3")
            .unwrap_err()
            .to_string()
            .contains("after"));
    }
}
