//! `mpl replay` and reading recordings: nothing written through a link planted in the shared
//! temp directory, `--only state`, a relative scene file resolved against the recorded run's
//! folder, a truncated recording reported with the tick where it ends, and bad input refused
//! with exit code 2.
//!
//! The recordings are of short lockstep runs: the recorder may not keep up with every
//! message, which these tests do not need (tests/recording.rs checks a replay reproducing
//! its run).

mod common;

use std::os::unix::fs::PermissionsExt as _;
use std::path::{Path, PathBuf};
use std::process::Output;

use common::*;

/// Ticks of the recorded runs.
const TICKS: u64 = 40;

/// The default launch file (no learner; its recorder on, its logger off), in `dir`, with
/// `extra` appended.
fn recording_launch(dir: &Path, extra: &str) -> PathBuf {
    let mut text = std::fs::read_to_string(default_launch()).unwrap();
    text.push_str("\n[logger]\nenabled = false\n");
    text.push_str(extra);
    write_launch(dir, "launch.toml", &text)
}

/// Records a lockstep run of `file`; returns its run directory.
fn record(file: &Path, tag: &str) -> PathBuf {
    let run_dir = temp_dir(tag).join("run");
    let out = launch(file, &run_dir, &["--ticks", &TICKS.to_string()]);
    assert_exit(&out, 0);
    assert!(run_dir.join("recording.mcap").is_file());
    run_dir
}

fn replay(file: &Path, run_dir: &Path, args: &[&str]) -> Output {
    mpl()
        .arg("replay")
        .arg(file)
        .args(["--speed", "0", "--run-dir"])
        .arg(run_dir)
        .args(args)
        .output()
        .unwrap()
}

fn stderr(out: &Output) -> String {
    String::from_utf8_lossy(&out.stderr).into_owned()
}

/// The `/tmp/mpl-replay-*` entries (the predictable folder an older `mpl replay` wrote to).
fn old_replay_dirs() -> Vec<PathBuf> {
    std::fs::read_dir("/tmp")
        .unwrap()
        .filter_map(Result::ok)
        .map(|e| e.path())
        .filter(|p| {
            p.file_name()
                .and_then(|n| n.to_str())
                .is_some_and(|n| n.starts_with("mpl-replay-"))
        })
        .collect()
}

/// Removes a folder when dropped (also when the test fails).
struct RemoveOnDrop(PathBuf);

impl Drop for RemoveOnDrop {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.0);
    }
}

#[test]
fn replay_writes_nothing_through_a_link_planted_at_the_old_predictable_temp_path() {
    let dir = temp_dir("replay-link");
    let orig = record(&recording_launch(&dir, ""), "replay-link-orig");
    // A file of the test's own that a planted link points at.
    let victim = dir.join("victim");
    std::fs::write(&victim, "precious\n").unwrap();
    std::fs::set_permissions(&victim, std::fs::Permissions::from_mode(0o600)).unwrap();
    // A private temp dir for the replay: it must stay empty.
    let tmp = dir.join("tmp");
    std::fs::create_dir(&tmp).unwrap();
    let before = old_replay_dirs();
    let rep = dir.join("rep");
    // The shell knows its pid, which `exec` hands to `mpl replay`: the link sits exactly
    // where an older replay wrote its launch file.
    let script = format!(
        "mkdir -p /tmp/mpl-replay-$$ && ln -s '{}' /tmp/mpl-replay-$$/launch.toml && echo $$ && \
         exec '{}' replay '{}' --speed 0 --run-dir '{}'",
        victim.display(),
        env!("CARGO_BIN_EXE_mpl"),
        orig.join("recording.mcap").display(),
        rep.display()
    );
    let out = std::process::Command::new("sh")
        .arg("-c")
        .arg(&script)
        .env("TMPDIR", &tmp)
        .output()
        .unwrap();
    let pid = String::from_utf8_lossy(&out.stdout)
        .lines()
        .next()
        .unwrap_or("")
        .trim()
        .to_string();
    assert!(!pid.is_empty(), "{}", stderr(&out));
    let _planted = RemoveOnDrop(PathBuf::from(format!("/tmp/mpl-replay-{pid}")));
    assert_exit(&out, 0);
    assert_eq!(std::fs::read_to_string(&victim).unwrap(), "precious\n");
    assert_eq!(
        std::fs::metadata(&victim).unwrap().permissions().mode() & 0o777,
        0o600
    );
    // The link is still a link to the victim: nothing replaced or followed it.
    let planted = PathBuf::from(format!("/tmp/mpl-replay-{pid}/launch.toml"));
    assert_eq!(std::fs::read_link(&planted).unwrap(), victim);
    // No new temp folder of the old kind, and nothing in the replay's temp dir.
    let new: Vec<_> = old_replay_dirs()
        .into_iter()
        .filter(|d| !before.contains(d) && !d.ends_with(format!("mpl-replay-{pid}")))
        .collect();
    assert!(new.is_empty(), "{new:?}");
    let left: Vec<_> = std::fs::read_dir(&tmp).unwrap().collect();
    assert!(
        left.is_empty(),
        "the replay wrote into its temp dir: {left:?}"
    );
    // The replay's launch file is in its run directory, naming the recording.
    let text = std::fs::read_to_string(rep.join("launch.toml")).unwrap();
    assert!(text.contains("[replay]"), "{text}");
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn replay_of_only_state_publishes_the_scene_from_the_launch_file_and_completes() {
    let dir = temp_dir("replay-state");
    let orig = record(&recording_launch(&dir, ""), "replay-state-orig");
    let rep = dir.join("rep");
    let out = replay(&orig.join("recording.mcap"), &rep, &["--only", "state"]);
    assert_exit(&out, 0);
    let summary = json(&rep.join("summary.json"));
    assert_eq!(summary["success"], true, "{summary}");
    assert_eq!(summary["ticks"], TICKS);
    let r = &summary["services"]["physics"]["report"]["replay"];
    assert_eq!(r["topics"], serde_json::json!(["state"]));
    assert_eq!(r["scene"], "launch file");
    // The planner ran live on that scene and was never restarted.
    let planner = &summary["services"]["planner"];
    assert_eq!(planner["restarts"], 0, "{planner}");
    assert!(
        r["live"]["plan"]["equal"].as_u64().unwrap()
            + r["live"]["plan"]["unrecorded"].as_u64().unwrap()
            > 0,
        "{r}"
    );
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn a_relative_scene_file_is_resolved_against_the_recorded_runs_folder() {
    let dir = temp_dir("replay-scene");
    let lab = dir.join("lab");
    std::fs::create_dir(&lab).unwrap();
    let out = mpl()
        .args(["scene", "generate", "--seed", "3", "--out"])
        .arg(lab.join("site.json"))
        .output()
        .unwrap();
    assert_exit(&out, 0);
    let mut text = std::fs::read_to_string(recording_launch(&dir, "")).unwrap();
    text = text.replace("site = { seed = 0 }", "site = \"site.json\"");
    assert!(text.contains("site = \"site.json\""), "{text}");
    let file = write_launch(&lab, "launch.toml", &text);
    let orig = record(&file, "replay-scene-orig");
    // Replayed from another folder, as the scene and state alone: the site comes from the
    // scene file next to the recorded launch file.
    let elsewhere = dir.join("elsewhere");
    std::fs::create_dir(&elsewhere).unwrap();
    let rep = dir.join("rep");
    let out = mpl()
        .current_dir(&elsewhere)
        .arg("replay")
        .arg(orig.join("recording.mcap"))
        .args(["--speed", "0", "--only", "state", "--run-dir"])
        .arg(&rep)
        .output()
        .unwrap();
    assert_exit(&out, 0);
    assert_eq!(json(&rep.join("summary.json"))["ticks"], TICKS);
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn a_truncated_recording_is_reported_with_the_tick_where_it_ends() {
    let dir = temp_dir("replay-cut");
    let orig = record(&recording_launch(&dir, ""), "replay-cut-orig");
    let bytes = std::fs::read(orig.join("recording.mcap")).unwrap();
    let cut = dir.join("cut.mcap");
    std::fs::write(&cut, &bytes[..bytes.len() * 2 / 3]).unwrap();
    let rep = dir.join("rep");
    let out = replay(&cut, &rep, &[]);
    let err = stderr(&out);
    assert_eq!(out.status.code(), Some(1), "{err}");
    let summary = json(&rep.join("summary.json"));
    let at = summary["recording"]["ends_at_tick"].as_u64().unwrap();
    assert!(at > 0 && at < TICKS, "{summary}");
    let said = format!("cut.mcap ends at tick {at}: truncated (");
    assert!(err.contains(&said), "{err}");
    assert!(!err.contains("died"), "{err}");
    assert_eq!(summary["success"], false);
    assert_eq!(summary["recording"]["damage"], "truncated");
    assert_eq!(summary["ticks"], at);
    let r = &summary["services"]["physics"]["report"]["replay"];
    assert_eq!(r["complete"], false);
    assert_eq!(r["recording_end"]["damage"]["kind"], "truncated");
    // Cut inside its header: nothing to replay, refused as bad input.
    std::fs::write(&cut, &bytes[..200]).unwrap();
    let out = replay(&cut, &dir.join("rep2"), &[]);
    assert_exit(&out, 2);
    assert!(stderr(&out).contains("cut.mcap"), "{}", stderr(&out));
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn bad_input_to_replay_exits_2_naming_the_file_or_the_flag() {
    let dir = temp_dir("replay-bad");
    let orig = record(&recording_launch(&dir, ""), "replay-bad-orig");
    let rec = orig.join("recording.mcap");
    let rep = dir.join("rep");
    let check = |file: &Path, args: &[&str], needles: &[&str]| {
        let out = replay(file, &rep, args);
        let err = stderr(&out);
        assert_eq!(out.status.code(), Some(2), "{args:?}: {err}");
        for n in needles {
            assert!(err.contains(n), "{args:?}: no {n:?} in {err}");
        }
        assert!(!rep.exists(), "{args:?}: a run directory for bad input");
    };
    check(&dir.join("none.mcap"), &[], &["none.mcap", "No such file"]);
    check(
        &orig.join("launch.toml"),
        &[],
        &["launch.toml", "not an MCAP file"],
    );
    check(
        Path::new("/dev/zero"),
        &[],
        &["/dev/zero", "not a regular file"],
    );
    check(
        &rec,
        &["--only", "state,bogus"],
        &["--only", "'bogus'", "allowed: scene, state, plan"],
    );
    check(&rec, &["--only", "command"], &["must include 'state'"]);
    check(&rec, &["--only", "health"], &["never replayed", "allowed:"]);
    let out = mpl()
        .arg("replay")
        .arg(&rec)
        .args(["--speed", "5000", "--run-dir"])
        .arg(&rep)
        .output()
        .unwrap();
    assert_exit(&out, 2);
    assert!(stderr(&out).contains("--speed 5000 is out of range; allowed 0..=1000"));
    // Another schema version: the hash in the run metadata changed.
    let hash = json(&orig.join("summary.json"))["schema_hash"]
        .as_str()
        .unwrap()
        .to_string();
    let mut bytes = std::fs::read(&rec).unwrap();
    let other: String = hash
        .chars()
        .map(|c| if c == '0' { '1' } else { '0' })
        .collect();
    let at = bytes
        .windows(hash.len())
        .position(|w| w == hash.as_bytes())
        .expect("the schema hash is in the file");
    bytes[at..at + hash.len()].copy_from_slice(other.as_bytes());
    let foreign = dir.join("foreign.mcap");
    std::fs::write(&foreign, &bytes).unwrap();
    check(
        &foreign,
        &[],
        &[
            "foreign.mcap",
            "recorded with schema",
            "this build is schema",
        ],
    );
    let _ = std::fs::remove_dir_all(&dir);
}
