//! `mpl bench hosts`: the pipeline on two hosts beside one host, in one invocation. Two hosts
//! of this machine ([`mpl_hosts::lab`]: network namespaces joined by a veth pair, else two
//! loopback ports): physics on "robot", planner, flocking, learner and oracle on "ground",
//! observers off. Per run pair: lockstep ticks/s on one host and on two, and the state hop
//! physics → learner (p50/p99) on one host and across the tunnel; then zenoh's own
//! publish/subscribe round trip / 2 between the same two hosts with a payload of a state's
//! size (reliable, as the tunnel's carrier publishes), the tunnel's baseline.

use std::path::{Path, PathBuf};
use std::process::Stdio;
use std::time::{Duration, Instant};

use anyhow::{bail, Context};
use serde_json::Value;

use super::pipeline::{launch, lockstep_args, machine_line, median, NO_OBSERVERS};

/// Where each service runs.
const PLACEMENT: [(&str, &str); 5] = [
    ("physics", "robot"),
    ("planner", "ground"),
    ("flocking", "ground"),
    ("learner", "ground"),
    ("oracle", "ground"),
];

/// Round trips of the zenoh baseline (paced: one per 10 ms), after 50 to warm up.
const ROUND_TRIPS: usize = 500;

/// The bench's launch file beside the original (so that its relative paths resolve alike),
/// removed on drop.
struct TempLaunch(PathBuf);

impl Drop for TempLaunch {
    fn drop(&mut self) {
        let _ = std::fs::remove_file(&self.0);
    }
}

/// The state hop physics → learner of a latency document: (p50, p99) in µs.
fn state_hop(latency: &Value) -> Option<(f64, f64)> {
    let h = latency["hops"].as_array()?.iter().find(|h| {
        h["kind"] == "hop"
            && h["topic"] == "state"
            && h["publisher"] == "physics"
            && h["subscriber"] == "learner"
    })?;
    Some((h["p50_ns"].as_f64()? / 1e3, h["p99_ns"].as_f64()? / 1e3))
}

/// Runs the comparison: `runs` pairs of `ticks`-tick lockstep runs.
pub fn run(file: &Path, ticks: u64, runs: usize) -> anyhow::Result<i32> {
    let lab = mpl_hosts::lab::Lab::new("mplb");
    println!("hosts: {}", lab.kind());
    let text = std::fs::read_to_string(file).with_context(|| format!("{}", file.display()))?;
    let dir = file
        .parent()
        .filter(|p| !p.as_os_str().is_empty())
        .unwrap_or(Path::new("."));
    let temp = TempLaunch(dir.join(format!(".mpl-bench-hosts-{}.toml", std::process::id())));
    std::fs::write(&temp.0, lab.place(&text, &PLACEMENT))?;
    let mut args = lockstep_args(ticks, "run.trace=false".into());
    args.extend(NO_OBSERVERS.iter().map(|s| s.to_string()));
    let (mut one_rate, mut two_rate) = (Vec::new(), Vec::new());
    let (mut one_hop, mut two_hop, mut rtt) = (Vec::new(), Vec::new(), Vec::new());
    let mut machine = None;
    for i in 0..runs.max(1) {
        // Alternate which goes first, so that a drift of the machine favours neither.
        for two in if i % 2 == 0 {
            [false, true]
        } else {
            [true, false]
        } {
            let (summary, latency) = match two {
                false => {
                    let r = launch(&temp.0, &args)?;
                    (r.summary, r.latency)
                }
                true => two_hosts(&lab, &temp.0, &args)?,
            };
            machine.get_or_insert_with(|| machine_line(&latency));
            let rate = summary["ticks_per_s"].as_f64().unwrap_or(f64::NAN);
            let hop = state_hop(&latency).context("no state hop physics → learner")?;
            match two {
                false => {
                    one_rate.push(rate);
                    one_hop.push(hop);
                }
                true => {
                    two_rate.push(rate);
                    two_hop.push(hop);
                    rtt.extend(summary["hosts"]["tunnel"]["ground"]["rtt_p50_us"].as_f64());
                }
            }
        }
    }
    let state_size = std::mem::size_of::<mpl_schema::State>();
    let zenoh = zenoh_between(&lab, state_size)?;
    let med = |v: &[(f64, f64)], k: usize| {
        let mut x: Vec<f64> = v.iter().map(|h| if k == 0 { h.0 } else { h.1 }).collect();
        median(&mut x)
    };
    let (o50, o99, t50, t99) = (
        med(&one_hop, 0),
        med(&one_hop, 1),
        med(&two_hop, 0),
        med(&two_hop, 1),
    );
    let (r1, r2) = (median(&mut one_rate), median(&mut two_rate));
    println!();
    println!("| state hop physics → learner ({state_size} B) | p50 µs | p99 µs |");
    println!("|---|---|---|");
    println!("| one host (shared memory) | {o50:.0} | {o99:.0} |");
    println!("| two hosts (the tunnel) | {t50:.0} | {t99:.0} |");
    println!(
        "| zenoh alone, round trip / 2 | {:.0} | {:.0} |",
        zenoh.0, zenoh.1
    );
    println!();
    println!("| lockstep, {ticks} ticks, observers off | ticks/s per run | median |");
    println!("|---|---|---|");
    let text = |v: &[f64]| {
        v.iter()
            .map(|r| format!("{r:.0}"))
            .collect::<Vec<_>>()
            .join(" / ")
    };
    println!("| one host | {} | {r1:.0} |", text(&one_rate));
    println!("| two hosts | {} | {r2:.0} |", text(&two_rate));
    println!();
    println!(
        "tunnel hop p50 = {:.2}x zenoh alone (target ≤ 1.5x); two hosts run at {:.2}x the \
         one-host tick rate; the tunnels' own note round trip p50 {:.0} µs",
        t50 / zenoh.0,
        r2 / r1,
        median(&mut rtt)
    );
    println!("{}", machine.unwrap_or_default());
    Ok(0)
}

/// One lockstep run on both hosts: the owner's summary.json and latency.json.
fn two_hosts(
    lab: &mpl_hosts::lab::Lab,
    file: &Path,
    args: &[String],
) -> anyhow::Result<(Value, Value)> {
    let exe = std::env::current_exe().context("locating the mpl executable")?;
    let dir = std::env::temp_dir().join(format!(
        "mpl-bench-hosts-{}-{}",
        std::process::id(),
        chrono::Local::now().format("%H%M%S%3f")
    ));
    let mut kids = Vec::new();
    for (i, host) in ["robot", "ground"].into_iter().enumerate() {
        let child = lab
            .command(i, &exe)
            .arg("launch")
            .arg(file)
            .args(["--host", host, "--run-dir"])
            .arg(dir.join(host))
            .args(args)
            .stdout(Stdio::null())
            .stderr(Stdio::piped())
            .spawn()
            .context("starting mpl launch --host")?;
        kids.push((host, child));
    }
    for (host, child) in kids {
        let out = child.wait_with_output()?;
        if !out.status.success() {
            bail!(
                "mpl launch --host {host} failed: {}",
                String::from_utf8_lossy(&out.stderr)
            );
        }
    }
    let read = |name: &str| -> anyhow::Result<Value> {
        let p = dir.join("robot").join(name);
        Ok(serde_json::from_str(
            &std::fs::read_to_string(&p).with_context(|| format!("{}", p.display()))?,
        )?)
    };
    let got = (read("summary.json")?, read("latency.json")?);
    let _ = std::fs::remove_dir_all(&dir);
    Ok(got)
}

/// zenoh's round trip / 2 between host 0 (ping) and host 1 (pong), `size`-byte payloads:
/// (p50, p99) µs.
fn zenoh_between(lab: &mpl_hosts::lab::Lab, size: usize) -> anyhow::Result<(f64, f64)> {
    let exe = std::env::current_exe().context("locating the mpl executable")?;
    let [a, b] = lab.endpoints.clone();
    let peer = |i: usize, role: &str, listen: &str, connect: &str| {
        lab.command(i, &exe)
            .args([
                "bench",
                "zenoh-peer",
                "--role",
                role,
                "--listen",
                listen,
                "--connect",
                connect,
            ])
            .args(["--size", &size.to_string()])
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .spawn()
    };
    let mut pong = peer(1, "pong", &b, &a)?;
    let ping = peer(0, "ping", &a, &b)?.wait_with_output()?;
    let _ = pong.kill();
    let _ = pong.wait();
    if !ping.status.success() {
        bail!(
            "zenoh ping failed: {}",
            String::from_utf8_lossy(&ping.stderr)
        );
    }
    let v: Value = serde_json::from_slice(&ping.stdout).context("zenoh ping's result")?;
    Ok((
        v["half_rtt_p50_us"].as_f64().unwrap_or(f64::NAN),
        v["half_rtt_p99_us"].as_f64().unwrap_or(f64::NAN),
    ))
}

/// `mpl bench zenoh-peer`: one end of the zenoh baseline, a peer listening on `listen` and
/// connecting to `connect`. `pong` answers every ping until killed; `ping` sends
/// [`ROUND_TRIPS`] paced pings after a warm-up and prints the round trip / 2 as JSON.
pub fn zenoh_peer(role: &str, listen: &str, connect: &str, size: usize) -> anyhow::Result<i32> {
    use zenoh::qos::Reliability;
    use zenoh::Wait;
    let mut config = zenoh::Config::default();
    for (k, v) in [
        ("mode", "\"peer\"".to_string()),
        ("scouting/multicast/enabled", "false".into()),
        ("listen/endpoints", serde_json::to_string(&[listen])?),
        ("connect/endpoints", serde_json::to_string(&[connect])?),
        ("connect/timeout_ms", "0".into()),
        ("connect/exit_on_failure", "false".into()),
    ] {
        config
            .insert_json5(k, &v)
            .map_err(|e| anyhow::anyhow!("zenoh {k}: {e}"))?;
    }
    let session = zenoh::open(config)
        .wait()
        .map_err(|e| anyhow::anyhow!("zenoh: {e}"))?;
    let (out, inp) = match role {
        "ping" => ("mpl-bench/ping", "mpl-bench/pong"),
        "pong" => ("mpl-bench/pong", "mpl-bench/ping"),
        other => bail!("unknown role '{other}'; allowed: ping, pong"),
    };
    let z = |e: zenoh::Error| anyhow::anyhow!("zenoh: {e}");
    let publisher = session
        .declare_publisher(out)
        .reliability(Reliability::Reliable)
        .wait()
        .map_err(z)?;
    let subscriber = session.declare_subscriber(inp).wait().map_err(z)?;
    if role == "pong" {
        loop {
            let sample = subscriber.recv().map_err(z)?;
            publisher.put(sample.payload().clone()).wait().map_err(z)?;
        }
    }
    let payload = vec![0u8; size];
    let mut half = Vec::new();
    let t0 = Instant::now();
    let mut i = 0;
    while half.len() < ROUND_TRIPS {
        if t0.elapsed() > Duration::from_secs(60) {
            bail!("no pong within 60 s ({} round trips)", half.len());
        }
        let sent = Instant::now();
        publisher.put(payload.clone()).wait().map_err(z)?;
        match subscriber
            .recv_timeout(Duration::from_millis(500))
            .map_err(z)?
        {
            Some(_) if i >= 50 => half.push(sent.elapsed().as_secs_f64() * 1e6 / 2.0),
            Some(_) => {}
            None => {}
        }
        // Late answers to a ping that timed out are dropped before the next.
        while let Ok(Some(_)) = subscriber.try_recv() {}
        i += 1;
        std::thread::sleep(Duration::from_millis(10));
    }
    let mut sorted = half.clone();
    sorted.sort_by(f64::total_cmp);
    let q = |p: f64| sorted[((sorted.len() - 1) as f64 * p).round() as usize];
    println!(
        "{}",
        serde_json::json!({"round_trips": half.len(), "size": size, "half_rtt_p50_us": q(0.5), "half_rtt_p99_us": q(0.99)})
    );
    Ok(0)
}
