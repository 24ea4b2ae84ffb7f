//! Introspection of a live run: `mpl topics`, `mpl echo`, `mpl hz`.

use std::io::Write;
use std::time::{Duration, Instant};

use anyhow::{anyhow, bail};
use mpl_record::json::{Renderer, Shape};
use mpl_runtime::{run, RunSpec, Runtime, Wakeup};
use mpl_schema::{
    Command, Episode, Health, Instruction, Message, Observed, Plan, Preference, Scene, State,
    Topic, Truth,
};

/// Calls `$f::<T>($args)` with the message type `T` of `$topic`.
macro_rules! with_type {
    ($topic:expr, $f:ident ( $($args:expr),* )) => {
        match $topic {
            Topic::Scene => $f::<Scene>($($args),*),
            Topic::State => $f::<State>($($args),*),
            Topic::Plan => $f::<Plan>($($args),*),
            Topic::Command => $f::<Command>($($args),*),
            Topic::Instruction => $f::<Instruction>($($args),*),
            Topic::Preference => $f::<Preference>($($args),*),
            Topic::Truth => $f::<Truth>($($args),*),
            Topic::Episode => $f::<Episode>($($args),*),
            Topic::Health => $f::<Health>($($args),*),
            Topic::Observed => $f::<Observed>($($args),*),
        }
    };
}

/// The run to inspect: `--run`, or the only live one.
fn pick_run(run: Option<&str>) -> anyhow::Result<RunSpec> {
    let live = run::live_runs();
    let id = match run {
        Some(id) => {
            if !live.iter().any(|l| l == id) {
                bail!(
                    "run '{id}' is not live (runs are private: only its user sees it); your live \
                     runs: {}",
                    if live.is_empty() {
                        "none".into()
                    } else {
                        live.join(", ")
                    }
                );
            }
            id.to_string()
        }
        None => match live.as_slice() {
            [one] => one.clone(),
            [] => bail!("no live run found (start one with `mpl launch`)"),
            many => bail!(
                "{} live runs; choose one with --run: {}",
                many.len(),
                many.join(", ")
            ),
        },
    };
    // Tools poll, so they work whatever wakeup mode the run uses.
    Ok(RunSpec::new(&id, Wakeup::BusyPoll)?)
}

fn topic_arg(name: &str) -> anyhow::Result<Topic> {
    Topic::from_name(name)
        .ok_or_else(|| anyhow!("unknown topic '{name}'; allowed: {}", Topic::allowed()))
}

fn observer(spec: &RunSpec, what: &str) -> anyhow::Result<Runtime> {
    Ok(Runtime::observer(
        spec,
        &format!("mpl-{what}-{}", std::process::id()),
    )?)
}

fn ports<T: Message>(rt: &Runtime, topic: Topic) -> anyhow::Result<Option<(usize, usize)>> {
    Ok(rt.topic_ports::<T>(topic)?)
}

/// `mpl topics`: one line per topic of the run.
pub fn topics(run: Option<&str>) -> anyhow::Result<i32> {
    let spec = pick_run(run)?;
    let rt = observer(&spec, "topics")?;
    let mut text = format!("run {}\n", spec.run_id);
    text += &format!(
        "{:<12} {:<18} {:>10} {:>11}\n",
        "topic", "message", "publishers", "subscribers"
    );
    for topic in Topic::ALL {
        let t = mpl_schema::all_types()
            .into_iter()
            .find(|t| t.name == topic.message_name());
        let type_name = t.map(|t| t.type_name).unwrap_or("?");
        let (p, s) = match with_type!(topic, ports(&rt, topic))? {
            Some((p, s)) => (p.to_string(), s.to_string()),
            None => ("-".to_string(), "-".to_string()),
        };
        text += &format!(
            "{:<12} {:<18} {:>10} {:>11}\n",
            topic.name(),
            type_name,
            p,
            s
        );
    }
    emit(&text)?;
    Ok(0)
}

/// Writes `text` to stdout; false when the reader has gone (`mpl hz state | head -1`), which
/// ends a printer quietly, as it ends any Unix filter.
fn emit(text: &str) -> std::io::Result<bool> {
    let mut out = std::io::stdout().lock();
    match out.write_all(text.as_bytes()).and_then(|()| out.flush()) {
        Ok(()) => Ok(true),
        Err(e) if e.kind() == std::io::ErrorKind::BrokenPipe => Ok(false),
        Err(e) => Err(e),
    }
}

/// How often `mpl echo` without messages looks whether its run still exists.
const RUN_GONE_CHECK: std::time::Duration = std::time::Duration::from_secs(1);

fn echo_typed<T: Message>(
    rt: &mut Runtime,
    topic: Topic,
    count: Option<u64>,
) -> anyhow::Result<i32> {
    let mut sub = rt.subscriber_with_buffer::<T>(topic, mpl_runtime::settings(topic).max_buffer)?;
    let mut printed = 0;
    let mut out = std::io::stdout().lock();
    let renderer = Renderer::new(Shape::Arrays);
    let run_id = rt.spec().run_id.clone();
    while count.is_none_or(|c| printed < c) {
        match rt.wait_for(&mut sub, Some(RUN_GONE_CHECK), |_| true) {
            Ok(m) => {
                let line = renderer.render(topic.message_name(), m.bytes()).value;
                match writeln!(out, "{line}").and_then(|()| out.flush()) {
                    Ok(()) => printed += 1,
                    // The reader went away (`mpl echo state | head`): stop as asked to.
                    Err(e) if e.kind() == std::io::ErrorKind::BrokenPipe => break,
                    Err(e) => return Err(e.into()),
                }
            }
            // The run ended: its launcher removed the run's root, so nothing more will come.
            Err(mpl_runtime::WaitError::Timeout { .. }) => {
                if !mpl_runtime::run::known_runs().contains(&run_id) {
                    eprintln!("run {run_id} ended");
                    // Its files are gone: closing our ports would only warn about them.
                    iceoryx2::prelude::set_log_level(iceoryx2::prelude::LogLevel::Error);
                    break;
                }
            }
            Err(mpl_runtime::WaitError::Shutdown) => break,
            Err(e) => return Err(e.into()),
        }
    }
    if sub.stats().invalid > 0 {
        eprintln!("{} invalid messages were dropped", sub.stats().invalid);
    }
    Ok(0)
}

/// `mpl echo TOPIC`: messages as JSON lines.
pub fn echo(topic: &str, count: Option<u64>, run: Option<&str>) -> anyhow::Result<i32> {
    let topic = topic_arg(topic)?;
    let spec = pick_run(run)?;
    let mut rt = observer(&spec, "echo")?;
    with_type!(topic, echo_typed(&mut rt, topic, count))
}

fn hz_typed<T: Message>(
    rt: &mut Runtime,
    topic: Topic,
    seconds: Option<f64>,
) -> anyhow::Result<i32> {
    let mut sub = rt.subscriber_with_buffer::<T>(topic, mpl_runtime::settings(topic).max_buffer)?;
    let start = Instant::now();
    let mut window = Instant::now();
    let (mut total, mut in_window) = (0u64, 0u64);
    let end = seconds.map(Duration::from_secs_f64);
    while !rt.stop_requested() && end.is_none_or(|e| start.elapsed() < e) {
        let mut got = false;
        while sub.try_recv()?.is_some() {
            total += 1;
            in_window += 1;
            got = true;
        }
        if window.elapsed() >= Duration::from_secs(1) {
            let rate = in_window as f64 / window.elapsed().as_secs_f64();
            if !emit(&format!("{}: {rate:.1} Hz\n", topic.name()))? {
                return Ok(0);
            }
            window = Instant::now();
            in_window = 0;
        }
        if !got {
            std::thread::sleep(Duration::from_micros(200));
        }
    }
    let secs = start.elapsed().as_secs_f64();
    emit(&format!(
        "{}: {total} messages in {secs:.2} s, mean {:.1} Hz\n",
        topic.name(),
        total as f64 / secs.max(1e-9)
    ))?;
    Ok(0)
}

/// `mpl hz TOPIC`: publication rate, once a second.
pub fn hz(topic: &str, seconds: Option<f64>, run: Option<&str>) -> anyhow::Result<i32> {
    let topic = topic_arg(topic)?;
    let spec = pick_run(run)?;
    let mut rt = observer(&spec, "hz")?;
    with_type!(topic, hz_typed(&mut rt, topic, seconds))
}
