//! `mpl latency RUN_DIR [--png OUT]`: the latency table of a finished run (from its
//! `latency.json`) and, with `--png`, a percentile figure of its hops, one panel per group.

pub(crate) mod panels;
pub(crate) mod plot;
mod split;

use std::path::Path;

use anyhow::{bail, Context};
use hdrhistogram::Histogram;
use mpl_runtime::latency::histogram;
use mpl_runtime::latency::table::{Percentiles, Row};
use serde_json::Value;

/// One hop of a run: its row and its histogram.
pub struct Hop {
    /// The table row.
    pub row: Row,
    /// The distribution, ns.
    pub histogram: Histogram<u64>,
}

/// Reads `<run dir>/latency.json`.
pub fn read(run_dir: &Path) -> anyhow::Result<Value> {
    let path = run_dir.join("latency.json");
    let text = std::fs::read_to_string(&path).with_context(|| {
        format!(
            "cannot read {} (written by `mpl launch` at the end of a run)",
            path.display()
        )
    })?;
    serde_json::from_str(&text).with_context(|| format!("{} is not JSON", path.display()))
}

/// The hops of a latency document, in file order.
pub fn hops(doc: &Value) -> anyhow::Result<Vec<Hop>> {
    let Some(list) = doc["hops"].as_array() else {
        bail!("latency.json has no 'hops' list");
    };
    let mut out = Vec::new();
    for h in list {
        let key = mpl_runtime::latency::file::hop_key(h)
            .with_context(|| format!("a hop without kind/topic/publisher/subscriber: {h}"))?;
        let histogram = histogram::from_json(&h["counts"])
            .with_context(|| format!("hop {}/{}: bad 'counts'", key.topic, key.publisher))?;
        let Some(p) = Percentiles::of(&histogram) else {
            continue;
        };
        out.push(Hop {
            row: Row {
                kind: key.kind.name().to_string(),
                topic: key.topic,
                publisher: key.publisher,
                subscriber: key.subscriber,
                p,
            },
            histogram,
        });
    }
    Ok(out)
}

/// The lines printed above the table: run, machine, pinning and deadline misses.
fn context_lines(doc: &Value) -> String {
    let m = &doc["machine"];
    let mut s = format!(
        "run {}: mode {}, wakeup {}, {} robots, tick {} s x speed {}\nmachine: {}\n",
        doc["run_id"].as_str().unwrap_or("?"),
        doc["mode"].as_str().unwrap_or("?"),
        doc["wakeup"].as_str().unwrap_or("?"),
        doc["robots"],
        doc["tick_s"],
        doc["speed"],
        mpl_launcher::latency::machine_text(m),
    );
    if let Some(services) = doc["services"].as_object() {
        for (name, v) in services {
            let cpu = match v["cpu"].as_u64() {
                Some(c) => format!("pinned to CPU {c}"),
                None => "not pinned".to_string(),
            };
            s.push_str(&format!(
                "  {name}: {cpu} (affinity {}), deadline misses {}\n",
                v["cpu_affinity"], v["deadline_misses"]
            ));
        }
    }
    s
}

/// Runs `mpl latency`.
pub fn run(run_dir: &Path, png: Option<&Path>) -> anyhow::Result<i32> {
    let doc = read(run_dir)?;
    let hops = hops(&doc)?;
    print!("{}", context_lines(&doc));
    if hops.is_empty() {
        println!("no latency samples were recorded");
        return Ok(1);
    }
    let rows: Vec<Row> = hops.iter().map(|h| h.row.clone()).collect();
    print!("{}", split::hops(&rows));
    if let Some(text) = split::cross_host(&doc) {
        print!("{text}");
    }
    print!("{}", split::end_to_end(&rows));
    match split::stages(&doc) {
        Some(t) => print!("per tick (from trace.json):\n{t}"),
        None => println!("no per-stage times: the run was not traced (run.trace = false)"),
    }
    if let Some(line) = split::critical_path(&doc) {
        println!("{line}");
    }
    if let Some(out) = png {
        for note in plot::percentiles_png(&hops, &doc, run_dir, out)? {
            println!("note: {note}");
        }
        println!("plot written to {}", out.display());
    }
    Ok(0)
}
