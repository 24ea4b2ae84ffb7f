//! Watch the `state` topic of a live run: tick, simulated time and the measured behaviour R.
//!
//! ```text
//! mpl launch --mode realtime &                     # any live run
//! cargo run --release -p mpl-examples --example watch_state -- [RUN_ID] [COUNT]
//! ```
//!
//! With one live run it needs no run id. It joins as an observer: it publishes nothing and
//! the run never waits for it.

use mpl_runtime::{run, RunSpec, Runtime, WaitError, Wakeup};
use mpl_schema::{State, Topic};

fn main() -> anyhow::Result<()> {
    let mut args = std::env::args().skip(1);
    let run_id = match args.next() {
        Some(id) => id,
        None => match run::live_runs().as_slice() {
            [one] => one.clone(),
            [] => anyhow::bail!("no live run (start one with `mpl launch --mode realtime`)"),
            many => anyhow::bail!("{} live runs; name one: {}", many.len(), many.join(", ")),
        },
    };
    let count: u64 = args.next().map_or(Ok(20), |c| c.parse())?;
    mpl_runtime::shutdown::install();
    // An observer polls, so it works whatever wakeup the run uses.
    let spec = RunSpec::new(&run_id, Wakeup::BusyPoll)?;
    let mut rt = Runtime::observer(&spec, &format!("watch-state-{}", std::process::id()))?;
    let mut states = rt.subscriber::<State>(Topic::State)?;
    println!("tick     sim_s   inner  height  speed  safety   (R, normalised)");
    for _ in 0..count {
        let st = match rt.wait_for(&mut states, None, |_| true) {
            Ok(st) => st,
            Err(WaitError::Shutdown) => break,
            Err(e) => return Err(e.into()),
        };
        let r = st.behaviour;
        println!(
            "{:<8} {:<7.2} {:<6.3} {:<7.3} {:<6.3} {:.3}",
            st.header.tick, st.sim_time, r[0], r[1], r[2], r[3]
        );
    }
    Ok(())
}
