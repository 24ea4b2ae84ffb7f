//! The rerun logger: one row per tick of a lockstep run read back with rerun's own reader,
//! every view of the blueprint backed by data, nothing lost in real time while the live view
//! is served (its page fetched, its gRPC port reached), one file per mission of a series, and
//! the errors of the serve keys.

use std::io::{Read, Write};
use std::net::{TcpListener, TcpStream};
use std::path::{Path, PathBuf};
use std::time::Duration;

use super::{launch_with, py, rerun_cli, run};
use crate::common::*;

/// Per entity of an `.rrd` (argv 1): its rows on the `tick` timeline (`n`, distinct, max,
/// and `one_per_tick`: exactly the ticks 0..=max), the recording ids and blueprints in the
/// file, and per view of the shipped blueprint (services/logger, argv 2) the entities with
/// data at or under its origin.
const RRD_TICKS: &str = r#"
import json, sys
from rerun.chunk import RrdReader
sys.path.insert(0, sys.argv[2])
import blueprint
r = RrdReader(sys.argv[1])
ticks, static = {}, set()
for c in r.stream():
    e = c.entity_path
    if "tick" in c.timeline_names:
        ticks.setdefault(e, []).extend(c.to_record_batch().column("tick").to_pylist())
    else:
        static.add(e)
def origins(o, out):
    if getattr(o, "origin", None) is not None:
        out.append("/" + str(o.origin).strip("/"))
    for k in ("root_container", "contents"):
        v = getattr(o, k, None)
        for c in (v if isinstance(v, (list, tuple)) else [v] if v is not None else []):
            origins(c, out)
    return out
data = set(ticks) | static
views = {o: sorted(e for e in data if e == o or e.startswith(o + "/")) for o in origins(blueprint.blueprint(), [])}
print(json.dumps({
    "ticks": {e: {"n": len(t), "distinct": len(set(t)), "max": max(t),
                  "one_per_tick": sorted(t) == list(range(max(t) + 1))} for e, t in ticks.items()},
    "static": sorted(static),
    "recordings": [s.recording_id for s in r.recordings()],
    "blueprints": len(r.blueprints()),
    "views": views,
}))
"#;

fn logger_dir() -> PathBuf {
    repo_launch().parent().unwrap().join("services/logger")
}

fn rrd(path: &Path) -> serde_json::Value {
    py(
        RRD_TICKS,
        &[path.to_str().unwrap(), logger_dir().to_str().unwrap()],
    )
}

fn verify(path: &Path) {
    let out = std::process::Command::new(rerun_cli())
        .args(["rrd", "verify"])
        .arg(path)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "rerun rrd verify {}: {}",
        path.display(),
        String::from_utf8_lossy(&out.stderr)
    );
}

/// Asserts that each of `entities` has exactly one row per tick 0..=`last`.
#[track_caller]
fn one_row_per_tick(got: &serde_json::Value, entities: &[String], last: u64) {
    for e in entities {
        let t = &got["ticks"][e];
        assert_eq!(t["one_per_tick"], true, "{e}: {t}");
        assert_eq!(t["max"], last, "{e}: {t}");
    }
}

/// The entities the logger writes on every state, and the oracle's h* (every state answered).
fn per_tick_entities() -> Vec<String> {
    let mut e: Vec<String> = [
        "/world/robots",
        "/world/robots/velocity",
        "/events/collisions",
    ]
    .map(String::from)
    .to_vec();
    for b in ["inner_distance", "height", "speed", "safety_distance"] {
        e.push(format!("/behaviour/{b}/measured"));
        e.push(format!("/behaviour/{b}/truth"));
    }
    e.push("/latency/state_to_command".into());
    e.push("/latency/state_to_truth".into());
    e
}

#[test]
fn a_lockstep_run_logs_one_row_per_tick_and_every_view_has_data() {
    let (run_dir, summary) = run(&launch_with(true), "rrd-lockstep", &["--ticks", "2000"]);
    let logger = &summary["services"]["logger"]["report"];
    assert_eq!(logger["messages_lost"], 0, "{logger}");
    assert_eq!(logger["states_logged"], 2001, "{logger}");
    assert_eq!(summary["observers"]["logger"]["messages_lost"], 0);
    for stage in ["drain", "log", "ack", "send"] {
        assert!(
            logger["stages"][stage]["s"].as_f64().is_some(),
            "stage {stage}: {logger}"
        );
    }
    let file = run_dir.join("recording.rrd");
    verify(&file);
    let got = rrd(&file);
    one_row_per_tick(&got, &per_tick_entities(), 2000);
    // The trail: a row every 10 ticks.
    assert_eq!(got["ticks"]["/world/robots/trails"]["n"], 201, "{got}");
    for e in ["/world/plan/route", "/world/plan/ellipsoid"] {
        assert!(got["ticks"][e]["n"].as_u64().unwrap() > 50, "{e}: {got}");
    }
    assert_eq!(got["recordings"][0], summary["run_id"]);
    assert_eq!(got["blueprints"], 1);
    let views = got["views"].as_object().unwrap();
    assert!(views.len() >= 9, "{got}");
    for (origin, entities) in views {
        assert!(
            !entities.as_array().unwrap().is_empty(),
            "the view of {origin} shows nothing: {got}"
        );
    }
}

/// A port nothing listens on now.
fn free_port() -> u16 {
    TcpListener::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .port()
}

/// The status line, headers and start of the page at 127.0.0.1:`port`/.
fn http_get(port: u16) -> String {
    let mut s = TcpStream::connect(("127.0.0.1", port)).unwrap();
    s.set_read_timeout(Some(Duration::from_secs(10))).unwrap();
    s.write_all(b"GET / HTTP/1.1\r\nHost: 127.0.0.1\r\nConnection: close\r\n\r\n")
        .unwrap();
    let mut page = Vec::new();
    let _ = s.take(64 * 1024).read_to_end(&mut page);
    String::from_utf8_lossy(&page).into_owned()
}

#[test]
fn a_realtime_run_loses_nothing_while_the_live_view_is_served() {
    let (grpc, web) = (free_port(), free_port());
    let run_dir = temp_dir("rrd-live").join("run");
    let ports = [
        format!("logger.grpc_port={grpc}"),
        format!("logger.web_port={web}"),
    ];
    let mut bg = Background::start(
        &launch_with(true),
        &run_dir,
        &[
            "--mode",
            "realtime",
            "--ticks",
            "2000",
            "--set",
            "logger.serve=true",
            "--set",
            &ports[0],
            "--set",
            &ports[1],
        ],
    );
    let url = format!(
        "live view: http://127.0.0.1:{web}/?url=rerun%2Bhttp%3A%2F%2F127.0.0.1%3A{grpc}%2Fproxy"
    );
    assert!(
        bg.wait_for_line(&url, Duration::from_secs(60)),
        "{:?}",
        bg.seen
    );
    assert!(
        bg.wait_for_line("episode started", Duration::from_secs(60)),
        "{:?}",
        bg.seen
    );
    let page = http_get(web);
    assert!(page.starts_with("HTTP/1.1 200"), "{page}");
    assert!(
        page.to_lowercase().contains("content-type: text/html"),
        "{page}"
    );
    assert!(page.contains("<html"), "{page}");
    // rerun-sdk 0.41's Python API has no reader for a gRPC proxy: the port is reached.
    TcpStream::connect(("127.0.0.1", grpc)).expect("the gRPC server listens");
    let (code, _) = bg.wait_exit(Duration::from_secs(240));
    assert_eq!(code, Some(0), "{:?}", bg.seen);
    let summary = json(&run_dir.join("summary.json"));
    let logger = &summary["services"]["logger"]["report"];
    assert_eq!(logger["messages_lost"], 0, "{logger}");
    assert_eq!(logger["states_logged"], 2001, "{logger}");
    // The recorder beside it too: every message of the 1x run, none lost.
    assert_eq!(
        summary["observers"]["recorder"]["messages_lost"], 0,
        "{}",
        summary["observers"]
    );
    assert_eq!(
        summary["observers"]["logger"]["messages_lost"], 0,
        "{}",
        summary["observers"]
    );
    let recorder = &summary["services"]["recorder"]["report"];
    assert_eq!(recorder["topics"]["state"]["written"], 2001, "{recorder}");
    assert_eq!(
        logger["serve"]["grpc"],
        format!("rerun+http://127.0.0.1:{grpc}/proxy")
    );
    // The file is complete beside the live view, and both ports are closed again.
    let file = run_dir.join("recording.rrd");
    verify(&file);
    let got = rrd(&file);
    one_row_per_tick(
        &got,
        &["/world/robots".into(), "/behaviour/height/measured".into()],
        2000,
    );
    for port in [grpc, web] {
        assert!(
            TcpListener::bind(("127.0.0.1", port)).is_ok(),
            "{port} still held"
        );
    }
}

#[test]
fn bad_serve_keys_and_a_port_in_use_are_refused_before_the_run() {
    let held = TcpListener::bind("127.0.0.1:0").unwrap();
    let busy = held.local_addr().unwrap().port();
    let free = format!("logger.grpc_port={}", free_port());
    let busy_key = format!("logger.web_port={busy}");
    let cases: [(Vec<&str>, Vec<String>); 4] = [
        (
            vec!["logger.serve=yes"],
            vec!["logger.serve = \"yes\"".into(), "true or false".into()],
        ),
        (
            vec!["logger.serve=true", "logger.grpc_port=70000"],
            vec!["logger.grpc_port = 70000".into(), "1..=65535".into()],
        ),
        (
            vec!["logger.serve=true", "logger.web_port=9876"],
            vec!["logger.web_port".into(), "also logger.grpc_port".into()],
        ),
        (
            vec!["logger.serve=true", &free, &busy_key],
            vec![
                format!("logger.web_port = {busy}: 127.0.0.1:{busy} cannot be bound"),
                "choose another port".into(),
            ],
        ),
    ];
    for (sets, needles) in cases {
        let run_dir = temp_dir("serve-keys").join("run");
        let mut cmd = mpl();
        cmd.arg("launch")
            .arg(launch_with(true))
            .args(["--ticks", "20", "--run-dir"])
            .arg(&run_dir);
        for s in &sets {
            cmd.args(["--set", s]);
        }
        let out = cmd.output().unwrap();
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{sets:?}: {err}");
        for n in &needles {
            assert!(err.contains(n.as_str()), "{sets:?}: {n:?} not in {err}");
        }
        assert!(
            !run_dir.join("summary.json").exists(),
            "{sets:?}: nothing ran"
        );
    }
    drop(held);
}

#[test]
fn a_series_writes_one_file_per_mission() {
    let dir = temp_dir("rrd-series");
    std::fs::copy(
        logger_dir().join("../../tests/recording/series_director.py"),
        dir.join("series_director.py"),
    )
    .unwrap();
    let mut text = std::fs::read_to_string(launch_with(true)).unwrap();
    text = text.replacen("[run]\n", "[run]\nseries = true\n", 1);
    text.push_str(
        "\n[services.director]\ncommand = [\"{python}\", \"series_director.py\"]\nobserver = true\n",
    );
    let file = write_launch(&dir, "launch.toml", &text);
    let (run_dir, summary) = run(&file, "rrd-series", &["--ticks", "100"]);
    let logger = &summary["services"]["logger"]["report"];
    assert_eq!(logger["missions"], 2, "{logger}");
    assert_eq!(logger["messages_lost"], 0, "{logger}");
    assert_eq!(logger["states_logged"], 202, "{logger}");
    let first = json(&run_dir.join("services/missions/0000.json"))["user"]
        .as_str()
        .unwrap()
        .to_string();
    let run_id = summary["run_id"].as_str().unwrap();
    for (name, user) in [
        (format!("mission-000-{first}.rrd"), first.clone()),
        (
            "mission-001-second_user.rrd".to_string(),
            "second/user".into(),
        ),
    ] {
        let path = run_dir.join(&name);
        verify(&path);
        let got = rrd(&path);
        one_row_per_tick(&got, &per_tick_entities(), 100);
        assert_eq!(got["recordings"][0], format!("{run_id}/{user}"), "{name}");
        assert_eq!(got["blueprints"], 1, "{name}");
        assert!(
            got["static"]
                .as_array()
                .unwrap()
                .contains(&"/world/site/buildings".into()),
            "{name}: the site in every mission: {got}"
        );
    }
    // Before the first start nothing flies: the run's file has the site and no tick.
    let before = rrd(&run_dir.join("recording.rrd"));
    assert!(before["ticks"].as_object().unwrap().is_empty(), "{before}");
}
