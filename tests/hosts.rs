//! Several hosts on one machine: host "robot" (physics, the recorder) and host "ground"
//! (planner, flocking, learner, oracle, the logger), each its own iceoryx2 system joined only
//! by the zenoh tunnel. Where the test may make network namespaces (root, `ip netns`), each
//! host lives in its own, joined by a veth pair (and `tc netem` delays that link); otherwise
//! the hosts listen on two loopback ports, and the test says which ran. Checked: a lockstep
//! run gives the one-host run's interventions and final state bit for bit; a real-time run
//! at 1x misses no deadline; with 20 ms delay and 1 % loss it completes and the latency table
//! shows the delay; a lost host stops the other cleanly within the heartbeat timeout; a host
//! with another launch file is refused by name.

mod common;

use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use common::*;
use serde_json::Value;

/// Two hosts of this machine, with the test's own launch files.
struct Lab(mpl_hosts::lab::Lab);

impl std::ops::Deref for Lab {
    type Target = mpl_hosts::lab::Lab;
    fn deref(&self) -> &Self::Target {
        &self.0
    }
}

impl Lab {
    /// Two network namespaces joined by a veth pair, or two loopback ports.
    fn new() -> Self {
        let lab = mpl_hosts::lab::Lab::new("mpl");
        eprintln!("hosts: {}", lab.kind());
        Self(lab)
    }

    /// `mpl` on host `i` (0: robot, 1: ground).
    fn mpl(&self, i: usize) -> Command {
        self.0.command(i, Path::new(env!("CARGO_BIN_EXE_mpl")))
    }

    /// The launch file: the repository's with a small model and the two hosts.
    fn launch_file(&self, dir: &Path, ticks: u64, mode: &str) -> PathBuf {
        let model = small_model(dir);
        let text = std::fs::read_to_string(repo_launch()).unwrap();
        let text = text.replace(
            "model = \"models/maml.safetensors\"",
            &format!("model = {:?}", model.display().to_string()),
        );
        let text = text
            .replace("ticks = 2000 ", &format!("ticks = {ticks} "))
            .replace("mode = \"lockstep\"", &format!("mode = {mode:?}"))
            .replace("heartbeat_timeout_s = 5.0", "heartbeat_timeout_s = 3.0");
        let text = self.place(
            &text,
            &[
                ("physics", "robot"),
                ("recorder", "robot"),
                ("planner", "ground"),
                ("flocking", "ground"),
                ("learner", "ground"),
                ("oracle", "ground"),
                ("logger", "ground"),
            ],
        );
        write_launch(dir, "hosts.toml", &text)
    }

    /// Starts `mpl launch FILE --host NAME` on host `i`, its stderr in `dir/NAME.err`.
    fn start(&self, i: usize, file: &Path, dir: &Path, extra: &[&str]) -> Child {
        let name = ["robot", "ground"][i];
        let err = std::fs::File::create(dir.join(format!("{name}.err"))).unwrap();
        self.mpl(i)
            .arg("launch")
            .arg(file)
            .args(["--host", name, "--run-dir"])
            .arg(dir.join(name))
            .args(extra)
            .stdout(Stdio::null())
            .stderr(err)
            .spawn()
            .unwrap()
    }
}

/// Waits for both launchers (at most `limit`); their exit codes.
fn wait_both(children: &mut [Child; 2], limit: Duration) -> [Option<i32>; 2] {
    let t0 = Instant::now();
    let mut codes = [None, None];
    while t0.elapsed() < limit && codes.iter().any(Option::is_none) {
        for (i, c) in children.iter_mut().enumerate() {
            if codes[i].is_none() {
                if let Ok(Some(s)) = c.try_wait() {
                    codes[i] = Some(s.code().unwrap_or(-1));
                }
            }
        }
        std::thread::sleep(Duration::from_millis(50));
    }
    for c in children.iter_mut() {
        let _ = c.kill();
        let _ = c.wait();
    }
    codes
}

fn stderr_of(dir: &Path, name: &str) -> String {
    std::fs::read_to_string(dir.join(format!("{name}.err"))).unwrap_or_default()
}

/// Runs both hosts to their end; (robot's summary.json, ground's host.json).
fn two_hosts(lab: &Lab, file: &Path, dir: &Path) -> (Value, Value) {
    std::fs::create_dir_all(dir).unwrap();
    let mut kids = [lab.start(0, file, dir, &[]), lab.start(1, file, dir, &[])];
    let codes = wait_both(&mut kids, Duration::from_secs(240));
    let (r, g) = (stderr_of(dir, "robot"), stderr_of(dir, "ground"));
    assert_eq!(codes, [Some(0), Some(0)], "robot:\n{r}\nground:\n{g}");
    (
        json(&dir.join("robot/summary.json")),
        json(&dir.join("ground/host.json")),
    )
}

/// Starts both hosts and returns once both have flown for two seconds.
fn flying(lab: &Lab, file: &Path, dir: &Path) -> [Child; 2] {
    let kids = [lab.start(0, file, dir, &[]), lab.start(1, file, dir, &[])];
    let t0 = Instant::now();
    for name in ["robot", "ground"] {
        while !stderr_of(dir, name).contains("episode started") {
            let err = stderr_of(dir, name);
            assert!(t0.elapsed() < Duration::from_secs(90), "{name}: {err}");
            std::thread::sleep(Duration::from_millis(100));
        }
    }
    std::thread::sleep(Duration::from_secs(2));
    kids
}

#[test]
fn a_lockstep_run_on_two_hosts_equals_the_one_host_run() {
    let dir = temp_dir("hosts-lockstep");
    let lab = Lab::new();
    let file = lab.launch_file(&dir, 300, "lockstep");
    let one = launch(&file, &dir.join("one"), &[]);
    assert_exit(&one, 0);
    let one = json(&dir.join("one/summary.json"));
    let (robot, ground) = two_hosts(&lab, &file, &dir);
    assert_eq!(robot["ticks"], 300);
    assert_eq!(
        robot["interventions"], one["interventions"],
        "the oracle's on ground"
    );
    assert!(robot["interventions"]["count"].as_u64().unwrap() > 0);
    assert_eq!(robot["flocking"], one["flocking"]);
    let state = |d: &Path| json(&d.join("services/physics.json"))["final_state"].clone();
    assert_eq!(
        state(&dir.join("robot")),
        state(&dir.join("one")),
        "bit for bit"
    );
    // The owner has the other host's reports; each host its own services' files.
    assert!(robot["hosts"]["reports_missing_from"]
        .as_array()
        .unwrap()
        .is_empty());
    for svc in ["planner", "flocking", "learner", "oracle", "logger"] {
        assert_eq!(robot["services"][svc]["host"], "ground", "{svc}");
        assert!(
            robot["services"][svc]["report"].is_object(),
            "{svc} report at the owner"
        );
        assert!(dir.join(format!("ground/services/{svc}.json")).exists());
    }
    assert_eq!(ground["hosts"]["owner"], "robot");
    let peer = &robot["hosts"]["tunnel"]["ground"];
    assert_eq!(
        peer["run_id"], ground["run_id"],
        "the owner names the other host's run"
    );
    assert!(peer["echoes"].as_u64().unwrap() > 5, "{peer}");
    assert_eq!(peer["same_clock"], true, "one kernel, one CLOCK_MONOTONIC");
    // Nothing lost by the observers on either host, nothing left in shared memory.
    assert_eq!(
        robot["observers"]["recorder"]["messages_lost"], 0,
        "{}",
        robot["observers"]
    );
    assert_eq!(robot["observers"]["logger"]["messages_lost"], 0);
    for s in [&robot, &ground] {
        assert!(
            leftover_resources(s).is_empty(),
            "{:?}",
            leftover_resources(s)
        );
    }
    // The cross-host hops are marked in the latency table.
    let hops = robot["latency"]["hops"].as_array().unwrap();
    let state_hop = hops
        .iter()
        .find(|h| h["topic"] == "state" && h["subscriber"] == "learner" && h["kind"] == "hop")
        .expect("a hop of state to the learner");
    assert_eq!(state_hop["hosts"], serde_json::json!(["robot", "ground"]));
    assert_eq!(state_hop["clocks"], "shared");
    let table = mpl()
        .arg("latency")
        .arg(dir.join("robot"))
        .output()
        .unwrap();
    let table = String::from_utf8_lossy(&table.stdout);
    assert!(
        table.contains("cross-host hops (through the tunnel):"),
        "{table}"
    );
    assert!(
        table.contains("state physics -> learner: host robot -> ground, clocks shared"),
        "{table}"
    );
}

#[test]
fn a_realtime_run_on_two_hosts_keeps_its_deadlines_and_over_netem_shows_the_delay() {
    let dir = temp_dir("hosts-realtime");
    let lab = Lab::new();
    let file = lab.launch_file(&dir, 200, "realtime");
    let (robot, _) = two_hosts(&lab, &file, &dir.join("clean"));
    assert_eq!(robot["ticks"], 200);
    let misses = &robot["services"]["physics"]["report"]["deadline_misses"];
    assert_eq!(*misses, 0, "1x real time across hosts");
    if !lab.netem(&["delay", "20ms", "loss", "1%"]) {
        eprintln!("hosts: no namespaces, so no netem: the slow-link half is skipped");
        return;
    }
    let (robot, _) = two_hosts(&lab, &file, &dir.join("netem"));
    assert_eq!(robot["ticks"], 200, "completes over a slow, lossy link");
    let hops = robot["latency"]["hops"].as_array().unwrap();
    let state_hop = hops
        .iter()
        .find(|h| h["topic"] == "state" && h["subscriber"] == "flocking" && h["kind"] == "hop")
        .expect("a hop of state to flocking");
    let p50 = state_hop["p50_ns"].as_u64().unwrap();
    assert!(
        p50 >= 20_000_000,
        "the table shows the link's 20 ms: {state_hop}"
    );
    let rtt = robot["hosts"]["tunnel"]["ground"]["rtt_p50_us"]
        .as_f64()
        .unwrap();
    assert!(rtt >= 40_000.0, "round trip over 2 x 20 ms: {rtt}");
}

#[test]
fn a_lost_host_stops_the_other_cleanly_within_the_heartbeat_timeout() {
    let dir = temp_dir("hosts-lost");
    let lab = Lab::new();
    let file = lab.launch_file(&dir, 100_000, "lockstep");
    let mut kids = flying(&lab, &file, &dir);
    // The ground host's processes die at once (its launcher's services follow it).
    let _ = kids[1].kill();
    let _ = kids[1].wait();
    let killed = Instant::now();
    let code = loop {
        if let Ok(Some(s)) = kids[0].try_wait() {
            break s.code();
        }
        assert!(
            killed.elapsed() < Duration::from_secs(30),
            "robot never stopped"
        );
        std::thread::sleep(Duration::from_millis(50));
    };
    let took = killed.elapsed();
    let err = stderr_of(&dir, "robot");
    assert_eq!(code, Some(1), "{err}");
    // 3 s of silence, then the services' grace: well within the bound.
    assert!(
        took < Duration::from_secs(3 + 3 + 5),
        "took {took:?}: {err}"
    );
    assert!(err.contains("host ground lost"), "{err}");
    let robot = json(&dir.join("robot/summary.json"));
    assert!(robot["exit_reason"]
        .as_str()
        .unwrap()
        .contains("host ground lost"));
    assert!(
        leftover_resources(&robot).is_empty(),
        "{:?}",
        leftover_resources(&robot)
    );
    let run_dir = dir.join("robot").display().to_string();
    let ground_dir = dir.join("ground").display().to_string();
    std::thread::sleep(Duration::from_millis(500));
    assert!(
        processes_mentioning(&run_dir).is_empty(),
        "robot's processes left"
    );
    assert!(
        processes_mentioning(&ground_dir).is_empty(),
        "ground's processes left"
    );
    if lab.ns.is_some() {
        // A cut link: both hosts see the other go silent and stop by themselves.
        let dir = dir.join("cut");
        std::fs::create_dir_all(&dir).unwrap();
        let mut kids = flying(&lab, &file, &dir);
        assert!(lab.cut());
        let codes = wait_both(&mut kids, Duration::from_secs(30));
        let (r, g) = (stderr_of(&dir, "robot"), stderr_of(&dir, "ground"));
        assert_eq!(codes, [Some(1), Some(1)], "robot:\n{r}\nground:\n{g}");
        assert!(r.contains("host ground lost"), "{r}");
        assert!(g.contains("host robot lost"), "{g}");
        for s in [
            json(&dir.join("robot/summary.json")),
            json(&dir.join("ground/host.json")),
        ] {
            assert!(
                leftover_resources(&s).is_empty(),
                "{:?}",
                leftover_resources(&s)
            );
        }
    }
}

#[test]
fn a_service_that_fails_on_its_host_is_restarted_there_and_the_run_completes() {
    let dir = temp_dir("hosts-restart");
    let lab = Lab::new();
    let file = lab.launch_file(&dir, 6000, "lockstep");
    let mut kids = flying(&lab, &file, &dir);
    // The planner needs the scene again: physics sends it on the owner's new announcement.
    let planner = wait_for_pid(&dir.join("ground"), "planner");
    unsafe {
        libc::kill(planner as i32, libc::SIGKILL);
    }
    let codes = wait_both(&mut kids, Duration::from_secs(240));
    let (r, g) = (stderr_of(&dir, "robot"), stderr_of(&dir, "ground"));
    assert_eq!(codes, [Some(0), Some(0)], "robot:\n{r}\nground:\n{g}");
    assert!(g.contains("restarting planner"), "{g}");
    assert!(
        r.contains("planner is ready again"),
        "the owner saw the restart: {r}"
    );
    let ground = json(&dir.join("ground/host.json"));
    assert_eq!(ground["services"]["planner"]["restarts"], 1);
    let robot = json(&dir.join("robot/summary.json"));
    assert_eq!(robot["ticks"], 6000);
    let scenes = &robot["services"]["recorder"]["report"]["topics"]["scene"]["received"];
    assert_eq!(
        *scenes, 2,
        "the scene at the start and once more for the restarted planner"
    );
}

#[test]
fn a_host_with_another_launch_file_is_refused_by_name() {
    let dir = temp_dir("hosts-refused");
    let lab = Lab::new();
    let file = lab.launch_file(&dir, 100, "lockstep");
    let mut kids = [
        lab.start(0, &file, &dir, &[]),
        lab.start(1, &file, &dir, &["--set", "seed=8"]),
    ];
    let codes = wait_both(&mut kids, Duration::from_secs(60));
    let (r, g) = (stderr_of(&dir, "robot"), stderr_of(&dir, "ground"));
    assert_eq!(codes, [Some(1), Some(1)], "robot:\n{r}\nground:\n{g}");
    for err in [&r, &g] {
        assert!(err.contains("runs another launch file (hash"), "{err}");
        assert!(
            err.contains("same file and the same --set options"),
            "{err}"
        );
    }
}

#[test]
fn launch_files_with_bad_hosts_are_refused_with_the_field() {
    let dir = temp_dir("hosts-bad");
    let base = std::fs::read_to_string(repo_launch()).unwrap();
    let cases: [(&str, &str); 4] = [
        (
            "[hosts.robot]\nlisten = [\"tcp/localhost:7447\"]\n",
            "hosts.robot.listen",
        ),
        (
            "[hosts.robot]\nlisten = [\"udp/10.0.0.1:7447\"]\n",
            "protocol 'udp'",
        ),
        (
            "[hosts.robot]\nlisten = [\"tcp/10.0.0.1:7447\"]\n",
            "services.physics.host",
        ),
        (
            "[hosts.Robot]\nlisten = [\"tcp/10.0.0.1:7447\"]\n",
            "not a host name",
        ),
    ];
    for (i, (extra, needle)) in cases.iter().enumerate() {
        let file = write_launch(&dir, &format!("bad{i}.toml"), &format!("{base}\n{extra}"));
        let out = mpl()
            .args(["launch"])
            .arg(&file)
            .args(["--host", "robot"])
            .output()
            .unwrap();
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{err}");
        assert!(err.contains(needle), "{needle}: {err}");
        assert!(
            err.contains(&format!("bad{i}.toml")),
            "names the file: {err}"
        );
    }
    let unknown = base.replace(
        "[services.physics]\n",
        "[services.physics]\nhost = \"moon\"\n",
    );
    let file = write_launch(&dir, "unknown.toml", &unknown);
    let out = mpl().args(["launch"]).arg(&file).output().unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("unknown host 'moon'"), "{err}");
    // The shipped example loads: its hosts are what an unknown --host is told.
    let example = repo_launch().parent().unwrap().join("examples/lab.toml");
    let out = mpl()
        .arg("launch")
        .arg(&example)
        .args(["--host", "moon"])
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{err}");
    assert!(
        err.contains("unknown host; declared: ground, robot"),
        "{err}"
    );
    let out = mpl()
        .args(["launch"])
        .arg(repo_launch())
        .args(["--host", "robot"])
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{err}");
    assert!(err.contains("declares no [hosts]"), "{err}");
}

/// A lab's authority, a certificate per host, and a rogue authority's certificate for
/// "ground" (openssl; X.509 v3, as rustls requires).
fn pki(dir: &Path) -> PathBuf {
    let pki = dir.join("pki");
    std::fs::create_dir_all(&pki).unwrap();
    let ssl = |args: &[&str]| {
        let out = Command::new("openssl")
            .args(args)
            .current_dir(&pki)
            .output()
            .unwrap();
        assert!(
            out.status.success(),
            "{}",
            String::from_utf8_lossy(&out.stderr)
        );
    };
    let days = ["-days", "30", "-nodes"];
    for ca in ["ca", "rogue-ca"] {
        let key = format!("{ca}-key.pem");
        let cert = format!("{ca}.pem");
        let subj = format!("/CN={ca}");
        ssl(&[
            &["req", "-x509", "-newkey", "rsa:2048"][..],
            &days,
            &["-subj", &subj, "-keyout", &key, "-out", &cert],
        ]
        .concat());
    }
    for (name, cn, ca) in [
        ("robot", "robot", "ca"),
        ("ground", "ground", "ca"),
        ("rogue", "ground", "rogue-ca"),
    ] {
        let ext = format!("{name}.ext");
        std::fs::write(
            pki.join(&ext),
            format!("subjectAltName=DNS:{cn}\nextendedKeyUsage=serverAuth,clientAuth\n"),
        )
        .unwrap();
        let (key, csr, cert) = (
            format!("{name}-key.pem"),
            format!("{name}.csr"),
            format!("{name}.pem"),
        );
        let subj = format!("/CN={cn}");
        ssl(&[
            "req", "-newkey", "rsa:2048", "-nodes", "-subj", &subj, "-keyout", &key, "-out", &csr,
        ]);
        let (ca_cert, ca_key) = (format!("{ca}.pem"), format!("{ca}-key.pem"));
        ssl(&[
            "x509",
            "-req",
            "-in",
            &csr,
            "-CA",
            &ca_cert,
            "-CAkey",
            &ca_key,
            "-CAcreateserial",
            "-days",
            "30",
            "-extfile",
            &ext,
            "-out",
            &cert,
        ]);
    }
    pki
}

/// `file` with TLS endpoints; "ground" presents `ground_cert` (`ground` or `rogue`).
fn with_tls(file: &Path, pki: &Path, ground_cert: &str, out: &str) -> PathBuf {
    let text = std::fs::read_to_string(file)
        .unwrap()
        .replace("[\"tcp/", "[\"tls/");
    let tls = |host: &str, cert: &str| {
        format!(
            "tls = {{ root_ca = {:?}, cert = {:?}, key = {:?} }}\n",
            pki.join("ca.pem").display().to_string(),
            pki.join(format!("{cert}.pem")).display().to_string(),
            pki.join(format!("{cert}-key.pem")).display().to_string()
        ) + &format!("\n# {host}\n")
    };
    let mut lines = String::new();
    for line in text.lines() {
        lines.push_str(line);
        lines.push('\n');
        if line.starts_with("listen = [\"tls/") {
            let host = if lines.contains("[hosts.ground]\nlisten") {
                "ground"
            } else {
                "robot"
            };
            let cert = if host == "ground" {
                ground_cert
            } else {
                "robot"
            };
            lines.push_str(&tls(host, cert));
        }
    }
    write_launch(file.parent().unwrap(), out, &lines)
}

#[test]
fn with_tls_the_hosts_fly_and_a_peer_the_lab_did_not_sign_is_refused() {
    let dir = temp_dir("hosts-tls");
    let lab = Lab::new();
    let file = lab.launch_file(&dir, 60, "lockstep");
    let pki = pki(&dir);
    let good = with_tls(&file, &pki, "ground", "tls.toml");
    let (robot, _) = two_hosts(&lab, &good, &dir.join("good"));
    assert_eq!(robot["ticks"], 60, "over mutual TLS");
    let rogue = with_tls(&file, &pki, "rogue", "rogue.toml");
    let dir = dir.join("rogue");
    std::fs::create_dir_all(&dir).unwrap();
    let short = ["--set", "run.ready_timeout_s=5"];
    let mut kids = [
        lab.start(0, &good, &dir, &short),
        lab.start(1, &rogue, &dir, &short),
    ];
    let codes = wait_both(&mut kids, Duration::from_secs(60));
    let (r, g) = (stderr_of(&dir, "robot"), stderr_of(&dir, "ground"));
    assert_eq!(codes, [Some(1), Some(1)], "robot:\n{r}\nground:\n{g}");
    for err in [&r, &g] {
        assert!(err.contains("the other hosts did not answer"), "{err}");
    }
    let refused = ["UnknownCA", "UnknownIssuer", "certificate"];
    assert!(
        refused.iter().any(|k| r.contains(k) || g.contains(k)),
        "the handshake's refusal is named:\nrobot:\n{r}\nground:\n{g}"
    );
}
