//! The supervisor's console, tested as a person uses it: a real browser (headless Chromium over
//! WebDriver) on the page of a live run. Realtime: five robots move, two behaviours' keys
//! give the matching `instruction` messages and move the learner's Ĥ; a second page watches;
//! the first page closed, the second instructs; the console killed, it is restarted and the
//! page reconnects. Lockstep: the page driven by the oracle's own rule, reading only what the
//! page shows, gives the oracle run's instructions and final state. Bad requests (token,
//! origin, malformed JSON) are refused and publish nothing.
//!
//! Needs `chromium` and `chromedriver` (Debian's `chromium`, `chromium-driver`: tools/deps).

mod common;

use std::io::{BufRead, BufReader};
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::Duration;

use common::*;

#[path = "../tools/src/bench/browser.rs"]
mod browser;
#[path = "console/oracle_page.rs"]
mod oracle_page;

use browser::{artifacts, free_port, Browser};

/// A launch file with the console (and a shadow oracle) in `mode` for `ticks`, on `port`.
fn console_launch(dir: &Path, mode: &str, ticks: u64, port: u16, model: &Path) -> PathBuf {
    let text = format!(
        r#"name = "console-test"
seed = 7
[run]
mode = "{mode}"
ticks = {ticks}
[scenario]
robots = 5
site = {{ seed = 0 }}
[oracle]
shadow = true
sample = {{ seed = 0, index = 0, split = "test" }}
[learner]
model = "{model}"
[console]
port = {port}
[services.physics]
[services.planner]
depends_on = ["physics"]
[services.flocking]
depends_on = ["physics", "planner"]
[services.learner]
depends_on = ["physics"]
[services.oracle]
depends_on = ["physics", "learner"]
[services.console]
depends_on = ["physics", "learner"]
restart = "on-failure"
max_restarts = 2
"#,
        model = model.display()
    );
    write_launch(dir, "console.toml", &text)
}

/// Starts `mpl launch` on `file` and waits for its episode: the launcher and the console's
/// URL it printed (`[mpl] console: URL`).
fn start_console_run(file: &Path, run_dir: &Path) -> (Background, String) {
    let mut bg = Background::start(file, run_dir, &[]);
    assert!(
        bg.wait_for_line("episode started", Duration::from_secs(60)),
        "{:?}",
        bg.seen
    );
    let url = bg
        .seen
        .iter()
        .find_map(|l| l.strip_prefix("[mpl] console: "))
        .and_then(|l| l.split_whitespace().next())
        .expect("the launcher prints the console's URL")
        .to_string();
    (bg, url)
}

/// `curl` of `url` with `args`: (status, body).
fn curl(url: &str, args: &[&str]) -> (u16, String) {
    let out = Command::new("curl")
        .args(["-s", "-o", "-", "-w", "\n%{http_code}"])
        .args(args)
        .arg(url)
        .output()
        .expect("curl");
    let text = String::from_utf8_lossy(&out.stdout).into_owned();
    let (body, code) = text.rsplit_once('\n').unwrap_or(("", "0"));
    (code.trim().parse().unwrap_or(0), body.to_string())
}

/// `mpl echo instruction` of a run, killed when dropped (also when the test fails).
struct Echo(std::process::Child);

impl Drop for Echo {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

/// `mpl echo instruction` of run `id`, each message's `ins` sent down a channel.
fn echo_instructions(id: &str) -> (Echo, std::sync::mpsc::Receiver<[i64; 4]>) {
    let mut child = mpl()
        .args(["echo", "instruction", "--run", id])
        .stdout(Stdio::piped())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    let out = child.stdout.take().unwrap();
    let (tx, rx) = std::sync::mpsc::channel();
    std::thread::spawn(move || {
        for line in BufReader::new(out).lines().map_while(Result::ok) {
            let v: serde_json::Value = serde_json::from_str(&line).unwrap_or_default();
            let ins: Vec<i64> = v["ins"].as_array().map_or(vec![], |a| {
                a.iter().filter_map(serde_json::Value::as_i64).collect()
            });
            if let Ok(ins) = <[i64; 4]>::try_from(ins) {
                if tx.send(ins).is_err() {
                    break;
                }
            }
        }
    });
    (Echo(child), rx)
}

/// The page's Ĥ (normalised) of behaviour `b` (`inner_distance`, ...).
fn h_hat(b: &Browser, behaviour: &str) -> f64 {
    b.attr(&format!("#b-{behaviour}"), "data-h-hat")
        .and_then(|v| v.parse().ok())
        .unwrap_or(f64::NAN)
}

/// The mean of Ĥ of `behaviour` on the page over `n` looks 50 ms apart.
fn mean_h_hat(b: &Browser, behaviour: &str, n: usize) -> f64 {
    let mut sum = 0.0;
    for _ in 0..n {
        sum += h_hat(b, behaviour);
        std::thread::sleep(Duration::from_millis(50));
    }
    sum / n as f64
}

#[test]
fn bad_requests_are_refused_and_publish_nothing() {
    let dir = temp_dir("console-refused");
    let model = small_model(&dir);
    let port = free_port();
    let file = console_launch(&dir, "realtime", 240, port, &model);
    let run_dir = dir.join("run");
    let (mut bg, url) = start_console_run(&file, &run_dir);
    let token = url.split("token=").nth(1).unwrap().to_string();
    let base = format!("http://127.0.0.1:{port}");
    let press = format!("{base}/api/press?token={token}");
    let ctype = ["-H", "Content-Type: application/json"];
    let body = r#"{"page":1,"behaviour":"speed","direction":"more"}"#;
    // No token, a wrong one, and the right one in the wrong place: 401, nothing served.
    assert_eq!(curl(&format!("{base}/"), &[]).0, 401);
    assert_eq!(
        curl(
            &format!("{base}/?token=0123456789abcdef0123456789abcdef"),
            &[]
        )
        .0,
        401
    );
    assert_eq!(
        curl(
            &format!("{base}/api/press"),
            &[&ctype[..], &["-d", body]].concat()
        )
        .0,
        401
    );
    assert_eq!(curl(&format!("{base}/console.js"), &[]).0, 401);
    // The right token: the page, with its assets carrying the token.
    let (code, page) = curl(&url, &[]);
    assert_eq!(code, 200);
    assert!(page.contains(&format!("console.js?token={token}")));
    // Another site's page may not post, nor open the stream.
    let evil = ["-H", "Origin: http://evil.example"];
    assert_eq!(
        curl(&press, &[&ctype[..], &evil[..], &["-d", body]].concat()).0,
        403
    );
    let upgrade = [
        "-H",
        "Connection: Upgrade",
        "-H",
        "Upgrade: websocket",
        "-H",
        "Sec-WebSocket-Version: 13",
        "-H",
        "Sec-WebSocket-Key: dGhlIHNhbXBsZSBub25jZQ==",
        "--max-time",
        "2",
    ];
    let ws = format!("{base}/ws?token={token}");
    assert_eq!(curl(&ws, &[&upgrade[..], &evil[..]].concat()).0, 403);
    // Malformed: not JSON, a missing field, an unknown behaviour, another content type: 400.
    for bad in [
        r#"{"page":1,"behaviour":"speed""#,
        r#"{"page":1,"direction":"more"}"#,
        r#"{"page":1,"behaviour":"colour","direction":"more"}"#,
        r#"{"page":1,"behaviour":"speed","direction":"sideways"}"#,
    ] {
        let (code, answer) = curl(&press, &[&ctype[..], &["-d", bad]].concat());
        assert_eq!(code, 400, "{bad}: {answer}");
        assert!(answer.contains("error"), "{answer}");
    }
    assert_eq!(
        curl(&press, &["-H", "Content-Type: text/plain", "-d", body]).0,
        400
    );
    // Well formed, but no page instructs: 409. A send in real time: 409.
    assert_eq!(curl(&press, &[&ctype[..], &["-d", body]].concat()).0, 409);
    let send = format!("{base}/api/send?token={token}");
    assert_eq!(
        curl(
            &send,
            &[&ctype[..], &["-d", r#"{"page":1,"period":0}"#]].concat()
        )
        .0,
        409
    );
    let (code, state) = curl(&format!("{base}/api/state?token={token}"), &[]);
    assert_eq!(code, 200);
    let state: serde_json::Value = serde_json::from_str(&state).unwrap();
    assert_eq!(state["console"]["pending"], serde_json::json!([0, 0, 0, 0]));
    let (code, _) = bg.wait_exit(Duration::from_secs(60));
    assert_eq!(code, Some(0), "{:?}", bg.seen);
    let summary = json(&run_dir.join("summary.json"));
    // Nothing was pressed: every period's instruction was "nothing" (no intervention).
    assert_eq!(summary["interventions"]["supervisor"], "person");
    assert_eq!(summary["interventions"]["count"], 0);
    assert!(summary["interventions"]["periods"].as_u64().unwrap() >= 5);
    let report = json(&run_dir.join("services").join("console.json"));
    assert_eq!(report["presses"], 0);
    assert!(leftover_resources(&summary).is_empty());
}

#[test]
fn a_person_supervises_a_realtime_run_from_the_browser() {
    let dir = temp_dir("console-realtime");
    let model = small_model(&dir);
    let port = free_port();
    let file = console_launch(&dir, "realtime", 1200, port, &model);
    let run_dir = dir.join("run");
    let (mut bg, url) = start_console_run(&file, &run_dir);
    let (echo, instructions) = echo_instructions(&bg.run_id());
    let b = Browser::start(&dir).unwrap();
    b.goto(&url).unwrap();
    // The page instructs (the only one), and shows five robots that move.
    assert!(b.until(Duration::from_secs(10), |b| b
        .attr("#role", "data-role")
        .as_deref()
        == Some("instructor")));
    let robots = |b: &Browser| -> Vec<[f64; 3]> {
        b.attr("#team", "data-robots")
            .and_then(|r| serde_json::from_str(&r).ok())
            .unwrap_or_default()
    };
    assert!(b.until(Duration::from_secs(10), |b| robots(b).len() == 5));
    let before = robots(&b);
    std::thread::sleep(Duration::from_secs(1));
    let after = robots(&b);
    let moved = before
        .iter()
        .zip(&after)
        .filter(|(p, q)| ((p[0] - q[0]).powi(2) + (p[1] - q[1]).powi(2)).sqrt() > 0.5);
    assert_eq!(moved.count(), 5, "{before:?} -> {after:?}");
    // Speed more (E) and height less (S) for three periods, once a period.
    let (speed0, height0) = (mean_h_hat(&b, "speed", 10), mean_h_hat(&b, "height", 10));
    let number =
        |b: &Browser, key: &str| b.attr("#period", key).and_then(|v| v.parse::<u64>().ok());
    let mut pressed_in = Vec::new();
    while pressed_in.len() < 3 {
        let p = number(&b, "data-index");
        // Early in a period, so that both presses fall in it.
        let early = number(&b, "data-ticks-left").is_some_and(|t| t >= 8);
        if p.is_some() && early && pressed_in.last() != Some(&p) {
            b.keys("es");
            assert!(
                b.until(Duration::from_secs(2), |b| {
                    b.attr("#b-speed .send", "data-value").as_deref() == Some("1")
                        && b.attr("#b-height .send", "data-value").as_deref() == Some("-1")
                }),
                "the page shows what will be sent"
            );
            pressed_in.push(p);
        }
        std::thread::sleep(Duration::from_millis(50));
    }
    // The topic carries the person's instructions: speed +1, height −1, three periods.
    let mut matching = 0;
    let t0 = std::time::Instant::now();
    while matching < 3 && t0.elapsed() < Duration::from_secs(10) {
        if let Ok(ins) = instructions.recv_timeout(Duration::from_millis(200)) {
            matching += usize::from(ins == [0, -1, 1, 0]);
        }
    }
    assert_eq!(matching, 3, "instructions on the topic");
    // The learner took them: its update count shows, and Ĥ moved the way of the presses.
    assert!(b.until(Duration::from_secs(5), |b| {
        b.attr("#updates", "data-value")
            .and_then(|v| v.parse::<u32>().ok())
            >= Some(3)
    }));
    let (speed1, height1) = (mean_h_hat(&b, "speed", 10), mean_h_hat(&b, "height", 10));
    assert!(speed1 > speed0 + 0.02, "speed Ĥ {speed0} -> {speed1}");
    assert!(height1 < height0 - 0.02, "height Ĥ {height0} -> {height1}");
    b.screenshot(&artifacts().join("console-realtime.png"));
    // A second page watches: its buttons are off and its presses refused.
    let first = b.new_window(&url);
    assert!(b.until(Duration::from_secs(10), |b| b
        .attr("#role", "data-role")
        .as_deref()
        == Some("watcher")));
    assert!(b.attr("#b-speed .more", "disabled").is_some());
    // The first page closed, the second instructs.
    let second = b.switch(first);
    b.close_window_to(second);
    assert!(b.until(Duration::from_secs(10), |b| b
        .attr("#role", "data-role")
        .as_deref()
        == Some("instructor")));
    // The console killed: the launcher restarts it and the page reconnects by itself.
    let pid = wait_for_pid(&run_dir, "console");
    unsafe { libc::kill(pid as i32, libc::SIGKILL) };
    assert!(b.until(Duration::from_secs(10), |b| b
        .text("#link")
        .starts_with("offline")));
    assert!(
        b.until(Duration::from_secs(20), |b| b.text("#link") == "online"
            && b.attr("#role", "data-role").as_deref() == Some("instructor"))
    );
    let tick0 = b.attr("#tick", "data-value");
    assert!(
        b.until(Duration::from_secs(5), |b| b.attr("#tick", "data-value")
            != tick0)
    );
    drop(b);
    let (code, _) = bg.wait_exit(Duration::from_secs(90));
    assert_eq!(code, Some(0), "{:?}", bg.seen);
    // `mpl echo` of the run ends by itself once the run has ended.
    let mut echo = echo;
    let t0 = std::time::Instant::now();
    while echo.0.try_wait().unwrap().is_none() && t0.elapsed() < Duration::from_secs(10) {
        std::thread::sleep(Duration::from_millis(50));
    }
    assert!(
        echo.0.try_wait().unwrap().is_some(),
        "mpl echo outlived its run"
    );
    let summary = json(&run_dir.join("summary.json"));
    assert_eq!(summary["services"]["console"]["restarts"], 1);
    assert!(summary["interventions"]["count"].as_u64().unwrap() >= 1);
    assert!(summary["shadow_oracle"]["periods"].as_u64().unwrap() > 0);
    assert!(leftover_resources(&summary).is_empty());
    assert!(processes_mentioning(&run_dir.display().to_string()).is_empty());
}

#[test]
fn the_oracles_rule_through_the_page_gives_the_oracles_instructions() {
    oracle_page::run();
}
