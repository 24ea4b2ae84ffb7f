//! One service's latency file, `<run dir>/latency/<service>.json`: its histograms per hop,
//! its CPU affinity and its deadline misses. A restarted service adds to the file of its
//! predecessor; the launcher merges every file of the run.

use std::path::{Path, PathBuf};

use hdrhistogram::Histogram;
use serde_json::{json, Value};

use super::histogram::{add_json, new_histogram, to_json};
use super::{Kind, TopicLatency};

/// Which messages a histogram holds: kind, topic, publisher and subscriber.
#[derive(Debug, Clone, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub struct HopKey {
    /// Hop or end to end.
    pub kind: Kind,
    /// Topic name.
    pub topic: String,
    /// Publishing service.
    pub publisher: String,
    /// Receiving service.
    pub subscriber: String,
}

/// One histogram with its key and its lost-message count.
#[derive(Debug, Clone)]
pub struct HopRecord {
    /// Which hop.
    pub key: HopKey,
    /// Messages never received (sequence gaps; hop rows only).
    pub lost: u64,
    /// Latency, ns.
    pub histogram: Histogram<u64>,
}

/// What one service measured.
#[derive(Debug, Clone, Default)]
pub struct ServiceLatency {
    /// Service instance name.
    pub service: String,
    /// Process ids that wrote (more than one after restarts).
    pub pids: Vec<u32>,
    /// Wakeup mode name.
    pub wakeup: String,
    /// CPUs the process was allowed to run on (sched_getaffinity).
    pub cpu_affinity: Vec<usize>,
    /// Ticks whose deadline the service missed (see docs/latency.md).
    pub deadline_misses: u64,
    /// Histograms, sorted by key.
    pub hops: Vec<HopRecord>,
}

/// The latency file of `service` in `run_dir`.
pub fn path(run_dir: &Path, service: &str) -> PathBuf {
    run_dir.join("latency").join(format!("{service}.json"))
}

impl ServiceLatency {
    /// Adds the histograms of `topics` (received by `self.service`).
    pub fn add_topics<'a>(&mut self, topics: impl IntoIterator<Item = &'a TopicLatency>) {
        for t in topics {
            for (source, p) in t.publishers() {
                for (kind, h, lost) in [
                    (Kind::Hop, &p.hop, p.lost),
                    (Kind::EndToEnd, &p.end_to_end, 0),
                    (Kind::Transport, &p.transport, 0),
                    (Kind::Queue, &p.queue, 0),
                ] {
                    if h.is_empty() {
                        continue;
                    }
                    let key = HopKey {
                        kind,
                        topic: t.topic().name().to_string(),
                        publisher: source.name().to_string(),
                        subscriber: self.service.clone(),
                    };
                    self.add_hop(key, lost, h);
                }
            }
        }
    }

    /// Adds one histogram (merging with the one of the same key).
    pub fn add_hop(&mut self, key: HopKey, lost: u64, h: &Histogram<u64>) {
        match self.hops.binary_search_by(|r| r.key.cmp(&key)) {
            Ok(i) => {
                let r = &mut self.hops[i];
                r.lost += lost;
                // Same bounds on both sides: addition cannot fail.
                let _ = r.histogram.add(h);
            }
            Err(i) => {
                let mut histogram = new_histogram();
                let _ = histogram.add(h);
                self.hops.insert(
                    i,
                    HopRecord {
                        key,
                        lost,
                        histogram,
                    },
                );
            }
        }
    }

    /// Adds everything `other` measured (a restarted process of the same service).
    pub fn merge(&mut self, other: &ServiceLatency) {
        self.pids.extend(&other.pids);
        self.deadline_misses += other.deadline_misses;
        for r in &other.hops {
            self.add_hop(r.key.clone(), r.lost, &r.histogram);
        }
    }

    /// The file's JSON.
    pub fn to_json(&self) -> Value {
        json!({
            "service": self.service,
            "pids": self.pids,
            "wakeup": self.wakeup,
            "cpu_affinity": self.cpu_affinity,
            "deadline_misses": self.deadline_misses,
            "hops": self.hops.iter().map(hop_json).collect::<Vec<_>>(),
        })
    }

    /// Reads the JSON of [`Self::to_json`]; `None` when it is not of that form.
    pub fn from_json(v: &Value) -> Option<Self> {
        let mut out = Self {
            service: v["service"].as_str()?.to_string(),
            pids: v["pids"]
                .as_array()?
                .iter()
                .filter_map(|p| p.as_u64().map(|p| p as u32))
                .collect(),
            wakeup: v["wakeup"].as_str().unwrap_or_default().to_string(),
            cpu_affinity: v["cpu_affinity"]
                .as_array()?
                .iter()
                .filter_map(|c| c.as_u64().map(|c| c as usize))
                .collect(),
            deadline_misses: v["deadline_misses"].as_u64().unwrap_or(0),
            hops: Vec::new(),
        };
        for h in v["hops"].as_array()? {
            let key = hop_key(h)?;
            let mut histogram = new_histogram();
            add_json(&mut histogram, &h["counts"])?;
            out.add_hop(key, h["lost"].as_u64().unwrap_or(0), &histogram);
        }
        Some(out)
    }

    /// Reads a latency file.
    pub fn read(path: &Path) -> std::io::Result<Self> {
        let text = std::fs::read_to_string(path)?;
        serde_json::from_str::<Value>(&text)
            .ok()
            .as_ref()
            .and_then(Self::from_json)
            .ok_or_else(|| {
                std::io::Error::new(
                    std::io::ErrorKind::InvalidData,
                    format!("{}: not a latency file", path.display()),
                )
            })
    }

    /// Writes the file atomically (temporary file, then rename), adding to what an earlier
    /// process of the same service wrote there.
    pub fn write_merged(&self, path: &Path) -> std::io::Result<()> {
        let mut all = match Self::read(path) {
            Ok(earlier) if earlier.service == self.service => earlier,
            _ => Self {
                service: self.service.clone(),
                ..Self::default()
            },
        };
        all.merge(self);
        all.wakeup = self.wakeup.clone();
        all.cpu_affinity = self.cpu_affinity.clone();
        if let Some(dir) = path.parent() {
            std::fs::create_dir_all(dir)?;
        }
        let bytes = serde_json::to_vec(&all.to_json()).map_err(std::io::Error::from)?;
        mpl_files::write_atomic(path, &bytes)
    }
}

fn hop_json(r: &HopRecord) -> Value {
    json!({
        "kind": r.key.kind.name(),
        "topic": r.key.topic,
        "publisher": r.key.publisher,
        "subscriber": r.key.subscriber,
        "lost": r.lost,
        "counts": to_json(&r.histogram),
    })
}

/// The key of a hop object (`kind`, `topic`, `publisher`, `subscriber`).
pub fn hop_key(v: &Value) -> Option<HopKey> {
    Some(HopKey {
        kind: Kind::from_name(v["kind"].as_str()?)?,
        topic: v["topic"].as_str()?.to_string(),
        publisher: v["publisher"].as_str()?.to_string(),
        subscriber: v["subscriber"].as_str()?.to_string(),
    })
}

/// CPUs this process may run on.
pub fn cpu_affinity() -> Vec<usize> {
    // SAFETY: a zeroed cpu_set_t is a valid empty set; sched_getaffinity writes at most its size.
    unsafe {
        let mut set: libc::cpu_set_t = core::mem::zeroed();
        if libc::sched_getaffinity(0, core::mem::size_of::<libc::cpu_set_t>(), &mut set) != 0 {
            return Vec::new();
        }
        (0..libc::CPU_SETSIZE as usize)
            .filter(|&c| libc::CPU_ISSET(c, &set))
            .collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use mpl_schema::{Header, SourceId, Topic};

    fn measured(service: &str, samples: u64, latency_ns: u64) -> ServiceLatency {
        let mut t = TopicLatency::new(Topic::State);
        for seq in 0..samples {
            let h = Header {
                tick: seq,
                seq,
                publish_ns: 1_000,
                origin_ns: 1_000,
                source: SourceId::Physics as u32,
                reserved: 0,
            };
            t.record(&h, 1_000 + latency_ns, None);
        }
        let mut s = ServiceLatency {
            service: service.into(),
            pids: vec![42],
            wakeup: "event".into(),
            cpu_affinity: vec![0, 1],
            deadline_misses: 1,
            hops: Vec::new(),
        };
        s.add_topics([&t]);
        s
    }

    #[test]
    fn json_round_trip() {
        let s = measured("flocking", 10, 7_000);
        let back = ServiceLatency::from_json(&s.to_json()).unwrap();
        assert_eq!(back.service, "flocking");
        assert_eq!(back.cpu_affinity, vec![0, 1]);
        // The hop, and its queue wait (no message woke the receiver: no transport row).
        let kinds: Vec<Kind> = back.hops.iter().map(|h| h.key.kind).collect();
        assert_eq!(kinds, vec![Kind::Hop, Kind::Queue]);
        assert_eq!(back.hops[1].histogram.len(), 10);
        assert_eq!(back.hops[0].key.topic, "state");
        assert_eq!(back.hops[0].key.publisher, "physics");
        assert_eq!(back.hops[0].key.subscriber, "flocking");
        assert_eq!(back.hops[0].histogram.len(), 10);
    }

    #[test]
    fn a_restarted_service_adds_to_its_file() {
        let dir = std::env::temp_dir().join(format!("mpl-latency-file-{}", std::process::id()));
        let p = path(&dir, "oracle");
        let _ = std::fs::remove_file(&p);
        measured("oracle", 10, 7_000).write_merged(&p).unwrap();
        measured("oracle", 5, 9_000).write_merged(&p).unwrap();
        let back = ServiceLatency::read(&p).unwrap();
        assert_eq!(back.hops[0].histogram.len(), 15);
        assert_eq!(back.deadline_misses, 2);
        assert_eq!(back.pids, vec![42, 42]);
        let _ = std::fs::remove_dir_all(&dir);
    }

    #[test]
    fn this_process_has_an_affinity() {
        assert!(!cpu_affinity().is_empty());
    }
}
