//! `mpl launch FILE --host NAME`: this host's part of a run spread over several (docs/hosts.md).
//! The launcher starts the tunnel first, then this host's services; it waits for the other
//! hosts' services through their health notices (which cross the tunnel like every topic),
//! watches their heartbeats (a host whose services all go silent is lost, and the run stops
//! with that reason), and at the end hands its services' reports to the owner (the host of
//! physics), which writes them into its run directory before `summary.json`.

use std::collections::BTreeMap;
use std::path::Path;
use std::time::{Duration, Instant};

use anyhow::Context;
use mpl_config::launch_file::Loaded;
use mpl_hosts::handover::{self, Incoming};
use mpl_hosts::note::{get, ChunkKind};
use mpl_hosts::{HostPlan, Plan, Tls};
use mpl_runtime::Runtime;

use crate::child::Supervised;
use crate::say;

/// The environment variable that names a service's host (set by `mpl launch --host`).
pub const HOST_VAR: &str = "MPL_HOST";

/// How long a host that does not own the run lets its services answer physics' final state
/// after physics' last notice (which, small, can overtake the state through the tunnel).
pub const FINAL_STATE_SETTLE: Duration = Duration::from_millis(500);

/// The name of the tunnel process among a host's services.
pub const TUNNEL: &str = "tunnel";

/// The run's hosts as seen from `host`.
pub fn plan(loaded: &Loaded, host: &str) -> anyhow::Result<Plan> {
    let owner = loaded
        .owner_host()
        .context("this launch file declares no [hosts]")?
        .to_string();
    let hosts = loaded
        .hosts()
        .keys()
        .map(|k| {
            let (listen, tls) = loaded.host(k.get_ref()).unwrap_or_default();
            HostPlan {
                name: k.get_ref().clone(),
                listen,
                tls: tls.map(|[root_ca, cert, key]| Tls { root_ca, cert, key }),
            }
        })
        .collect();
    Ok(Plan {
        host: host.to_string(),
        owner,
        hosts,
        launch_hash: mpl_schema::layout::fnv1a64(loaded.text.as_bytes()),
    })
}

/// Checks `--host NAME` against the launch file: Ok(None) runs every service here.
pub fn chosen(loaded: &Loaded, host: Option<&str>) -> Result<Option<String>, String> {
    let names = || {
        loaded
            .hosts()
            .keys()
            .map(|k| k.get_ref().as_str())
            .collect::<Vec<_>>()
            .join(", ")
    };
    match host {
        None => Ok(None),
        Some(h) if loaded.hosts().is_empty() => Err(format!(
            "--host {h}: {} declares no [hosts]; remove --host to run every service here",
            loaded.file.name.get_ref()
        )),
        Some(h) if loaded.hosts().keys().any(|k| k.get_ref() == h) => Ok(Some(h.to_string())),
        Some(h) => Err(format!("--host {h}: unknown host; declared: {}", names())),
    }
}

/// The launcher's list for host `host`: the tunnel, then every service in start order, those
/// of other hosts watched rather than started.
pub(crate) fn services(loaded: &Loaded, host: &str) -> Vec<Supervised> {
    let mut out = vec![Supervised::new(TUNNEL, Default::default(), None)];
    for n in &loaded.order {
        let section = loaded.service(n).cloned().unwrap_or_default();
        let mut s = Supervised::new(n, section, loaded.user_node(n).cloned());
        match loaded.host_of(n) {
            Some(h) if h != host => s.remote = Some(h.to_string()),
            _ => {}
        }
        out.push(s);
    }
    out
}

/// Hands this host's reports to the owner and waits (at most `limit`) for its receipt.
pub(crate) fn hand_over(
    rt: &Runtime,
    run_dir: &Path,
    plan: &Plan,
    services: &[Supervised],
    limit: Duration,
) -> anyhow::Result<()> {
    let files = mpl_hosts::topics::files(rt.node())?;
    let publisher = files.publisher()?;
    let acks = files.subscriber()?;
    let mut names = Vec::new();
    for s in services.iter().filter(|s| s.remote.is_none()) {
        for name in [
            format!("services/{}.json", s.name),
            format!("latency/{}.json", s.name),
        ] {
            if let Ok(bytes) = std::fs::read(run_dir.join(&name)) {
                names.push((name, bytes));
            }
        }
    }
    let send = |c: mpl_hosts::note::FileChunk| -> anyhow::Result<()> {
        publisher
            .send_copy(c)
            .map(|_| ())
            .map_err(|e| anyhow::anyhow!("hand over a file: {e:?}"))
    };
    let t0 = Instant::now();
    let mut last_sent = None::<Instant>;
    loop {
        // Sent again every second until the owner acknowledges: a part lost on the way (a
        // tunnel that was still connecting) arrives the next time.
        if last_sent.is_none_or(|t| t.elapsed() > Duration::from_secs(1)) {
            for (name, bytes) in &names {
                for c in handover::chunks(&plan.host, &plan.owner, name, bytes) {
                    send(c)?;
                    std::thread::sleep(Duration::from_micros(500));
                }
            }
            let mut done = handover::blank(ChunkKind::Done, &plan.host, &plan.owner);
            done.part = names.len() as u32;
            send(done)?;
            last_sent = Some(Instant::now());
        }
        while let Ok(Some(c)) = acks.receive() {
            if ChunkKind::from_u32(c.kind) == Some(ChunkKind::Ack)
                && get(&c.to_host) == plan.host
                && get(&c.host) == plan.owner
            {
                say(&format!(
                    "handed {} file(s) to host {} (its summary.json has this host's services)",
                    names.len(),
                    plan.owner
                ));
                return Ok(());
            }
        }
        if t0.elapsed() > limit {
            anyhow::bail!(
                "host {} did not take this host's reports within {limit:?}; they stay in {}",
                plan.owner,
                run_dir.display()
            );
        }
        std::thread::sleep(Duration::from_millis(10));
    }
}

/// The owner's side: receives every other host's reports into `run_dir` (at most `limit`;
/// none from a `lost` host), acknowledging each host once all its files are whole. Returns
/// the hosts that did not send them all.
pub(crate) fn take_over(
    rt: &Runtime,
    run_dir: &Path,
    plan: &Plan,
    lost: &[String],
    limit: Duration,
) -> anyhow::Result<Vec<String>> {
    let files = mpl_hosts::topics::files(rt.node())?;
    let publisher = files.publisher()?;
    let subscriber = files.subscriber()?;
    let mut incoming: BTreeMap<String, Incoming> = BTreeMap::new();
    let mut done: Vec<String> = Vec::new();
    let others: Vec<String> = plan
        .others()
        .into_iter()
        .filter(|o| !lost.contains(o))
        .collect();
    let t0 = Instant::now();
    while done.len() < others.len() && t0.elapsed() < limit {
        while let Ok(Some(c)) = subscriber.receive() {
            let from = get(&c.host).to_string();
            if get(&c.to_host) != plan.host || !others.contains(&from) {
                continue;
            }
            incoming.entry(from).or_default().take(&c);
        }
        for (host, inc) in &incoming {
            if done.contains(host) || !inc.complete() {
                continue;
            }
            for (name, bytes) in inc.whole() {
                let path = run_dir.join(name);
                if let Some(dir) = path.parent() {
                    std::fs::create_dir_all(dir)?;
                }
                mpl_config::run_dir::write_atomic(&path, &bytes)?;
            }
            let ack = handover::blank(ChunkKind::Ack, &plan.host, host);
            publisher
                .send_copy(ack)
                .map_err(|e| anyhow::anyhow!("acknowledge host {host}: {e:?}"))?;
            done.push(host.clone());
        }
        std::thread::sleep(Duration::from_millis(5));
    }
    // Acknowledged again for a host whose first acknowledgement may have been lost.
    for host in &done {
        let _ = publisher.send_copy(handover::blank(ChunkKind::Ack, &plan.host, host));
    }
    Ok(others.into_iter().filter(|o| !done.contains(o)).collect())
}

/// The last line of a service's log that says something (without its `error: `), for the
/// launcher's message when the tunnel stops before it is ready.
pub(crate) fn last_line(log: &Path) -> String {
    let text = std::fs::read(log).unwrap_or_default();
    let text = String::from_utf8_lossy(&text[text.len().saturating_sub(4096)..]).into_owned();
    text.lines()
        .rev()
        .map(str::trim)
        .find(|l| !l.is_empty())
        .map(|l| l.strip_prefix("error: ").unwrap_or(l).to_string())
        .unwrap_or_else(|| "its log is empty".into())
}

/// Why the other hosts did not answer, from the tunnel's log: zenoh's last complaint about a
/// connection (a refused TLS handshake: `UnknownCA`, `UnknownIssuer`; a host not up:
/// `Connection refused`), else the tunnel's own last line.
pub(crate) fn why_unanswered(log: &Path) -> String {
    let text = std::fs::read(log).unwrap_or_default();
    let text = String::from_utf8_lossy(&text[text.len().saturating_sub(16384)..]).into_owned();
    let plain = |l: &str| {
        // Without the terminal colours of zenoh's log lines.
        let mut out = String::new();
        let mut esc = false;
        for c in l.chars() {
            match (esc, c) {
                (false, '\u{1b}') => esc = true,
                (true, 'm') => esc = false,
                (true, _) => {}
                (false, c) => out.push(c),
            }
        }
        out
    };
    let complaint = text
        .lines()
        .rev()
        .map(plain)
        .find(|l| l.contains("Unable to connect to") || l.contains("invalid peer certificate"));
    match complaint {
        Some(l) => {
            // From zenoh's message on, without its source locations and hints.
            let from = ["Unable to connect", "invalid peer certificate"]
                .iter()
                .filter_map(|k| l.find(k))
                .min()
                .unwrap_or(0);
            let l = &l[from..];
            let l = l.split(" at /").next().unwrap_or(l);
            l.split(" Hint:").next().unwrap_or(l).trim().to_string()
        }
        None => last_line(log),
    }
}

/// `host` in `summary.json`: this host, the owner, and what the tunnel measured.
pub(crate) fn summary_block(run_dir: &Path, plan: &Plan, missing: &[String]) -> serde_json::Value {
    let tunnel = std::fs::read_to_string(mpl_config::run_dir::service_report(run_dir, TUNNEL))
        .ok()
        .and_then(|t| serde_json::from_str::<serde_json::Value>(&t).ok())
        .unwrap_or(serde_json::Value::Null);
    serde_json::json!({
        "this": plan.host,
        "owner": plan.owner,
        "hosts": plan.hosts.iter().map(|h| &h.name).collect::<Vec<_>>(),
        "reports_missing_from": missing,
        "tunnel": tunnel["hosts"],
    })
}

/// The end of the run as the other hosts' notices tell it: Ok when physics (on another host)
/// stopped after its last tick; Err with the reason when it stopped earlier, or when a host's
/// services all went silent for `timeout` (the host is lost: the run stops; this launcher does
/// not take a host back mid-run).
pub(crate) fn remote_end(
    loaded: &Loaded,
    services: &[Supervised],
    timeout: Duration,
) -> Option<Result<(), String>> {
    if let Some(p) = services
        .iter()
        .find(|s| s.name == "physics" && s.remote.is_some() && s.stopping)
    {
        let total = *loaded.file.run.ticks.get_ref();
        let host = p.remote.as_deref().unwrap_or("?");
        return Some(
            match p.ticks >= total || *loaded.file.run.until_done.get_ref() {
                true => Ok(()),
                false => Err(format!(
                    "host {host} ended the run at tick {} of {total} (its summary.json says why)",
                    p.ticks
                )),
            },
        );
    }
    let ready = services
        .iter()
        .filter(|s| s.phase == crate::child::Phase::Ready);
    let (host, names) = quiet_hosts(ready, timeout).into_iter().next()?;
    Some(Err(format!(
        "host {host} lost: no notice from {} for {:.1} s (run.heartbeat_timeout_s): its \
         processes stopped or the network to it is cut",
        names.join(", "),
        timeout.as_secs_f64()
    )))
}

/// The other hosts among `services` whose services have all been silent for `timeout`, each
/// with those services' names.
fn quiet_hosts<'a>(
    services: impl Iterator<Item = &'a Supervised>,
    timeout: Duration,
) -> Vec<(String, Vec<String>)> {
    let mut by_host: BTreeMap<&str, Vec<&Supervised>> = BTreeMap::new();
    for s in services {
        if let Some(h) = &s.remote {
            by_host.entry(h).or_default().push(s);
        }
    }
    by_host
        .into_iter()
        .filter(|(_, list)| list.iter().all(|s| s.last_heard.elapsed() > timeout))
        .map(|(h, list)| (h.to_string(), list.iter().map(|s| s.name.clone()).collect()))
        .collect()
}

/// Marks the hops between two hosts in the latency document: `hosts` [publisher's,
/// subscriber's] and `clocks`: `shared` (one kernel: the one-way figures are exact) or
/// `corrected` (each host's clock offset from the owner, measured by the tunnels' echoes, is
/// taken out of the figures: exact within `clock_uncertainty_ns`).
pub(crate) fn annotate_hops(doc: &mut serde_json::Value, loaded: &Loaded, run_dir: &Path) {
    let Some(owner) = loaded.owner_host() else {
        return;
    };
    let tunnel = std::fs::read_to_string(mpl_config::run_dir::service_report(run_dir, TUNNEL))
        .ok()
        .and_then(|t| serde_json::from_str::<serde_json::Value>(&t).ok())
        .unwrap_or_default();
    // Each host's clock minus the owner's, ns, and its uncertainty.
    let offset = |host: &str| -> (i64, u64, bool) {
        if host == owner {
            return (0, 0, true);
        }
        let p = &tunnel["hosts"][host];
        let ns = |k: &str| (p[k].as_f64().unwrap_or(0.0) * 1e3) as i64;
        (
            ns("clock_offset_us"),
            ns("clock_offset_uncertainty_us").unsigned_abs(),
            p["same_clock"].as_bool().unwrap_or(false),
        )
    };
    let Some(hops) = doc["hops"].as_array_mut() else {
        return;
    };
    for h in hops {
        let (Some(p), Some(s)) = (h["publisher"].as_str(), h["subscriber"].as_str()) else {
            continue;
        };
        let (Some(ph), Some(sh)) = (loaded.host_of(p), loaded.host_of(s)) else {
            continue;
        };
        if ph == sh {
            continue;
        }
        let (po, pu, pshared) = offset(ph);
        let (so, su, sshared) = offset(sh);
        h["hosts"] = serde_json::json!([ph, sh]);
        if pshared && sshared {
            h["clocks"] = "shared".into();
            continue;
        }
        // measured = true + (subscriber's clock - publisher's clock)
        let shift = so - po;
        for key in ["p50_ns", "p90_ns", "p99_ns", "p999_ns", "max_ns", "mean_ns"] {
            if let Some(v) = h[key].as_f64() {
                h[key] = serde_json::json!((v - shift as f64).max(0.0) as u64);
            }
        }
        h["clocks"] = "corrected".into();
        h["clock_shift_ns"] = shift.into();
        h["clock_uncertainty_ns"] = (pu + su).into();
    }
}

/// The other hosts whose services have all been silent for `timeout`: lost, so that nothing
/// is waited for from them at the end.
pub(crate) fn silent(services: &[Supervised], timeout: Duration) -> Vec<String> {
    quiet_hosts(services.iter(), timeout)
        .into_iter()
        .map(|(h, _)| h)
        .collect()
}
