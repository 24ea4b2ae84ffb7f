//! `mpl service tunnel`: this host's tunnel to the other hosts of a run (`mpl launch --host`).
//! It holds every topic of the run open, bridges them through iceoryx2's zenoh link, and
//! greets the other hosts ten times a second: it reports ready once every other host has
//! answered with the same schema, protocol and launch file and every relayed service is
//! bridged; it refuses (and exits with the reason) a host that differs. Its report
//! (`services/tunnel.json`) has each host's run id, round trip and clock offset.

use std::collections::BTreeMap;
use std::ops::ControlFlow;
use std::path::Path;
use std::time::{Duration, Instant};

use anyhow::Context;
use iceoryx2::prelude::*;
use mpl_hosts::clock::Echoes;
use mpl_hosts::note::{self, get, put, Note, NoteKind, PROTOCOL};
use mpl_hosts::{Bridge, Plan};
use mpl_runtime::{shutdown, RunSpec, Runtime};
use mpl_schema::SourceId;
use serde_json::json;

use mpl_config::launch_file::Loaded;

/// How often the tunnel looks for new services once every relayed one is bridged.
const SETTLED_DISCOVERY: Duration = Duration::from_secs(2);

/// How often the tunnel greets the other hosts.
const NOTE_EVERY: Duration = Duration::from_millis(100);

/// What the tunnel knows of another host.
#[derive(Debug, Default)]
struct Peer {
    run_id: String,
    boot_id: String,
    owner: bool,
    /// Their last note: its send time (their clock) and our receipt (ours).
    last: Option<(u64, u64)>,
    echoes: Echoes,
    notes: u64,
}

/// Runs the tunnel of host `MPL_HOST` until a stop is requested.
pub(crate) fn run(loaded: &Loaded, spec: &RunSpec, run_dir: &Path) -> anyhow::Result<()> {
    let host = std::env::var(crate::hosts::HOST_VAR)
        .context("the tunnel runs under `mpl launch --host NAME`, which names its host")?;
    let plan = crate::hosts::plan(loaded, &host)?;
    let mut rt = Runtime::new(spec, SourceId::Tunnel, "tunnel")?;
    let (mut held, events) = mpl_hosts::topics::hold_all(&rt, loaded.plan_schedule().period)?;
    let notes = mpl_hosts::topics::notes(rt.node())?;
    let files = mpl_hosts::topics::files(rt.node())?;
    let mut hashes: Vec<_> = held.iter().flat_map(|h| h.hashes.iter().copied()).collect();
    hashes.extend([notes.hash(), files.hash()]);
    let note_pub = notes.publisher()?;
    let note_sub = notes.subscriber()?;
    let config = spec.iceoryx_config()?;
    let link_node = NodeBuilder::new()
        .name(&"tunnel-link".try_into()?)
        .config(&config)
        .signal_handling_mode(SignalHandlingMode::Disabled)
        .create::<ipc::Service>()
        .map_err(|e| anyhow::anyhow!("the tunnel's node: {e:?}"))?;
    let me = plan.this().context("this host is in the plan")?;
    eprintln!(
        "tunnel of host {host}: listening on {}; other hosts: {}",
        me.listen.join(", "),
        plan.others().join(", ")
    );
    let mut bridge = Bridge::open(link_node, &config, plan.zenoh_config()?, &events)?;
    let boot_id = note::boot_id();
    let mut peers: BTreeMap<String, Peer> = BTreeMap::new();
    let mut sent_at = Instant::now() - NOTE_EVERY;
    let mut round = 0usize;
    let mut ready = false;
    let mut waiting_said = Instant::now();
    let others = plan.others();
    let ended: anyhow::Result<()> = bridge
        .run(Duration::from_millis(20), |link, discovery| {
            if shutdown::requested() {
                return ControlFlow::Break(Ok(()));
            }
            let relay = link.node().id();
            for h in held.iter_mut() {
                if let Err(e) = h.wake_for(relay) {
                    return ControlFlow::Break(Err(e.into()));
                }
            }
            let now = mpl_runtime::monotonic_ns();
            while let Ok(Some(s)) = note_sub.receive() {
                let n = *s.payload();
                let taken = take(&plan, &mut peers, &n, now);
                if let Ok(Some(why)) = &taken {
                    eprintln!("{why}");
                    let _ = refuse(&note_pub, &plan, spec, get(&n.host), why);
                }
                if let Err(e) = taken {
                    // Said to the other host too, which may not have heard us yet.
                    let from = get(&n.host).to_string();
                    let _ = refuse(&note_pub, &plan, spec, &from, &format!("{e:#}"));
                    for _ in 0..5 {
                        let _ = link.propagate();
                        std::thread::sleep(Duration::from_millis(50));
                    }
                    return ControlFlow::Break(Err(e));
                }
            }
            if sent_at.elapsed() >= NOTE_EVERY {
                let echo = others.get(round % others.len().max(1)).cloned();
                round += 1;
                if let Err(e) = greet(&note_pub, &plan, spec, &boot_id, echo.as_deref(), &peers) {
                    return ControlFlow::Break(Err(e));
                }
                // On its way now, not at the next wakeup: the echo times the tunnel alone.
                let _ = link.propagate();
                sent_at = Instant::now();
            }
            if !ready {
                let heard = others.iter().all(|o| peers.contains_key(o));
                let bridged = hashes.iter().all(|h| link.bridges().contains(h));
                if heard && bridged {
                    eprintln!("every host answered; {} services bridged", hashes.len());
                    if let Err(e) = rt.ready() {
                        return ControlFlow::Break(Err(e.into()));
                    }
                    ready = true;
                    *discovery = SETTLED_DISCOVERY;
                } else if waiting_said.elapsed() > Duration::from_secs(5) {
                    let missing: Vec<&str> = others
                        .iter()
                        .filter(|o| !peers.contains_key(*o))
                        .map(String::as_str)
                        .collect();
                    eprintln!("waiting for hosts: {}", missing.join(", "));
                    waiting_said = Instant::now();
                }
            }
            if let Err(e) = rt.heartbeat() {
                return ControlFlow::Break(Err(e.into()));
            }
            ControlFlow::Continue(())
        })
        .map_err(anyhow::Error::from)
        .and_then(|r| r);
    report(run_dir, &plan, &peers, &boot_id, &bridge.stats)?;
    drop(held);
    ended
}

/// Checks and keeps one note; an error ends the tunnel with the reason; Some(reason) refuses
/// the sender and goes on.
fn take(
    plan: &Plan,
    peers: &mut BTreeMap<String, Peer>,
    n: &Note,
    now: u64,
) -> anyhow::Result<Option<String>> {
    let from = get(&n.host).to_string();
    if from == plan.host {
        return Ok(None);
    }
    if n.protocol != PROTOCOL {
        anyhow::bail!(
            "host {from} speaks the hosts' protocol {} (this host: {PROTOCOL}): build every host \
             from the same commit",
            n.protocol
        );
    }
    if NoteKind::from_u32(n.kind) == Some(NoteKind::Refuse) {
        if get(&n.echo_host) == plan.host {
            anyhow::bail!("host {from} refused this host: {}", get(&n.reason));
        }
        return Ok(None);
    }
    if !plan.hosts.iter().any(|h| h.name == from) {
        anyhow::bail!(
            "a host named '{from}' answered, which this launch file does not declare (hosts: {})",
            plan.hosts
                .iter()
                .map(|h| h.name.as_str())
                .collect::<Vec<_>>()
                .join(", ")
        );
    }
    let schema = get(&n.schema_hash);
    if schema != mpl_schema::schema_hash() {
        anyhow::bail!(
            "host {from} runs schema {schema}, this host {}: its messages would not be read \
             alike; build every host from the same commit",
            mpl_schema::schema_hash()
        );
    }
    if n.launch_hash != plan.launch_hash {
        anyhow::bail!(
            "host {from} runs another launch file (hash {:016x}, this host {:016x}): start every \
             host with the same file and the same --set options",
            n.launch_hash,
            plan.launch_hash
        );
    }
    let run_id = get(&n.run_id).to_string();
    let peer = peers.entry(from.clone()).or_default();
    if !peer.run_id.is_empty() && peer.run_id != run_id {
        // Refused, and this run goes on without it (its old processes are lost).
        return Ok(Some(format!(
            "host {from} came back as a new run ({run_id}, was {}): this run does not take a \
             host back; start the run anew on every host",
            peer.run_id
        )));
    }
    peer.run_id = run_id;
    peer.boot_id = get(&n.boot_id).to_string();
    peer.owner = n.owner == 1;
    peer.last = Some((n.sent_ns, now));
    peer.notes += 1;
    if get(&n.echo_host) == plan.host && n.echo_sent_ns != 0 {
        peer.echoes
            .add(n.echo_sent_ns, n.echo_held_ns, n.sent_ns, now);
    }
    Ok(None)
}

/// Publishes a refusal of host `to` with the reason (as this host sees it).
fn refuse(
    publisher: &iceoryx2::port::publisher::Publisher<ipc::Service, Note, ()>,
    plan: &Plan,
    spec: &RunSpec,
    to: &str,
    reason: &str,
) -> anyhow::Result<()> {
    let mut n = blank(plan, spec, "");
    n.kind = NoteKind::Refuse as u32;
    put(&mut n.echo_host, to);
    put(&mut n.reason, reason);
    n.sent_ns = mpl_runtime::monotonic_ns();
    publisher
        .send_copy(n)
        .map_err(|e| anyhow::anyhow!("send a note: {e:?}"))?;
    Ok(())
}

/// A hello of this host with no echo yet.
fn blank(plan: &Plan, spec: &RunSpec, boot_id: &str) -> Note {
    let mut n = Note {
        sent_ns: 0,
        echo_sent_ns: 0,
        echo_held_ns: 0,
        launch_hash: plan.launch_hash,
        protocol: PROTOCOL,
        kind: NoteKind::Hello as u32,
        owner: u32::from(plan.owns()),
        reserved: 0,
        host: [0; note::HOST_LEN],
        echo_host: [0; note::HOST_LEN],
        run_id: [0; note::RUN_LEN],
        schema_hash: [0; 16],
        boot_id: [0; 40],
        reason: [0; 256],
    };
    put(&mut n.host, &plan.host);
    put(&mut n.run_id, &spec.run_id);
    put(&mut n.schema_hash, mpl_schema::schema_hash());
    put(&mut n.boot_id, boot_id);
    n
}

/// Publishes this host's note, echoing `echo`'s last one.
fn greet(
    publisher: &iceoryx2::port::publisher::Publisher<ipc::Service, Note, ()>,
    plan: &Plan,
    spec: &RunSpec,
    boot_id: &str,
    echo: Option<&str>,
    peers: &BTreeMap<String, Peer>,
) -> anyhow::Result<()> {
    let sample = publisher
        .loan_uninit()
        .map_err(|e| anyhow::anyhow!("loan a note: {e:?}"))?;
    let mut n = blank(plan, spec, boot_id);
    let now = mpl_runtime::monotonic_ns();
    if let Some((name, (their_sent, got))) =
        echo.and_then(|e| peers.get(e).and_then(|p| p.last.map(|l| (e, l))))
    {
        put(&mut n.echo_host, name);
        n.echo_sent_ns = their_sent;
        n.echo_held_ns = now.saturating_sub(got);
    }
    n.sent_ns = mpl_runtime::monotonic_ns();
    n.echo_held_ns += n.sent_ns.saturating_sub(now);
    sample
        .write_payload(n)
        .send()
        .map_err(|e| anyhow::anyhow!("send a note: {e:?}"))?;
    Ok(())
}

/// Writes `services/tunnel.json`: each other host's run id, whether it shares this clock,
/// its round trip and clock offset.
fn report(
    run_dir: &Path,
    plan: &Plan,
    peers: &BTreeMap<String, Peer>,
    boot_id: &str,
    discovery: &mpl_hosts::bridge::DiscoveryStats,
) -> anyhow::Result<()> {
    let us = |ns: Option<u64>| ns.map(|v| v as f64 / 1e3);
    let hosts: serde_json::Map<String, serde_json::Value> = peers
        .iter()
        .map(|(name, p)| {
            (
                name.clone(),
                json!({
                    "run_id": p.run_id,
                    "owner": p.owner,
                    "notes": p.notes,
                    "same_clock": !boot_id.is_empty() && p.boot_id == boot_id,
                    "echoes": p.echoes.count,
                    "rtt_p50_us": us(p.echoes.rtt_quantile(0.5)),
                    "rtt_p99_us": us(p.echoes.rtt_quantile(0.99)),
                    "clock_offset_us": p.echoes.offset().map(|o| o as f64 / 1e3),
                    "clock_offset_uncertainty_us": us(p.echoes.uncertainty()),
                }),
            )
        })
        .collect();
    let report = json!({
        "host": plan.host,
        "owner": plan.owner,
        "listen": plan.this().map(|h| h.listen.clone()),
        "hosts": hosts,
        "discoveries": discovery.discoveries,
        "discovery_ms_mean": discovery.discovery_ns_sum as f64 / discovery.discoveries.max(1) as f64 / 1e6,
        "discovery_ms_max": discovery.discovery_ns_max as f64 / 1e6,
    });
    mpl_config::run_dir::write_json(
        &mpl_config::run_dir::service_report(run_dir, "tunnel"),
        &report,
    )
}
