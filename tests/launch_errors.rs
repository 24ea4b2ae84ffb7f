//! Broken launch files: each gives exit code 2 and a message naming the problem, its place
//! and the allowed values; none starts a process or leaves a run directory.

mod common;

use common::*;

const GOOD: &str = r#"name = "t"
[run]
ticks = 10

[services.physics]

[services.flocking]
depends_on = ["physics"]
"#;

fn check(tag: &str, text: Option<&str>, expect: &[&str]) {
    let dir = temp_dir(tag);
    let file = match text {
        Some(t) => write_launch(&dir, "launch.toml", t),
        None => dir.join("does-not-exist.toml"),
    };
    let run_dir = dir.join("run");
    let out = mpl()
        .current_dir(&dir)
        .arg("launch")
        .arg(&file)
        .arg("--run-dir")
        .arg(&run_dir)
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(
        out.status.code(),
        Some(2),
        "{tag}: expected exit 2, got {:?}: {stderr}",
        out.status.code()
    );
    for e in expect {
        assert!(stderr.contains(e), "{tag}: message lacks {e:?}:\n{stderr}");
    }
    assert!(
        !run_dir.exists() && !dir.join("runs").exists(),
        "{tag}: a run directory was created"
    );
    assert!(
        processes_mentioning(&run_dir.display().to_string()).is_empty(),
        "{tag}: processes left"
    );
}

#[test]
fn the_good_file_is_accepted() {
    let dir = temp_dir("good");
    let file = write_launch(&dir, "launch.toml", GOOD);
    let out = launch(&file, &dir.join("run"), &[]);
    assert_exit(&out, 0);
}

#[test]
fn unknown_key() {
    check(
        "unknown-key",
        Some(&GOOD.replace("ticks = 10", "ticks = 10\nspeeed = 2.0")),
        &[
            "launch.toml:4:1",
            "unknown field `speeed`",
            "expected one of",
            "`speed`",
        ],
    );
}

#[test]
fn wrong_type() {
    check(
        "wrong-type",
        Some(&GOOD.replace("ticks = 10", "ticks = \"ten\"")),
        &["launch.toml:3:9", "invalid type", "expected u64"],
    );
}

#[test]
fn value_out_of_range() {
    check(
        "range",
        Some(&GOOD.replace("ticks = 10", "ticks = 10\ntick_s = 7.5")),
        &[
            "launch.toml:4:10",
            "run.tick_s",
            "7.5 is out of range",
            "allowed 0.01..=1",
        ],
    );
    check(
        "robots",
        Some(&format!("{GOOD}[scenario]\nrobots = 5000\n")),
        &["scenario.robots", "allowed 1..=1024"],
    );
}

/// The start grid is checked with the contact rule of every tick: a team that would start
/// outside the site, in a building or in contact is refused, naming the robots.
#[test]
fn a_start_formation_in_contact_is_refused_naming_the_robots() {
    check(
        "start-1000",
        Some(&format!("{GOOD}[scenario]\nrobots = 1000\n")),
        &[
            "scenario.robots, scenario.spacing, scenario.start",
            "the start formation of 1000 robots at spacing 4 m",
            "outside the site",
            "in or touching a building",
        ],
    );
    check(
        "start-dense",
        Some(&format!("{GOOD}[scenario]\nspacing = 0.5\n")),
        &[
            "5 robots at spacing 0.5 m",
            "8 pairs closer than r_coll (0 and 1,",
        ],
    );
    check(
        "start-open",
        Some(&format!(
            "{GOOD}[scenario]\nsite = {{ open = true }}\nstart = [0.0, 0.0, 0.0]\n"
        )),
        &["robots 0, 1, 2, 3, 4 on or under the ground"],
    );
}

#[test]
fn bad_enum_value() {
    check(
        "enum",
        Some(&GOOD.replace("ticks = 10", "ticks = 10\nmode = \"fast\"")),
        &[
            "launch.toml:4:8",
            "unknown variant `fast`",
            "`lockstep`",
            "`realtime`",
        ],
    );
}

#[test]
fn unknown_service() {
    check(
        "service",
        Some(&format!("{GOOD}[services.radar]\n")),
        &[
            "launch.toml:9:11",
            "unknown service 'radar'",
            "allowed: physics, planner, flocking",
        ],
    );
}

#[test]
fn missing_file() {
    check(
        "missing",
        None,
        &["does-not-exist.toml", "cannot read the launch file"],
    );
}

#[test]
fn dependency_cycle() {
    let text = GOOD.replace(
        "[services.physics]\n",
        "[services.physics]\ndepends_on = [\"flocking\"]\n",
    );
    check(
        "cycle",
        Some(&text),
        &["dependency cycle", "physics -> flocking -> physics"],
    );
}

#[test]
fn missing_dependency() {
    let text = GOOD.replace(
        "depends_on = [\"physics\"]",
        "depends_on = [\"physics\", \"planner\"]",
    );
    check(
        "missing-dep",
        Some(&text),
        &[
            "launch.toml:8:26",
            "services.flocking.depends_on",
            "depends on 'planner', which is not in [services]",
        ],
    );
}

#[test]
fn bad_override() {
    let dir = temp_dir("override");
    let file = write_launch(&dir, "launch.toml", GOOD);
    let out = mpl()
        .current_dir(&dir)
        .arg("launch")
        .arg(&file)
        .args(["--set", "run.ticks=-4"])
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(2));
    assert!(
        String::from_utf8_lossy(&out.stderr).contains("invalid value"),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
}

/// `mpl launch FILE --set ...` in `dir`: exit 2, stderr holding every one of `expect`, no run
/// directory.
fn refused_with(dir: &std::path::Path, file: &std::path::Path, sets: &[&str], expect: &[&str]) {
    let run_dir = dir.join("run");
    let mut cmd = mpl();
    cmd.current_dir(dir).arg("launch").arg(file);
    for s in sets {
        cmd.args(["--set", s]);
    }
    let out = cmd.arg("--run-dir").arg(&run_dir).output().unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{sets:?}: {stderr}");
    for e in expect {
        assert!(stderr.contains(e), "{sets:?}: lacks {e:?}:\n{stderr}");
    }
    assert!(!run_dir.exists(), "{sets:?}: a run directory was created");
}

#[test]
fn an_endless_launch_file_or_model_is_refused_at_its_size_limit() {
    let dir = temp_dir("endless");
    refused_with(
        &dir,
        std::path::Path::new("/dev/zero"),
        &[],
        &["/dev/zero", "allowed at most 1048576 bytes"],
    );
    let file = write_launch(
        &dir,
        "launch.toml",
        &format!("{GOOD}\n[services.learner]\ndepends_on = [\"physics\"]\n"),
    );
    refused_with(
        &dir,
        &file,
        &["learner.model=/dev/zero"],
        &["/dev/zero", "allowed at most 67108864 bytes"],
    );
}

#[test]
fn a_sampled_user_past_the_largest_index_is_refused_and_an_inline_table_key_can_be_set() {
    let dir = temp_dir("sample-index");
    let text = GOOD.replacen(
        "[run]",
        "[oracle]\nsample = { seed = 1, index = 2 }\n\n[run]",
        1,
    );
    let file = write_launch(&dir, "launch.toml", &text);
    refused_with(
        &dir,
        &file,
        &["oracle.sample.index=4294967295"],
        &[
            "oracle.sample.index",
            "4294967295 is out of range; allowed 0..=9999999",
        ],
    );
    let out = mpl()
        .current_dir(&dir)
        .arg("launch")
        .arg(&file)
        .args(["--set", "oracle.sample.index=3", "--run-dir"])
        .arg(dir.join("run3"))
        .output()
        .unwrap();
    assert_exit(&out, 0);
    let used = std::fs::read_to_string(dir.join("run3").join("launch.toml")).unwrap();
    assert!(used.contains("index = 3"), "{used}");
}

#[test]
fn a_python_mirror_of_another_schema_is_refused_in_one_line() {
    let Ok(python) = std::env::var("MPL_RECORDING_PYTHON") else {
        panic!("MPL_RECORDING_PYTHON is not set: run the tests with tools/test");
    };
    let dir = temp_dir("py-schema");
    let logger = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../services/logger");
    let prefix = format!("mpltest{}_", std::process::id());
    // One node opens `health` with this build's schema, a second with a stale mirror's hash.
    let script = format!(
        r#"import sys
sys.path.insert(0, {logger:?})
import transport, mpl_schema as schema
s = {{"max_publishers": 2, "max_subscribers": 4, "max_nodes": 8, "max_buffer": 4, "history": 0, "safe_overflow": True}}
first = transport.Port(transport.open_node({prefix:?}, {root:?}, "a"), "health", s)
schema.SCHEMA_HASH = "0000000000000000"
transport.Port(transport.open_node({prefix:?}, {root:?}, "b"), "health", s)
"#,
        logger = logger.display().to_string(),
        root = dir.display().to_string(),
    );
    let out = std::process::Command::new(python)
        .args(["-c", &script])
        .output()
        .unwrap();
    for e in std::fs::read_dir("/dev/shm").unwrap().flatten() {
        if e.file_name().to_string_lossy().starts_with(&prefix) {
            let _ = std::fs::remove_file(e.path());
        }
    }
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(1), "{stderr}");
    assert!(!stderr.contains("Traceback"), "{stderr}");
    assert_eq!(stderr.trim().lines().count(), 1, "{stderr}");
    assert!(
        stderr.contains("'health'")
            && stderr.contains("0000000000000000")
            && stderr.contains("mpl schema python"),
        "{stderr}"
    );
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn a_console_beside_the_instructing_oracle_or_a_series_is_refused() {
    let console = format!("{GOOD}\n[services.console]\ndepends_on = [\"physics\"]\n");
    check(
        "console-and-oracle",
        Some(&format!("{console}\n[services.oracle]\n")),
        &[
            "services.oracle",
            "oracle and console both publish 'instruction'",
            "[oracle] shadow = true",
        ],
    );
    check(
        "shadow-without-console",
        Some(&format!(
            "{GOOD}\n[oracle]\nshadow = true\n\n[services.oracle]\n"
        )),
        &["oracle.shadow", "no [services.console] is listed"],
    );
    check(
        "console-in-a-series",
        Some(&console.replace("ticks = 10", "ticks = 10\nseries = true")),
        &[
            "run.series",
            "a person at the console supervises one mission",
        ],
    );
    check(
        "console-bind",
        Some(&format!("{console}\n[console]\nbind = \"localhost\"\n")),
        &["console.bind", "not an IP address", "\"0.0.0.0\""],
    );
    check(
        "console-token",
        Some(&format!("{console}\n[console]\ntoken = \"short\"\n")),
        &["console.token", "16 to 128 letters"],
    );
    check(
        "console-port",
        Some(&format!("{console}\n[console]\nport = 0\n")),
        &["console.port = 0", "1..=65535"],
    );
}
