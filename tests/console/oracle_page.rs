//! The oracle's own rule through the page: a lockstep mission where the test plays the person,
//! reading only what the page shows (the period's mean R, Ĥ, the features I, whether the team
//! is near an obstacle) and pressing its keys; the instructions, the interventions and the
//! final state equal those of the oracle's own run of that user.

use std::time::Duration;

use mpl_oracle::{instruct, Family, Split};

use super::browser::{free_port, Browser};
use super::common::*;
use super::{console_launch, start_console_run};

/// Periods the mission lasts (20 ticks each).
const PERIODS: u64 = 8;

/// The keys of `ins`: per behaviour less/more (docs/console.md).
fn keys_of(ins: &[i32; 4]) -> String {
    const KEYS: [(char, char); 4] = [('a', 'q'), ('s', 'w'), ('d', 'e'), ('f', 'r')];
    ins.iter()
        .zip(KEYS)
        .filter(|(i, _)| **i != 0)
        .map(|(i, (less, more))| if *i > 0 { more } else { less })
        .collect()
}

const NAMES: [&str; 4] = ["inner_distance", "height", "speed", "safety_distance"];

/// The test's person: every period, the oracle's rule on what the page shows.
fn supervise(b: &Browser, user: &mpl_oracle::User) -> Vec<[i32; 4]> {
    let mut sent = Vec::new();
    for n in 0..PERIODS {
        let waiting = |b: &Browser| {
            b.attr("#period", "data-waiting").as_deref() == Some(&n.to_string())
                && b.attr("#period", "data-index").as_deref() == Some(&n.to_string())
        };
        assert!(
            b.until(Duration::from_secs(30), waiting),
            "period {n} never waited"
        );
        let num = |css: &str, key: &str| -> f64 {
            b.attr(css, key).and_then(|v| v.parse().ok()).expect(key)
        };
        let features: Vec<f64> =
            serde_json::from_str(&b.attr("#situation", "data-features").unwrap()).unwrap();
        let features: [f64; 20] = features.try_into().unwrap();
        let near = b.attr("#situation", "data-near-obstacle").as_deref() == Some("true");
        let h_hat = NAMES.map(|name| num(&format!("#b-{name}"), "data-h-hat"));
        let r = NAMES.map(|name| num(&format!("#b-{name}"), "data-r-period"));
        let h_star = mpl_oracle::h_star(Family::V1, user, &features);
        let j = instruct(&h_star, &r, Some(&h_hat), near, true);
        b.keys(&keys_of(&j.ins));
        let shown = |b: &Browser| {
            NAMES.iter().zip(j.ins).all(|(name, i)| {
                b.attr(&format!("#b-{name} .send"), "data-value").as_deref() == Some(&i.to_string())
            })
        };
        assert!(
            b.until(Duration::from_secs(5), shown),
            "period {n}: the page shows {:?}",
            j.ins
        );
        b.keys("\u{E007}");
        assert!(
            b.until(Duration::from_secs(10), |b| !waiting(b)),
            "period {n}: sent"
        );
        sent.push(j.ins);
    }
    sent
}

/// Runs the mission through the page, then the oracle's own run; compares them.
pub fn run() {
    let dir = temp_dir("console-oracle");
    let model = small_model(&dir);
    let port = free_port();
    let ticks = PERIODS * 20;
    let file = console_launch(&dir, "lockstep", ticks, port, &model);
    // The person's run is recorded (to replay it below).
    let text = std::fs::read_to_string(&file).unwrap() + "[services.recorder]\n";
    std::fs::write(&file, &text).unwrap();
    let run_dir = dir.join("person");
    let (mut bg, url) = start_console_run(&file, &run_dir);
    let b = Browser::start(&dir).unwrap();
    b.goto(&url).unwrap();
    let user = mpl_oracle::sample_user(0, Split::Test, Family::V1, 0).unwrap();
    let sent = supervise(&b, &user);
    drop(b);
    let (code, _) = bg.wait_exit(Duration::from_secs(60));
    assert_eq!(code, Some(0), "{:?}", bg.seen);
    assert!(
        sent.iter().any(|i| i.iter().any(|v| *v != 0)),
        "the rule instructed nothing: {sent:?}"
    );
    // The oracle's own run of the same user: no console, the oracle instructs.
    let text = std::fs::read_to_string(&file).unwrap();
    let text = without_service(&text, "recorder");
    let text = without_service(&text, "console").replace("shadow = true", "shadow = false");
    let oracle_file = write_launch(&dir, "oracle.toml", &text);
    let oracle_dir = dir.join("oracle");
    let out = launch(&oracle_file, &oracle_dir, &[]);
    assert_exit(&out, 0);
    let person = json(&run_dir.join("summary.json"));
    let oracle = json(&oracle_dir.join("summary.json"));
    assert_eq!(person["interventions"]["supervisor"], "person");
    for key in ["count", "instruction_steps", "periods"] {
        assert_eq!(
            person["interventions"][key], oracle["interventions"][key],
            "interventions.{key}"
        );
    }
    // A person's interventions carry no cause (that needs h*); the rest is the oracle's.
    let without_cause = |log: &serde_json::Value| -> Vec<serde_json::Value> {
        let mut log = log.as_array().cloned().unwrap_or_default();
        for i in &mut log {
            i.as_object_mut().map(|o| o.remove("cause"));
        }
        log
    };
    assert_eq!(
        without_cause(&person["interventions"]["log"]),
        without_cause(&oracle["interventions"]["log"]),
        "interventions.log"
    );
    // The shadow judged the person's run as the oracle did its own.
    assert_eq!(
        person["shadow_oracle"]["log"],
        oracle["interventions"]["log"]
    );
    let final_state =
        |d: &std::path::Path| json(&d.join("services").join("physics.json"))["final_state"].clone();
    assert_eq!(
        final_state(&run_dir),
        final_state(&oracle_dir),
        "final state bit for bit"
    );
    assert_eq!(person["ticks"], oracle["ticks"]);
    // The person's run replays, its instructions from the recording, to the same Ĥ.
    let out = mpl()
        .arg("replay")
        .arg(run_dir.join("recording.mcap"))
        .args(["--only", "scene,state,instruction", "--run-dir"])
        .arg(dir.join("replay"))
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{stderr}");
    assert!(
        stderr.contains("replay reproduced the recording"),
        "{stderr}"
    );
}
