//! The critical path of a tick: which stage bounds the tick rate.
//!
//! Lockstep: a physics tick runs from its `state` publish to the next one. The path is
//! walked back from physics' wait that ended last in the tick: that message's publish, the
//! publisher's last wait before it, that message's publish, ... until physics' own `state`.
//! Each stage on the path is charged from the end of that wait to the moment its message was
//! sent (its compute and publish); the gaps from a send to the wait it ended are transport
//! and wakeups (the publisher's notify among them); physics is charged its publish and what
//! follows its last wait.
//!
//! Real time: physics sleeps to the next period; the period bounds the tick rate unless a
//! stage's compute and publish per tick reach it.

use std::collections::BTreeMap;

use hdrhistogram::Histogram;
use mpl_config::launch_file::Mode;
use mpl_runtime::latency::histogram::new_histogram;
use mpl_runtime::latency::table::human_ns;
use mpl_runtime::trace::{Span, SpanKind};
use mpl_schema::Topic;
use serde_json::{json, Value};

use super::stages::StageTimes;
use super::{Publishes, Track};

/// Charged to transport and wakeups in [`Tick::shares`].
pub const TRANSPORT: &str = "transport";

/// The critical path of one physics tick.
#[derive(Debug, Clone, PartialEq)]
pub struct Tick {
    /// The tick.
    pub tick: u64,
    /// State publish to the next state publish, ns.
    pub tick_ns: u64,
    /// The services on the path, physics first and last.
    pub chain: Vec<String>,
    /// Per service (and [`TRANSPORT`]), ns on the path; they sum to `tick_ns`.
    pub shares: BTreeMap<String, u64>,
    /// The durations of the spans on the path (publish and compute slices), ns: at most
    /// `tick_ns`.
    pub spans_ns: u64,
}

/// The time in [from, to] of the compute, publish and notify spans of `spans`, summed.
fn work_between(spans: &[Span], from: u64, to: u64) -> u64 {
    spans
        .iter()
        .filter(|s| {
            matches!(
                s.kind,
                SpanKind::Compute | SpanKind::Publish | SpanKind::Notify
            )
        })
        .map(|s| s.end_ns.min(to).saturating_sub(s.start_ns.max(from)))
        .sum()
}

/// The last wait of `spans[..before]` (by index), within `lookback` spans.
fn last_wait(spans: &[Span], before: usize) -> Option<usize> {
    let lookback = 64;
    (before.saturating_sub(lookback)..before)
        .rev()
        .find(|&i| matches!(spans[i].kind, SpanKind::Wait | SpanKind::Sleep))
}

/// The critical paths of every physics tick of a lockstep run.
pub fn lockstep_ticks(tracks: &[Track], publishes: &Publishes) -> Vec<Tick> {
    let Some(p) = tracks.iter().position(|t| t.service == "physics") else {
        return Vec::new();
    };
    let physics = &tracks[p].spans;
    let starts: Vec<usize> = (0..physics.len())
        .filter(|&i| physics[i].kind == SpanKind::Publish && physics[i].topic == Some(Topic::State))
        .collect();
    let mut out = Vec::new();
    for w in starts.windows(2) {
        let (first, next) = (w[0], w[1]);
        let (head, tick_end) = (&physics[first], physics[next].start_ns);
        let mut shares: BTreeMap<String, u64> = BTreeMap::new();
        let mut chain = vec!["physics".to_string()];
        let mut spans_ns = 0;
        // Physics' wait that ended last in this tick.
        let last = (first..next)
            .filter(|&i| physics[i].kind == SpanKind::Wait)
            .max_by_key(|&i| physics[i].end_ns);
        let Some(last) = last else { continue };
        let tail_from = physics[last].end_ns;
        *shares.entry("physics".into()).or_default() += tick_end - tail_from;
        spans_ns += work_between(&physics[first..next], tail_from, tick_end);
        // Walk back from the message that ended it.
        let mut taken = physics[last];
        let mut reached = tail_from;
        for _ in 0..16 {
            let Some((t, i)) = publishes.of_message(tracks, &taken) else {
                break;
            };
            let spans = &tracks[t].spans;
            let publish = spans[i];
            *shares.entry(TRANSPORT.into()).or_default() += reached.saturating_sub(publish.end_ns);
            if t == p {
                // Physics' own state: the path's head.
                break;
            }
            let from = last_wait(spans, i).map_or(publish.start_ns, |w| spans[w].end_ns);
            let from = from.max(head.end_ns).min(publish.end_ns);
            *shares.entry(tracks[t].service.clone()).or_default() += publish.end_ns - from;
            spans_ns += work_between(&spans[i.saturating_sub(64)..=i], from, publish.end_ns);
            chain.push(tracks[t].service.clone());
            reached = from;
            match last_wait(spans, i).map(|w| spans[w]) {
                Some(w) if w.kind == SpanKind::Wait && w.end_ns > head.end_ns => taken = w,
                // A sleep, or a message older than this tick: the path starts here.
                _ => {
                    *shares.entry(TRANSPORT.into()).or_default() +=
                        from.saturating_sub(head.end_ns);
                    break;
                }
            }
        }
        let head_ns = head.end_ns - head.start_ns;
        *shares.entry("physics".into()).or_default() += head_ns;
        spans_ns += head_ns;
        chain.push("physics".into());
        chain.reverse();
        chain.dedup();
        out.push(Tick {
            tick: head.tick,
            tick_ns: tick_end - head.start_ns,
            chain,
            shares,
            spans_ns,
        });
    }
    out
}

/// The `critical_path` block of `latency.json`, with its one-line reading in `line`.
pub fn of(
    tracks: &[Track],
    publishes: &Publishes,
    times: &BTreeMap<String, StageTimes>,
    mode: Mode,
    period_ns: u64,
) -> Value {
    match mode {
        Mode::Lockstep => lockstep(&lockstep_ticks(tracks, publishes)),
        Mode::Realtime => realtime(times, period_ns),
    }
}

fn p50(h: &Histogram<u64>) -> u64 {
    h.value_at_quantile(0.5)
}

fn lockstep(ticks: &[Tick]) -> Value {
    if ticks.is_empty() {
        return json!({"mode": "lockstep", "ticks": 0, "line": "lockstep: no complete physics tick was traced"});
    }
    let mut tick = new_histogram();
    let mut total: BTreeMap<&str, u64> = BTreeMap::new();
    let mut chains: BTreeMap<&[String], u64> = BTreeMap::new();
    for t in ticks {
        tick.saturating_record(t.tick_ns);
        for (k, v) in &t.shares {
            *total.entry(k).or_default() += v;
        }
        *chains.entry(&t.chain).or_default() += 1;
    }
    let sum: u64 = total.values().sum::<u64>().max(1);
    let share = |k: &str| total.get(k).copied().unwrap_or(0) as f64 / sum as f64;
    let chain = chains
        .iter()
        .max_by_key(|(_, n)| **n)
        .map(|(c, _)| c.to_vec())
        .unwrap_or_default();
    let bound = total
        .iter()
        .filter(|(k, _)| **k != TRANSPORT)
        .max_by_key(|(_, v)| **v)
        .map(|(k, _)| k.to_string())
        .unwrap_or_default();
    let mut parts: Vec<(&str, u64)> = total.iter().map(|(k, v)| (*k, *v)).collect();
    parts.sort_by_key(|p| std::cmp::Reverse(p.1));
    let shares_text: Vec<String> = parts
        .iter()
        .map(|(k, _)| format!("{k} {:.0} %", 100.0 * share(k)))
        .collect();
    let bound_text = if share(TRANSPORT) > share(&bound) {
        format!("transport and wakeups bound the tick rate (then {bound})")
    } else {
        format!("{bound} bounds the tick rate")
    };
    let line = format!(
        "lockstep critical path {}, tick p50 {}: {}; {bound_text}",
        chain.join(" → "),
        human_ns(p50(&tick)),
        shares_text.join(", ")
    );
    json!({
        "mode": "lockstep",
        "ticks": ticks.len(),
        "tick_p50_ns": p50(&tick),
        "chain": chain,
        "shares": parts.iter().map(|(k, _)| (k.to_string(), json!(share(k)))).collect::<serde_json::Map<_, _>>(),
        "bound_by": bound,
        "line": line,
    })
}

fn realtime(times: &BTreeMap<String, StageTimes>, period_ns: u64) -> Value {
    // A stage's busy time per tick it handles (compute and publish, p99) against its budget:
    // the period times its stride (the planner has a planning period for each plan).
    let busiest = times
        .iter()
        .map(|(name, st)| {
            let mut busy = st.per_tick[0].clone();
            let _ = busy.add(&st.per_tick[1]);
            let p99 = busy.value_at_quantile(0.99);
            let budget = period_ns.max(1) * st.stride.max(1);
            (name.clone(), p99, budget, p99 as f64 / budget as f64)
        })
        .max_by(|a, b| a.3.total_cmp(&b.3));
    let Some((stage, busy, budget, frac)) = busiest else {
        return json!({"mode": "realtime", "line": "realtime: no stage was traced"});
    };
    let per = match budget / period_ns.max(1) {
        1 => "per tick".to_string(),
        n => format!("per {n} ticks"),
    };
    let (bound, line) = if frac >= 1.0 {
        (
            stage.clone(),
            format!(
                "realtime: {stage} bounds the tick rate: its compute and publish (p99 {}) reach its budget ({} {per})",
                human_ns(busy),
                human_ns(budget)
            ),
        )
    } else {
        (
            "period".to_string(),
            format!(
                "realtime: the period ({}) bounds the tick rate; the busiest stage is {stage} (compute and publish p99 {}, {:.0} % of its {} {per})",
                human_ns(period_ns),
                human_ns(busy),
                100.0 * frac,
                human_ns(budget)
            ),
        )
    };
    json!({"mode": "realtime", "period_ns": period_ns, "busiest": stage, "busiest_p99_ns": busy, "budget_ns": budget, "bound_by": bound, "line": line})
}

#[cfg(test)]
mod tests {
    use super::*;
    use mpl_schema::SourceId;

    fn span(
        kind: SpanKind,
        start: u64,
        end: u64,
        topic: Option<Topic>,
        peer: SourceId,
        seq: u64,
    ) -> Span {
        Span {
            kind,
            tick: seq,
            start_ns: start,
            end_ns: end,
            topic,
            peer: peer as u8,
            seq,
        }
    }

    #[test]
    fn the_path_runs_back_through_the_stages_and_sums_to_the_tick() {
        use SpanKind::*;
        let (s, f) = (Some(Topic::State), Some(Topic::Command));
        let physics = vec![
            span(Publish, 0, 10, s, SourceId::Physics, 0),
            span(Wait, 10, 200, f, SourceId::Flocking, 0),
            span(Compute, 200, 260, None, SourceId::Physics, 0),
            span(Publish, 270, 280, s, SourceId::Physics, 1),
            span(Wait, 280, 300, f, SourceId::Flocking, 1),
            span(Publish, 400, 410, s, SourceId::Physics, 2),
        ];
        let flocking = vec![
            span(Wait, 0, 30, s, SourceId::Physics, 0),
            span(Compute, 30, 150, None, SourceId::Physics, 0),
            span(Publish, 150, 160, f, SourceId::Physics, 0),
            span(Wait, 281, 290, s, SourceId::Physics, 1),
            span(Publish, 290, 295, f, SourceId::Physics, 1),
        ];
        let tracks = vec![
            Track {
                service: "physics".into(),
                source: SourceId::Physics,
                pid: 1,
                spans: physics,
            },
            Track {
                service: "flocking".into(),
                source: SourceId::Flocking,
                pid: 2,
                spans: flocking,
            },
        ];
        let ticks = lockstep_ticks(&tracks, &Publishes::of(&tracks));
        assert_eq!(ticks.len(), 2);
        let t = &ticks[0];
        assert_eq!(t.tick_ns, 270);
        assert_eq!(t.chain, vec!["physics", "flocking", "physics"]);
        assert_eq!(
            t.shares["flocking"], 130,
            "from its wait's end to its publish's end"
        );
        assert_eq!(t.shares["physics"], 10 + 70, "its publish and its tail");
        assert_eq!(t.shares.values().sum::<u64>(), t.tick_ns);
        assert_eq!(t.spans_ns, 10 + 120 + 10 + 60);
        assert!(t.spans_ns <= t.tick_ns);
        // The first tick alone: flocking's 130 of 270 ns (the second is physics' long tail).
        let doc = lockstep(&ticks[..1]);
        assert_eq!(doc["bound_by"], "flocking");
        assert!(
            doc["line"].as_str().unwrap().contains("flocking bounds"),
            "{}",
            doc["line"]
        );
    }
}
