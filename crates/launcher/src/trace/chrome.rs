//! `trace.json` in the Chrome trace-event format (the JSON object form), which Perfetto UI
//! (ui.perfetto.dev) and `chrome://tracing` open: one process for the run, one thread track
//! per service, one complete slice (`"ph": "X"`) per span, and a flow arrow (`"s"` at the
//! publish, `"f"` at the receipt) from each message's publish to each service that took it.
//!
//! Times are microseconds since the run's first span (CLOCK_MONOTONIC, whose origin is kept
//! in `otherData.t0_ns`).

use std::fmt::Write;

use mpl_runtime::trace::{Span, SpanKind};
use mpl_schema::SourceId;

use super::{Publishes, Track};

/// The tracks' services in display order: the registry's built-in order, then users' nodes.
pub fn services(tracks: &[Track]) -> Vec<String> {
    let mut names: Vec<String> = tracks.iter().map(|t| t.service.clone()).collect();
    names.sort_by_key(|n| {
        let built_in = mpl_config::registry::BUILT_IN
            .iter()
            .position(|b| b.name == n.as_str());
        (built_in.unwrap_or(usize::MAX), n.clone())
    });
    names.dedup();
    names
}

/// The slice name of a span: `wait command`, `publish state`, `compute`, `sleep`.
fn slice_name(s: &Span) -> String {
    match s.topic {
        Some(t) => format!("{} {}", s.kind.name(), t.name()),
        None => s.kind.name().to_string(),
    }
}

/// Microseconds since `t0` with nanosecond digits.
fn us(ns: u64, t0: u64) -> String {
    let d = ns.saturating_sub(t0);
    format!("{}.{:03}", d / 1_000, d % 1_000)
}

/// The most spans the file holds (about 150 MB of JSON, what Perfetto UI opens in a browser):
/// a longer run's file holds its first `MAX_SPANS` spans, and `otherData.spans_left_out` says
/// how many were left out (the stage times and the critical path use them all).
pub const MAX_SPANS: usize = 1_000_000;

/// The start time from which spans are left out (`u64::MAX`: none).
fn cutoff(tracks: &[Track]) -> u64 {
    let mut starts: Vec<u64> = tracks
        .iter()
        .flat_map(|t| t.spans.iter().map(|s| s.start_ns))
        .collect();
    if starts.len() <= MAX_SPANS {
        return u64::MAX;
    }
    *starts.select_nth_unstable(MAX_SPANS).1
}

/// The whole document.
pub fn render(tracks: &[Track], publishes: &Publishes, run_id: &str) -> String {
    let names = services(tracks);
    let tid = |service: &str| names.iter().position(|n| n == service).map_or(0, |i| i + 1);
    let t0 = tracks
        .iter()
        .flat_map(|t| t.spans.iter().map(|s| s.start_ns))
        .min()
        .unwrap_or(0);
    let mut out = String::with_capacity(1 << 20);
    let run = serde_json::to_string(&format!("mpl run {run_id}")).expect("a string");
    let cutoff = cutoff(tracks);
    out.push_str("{\"displayTimeUnit\":\"ns\",\"traceEvents\":[\n");
    let _ = write!(
        out,
        "{{\"ph\":\"M\",\"name\":\"process_name\",\"pid\":1,\"tid\":0,\"args\":{{\"name\":{run}}}}}"
    );
    for (i, n) in names.iter().enumerate() {
        let name = serde_json::to_string(n).expect("a string");
        let _ = write!(
            out,
            ",\n{{\"ph\":\"M\",\"name\":\"thread_name\",\"pid\":1,\"tid\":{},\"args\":{{\"name\":{name}}}}}",
            i + 1
        );
        let _ = write!(
            out,
            ",\n{{\"ph\":\"M\",\"name\":\"thread_sort_index\",\"pid\":1,\"tid\":{},\"args\":{{\"sort_index\":{}}}}}",
            i + 1,
            i + 1
        );
    }
    let mut flow_id = 0u64;
    for track in tracks {
        let me = tid(&track.service);
        for s in track.spans.iter().filter(|s| s.start_ns < cutoff) {
            if s.kind == SpanKind::Receive {
                let Some((t, i)) = publishes.of_message(tracks, s) else {
                    continue;
                };
                let p = &tracks[t].spans[i];
                let topic = s.topic.map_or("?", |t| t.name());
                flow_id += 1;
                // The start inside the publish slice, the end just inside the slice that took
                // it (a wait ends at the moment the message was taken).
                let start = p.start_ns + (p.end_ns - p.start_ns) / 2;
                let end = s.end_ns.saturating_sub(1).max(start);
                let _ = write!(
                    out,
                    ",\n{{\"ph\":\"s\",\"name\":\"{topic}\",\"cat\":\"message\",\"id\":{flow_id},\"pid\":1,\"tid\":{},\"ts\":{}}}",
                    tid(&tracks[t].service),
                    us(start, t0)
                );
                let _ = write!(
                    out,
                    ",\n{{\"ph\":\"f\",\"bp\":\"e\",\"name\":\"{topic}\",\"cat\":\"message\",\"id\":{flow_id},\"pid\":1,\"tid\":{me},\"ts\":{},\"args\":{{\"seq\":{},\"woke_ns\":{}}}}}",
                    us(end, t0),
                    s.seq,
                    s.start_ns
                );
                continue;
            }
            let peer = SourceId::from_u32(u32::from(s.peer)).map_or("", |p| p.name());
            let _ = write!(
                out,
                ",\n{{\"ph\":\"X\",\"name\":\"{}\",\"cat\":\"{}\",\"pid\":1,\"tid\":{me},\"ts\":{},\"dur\":{},\"args\":{{\"tick\":{},\"pid\":{}",
                slice_name(s),
                s.kind.name(),
                us(s.start_ns, t0),
                us(s.end_ns, s.start_ns),
                s.tick,
                track.pid
            );
            if matches!(s.kind, SpanKind::Wait | SpanKind::Publish) {
                let _ = write!(out, ",\"seq\":{}", s.seq);
            }
            if !peer.is_empty() {
                let _ = write!(out, ",\"from\":\"{peer}\"");
            }
            out.push_str("}}");
        }
    }
    let left_out: usize = tracks
        .iter()
        .map(|t| t.spans.iter().filter(|s| s.start_ns >= cutoff).count())
        .sum();
    let _ = write!(
        out,
        "\n],\"otherData\":{{\"run_id\":{},\"clock\":\"CLOCK_MONOTONIC\",\"t0_ns\":{t0},\"spans_left_out\":{left_out}}}}}\n",
        serde_json::to_string(run_id).expect("a string")
    );
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use mpl_schema::Topic;

    fn span(
        kind: SpanKind,
        tick: u64,
        start: u64,
        end: u64,
        topic: Option<Topic>,
        seq: u64,
    ) -> Span {
        Span {
            kind,
            tick,
            start_ns: start,
            end_ns: end,
            topic,
            peer: SourceId::Physics as u8,
            seq,
        }
    }

    #[test]
    fn slices_tracks_and_flows_are_well_formed_json() {
        let tracks = vec![
            Track {
                service: "physics".into(),
                source: SourceId::Physics,
                pid: 10,
                spans: vec![span(
                    SpanKind::Publish,
                    0,
                    1_000,
                    3_000,
                    Some(Topic::State),
                    0,
                )],
            },
            Track {
                service: "flocking".into(),
                source: SourceId::Flocking,
                pid: 11,
                spans: vec![
                    span(SpanKind::Wait, 0, 500, 5_000, Some(Topic::State), 0),
                    span(SpanKind::Receive, 0, 4_000, 5_000, Some(Topic::State), 0),
                    span(SpanKind::Compute, 0, 5_000, 9_000, None, 0),
                ],
            },
        ];
        let text = render(&tracks, &Publishes::of(&tracks), "r1");
        let doc: serde_json::Value = serde_json::from_str(&text).expect("JSON");
        let events = doc["traceEvents"].as_array().unwrap();
        let ph = |p: &str| events.iter().filter(|e| e["ph"] == p).count();
        assert_eq!(ph("X"), 3);
        assert_eq!((ph("s"), ph("f")), (1, 1));
        let names: Vec<_> = events
            .iter()
            .filter(|e| e["name"] == "thread_name")
            .map(|e| {
                (
                    e["tid"].as_u64().unwrap(),
                    e["args"]["name"].as_str().unwrap(),
                )
            })
            .collect();
        assert_eq!(names, vec![(1, "physics"), (2, "flocking")]);
        let flow_end = events.iter().find(|e| e["ph"] == "f").unwrap();
        assert_eq!(flow_end["tid"], 2);
        // 1 ns before the receipt, in µs since the first span (500 ns).
        assert_eq!(
            flow_end["ts"].as_f64().unwrap(),
            4.499,
            "just inside the wait"
        );
        let wait = events.iter().find(|e| e["name"] == "wait state").unwrap();
        assert_eq!(wait["dur"].as_f64().unwrap(), 4.5);
        assert_eq!(wait["args"]["from"], "physics");
    }
}
