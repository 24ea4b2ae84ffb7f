//! Round-trip latency between two processes for 64 B, 4 KiB and 1 MiB payloads: through the
//! runtime (event wakeup, busy poll), through raw iceoryx2 (same two modes) and through a
//! Unix-domain socket, all in one run.

use std::io::{Read, Write};
use std::os::unix::net::{UnixListener, UnixStream};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use anyhow::{bail, Context};
use iceoryx2::prelude::*;
use mpl_runtime::{RunSpec, Runtime, Wakeup};
use mpl_schema::layout::{Field, Layout, Ty, TypeLayout};
use mpl_schema::{Header, Message, SourceId, Topic, Validate, ValidationError};

macro_rules! blob {
    ($name:ident, $bytes:expr, $tname:literal) => {
        /// A benchmark payload of exactly this many bytes, header included.
        #[derive(Debug, Clone, Copy, ZeroCopySend)]
        #[type_name($tname)]
        #[repr(C)]
        pub struct $name {
            header: Header,
            data: [u8; $bytes - core::mem::size_of::<Header>()],
        }
        impl Layout for $name {
            const TYPE_NAME: &'static str = $tname;
            fn layout() -> TypeLayout {
                let h = core::mem::size_of::<Header>();
                TypeLayout {
                    name: stringify!($name),
                    type_name: $tname,
                    size: $bytes,
                    align: 8,
                    fields: vec![
                        Field {
                            name: "header",
                            offset: 0,
                            size: h,
                            ty: Ty::Struct("Header"),
                            count: None,
                        },
                        Field {
                            name: "data",
                            offset: h,
                            size: $bytes - h,
                            ty: Ty::Array(Box::new(Ty::U8), $bytes - h),
                            count: None,
                        },
                    ],
                }
            }
        }
        impl Validate for $name {
            fn validate(&self) -> Result<(), ValidationError> {
                self.header.validate()
            }
        }
        // SAFETY: #[repr(C)] header and bytes; all-zero is valid.
        unsafe impl Message for $name {
            fn header(&self) -> &Header {
                &self.header
            }
            fn header_mut(&mut self) -> &mut Header {
                &mut self.header
            }
        }
    };
}

blob!(Blob64, 64, "mpl::bench::Blob64");
blob!(Blob4K, 4096, "mpl::bench::Blob4K");
blob!(Blob1M, 1 << 20, "mpl::bench::Blob1M");

const PING: Topic = Topic::Instruction;
const PONG: Topic = Topic::Preference;
const STOP: u64 = u64::MAX;
const CASES: [&str; 5] = [
    "runtime-event",
    "raw-event",
    "runtime-busy",
    "raw-busy",
    "unix-socket",
];

/// Round-trip times of one case.
struct Stats {
    p50_us: f64,
    p99_us: f64,
    mean_us: f64,
}

fn stats(mut samples: Vec<Duration>) -> Stats {
    samples.sort();
    let us = |d: Duration| d.as_secs_f64() * 1e6;
    let n = samples.len();
    Stats {
        p50_us: us(samples[n / 2]),
        p99_us: us(samples[(n * 99 / 100).min(n - 1)]),
        mean_us: samples.iter().map(|d| us(*d)).sum::<f64>() / n as f64,
    }
}

fn spawn_peer(case: &str, size: usize, run_id: &str) -> anyhow::Result<Child> {
    let exe = std::env::current_exe()?;
    Command::new(exe)
        .args(["bench", "echo-peer", case, &size.to_string(), run_id])
        .stdin(Stdio::null())
        .spawn()
        .context("starting the echo peer")
}

fn wakeup_of(case: &str) -> Wakeup {
    if case.ends_with("busy") {
        Wakeup::BusyPoll
    } else {
        Wakeup::Event
    }
}

/// `mpl bench transport`.
pub fn run(iterations: u64) -> anyhow::Result<i32> {
    println!("| payload | case | p50 µs | p99 µs | mean µs | p50 ratio |");
    println!("|---|---|---|---|---|---|");
    for size in [64usize, 4096, 1 << 20] {
        let iters = if size == 1 << 20 {
            iterations / 10
        } else {
            iterations
        }
        .max(100);
        let mut results: Vec<(&str, Stats)> = Vec::new();
        for case in CASES {
            let run_id = format!("bench-{}-{case}-{size}", std::process::id());
            let s = match size {
                64 => measure::<Blob64>(case, size, &run_id, iters)?,
                4096 => measure::<Blob4K>(case, size, &run_id, iters)?,
                _ => measure::<Blob1M>(case, size, &run_id, iters)?,
            };
            results.push((case, s));
        }
        let p50 = |name: &str| {
            results
                .iter()
                .find(|(c, _)| *c == name)
                .map(|(_, s)| s.p50_us)
                .unwrap_or(f64::NAN)
        };
        for (case, s) in &results {
            let ratio = match *case {
                "runtime-event" => format!("{:.2}x raw-event", s.p50_us / p50("raw-event")),
                "runtime-busy" => format!("{:.2}x raw-busy", s.p50_us / p50("raw-busy")),
                "unix-socket" => format!("{:.2}x raw-event", s.p50_us / p50("raw-event")),
                _ => "1.00 (baseline)".to_string(),
            };
            println!(
                "| {} | {case} | {:.2} | {:.2} | {:.2} | {ratio} |",
                human(size),
                s.p50_us,
                s.p99_us,
                s.mean_us
            );
        }
    }
    Ok(0)
}

fn human(size: usize) -> String {
    match size {
        s if s >= 1 << 20 => format!("{} MiB", s >> 20),
        s if s >= 1024 => format!("{} KiB", s >> 10),
        s => format!("{s} B"),
    }
}

fn measure<T: Message>(case: &str, size: usize, run_id: &str, iters: u64) -> anyhow::Result<Stats> {
    match case {
        "runtime-event" | "runtime-busy" => runtime_ping::<T>(case, size, run_id, iters),
        "raw-event" | "raw-busy" => {
            raw::ping::<T>(case, size, run_id, iters, Duration::ZERO).map(|(rtt, _)| rtt)
        }
        "unix-socket" => socket_ping(size, run_id, iters),
        _ => bail!("unknown case {case}"),
    }
}

fn runtime_ping<T: Message>(
    case: &str,
    size: usize,
    run_id: &str,
    iters: u64,
) -> anyhow::Result<Stats> {
    let spec = RunSpec::new(run_id, wakeup_of(case))?;
    let result = (|| {
        let mut rt = Runtime::new(&spec, SourceId::Tool, "bench-ping")?;
        let mut ping = rt.publisher::<T>(PING)?;
        let mut pong = rt.subscriber::<T>(PONG)?;
        let mut peer = spawn_peer(case, size, run_id)?;
        // Warm up until the peer answers.
        let mut k = 0;
        loop {
            ping.publish(k, 0, |_| {})?;
            if rt
                .wait_tick(&mut pong, k, Some(Duration::from_millis(50)))
                .is_ok()
            {
                break;
            }
            k += 1;
        }
        let mut samples = Vec::with_capacity(iters as usize);
        for i in 0..iters {
            let tick = k + 1 + i;
            let t0 = Instant::now();
            ping.publish(tick, 0, |_| {})?;
            rt.wait_tick(&mut pong, tick, Some(Duration::from_secs(5)))?;
            samples.push(t0.elapsed());
        }
        ping.publish(STOP, 0, |_| {})?;
        peer.wait()?;
        anyhow::Ok(stats(samples))
    })();
    spec.remove_resources();
    result
}

fn socket_ping(size: usize, run_id: &str, iters: u64) -> anyhow::Result<Stats> {
    let path = std::env::temp_dir().join(format!("{run_id}.sock"));
    let _ = std::fs::remove_file(&path);
    let listener = UnixListener::bind(&path)?;
    let mut peer = spawn_peer("unix-socket", size, run_id)?;
    let (mut stream, _) = listener.accept()?;
    let out = vec![7u8; size];
    let mut back = vec![0u8; size];
    let mut samples = Vec::with_capacity(iters as usize);
    for _ in 0..iters + 10 {
        let t0 = Instant::now();
        stream.write_all(&out)?;
        stream.read_exact(&mut back)?;
        samples.push(t0.elapsed());
    }
    drop(stream);
    peer.wait()?;
    let _ = std::fs::remove_file(&path);
    Ok(stats(samples.split_off(10)))
}

/// The echo side: answers every ping with a pong of the same tick and payload.
pub fn echo_peer(case: &str, size: usize, run_id: &str) -> anyhow::Result<i32> {
    match (case, size) {
        ("unix-socket", _) => {
            let path = std::env::temp_dir().join(format!("{run_id}.sock"));
            let mut s = UnixStream::connect(&path)?;
            let mut buf = vec![0u8; size];
            while s.read_exact(&mut buf).is_ok() {
                s.write_all(&buf)?;
            }
            Ok(0)
        }
        (_, 64) => echo_typed::<Blob64>(case, run_id),
        (_, 4096) => echo_typed::<Blob4K>(case, run_id),
        _ => echo_typed::<Blob1M>(case, run_id),
    }
}

fn echo_typed<T: Message>(case: &str, run_id: &str) -> anyhow::Result<i32> {
    if case.starts_with("raw") {
        return raw::echo::<T>(case, run_id);
    }
    let spec = RunSpec::new(run_id, wakeup_of(case))?;
    let mut rt = Runtime::new(&spec, SourceId::Tool, "bench-echo")?;
    let mut ping = rt.subscriber::<T>(PING)?;
    let mut pong = rt.publisher::<T>(PONG)?;
    loop {
        let m = rt.wait_for(&mut ping, None, |_| true)?;
        let tick = m.header().tick;
        if tick == STOP {
            return Ok(0);
        }
        pong.publish(tick, 0, |out| *out = *m)?;
    }
}

mod raw;

/// The raw iceoryx2 baseline of the latency benchmark, 64 B with event wakeup (listener
/// wait), `pause` slept between round trips: (round trip p50, p99; one way p50, p99), µs.
pub(super) fn raw_event_baseline_us(iterations: u64, pause: Duration) -> anyhow::Result<[f64; 4]> {
    let run_id = format!("bench-{}-raw-{}", std::process::id(), pause.as_millis());
    let (rtt, one) = raw::ping::<Blob64>("raw-event", 64, &run_id, iterations.max(10), pause)?;
    Ok([rtt.p50_us, rtt.p99_us, one.p50_us, one.p99_us])
}
