//! `mpl export`: the recording of a lockstep run rewritten as JSON with JSON Schemas, read by
//! readers that know nothing of MPL (Python's `mcap` and `jsonschema`), and bad input refused
//! with exit code 2 and nothing written.
//!
//! The Python check needs `MPL_RECORDING_PYTHON`: an interpreter with `mcap` and `jsonschema`
//! (tools/test makes one); without it the test fails and says so.

mod common;

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::{Command, Output};

use common::*;
use mpl_record::{WallClock, Writer};
use mpl_schema::{zeroed_box, Message as _, State, Topic};

/// The interpreter with `mcap` and `jsonschema` (tools/test sets it).
fn python() -> PathBuf {
    PathBuf::from(std::env::var("MPL_RECORDING_PYTHON").expect(
        "MPL_RECORDING_PYTHON is not set: run the tests with tools/test, which creates the \
         Python environment (mcap, jsonschema) these checks read exports with",
    ))
}

fn export(file: &Path, out: &Path) -> Output {
    mpl()
        .arg("export")
        .arg(file)
        .arg("--out")
        .arg(out)
        .output()
        .unwrap()
}

fn stderr(out: &Output) -> String {
    String::from_utf8_lossy(&out.stderr).into_owned()
}

/// Reads the recording (argv 1) and its export (argv 2) with `mcap`, validates every exported
/// message against its channel's JSON Schema with `jsonschema`, and reports what it found.
const CHECK: &str = r#"
import json, sys, time
from mcap.reader import make_reader
from jsonschema import Draft202012Validator

def read(path):
    with open(path, "rb") as f:
        r = make_reader(f)
        meta = {m.name: dict(m.metadata) for m in r.iter_metadata()}
        msgs = list(r.iter_messages(log_time_order=False))
    return meta, msgs

raw_meta, raw = read(sys.argv[1])
exp_meta, exp = read(sys.argv[2])
now, day = time.time_ns(), 86400 * 10**9
offset = int(raw_meta["mpl.run"]["clock_offset_ns"])
out = {"raw": {}, "export": {}, "schemas": {}, "invalid": [], "mismatch": [], "counted": {},
       "n_robots": [], "far_times": 0, "log_before_publish": 0, "stamp_not_offset": 0}

def header(data, at):
    return int.from_bytes(data.ljust(40, b"\0")[at:at + 8], "little")

for schema, ch, m in raw:
    out["raw"][ch.topic] = out["raw"].get(ch.topic, 0) + 1
    out["far_times"] += abs(m.log_time - now) > day or abs(m.publish_time - now) > day
    out["log_before_publish"] += m.log_time < m.publish_time
    # The payload keeps the monotonic publish stamp; the MCAP time is it plus the offset.
    out["stamp_not_offset"] += m.publish_time != header(m.data, 16) + offset

validators = {}
for (schema, ch, m), (_, rch, rm) in zip(exp, raw):
    t = ch.topic
    out["export"][t] = out["export"].get(t, 0) + 1
    out["schemas"][t] = [schema.name, schema.encoding, ch.message_encoding]
    if schema.id not in validators:
        s = json.loads(schema.data)
        Draft202012Validator.check_schema(s)
        validators[schema.id] = Draft202012Validator(s)
    msg = json.loads(m.data)
    errors = [e.message for e in validators[schema.id].iter_errors(msg)]
    if errors and len(out["invalid"]) < 5:
        out["invalid"].append([t, errors[:3]])
    same = (t, m.sequence, m.log_time, m.publish_time, msg["header"]["tick"], msg["header"]["seq"]) \
        == (rch.topic, rm.sequence, rm.log_time, rm.publish_time, header(rm.data, 0), header(rm.data, 8))
    if not same and len(out["mismatch"]) < 5:
        out["mismatch"].append([t, m.sequence, rch.topic, rm.sequence])
    for array, count in [("robots", "n_robots"), ("obstacles", "n_obstacles"),
                         ("targets", "n_targets"), ("waypoints", "n_waypoints"),
                         ("region_a", "n_faces"), ("v_desired", "n_robots")]:
        if array in msg:
            key = t + "." + array
            ok = len(msg[array]) == msg[count]
            out["counted"][key] = out["counted"].get(key, True) and ok
    if t == "state":
        out["n_robots"] = sorted(set(out["n_robots"]) | {msg["n_robots"]})
out["run_kept"] = exp_meta.get("mpl.run") == raw_meta["mpl.run"]
out["export_meta"] = exp_meta.get("mpl.export", {})
out["pairs"] = min(len(exp), len(raw))
print(json.dumps(out))
"#;

#[test]
fn the_export_of_a_lockstep_run_decodes_and_validates_in_python_message_by_message() {
    let dir = temp_dir("export");
    let run_dir = dir.join("run");
    // The tests' default launch file (no learner, no observers) with the recorder.
    let text = std::fs::read_to_string(default_launch()).unwrap() + "\n[services.recorder]\n";
    let file = write_launch(&dir, "launch.toml", &text);
    let out = launch(&file, &run_dir, &["--ticks", "60"]);
    assert_exit(&out, 0);
    let rec = run_dir.join("recording.mcap");
    let file = dir.join("export.mcap");
    let out = export(&rec, &file);
    assert_exit(&out, 0);
    assert!(stderr(&out).contains("[mpl] exported "), "{}", stderr(&out));
    let py = Command::new(python())
        .arg("-c")
        .arg(CHECK)
        .arg(&rec)
        .arg(&file)
        .output()
        .unwrap();
    assert!(
        py.status.success(),
        "python: {}",
        String::from_utf8_lossy(&py.stderr)
    );
    let got: serde_json::Value = serde_json::from_slice(&py.stdout).unwrap();
    assert_eq!(got["invalid"], serde_json::json!([]), "{got}");
    assert_eq!(got["mismatch"], serde_json::json!([]), "{got}");
    assert_eq!(got["raw"], got["export"], "messages per topic");
    let summary = json(&run_dir.join("summary.json"));
    let written = &summary["services"]["recorder"]["report"]["topics"];
    for (topic, n) in got["export"].as_object().unwrap() {
        assert_eq!(written[topic]["written"], *n, "{topic}: export vs recorder");
    }
    // Lockstep: nothing lost, a state per tick (tick 0 included).
    assert_eq!(got["export"]["state"], 61, "{got}");
    for topic in ["scene", "command", "plan", "truth", "episode", "health"] {
        assert!(got["export"][topic].as_u64() > Some(0), "{topic}: {got}");
    }
    assert_eq!(got["n_robots"], serde_json::json!([5]));
    for (key, ok) in got["counted"].as_object().unwrap() {
        assert_eq!(ok, true, "{key}: not as long as its count");
    }
    for key in [
        "state.robots",
        "scene.obstacles",
        "plan.waypoints",
        "command.v_desired",
    ] {
        assert!(got["counted"].get(key).is_some(), "{key} never seen: {got}");
    }
    assert_eq!(
        got["schemas"]["state"],
        serde_json::json!(["mpl.State", "jsonschema", "json"])
    );
    assert_eq!(got["far_times"], 0, "wall-clock times, within a day of now");
    assert_eq!(got["log_before_publish"], 0);
    assert_eq!(got["stamp_not_offset"], 0, "publish time = stamp + offset");
    assert_eq!(got["run_kept"], true);
    assert_eq!(got["export_meta"]["messages"], got["pairs"].to_string());
    assert_eq!(got["export_meta"]["not_finite_as_null"], "0");
    let _ = std::fs::remove_dir_all(&dir);
}

/// The bytes of a `State` of `n` robots at `tick`.
fn state(tick: u64, n: u32) -> Vec<u8> {
    let mut st = zeroed_box::<State>();
    st.header_mut().tick = tick;
    st.header_mut().seq = tick;
    st.header_mut().publish_ns = 1_000 + tick;
    st.n_robots = n;
    for (i, r) in st.robots[..n as usize].iter_mut().enumerate() {
        r.pos = [i as f64, 2.0, 3.0];
    }
    // SAFETY: State is #[repr(C)] plain data without padding (schema/tests/layout.rs).
    let bytes = unsafe {
        std::slice::from_raw_parts((&*st as *const State).cast::<u8>(), size_of::<State>())
    };
    bytes.to_vec()
}

/// Robots per state of the synthetic recording: enough bytes for several MCAP chunks.
const ROBOTS: u32 = 100;

/// A recording of `ticks` states of [`ROBOTS`] robots, written as the recorder writes one.
fn synthetic(path: &Path, ticks: u64) {
    let clock = WallClock::with_offset(1_700_000_000_000_000_000);
    let mut w = Writer::create(path, "synthetic", "name = \"x\"\n", Path::new("/"), clock).unwrap();
    for tick in 0..ticks {
        w.write(
            Topic::State,
            &state(tick, ROBOTS),
            tick,
            1_000 + tick,
            2_000 + tick,
        )
        .unwrap();
    }
    w.finish().unwrap();
}

/// The entries of `dir` (temporary files included).
fn entries(dir: &Path) -> Vec<String> {
    let mut v: Vec<String> = std::fs::read_dir(dir)
        .unwrap()
        .flatten()
        .map(|e| e.file_name().to_string_lossy().into_owned())
        .collect();
    v.sort();
    v
}

/// The messages and metadata of an export, read with the `mcap` crate.
fn read_export(path: &Path) -> (Vec<serde_json::Value>, Vec<u64>, BTreeMap<String, String>) {
    let bytes = std::fs::read(path).unwrap();
    let (mut msgs, mut times) = (Vec::new(), Vec::new());
    for m in mcap::MessageStream::new(&bytes).unwrap() {
        let m = m.unwrap();
        assert_eq!(m.channel.message_encoding, "json");
        msgs.push(serde_json::from_slice(&m.data).unwrap());
        times.push(m.log_time);
    }
    let mut meta = BTreeMap::new();
    for r in mcap::read::LinearReader::new(&bytes).unwrap() {
        if let mcap::records::Record::Metadata(m) = r.unwrap() {
            if m.name == "mpl.export" {
                meta = m.metadata;
            }
        }
    }
    (msgs, times, meta)
}

#[test]
fn bad_input_to_export_exits_2_and_writes_nothing_and_a_cut_recording_exports_its_part() {
    let dir = temp_dir("export-bad");
    let rec = dir.join("rec.mcap");
    synthetic(&rec, 600);
    let out = dir.join("out");
    std::fs::create_dir_all(&out).unwrap();
    let target = out.join("export.mcap");
    let check = |file: &Path, to: &Path, needles: &[&str]| {
        let before = entries(&out);
        let o = export(file, to);
        let err = stderr(&o);
        assert_eq!(o.status.code(), Some(2), "{}: {err}", file.display());
        for n in needles {
            assert!(err.contains(n), "no {n:?} in {err}");
        }
        assert_eq!(entries(&out), before, "{err}: something written");
    };
    check(
        &dir.join("none.mcap"),
        &target,
        &["none.mcap", "No such file"],
    );
    let text = dir.join("launch.toml");
    std::fs::write(&text, "name = \"x\"\n").unwrap();
    check(&text, &target, &["launch.toml", "not an MCAP file"]);
    check(
        Path::new("/dev/zero"),
        &target,
        &["/dev/zero", "not a regular file"],
    );
    // MCAP, but not a recording of `mpl launch`.
    let other = dir.join("other.mcap");
    let mut w = mcap::Writer::new(std::io::BufWriter::new(
        std::fs::File::create(&other).unwrap(),
    ))
    .unwrap();
    w.finish().unwrap();
    drop(w);
    check(
        &other,
        &target,
        &["other.mcap", "no readable 'mpl.run' metadata"],
    );
    // Another schema version: the hash in the run metadata changed.
    let mut bytes = std::fs::read(&rec).unwrap();
    let hash = mpl_schema::schema_hash();
    let at = bytes
        .windows(hash.len())
        .position(|w| w == hash.as_bytes())
        .unwrap();
    bytes[at..at + hash.len()].copy_from_slice(b"0123456789abcdef");
    let foreign = dir.join("foreign.mcap");
    std::fs::write(&foreign, &bytes).unwrap();
    check(
        &foreign,
        &target,
        &["foreign.mcap", "recorded with schema \"0123456789abcdef\""],
    );
    check(&rec, &out, &["--out", "is a directory"]);
    check(&rec, &out.join("no").join("x.mcap"), &["does not exist"]);
    check(&rec, &rec, &["is the recording itself"]);

    // A good export, over an old file at the path.
    std::fs::write(&target, b"old").unwrap();
    assert_exit(&export(&rec, &target), 0);
    assert_eq!(entries(&out), ["export.mcap"]);
    let (msgs, times, meta) = read_export(&target);
    assert_eq!(msgs.len(), 600);
    assert_eq!(msgs[7]["header"]["tick"], 7);
    assert_eq!(
        msgs[7]["robots"][2]["pos"],
        serde_json::json!({"x": 2.0, "y": 2.0, "z": 3.0})
    );
    assert_eq!(msgs[7]["robots"].as_array().unwrap().len(), ROBOTS as usize);
    assert_eq!(times[7], 1_700_000_000_000_000_000 + 2_007, "log time kept");
    assert_eq!(meta["messages"], "600");
    assert!(!meta.contains_key("source_damage"));
    // An export is not a recording.
    check(
        &target,
        &dir.join("out").join("again.mcap"),
        &["an export of `mpl export`"],
    );
    let _ = std::fs::remove_file(&target);

    // Cut short: the readable part is exported, and the exit code says the file is damaged.
    let full = std::fs::read(&rec).unwrap();
    let cut = dir.join("cut.mcap");
    std::fs::write(&cut, &full[..full.len() / 2]).unwrap();
    let o = export(&cut, &target);
    assert_eq!(o.status.code(), Some(1), "{}", stderr(&o));
    assert!(stderr(&o).contains("truncated"), "{}", stderr(&o));
    let (msgs, _, meta) = read_export(&target);
    assert!(!msgs.is_empty() && msgs.len() < 600, "{}", msgs.len());
    assert_eq!(meta["source_damage"], "truncated");
    assert_eq!(meta["messages"], msgs.len().to_string());
    let _ = std::fs::remove_dir_all(&dir);
}
