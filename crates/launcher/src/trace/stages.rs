//! Each stage's time per tick, from its spans: compute, publish, wait and sleep summed over
//! the spans of one tick, as p50 / p99 / max over the ticks it handled.

use std::collections::BTreeMap;

use hdrhistogram::Histogram;
use mpl_runtime::latency::histogram::new_histogram;
use mpl_runtime::latency::table::Percentiles;
use mpl_runtime::trace::{Span, SpanKind};
use serde_json::{json, Value};

use super::Track;

/// The kinds summed per tick, in table order (publish with its notify).
pub const KINDS: [SpanKind; 4] = [
    SpanKind::Compute,
    SpanKind::Publish,
    SpanKind::Wait,
    SpanKind::Sleep,
];

/// Per-tick sums of one service: one histogram per kind of [`KINDS`].
pub struct StageTimes {
    /// Ticks handled.
    pub ticks: u64,
    /// The usual step between the ticks it handled (median; 1: every tick, the planner: its
    /// planning period).
    pub stride: u64,
    /// Per kind, the time per tick, ns.
    pub per_tick: [Histogram<u64>; 4],
}

/// One tick a service handled: its number and, per kind of [`KINDS`], its time in it, ns.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct TickTimes {
    /// The tick.
    pub tick: u64,
    /// Per kind of [`KINDS`], ns (a publish's notify counts with it).
    pub ns: [u64; 4],
}

/// The ticks of one process's spans: each run of consecutive spans of one tick (receipts left
/// out: they lie inside the others) summed per kind. The one per-tick rule of the stage
/// table and of the rerun log's `/latency/stages`.
pub fn per_tick(spans: &[Span]) -> Vec<TickTimes> {
    let spans: Vec<Span> = spans
        .iter()
        .filter(|s| s.kind != SpanKind::Receive)
        .copied()
        .collect();
    spans
        .chunk_by(|a, b| a.tick == b.tick)
        .map(|tick| {
            let mut ns = [0u64; 4];
            for s in tick {
                let kind = match s.kind {
                    SpanKind::Notify => SpanKind::Publish,
                    k => k,
                };
                if let Some(i) = KINDS.iter().position(|k| *k == kind) {
                    ns[i] += s.end_ns.saturating_sub(s.start_ns);
                }
            }
            TickTimes {
                tick: tick[0].tick,
                ns,
            }
        })
        .collect()
}

/// Per-tick times of every service (its processes together), by service name.
pub fn times(tracks: &[Track]) -> BTreeMap<String, StageTimes> {
    let mut out: BTreeMap<String, StageTimes> = BTreeMap::new();
    for track in tracks {
        let st = out
            .entry(track.service.clone())
            .or_insert_with(|| StageTimes {
                ticks: 0,
                stride: 1,
                per_tick: std::array::from_fn(|_| new_histogram()),
            });
        let ticks = per_tick(&track.spans);
        let mut steps: Vec<u64> = ticks
            .windows(2)
            .filter(|w| w[1].tick > w[0].tick)
            .map(|w| w[1].tick - w[0].tick)
            .collect();
        steps.sort_unstable();
        if let Some(m) = steps.get(steps.len() / 2) {
            st.stride = st.stride.max(*m);
        }
        for t in &ticks {
            st.ticks += 1;
            for (h, ns) in st.per_tick.iter_mut().zip(t.ns) {
                h.saturating_record(ns);
            }
        }
    }
    out
}

/// p50, p99, max and mean of a histogram, ns.
pub fn summary(h: &Histogram<u64>) -> Value {
    match Percentiles::of(h) {
        Some(p) => {
            json!({"p50_ns": p.p50_ns, "p99_ns": p.p99_ns, "max_ns": p.max_ns, "mean_ns": p.mean_ns})
        }
        None => Value::Null,
    }
}

/// The `stages` block of `latency.json` from [`times`]: per service, ticks, stride and the
/// per-tick times.
pub fn of(times: &BTreeMap<String, StageTimes>) -> Value {
    let mut doc = serde_json::Map::new();
    for (name, st) in times {
        let mut entry = serde_json::Map::new();
        entry.insert("ticks".into(), json!(st.ticks));
        entry.insert("stride".into(), json!(st.stride));
        for (h, kind) in st.per_tick.iter().zip(KINDS) {
            // A kind the stage never had (most have no sleeps) has no entry.
            if h.max() > 0 {
                entry.insert(kind.name().into(), summary(h));
            }
        }
        doc.insert(name.clone(), Value::Object(entry));
    }
    Value::Object(doc)
}

#[cfg(test)]
mod tests {
    use super::*;
    use mpl_schema::SourceId;

    fn span(kind: SpanKind, tick: u64, start: u64, end: u64) -> Span {
        Span {
            kind,
            tick,
            start_ns: start,
            end_ns: end,
            topic: None,
            peer: 0,
            seq: 0,
        }
    }

    #[test]
    fn a_tick_sums_its_spans_of_each_kind() {
        let spans = vec![
            span(SpanKind::Wait, 1, 0, 100),
            span(SpanKind::Compute, 1, 100, 1_100),
            span(SpanKind::Receive, 1, 150, 160),
            span(SpanKind::Compute, 1, 1_200, 2_200),
            span(SpanKind::Publish, 1, 2_200, 2_300),
            span(SpanKind::Wait, 2, 3_000, 3_500),
            span(SpanKind::Compute, 2, 3_500, 4_500),
        ];
        let tracks = vec![Track {
            service: "flocking".into(),
            source: SourceId::Flocking,
            pid: 1,
            spans,
        }];
        let t = times(&tracks);
        let f = &t["flocking"];
        assert_eq!(f.ticks, 2);
        assert_eq!(f.stride, 1);
        let compute = &f.per_tick[0];
        assert_eq!(compute.len(), 2);
        assert_eq!(compute.max(), compute.highest_equivalent(2_000));
        assert_eq!(compute.min(), compute.lowest_equivalent(1_000));
    }
}
