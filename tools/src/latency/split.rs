//! The tables of `mpl latency` beyond the hop percentiles: each hop split into transport
//! (publish to the receiver's wakeup) and queue wait (wakeup to use), each stage's time per
//! tick, and the critical-path line.

use mpl_runtime::latency::table::{align, human_ns, Row, KEY_HEAD};
use serde_json::Value;

/// One line per hop: its total, then transport and queue wait.
pub fn hops(rows: &[Row]) -> String {
    let find = |kind: &str, r: &Row| {
        rows.iter().find(|o| {
            o.kind == kind
                && (&o.topic, &o.publisher, &o.subscriber)
                    == (&r.topic, &r.publisher, &r.subscriber)
        })
    };
    let mut lines: Vec<Vec<String>> = vec![KEY_HEAD
        .into_iter()
        .chain([
            "p50",
            "p99",
            "max",
            "|",
            "woke",
            "transport p50",
            "p99",
            "|",
            "queue p50",
            "p99",
        ])
        .map(str::to_string)
        .collect()];
    for r in rows.iter().filter(|r| r.kind == "hop") {
        let mut l = r.key_cells();
        l.extend([
            human_ns(r.p.p50_ns),
            human_ns(r.p.p99_ns),
            human_ns(r.p.max_ns),
        ]);
        match find("transport", r) {
            Some(t) => l.extend([
                "|".to_string(),
                t.p.count.to_string(),
                human_ns(t.p.p50_ns),
                human_ns(t.p.p99_ns),
            ]),
            None => l.extend(["|".to_string(), "0".into(), "-".into(), "-".into()]),
        }
        match find("queue", r) {
            Some(q) => l.extend(["|".to_string(), human_ns(q.p.p50_ns), human_ns(q.p.p99_ns)]),
            None => l.extend(["|".to_string(), "-".into(), "-".into()]),
        }
        lines.push(l);
    }
    align(&lines, 4)
}

/// On several hosts: which hops crossed between hosts, and how their clocks were handled
/// (docs/hosts.md); None on one host.
pub fn cross_host(doc: &Value) -> Option<String> {
    let mut out = String::new();
    for h in doc["hops"]
        .as_array()?
        .iter()
        .filter(|h| h["kind"] == "hop")
    {
        let Some(hosts) = h["hosts"].as_array() else {
            continue;
        };
        let host = |i: usize| {
            hosts
                .get(i)
                .and_then(Value::as_str)
                .unwrap_or("?")
                .to_string()
        };
        let clocks = match h["clocks"].as_str() {
            Some("shared") => "clocks shared (one kernel): one-way, exact".to_string(),
            Some("corrected") => format!(
                "clocks differ: corrected by {} (measured offset, ± {})",
                human_ns(h["clock_shift_ns"].as_i64().unwrap_or(0).unsigned_abs()),
                human_ns(h["clock_uncertainty_ns"].as_u64().unwrap_or(0))
            ),
            _ => "clocks unknown".into(),
        };
        out.push_str(&format!(
            "  {} {} -> {}: host {} -> {}, {clocks}\n",
            h["topic"].as_str().unwrap_or("?"),
            h["publisher"].as_str().unwrap_or("?"),
            h["subscriber"].as_str().unwrap_or("?"),
            host(0),
            host(1)
        ));
    }
    (!out.is_empty()).then(|| format!("cross-host hops (through the tunnel):\n{out}"))
}

/// One line per end-to-end row (state published to the answer received).
pub fn end_to_end(rows: &[Row]) -> String {
    let chosen: Vec<Row> = rows
        .iter()
        .filter(|r| r.kind == "end_to_end")
        .cloned()
        .collect();
    match chosen.is_empty() {
        true => String::new(),
        false => mpl_runtime::latency::table::render(&chosen),
    }
}

/// Each stage's compute, publish and wait per tick (from the run's trace), or None when the
/// run was not traced.
pub fn stages(doc: &Value) -> Option<String> {
    let stages = doc["stages"].as_object()?;
    let cell = |v: &Value, k: &str| v[k].as_u64().map_or("-".to_string(), human_ns);
    let mut lines: Vec<Vec<String>> = vec![[
        "stage",
        "ticks",
        "compute p50",
        "p99",
        "max",
        "|",
        "publish p50",
        "p99",
        "|",
        "wait p50",
        "p99",
        "|",
        "sleep p50",
        "p99",
    ]
    .iter()
    .map(|s| s.to_string())
    .collect()];
    for (name, s) in stages {
        lines.push(vec![
            name.clone(),
            s["ticks"].to_string(),
            cell(&s["compute"], "p50_ns"),
            cell(&s["compute"], "p99_ns"),
            cell(&s["compute"], "max_ns"),
            "|".into(),
            cell(&s["publish"], "p50_ns"),
            cell(&s["publish"], "p99_ns"),
            "|".into(),
            cell(&s["wait"], "p50_ns"),
            cell(&s["wait"], "p99_ns"),
            "|".into(),
            cell(&s["sleep"], "p50_ns"),
            cell(&s["sleep"], "p99_ns"),
        ]);
    }
    Some(align(&lines, 1))
}

/// The critical-path line, if the run was traced.
pub fn critical_path(doc: &Value) -> Option<String> {
    doc["critical_path"]["line"].as_str().map(str::to_string)
}
