//! `latency.json` of a run: the latency files of every service merged into one table (p50,
//! p90, p99, p99.9, max and count per hop), with the run mode, the wakeup mode, each
//! service's core pinning and deadline misses, and the machine; the same, without the
//! histogram buckets, as the `latency` block of `summary.json`.

use std::path::Path;

use mpl_runtime::latency::file::{self, ServiceLatency};
use mpl_runtime::latency::histogram;
use mpl_runtime::latency::table::Percentiles;
use mpl_runtime::RunSpec;
use serde_json::{json, Value};

use crate::launch_file::{cpu, Loaded};

/// The machine the run ran on: CPU model (from /proc/cpuinfo), CPUs online, kernel.
pub fn machine() -> Value {
    let cpuinfo = std::fs::read_to_string("/proc/cpuinfo").unwrap_or_default();
    let model = cpuinfo
        .lines()
        .find(|l| l.starts_with("model name"))
        .and_then(|l| l.split_once(':'))
        .map(|(_, m)| m.trim().to_string());
    let kernel = std::fs::read_to_string("/proc/sys/kernel/osrelease")
        .ok()
        .map(|k| k.trim().to_string());
    json!({"cpu_model": model, "cpus_online": cpu::online_cpus(), "kernel": kernel})
}

/// Merges the latency files of `services` into the run's latency document (with buckets).
pub fn merge(run_dir: &Path, loaded: &Loaded, spec: &RunSpec, services: &[String]) -> Value {
    let mut all = ServiceLatency::default();
    let mut per_service = serde_json::Map::new();
    for name in services {
        let requested = loaded.service(name).and_then(|s| cpu::requested(&s.cpu));
        let entry = match ServiceLatency::read(&file::path(run_dir, name)) {
            Ok(s) => {
                all.merge(&s);
                json!({
                    "cpu": requested,
                    "cpu_affinity": s.cpu_affinity,
                    "pids": s.pids,
                    "deadline_misses": s.deadline_misses,
                })
            }
            Err(e) => json!({"cpu": requested, "error": e.to_string()}),
        };
        per_service.insert(name.clone(), entry);
    }
    let hops: Vec<Value> = all
        .hops
        .iter()
        .filter_map(|r| {
            let p = Percentiles::of(&r.histogram)?;
            Some(json!({
                "kind": r.key.kind.name(),
                "topic": r.key.topic,
                "publisher": r.key.publisher,
                "subscriber": r.key.subscriber,
                "count": p.count,
                "lost": r.lost,
                "p50_ns": p.p50_ns,
                "p90_ns": p.p90_ns,
                "p99_ns": p.p99_ns,
                "p999_ns": p.p999_ns,
                "max_ns": p.max_ns,
                "mean_ns": p.mean_ns,
                "counts": histogram::to_json(&r.histogram),
            }))
        })
        .collect();
    let f = &loaded.file;
    json!({
        "run_id": spec.run_id,
        "mode": f.run.mode.name(),
        "wakeup": spec.wakeup.name(),
        "tick_s": f.run.tick_s.get_ref(),
        "speed": f.run.speed.get_ref(),
        "robots": f.scenario.robots.get_ref(),
        "machine": machine(),
        "services": per_service,
        "hops": hops,
    })
}

/// The document without the histogram buckets (for `summary.json`).
pub fn without_buckets(doc: &Value) -> Value {
    let mut d = doc.clone();
    if let Some(hops) = d["hops"].as_array_mut() {
        for h in hops {
            if let Some(o) = h.as_object_mut() {
                o.remove("counts");
            }
        }
    }
    d
}

/// Writes `<run dir>/latency.json` and adds the `latency` block to `summary.json` (which
/// must have been written).
pub fn write(
    run_dir: &Path,
    loaded: &Loaded,
    spec: &RunSpec,
    services: &[String],
) -> anyhow::Result<()> {
    let doc = merge(run_dir, loaded, spec, services);
    crate::run_dir::write_json(&run_dir.join("latency.json"), &doc)?;
    let summary_path = run_dir.join("summary.json");
    let text = std::fs::read_to_string(&summary_path)?;
    let mut summary: Value = serde_json::from_str(&text)?;
    summary["latency"] = without_buckets(&doc);
    crate::run_dir::write_json(&summary_path, &summary)
}
