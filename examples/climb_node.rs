//! A user's own node in Rust that replaces flocking: every robot climbs to 15 m and hovers.
//! It answers each `state` with a `command` of the same tick (in real time the newest
//! state), so it runs in lockstep as in real time. Build it (`cargo build --release -p mpl-examples --example climb_node`) and
//! declare it in a launch file in place of `[services.flocking]`:
//!
//! ```toml
//! [services.climb]
//! command = ["target/release/examples/climb_node"]
//! inputs = ["state"]
//! outputs = ["command"]
//! depends_on = ["physics"]
//! ```
//!
//! `mpl launch` starts it with the run in its environment (`MPL_RUN_ID`, `MPL_NODE_NAME`,
//! `MPL_WAKEUP`, ...); it reports ready and heartbeats through the runtime, and stops on
//! SIGTERM or SIGINT like every service.

use mpl_runtime::{RunSpec, Runtime, WaitError, Wakeup};
use mpl_schema::{Command, SourceId, State, Topic};

/// The height the team climbs to, m.
const HEIGHT: f64 = 15.0;
/// Climb rate per metre of height still to go, 1/s; at most [`MAX_CLIMB`].
const GAIN: f64 = 0.8;
/// Fastest climb or descent, m/s.
const MAX_CLIMB: f64 = 3.0;

fn env(name: &str) -> anyhow::Result<String> {
    std::env::var(name).map_err(|_| anyhow::anyhow!("{name} is not set: start me with mpl launch"))
}

fn main() -> anyhow::Result<()> {
    mpl_runtime::shutdown::install();
    let wakeup = Wakeup::from_name(&env("MPL_WAKEUP")?).unwrap_or_default();
    let spec = RunSpec::new(&env("MPL_RUN_ID")?, wakeup)?;
    let realtime = env("MPL_MODE")? == "realtime";
    let mut rt = Runtime::new(&spec, SourceId::User, &env("MPL_NODE_NAME")?)?;
    let mut states = rt.subscriber::<State>(Topic::State)?;
    let mut commands = rt.publisher::<Command>(Topic::Command)?;
    rt.ready()?;
    loop {
        let mut st = match rt.wait_for(&mut states, None, |_| true) {
            Ok(st) => st,
            Err(WaitError::Shutdown) => return Ok(()),
            Err(e) => return Err(e.into()),
        };
        // Lockstep: every state in turn (physics waits for each answer). Real time: the
        // newest; the ones it replaces are never answered.
        if realtime {
            while let Some(newer) = states.try_recv()? {
                st = newer;
            }
        }
        let (tick, origin) = (st.header.tick, st.header.publish_ns);
        let robots = st.active().to_vec();
        drop(st);
        commands.publish(tick, origin, |c| {
            c.n_robots = robots.len() as u32;
            c.reserved = 0;
            for (v, r) in c.v_desired.iter_mut().zip(&robots) {
                let climb = (GAIN * (HEIGHT - r.meas_pos[2])).clamp(-MAX_CLIMB, MAX_CLIMB);
                *v = [0.0, 0.0, climb];
            }
        })?;
        rt.tick_done()?;
    }
}
