//! `mpl bench console`: how fast a person's answer takes effect, measured in the browser. A
//! lockstep run with the console (the default model, no observers) in headless Chromium: every
//! period the benchmark presses *speed more* and `Enter`; the page times, from the `Enter` key,
//! the instruction published (the console's stamp), the learner's Ĥ updated (when the console
//! first saw the new update count) and that Ĥ shown (the page's next paint). One wall clock:
//! the browser and the console run on this machine.

use std::io::{BufRead, BufReader};
use std::process::{Command, Stdio};
use std::time::Duration;

use anyhow::{bail, Context};

use super::browser::{free_port, Browser};

/// The launch file of the benchmark: the console instead of the oracle, in lockstep.
fn launch_text(periods: u64, port: u16, rate_hz: f64, model: &std::path::Path) -> String {
    format!(
        r#"name = "bench-console"
seed = 7
[run]
mode = "lockstep"
ticks = {ticks}
[scenario]
robots = 5
site = {{ seed = 0 }}
[learner]
model = "{model}"
[console]
port = {port}
max_rate_hz = {rate_hz}
[services.physics]
[services.planner]
depends_on = ["physics"]
[services.flocking]
depends_on = ["physics", "planner"]
[services.learner]
depends_on = ["physics"]
[services.console]
depends_on = ["physics", "learner"]
"#,
        ticks = 20 * (periods + 2),
        model = model.display()
    )
}

/// The benchmark's `mpl launch`: stopped like Ctrl-C when the benchmark ends, even early
/// (it then stops its services and removes its shared memory).
struct Launcher(std::process::Child);

impl Drop for Launcher {
    fn drop(&mut self) {
        // SAFETY: a signal to our own child's pid.
        unsafe { libc::kill(self.0.id() as i32, libc::SIGINT) };
        let _ = self.0.wait();
    }
}

/// p50, p99 and max of `v` (sorted in place), ms.
fn quantiles(v: &mut [f64]) -> serde_json::Value {
    v.sort_by(f64::total_cmp);
    let at = |q: f64| v[((q * (v.len() - 1) as f64).round() as usize).min(v.len() - 1)];
    serde_json::json!({ "p50_ms": at(0.5), "p99_ms": at(0.99), "max_ms": at(1.0) })
}

/// The page's frame rates compared: the default (20 Hz) and the most the console allows.
const RATES_HZ: [f64; 2] = [20.0, 60.0];

/// Runs `periods` answers at each of [`RATES_HZ`] and prints one JSON line per rate, then the
/// ratio of the key-to-page p50s.
pub fn run(periods: u64) -> anyhow::Result<i32> {
    let mut p50 = Vec::new();
    for rate in RATES_HZ {
        let line = answers(periods, rate)?;
        p50.push(
            line["key_to_shown_on_page"]["p50_ms"]
                .as_f64()
                .unwrap_or(f64::NAN),
        );
        println!("{line}");
    }
    println!(
        "{}",
        serde_json::json!({
            "shown_p50_ratio": p50[1] / p50[0],
            "of": format!("key to shown on the page, p50: {} Hz / {} Hz", RATES_HZ[1], RATES_HZ[0]),
        })
    );
    Ok(0)
}

/// `periods` answers with the page fed at `rate_hz`: their latencies, as one JSON object.
fn answers(periods: u64, rate_hz: f64) -> anyhow::Result<serde_json::Value> {
    let dir = tempfile::tempdir().context("a temporary folder")?;
    let model = std::env::current_dir()?
        .join("models")
        .join("maml.safetensors");
    let port = free_port();
    let file = dir.path().join("console.toml");
    std::fs::write(&file, launch_text(periods, port, rate_hz, &model))?;
    let mut launcher = Launcher(
        Command::new(std::env::current_exe()?)
            .arg("launch")
            .arg(&file)
            .arg("--run-dir")
            .arg(dir.path().join("run"))
            .stdout(Stdio::null())
            .stderr(Stdio::piped())
            .spawn()
            .context("starting mpl launch")?,
    );
    let stderr = launcher.0.stderr.take().context("the launcher's stderr")?;
    let mut lines = BufReader::new(stderr).lines();
    let url = loop {
        let Some(line) = lines.next().transpose()? else {
            bail!("the launcher ended before it printed the console's URL");
        };
        if let Some(rest) = line.strip_prefix("[mpl] console: ") {
            break rest
                .split_whitespace()
                .next()
                .unwrap_or_default()
                .to_string();
        }
    };
    // Keep draining the launcher's lines (it must never block on a full pipe); the last ones
    // explain a failure.
    let said = std::sync::Arc::new(std::sync::Mutex::new(Vec::<String>::new()));
    let keep = said.clone();
    std::thread::spawn(move || {
        for l in lines.map_while(Result::ok) {
            keep.lock().unwrap_or_else(|e| e.into_inner()).push(l);
        }
    });
    let run_dir = dir.path().join("run");
    let launcher_said = || {
        let console = std::fs::read_to_string(run_dir.join("logs").join("console.log"));
        format!(
            "{}\nconsole log: {}",
            said.lock().unwrap_or_else(|e| e.into_inner()).join("\n"),
            console.unwrap_or_default()
        )
    };
    let b = Browser::start(dir.path())?;
    b.goto(&url)?;
    for n in 0..periods {
        let waiting =
            |b: &Browser| b.attr("#period", "data-waiting").as_deref() == Some(&n.to_string());
        if !b.until(Duration::from_secs(60), waiting) {
            bail!(
                "period {n} never waited for an answer; the launcher said:\n{}",
                launcher_said()
            );
        }
        b.keys("e");
        let shown = |b: &Browser| b.attr("#b-speed .send", "data-value").as_deref() == Some("1");
        if !b.until(Duration::from_secs(5), shown) {
            bail!("period {n}: the page never showed the press");
        }
        b.keys("\u{E007}");
        let measured = |b: &Browser| b.eval("return window.mplLatency.length").as_u64() > Some(n);
        if !b.until(Duration::from_secs(30), measured) {
            bail!(
                "period {n}: the answer never took effect on the page (updates {:?}); the launcher said:\n{}",
                b.attr("#updates", "data-value"),
                launcher_said()
            );
        }
    }
    let samples = b.eval("return window.mplLatency");
    drop(b);
    drop(launcher);
    let column = |key: &str| -> Vec<f64> {
        samples
            .as_array()
            .map(|a| a.iter().filter_map(|s| s[key].as_f64()).collect())
            .unwrap_or_default()
    };
    let (mut published, mut updated, mut shown) =
        (column("published"), column("updated"), column("shown"));
    if published.is_empty() {
        bail!("no answer was measured");
    }
    Ok(serde_json::json!({
        "answers": published.len(),
        "max_rate_hz": rate_hz,
        "key_to_instruction_published": quantiles(&mut published),
        "key_to_learner_updated": quantiles(&mut updated),
        "key_to_shown_on_page": quantiles(&mut shown),
        "mode": "lockstep, 5 robots, default model; headless Chromium on this machine",
    }))
}
