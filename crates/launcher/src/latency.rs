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

use mpl_config::launch_file::{cpu, Loaded};

/// The machine the run ran on: CPU model (from /proc/cpuinfo), CPUs online, kernel and idle
/// driver (on a KVM guest, whether an idle vCPU polls before it halts sets the wakeup latency).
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
    json!({"cpu_model": model, "cpus_online": cpu::online_cpus(), "kernel": kernel, "cpuidle": cpuidle()})
}

/// The cpuidle driver and governor, and the guest's halt-poll limit where the haltpoll driver
/// has one (`/sys/module/haltpoll/parameters/guest_halt_poll_ns`); null fields where absent.
fn cpuidle() -> Value {
    let read = |p: &str| {
        std::fs::read_to_string(p)
            .ok()
            .map(|v| v.trim().to_string())
    };
    let sys = "/sys/devices/system/cpu/cpuidle";
    json!({
        "driver": read(&format!("{sys}/current_driver")),
        "governor": read(&format!("{sys}/current_governor_ro"))
            .or_else(|| read(&format!("{sys}/current_governor"))),
        "guest_halt_poll_ns": read("/sys/module/haltpoll/parameters/guest_halt_poll_ns")
            .and_then(|v| v.parse::<u64>().ok()),
    })
}

/// One line naming the machine of a latency document's `machine` object, as the tables print
/// it: "AMD EPYC, 2 CPUs online, Linux 6.1, cpuidle haltpoll (halt poll 0 ns)".
pub fn machine_text(m: &Value) -> String {
    let mut s = format!(
        "{}, {} CPUs online, Linux {}",
        m["cpu_model"].as_str().unwrap_or("unknown CPU"),
        m["cpus_online"],
        m["kernel"].as_str().unwrap_or("?"),
    );
    let idle = &m["cpuidle"];
    if let Some(d) = idle["driver"].as_str() {
        s.push_str(&format!(", cpuidle {d}"));
        if let Some(ns) = idle["guest_halt_poll_ns"].as_u64() {
            s.push_str(&format!(" (halt poll {ns} ns)"));
        }
    }
    s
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

/// Writes `<run dir>/latency.json` and adds the `latency` block to `summary` (`summary.json`
/// or a host's `host.json`, which must have been written).
pub fn write(
    run_dir: &Path,
    loaded: &Loaded,
    spec: &RunSpec,
    services: &[String],
    summary: &str,
) -> anyhow::Result<()> {
    let mut doc = merge(run_dir, loaded, spec, services);
    crate::hosts::annotate_hops(&mut doc, loaded, run_dir);
    if let Err(e) = crate::trace::write(run_dir, loaded, &spec.run_id, &mut doc) {
        crate::say(&format!("trace.json not written: {e:#}"));
    }
    mpl_config::run_dir::write_json(&run_dir.join("latency.json"), &doc)?;
    let summary_path = run_dir.join(summary);
    let text = std::fs::read_to_string(&summary_path)?;
    let mut summary: Value = serde_json::from_str(&text)?;
    summary["latency"] = without_buckets(&doc);
    mpl_config::run_dir::write_json(&summary_path, &summary)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_machine_line_names_the_idle_driver_and_its_halt_poll() {
        let m = json!({"cpu_model": "AMD EPYC", "cpus_online": 2, "kernel": "6.1",
            "cpuidle": {"driver": "haltpoll", "governor": "haltpoll", "guest_halt_poll_ns": 0}});
        assert_eq!(
            machine_text(&m),
            "AMD EPYC, 2 CPUs online, Linux 6.1, cpuidle haltpoll (halt poll 0 ns)"
        );
        let m = json!({"cpu_model": null, "cpus_online": 4, "kernel": "6.1",
            "cpuidle": {"driver": "intel_idle", "governor": "menu", "guest_halt_poll_ns": null}});
        assert_eq!(
            machine_text(&m),
            "unknown CPU, 4 CPUs online, Linux 6.1, cpuidle intel_idle"
        );
        // What this machine reports has the same shape.
        assert!(machine()["cpuidle"].is_object());
    }
}
