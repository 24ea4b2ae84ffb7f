//! Soak: a real-time run of every default service with the memory of each process and the
//! run's shared-memory use sampled every 10 s. Memory must stay flat and `/dev/shm` must not
//! grow. Two minutes in CI; `MPL_SOAK_S=1800` for the 30-minute soak (not in CI). The samples
//! are printed as JSON lines for the record, each with physics' tick and the ticks it fell
//! short of 20 Hz since the last sample (its deadline misses in those 10 s: a physics more than
//! half a period late skips ahead instead of catching up).

mod common;

use std::time::{Duration, Instant};

use common::*;

/// Resident set size of `pid`, bytes.
fn rss(pid: u32) -> Option<u64> {
    let status = std::fs::read_to_string(format!("/proc/{pid}/status")).ok()?;
    let kb = status
        .lines()
        .find(|l| l.starts_with("VmRSS:"))?
        .split_whitespace()
        .nth(1)?
        .parse::<u64>()
        .ok()?;
    Some(kb * 1024)
}

/// Bytes of `/dev/shm` files whose name starts with `prefix`.
fn shm_bytes(prefix: &str) -> u64 {
    std::fs::read_dir("/dev/shm")
        .unwrap()
        .flatten()
        .filter(|e| e.file_name().to_string_lossy().starts_with(prefix))
        .filter_map(|e| e.metadata().ok())
        .map(|m| m.len())
        .sum()
}

#[test]
fn a_real_time_run_keeps_memory_and_shared_memory_flat() {
    let seconds: u64 = std::env::var("MPL_SOAK_S")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(120);
    let (run_dir, mut bg) =
        Background::ready("soak", &["--mode", "realtime", "--ticks", "100000000"]);
    let run_id = bg.run_id();
    let prefix = mpl_runtime::RunSpec::new(&run_id, mpl_runtime::Wakeup::Event)
        .unwrap()
        .prefix();
    let services = ["physics", "planner", "flocking", "oracle"];
    let rt = mpl_runtime::Runtime::new(
        &mpl_runtime::RunSpec::new(&run_id, mpl_runtime::Wakeup::Event).unwrap(),
        mpl_schema::SourceId::Tool,
        "soak-sampler",
    )
    .unwrap();
    let mut states = rt
        .subscriber::<mpl_schema::State>(mpl_schema::Topic::State)
        .unwrap();
    let mut tick = 0u64;
    let mut last: Option<(Instant, u64)> = None;
    let mut samples: Vec<(u64, Vec<u64>)> = Vec::new();
    let t0 = Instant::now();
    let mut next = Duration::ZERO;
    while t0.elapsed() < Duration::from_secs(seconds) {
        if t0.elapsed() >= next {
            let mems: Vec<u64> = services
                .iter()
                .map(|s| {
                    let needle = format!("service {s} --run-dir {}", run_dir.display());
                    processes_mentioning(&needle)
                        .first()
                        .and_then(|p| rss(*p))
                        .unwrap_or(0)
                })
                .collect();
            let shm = shm_bytes(&prefix);
            let now = Instant::now();
            // Ticks expected at 20 Hz since the last sample, less those simulated.
            let shortfall = last.map_or(0, |(t, k)| {
                let expected = ((now - t).as_secs_f64() * 20.0).round() as i64;
                (expected - (tick - k) as i64).max(0)
            });
            last = Some((now, tick));
            println!(
                "{{\"t_s\": {}, \"rss\": {:?}, \"shm_bytes\": {shm}, \"tick\": {tick}, \
                 \"ticks_short\": {shortfall}}}",
                t0.elapsed().as_secs(),
                mems
            );
            samples.push((shm, mems));
            next += Duration::from_secs(10);
        }
        while let Ok(Some(s)) = states.try_recv() {
            tick = s.header.tick;
        }
        std::thread::sleep(Duration::from_millis(20));
    }
    drop((states, rt));
    bg.signal(libc::SIGINT);
    assert_eq!(
        bg.wait_exit(Duration::from_secs(20)).0,
        Some(130),
        "{:?}",
        bg.seen
    );
    let summary = json(&run_dir.join("summary.json"));
    assert!(leftover_resources(&summary).is_empty());
    // For the record (timing depends on the machine, so it is reported, not asserted).
    println!(
        "{{\"deadline_misses\": {}, \"ticks\": {}}}",
        summary["services"]["physics"]["report"]["deadline_misses"], summary["ticks"]
    );

    assert!(samples.len() >= 3, "{samples:?}");
    // From the second sample on (start-up allocations done): shared memory is exactly
    // constant and no process grows by more than 1 MiB + 5 %.
    let (shm0, mem0) = samples[1].clone();
    for (i, (shm, mem)) in samples.iter().enumerate().skip(1) {
        assert_eq!(
            *shm, shm0,
            "shared memory changed by sample {i}: {samples:?}"
        );
        for (k, (m, m0)) in mem.iter().zip(&mem0).enumerate() {
            assert!(*m > 0, "{} not found at sample {i}", services[k]);
            assert!(
                *m <= m0 + (1 << 20) + m0 / 20,
                "{} grew from {m0} to {m} bytes by sample {i}",
                services[k]
            );
        }
    }
}
