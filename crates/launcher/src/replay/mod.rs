//! `mpl replay FILE`: publishes a recording back into a fresh run (its own run id and run
//! directory), always in lockstep. Physics is replaced by a replayer that publishes the
//! recorded topics tick by tick; the services whose topics are not replayed run live, in
//! lockstep with it, and the replayer compares what they publish with the recording. The
//! replay's launch file is built in memory (nothing is written outside its run directory).

use std::path::{Path, PathBuf};

use anyhow::{bail, Context};
use mpl_schema::Topic;
use toml_edit::{value, Array, DocumentMut, Item};

use mpl_record::Recording;

/// Options of `mpl replay`.
pub struct ReplayArgs {
    /// The `.mcap` recording.
    pub file: PathBuf,
    /// `--speed X`: X times the recorded tick rate; 0 = as fast as the services take it
    /// (default: 0 for a lockstep recording, 1 for a real-time one).
    pub speed: Option<f64>,
    /// `--only a,b`: the topics to publish from the recording (default: `scene,state`, what
    /// physics published).
    pub only: Option<Vec<String>>,
    /// `--run-dir DIR`.
    pub run_dir: Option<PathBuf>,
}

/// Topics never replayed: the launcher of the replay announces its own episode, every
/// process of the replay reports its own health, and the replay's observers acknowledge what
/// they themselves took.
const NEVER: [Topic; 3] = [Topic::Episode, Topic::Health, Topic::Observed];

/// Topics replayed without `--only`: what physics published. Every other service runs live
/// and what it publishes is compared with the recording.
const DEFAULT: [Topic; 2] = [Topic::Scene, Topic::State];

/// The topics `--only` may list.
fn replayable() -> String {
    Topic::ALL
        .into_iter()
        .filter(|t| !NEVER.contains(t))
        .map(|t| t.name())
        .collect::<Vec<_>>()
        .join(", ")
}

/// The replayed topics: `--only`, checked, or what physics published.
fn replayed(only: Option<&[String]>) -> anyhow::Result<Vec<Topic>> {
    let topics = match only {
        None => DEFAULT.to_vec(),
        Some(names) => {
            let mut out = Vec::new();
            for n in names.iter().flat_map(|n| n.split(',')).map(str::trim) {
                let t = Topic::from_name(n).with_context(|| {
                    format!("--only: unknown topic '{n}'; allowed: {}", replayable())
                })?;
                if NEVER.contains(&t) {
                    bail!(
                        "--only: '{n}' is never replayed (the replay announces its own episode \
                         and health); allowed: {}",
                        replayable()
                    );
                }
                if !out.contains(&t) {
                    out.push(t);
                }
            }
            out
        }
    };
    if !topics.contains(&Topic::State) {
        bail!(
            "--only must include 'state': the replay stands in for physics; allowed: {}",
            replayable()
        );
    }
    Ok(topics)
}

/// The launch file of the replay: the recorded one without the services whose topics are
/// replayed, at most `last_tick` ticks, and with a `[replay]` section (its relative paths
/// resolve against the recorded run's folder, the base the replay is loaded with).
fn replay_launch(
    rec: &Recording,
    recorded: &mpl_config::launch_file::Loaded,
    file: &Path,
    topics: &[Topic],
    speed: f64,
    last_tick: u64,
) -> anyhow::Result<String> {
    let mut doc: DocumentMut = rec
        .launch_text()
        .parse()
        .context("the recording's launch file does not parse")?;
    // What each recorded service publishes, as the launch file declares it.
    let services: Vec<(String, Vec<Topic>)> = recorded
        .order
        .iter()
        .map(|s| (s.clone(), recorded.outputs_of(s)))
        .collect();
    let mut dropped = Vec::new();
    for (s, out) in &services {
        let covered = out.iter().filter(|t| topics.contains(t)).count();
        if s == "physics" || out.is_empty() || covered == 0 {
            continue;
        }
        if covered < out.len() {
            bail!(
                "--only: service {s} publishes {}; replay all of them or none",
                out.iter()
                    .map(|t| t.name())
                    .collect::<Vec<_>>()
                    .join(" and ")
            );
        }
        dropped.push(s.clone());
    }
    if let Some(t) = doc.get_mut("services").and_then(Item::as_table_like_mut) {
        for s in &dropped {
            t.remove(s);
        }
        for (_, section) in t.iter_mut() {
            if let Some(deps) = section.get_mut("depends_on").and_then(|d| d.as_array_mut()) {
                deps.retain(|d| d.as_str().is_none_or(|d| !dropped.iter().any(|x| x == d)));
            }
        }
    }
    // The replayer stands in for physics: it plays the file once (a restart would play it
    // again from the start), so its end, complete or not, ends the run.
    if let Some(physics) = doc
        .get_mut("services")
        .and_then(|t| t.get_mut("physics"))
        .and_then(Item::as_table_like_mut)
    {
        physics.insert("restart", value("never"));
    }
    // A replay always runs in lockstep: the live services answer every replayed state.
    if doc.get("run").and_then(Item::as_table_like).is_none() {
        doc["run"] = Item::Table(toml_edit::Table::new());
    }
    doc["run"]["mode"] = value("lockstep");
    // A recording that ends early (cut short, or of a run stopped early) is replayed up to its
    // last state, which then ends the replay.
    if last_tick < *recorded.file.run.ticks.get_ref() {
        doc["run"]["ticks"] = value(i64::try_from(last_tick)?);
    }
    let name = doc
        .get("name")
        .and_then(|n| n.as_str())
        .unwrap_or("mpl")
        .to_string();
    doc["name"] = value(format!("{}-replay", &name[..name.len().min(25)]));
    let mut list = Array::new();
    for t in topics {
        list.push(t.name());
    }
    let mut section = toml_edit::Table::new();
    section["file"] = value(std::fs::canonicalize(file)?.display().to_string());
    section["topics"] = value(list);
    section["speed"] = value(speed);
    doc["replay"] = Item::Table(section);
    Ok(doc.to_string())
}

/// Bad input to `mpl replay` (exit code 2): the message names the file or flag.
struct BadInput(String);

impl<E: std::fmt::Display> From<E> for BadInput {
    fn from(e: E) -> Self {
        BadInput(e.to_string())
    }
}

/// What a checked `mpl replay` runs: the loaded launch file of the replay and what the
/// recording holds.
struct Prepared {
    /// The recorded run's id.
    run_id: String,
    /// The restarted publishers the recording marks.
    gaps: Vec<std::collections::BTreeMap<String, String>>,
    /// Where the recording ends.
    end: mpl_record::End,
    loaded: mpl_config::launch_file::Loaded,
    topics: Vec<Topic>,
    /// The recorded run's ticks (the replay's may be fewer, when the recording ends early).
    recorded_ticks: u64,
    /// The pace, times the recorded tick rate (0: as fast as the services take it).
    speed: f64,
}

/// Checks the arguments and the recording and builds the replay's launch file, in memory:
/// nothing is written outside the replay's run directory.
fn prepare(args: &ReplayArgs) -> Result<Prepared, BadInput> {
    if let Some(speed) = args.speed {
        if !(speed.is_finite() && (0.0..=1000.0).contains(&speed)) {
            return Err(BadInput(format!(
                "--speed {speed} is out of range; allowed 0..=1000 (0 = as fast as the \
                 services take it)"
            )));
        }
    }
    let topics = replayed(args.only.as_deref()).map_err(|e| BadInput(format!("{e:#}")))?;
    let rec = Recording::open(&args.file).map_err(|e| BadInput(format!("cannot replay {e}")))?;
    let shown = args.file.display();
    let end = rec.end().clone();
    let Some(last) = end.last_state_tick.filter(|&t| t > 0) else {
        let why = match &end.damage {
            Some(d) => format!("{} ({})", d.kind.name(), d.detail),
            None => "no later state recorded".to_string(),
        };
        return Err(BadInput(format!(
            "{shown} ends at tick {}: {why}; nothing to replay",
            end.last_state_tick.unwrap_or(0)
        )));
    };
    let base = rec.base_dir();
    let recorded = recorded_launch(&rec, &args.file)?;
    let recorded_ticks = *recorded.file.run.ticks.get_ref();
    // A lockstep run's pace was its pipeline's, not the clock's: replay it as fast as it goes.
    let speed = args.speed.unwrap_or(match recorded.file.run.mode {
        mpl_config::launch_file::Mode::Lockstep => 0.0,
        _ => 1.0,
    });
    let text = replay_launch(&rec, &recorded, &args.file, &topics, speed, last)
        .map_err(|e| BadInput(format!("{shown}: {e:#}")))?;
    let label = PathBuf::from(format!("{shown} (its launch file, for the replay)"));
    let loaded = mpl_config::launch_file::parse(&label, &text, &base)
        .map_err(|e| BadInput(format!("{e}")))?;
    // The recording itself is dropped here: the stand-in reads its own copy.
    Ok(Prepared {
        run_id: rec.run_id().to_string(),
        gaps: rec.gaps().to_vec(),
        end,
        loaded,
        topics,
        recorded_ticks,
        speed,
    })
}

/// The recorded launch file, parsed with the recorded run's folder as its base.
fn recorded_launch(
    rec: &Recording,
    file: &Path,
) -> Result<mpl_config::launch_file::Loaded, BadInput> {
    let base = rec.base_dir();
    let label = PathBuf::from(format!("{} (its recorded launch file)", file.display()));
    mpl_config::launch_file::parse(&label, rec.launch_text(), &base).map_err(|e| {
        let mut msg = e.to_string();
        if !base.is_dir() {
            msg.push_str(&format!(
                "\n(relative paths in it resolve against the recorded run's folder {}, which \
                 is gone)",
                base.display()
            ));
        }
        BadInput(msg)
    })
}

/// Marks the summary of a replay of a damaged recording: not a success, and why.
fn mark_damaged(run_dir: &Path, why: &str, last: u64, damage: &mpl_record::Damage) {
    let path = run_dir.join("summary.json");
    let Ok(text) = std::fs::read_to_string(&path) else {
        return;
    };
    let Ok(mut summary) = serde_json::from_str::<serde_json::Value>(&text) else {
        return;
    };
    summary["success"] = serde_json::Value::Bool(false);
    summary["exit_reason"] = why.into();
    summary["exit_code"] = 1.into();
    summary["recording"] = serde_json::json!({
        "ends_at_tick": last,
        "damage": damage.kind.name(),
        "detail": damage.detail,
    });
    if let Err(e) = mpl_config::run_dir::write_json(&path, &summary) {
        eprintln!("[mpl] could not mark {}: {e:#}", path.display());
    }
}

/// Runs `mpl replay`; returns the process exit code: that of the launch, 2 for bad input
/// (arguments, an unreadable or foreign recording), 1 when the recording is damaged (it is
/// replayed up to the tick where it ends).
pub fn replay(args: ReplayArgs) -> anyhow::Result<i32> {
    let p = match prepare(&args) {
        Ok(p) => p,
        Err(BadInput(msg)) => {
            eprintln!("error: {msg}");
            return Ok(2);
        }
    };
    let shown = args.file.display();
    eprintln!(
        "[mpl] replaying {shown} (run {}): {}; {}",
        p.run_id,
        p.topics
            .iter()
            .map(|t| t.name())
            .collect::<Vec<_>>()
            .join(", "),
        if p.speed == 0.0 {
            "as fast as the services take it".to_string()
        } else {
            format!("{}x the recorded tick rate", p.speed)
        }
    );
    for g in &p.gaps {
        let get = |k: &str| g.get(k).map_or("?", String::as_str);
        eprintln!(
            "[mpl] the recording marks a restarted publisher on {} (source {}): sequence {} then {}",
            get("topic"),
            get("source"),
            get("last_seq_before"),
            get("first_seq_after")
        );
    }
    let end = p.end;
    let last = end.last_state_tick.unwrap_or(0);
    let damaged = end.damage.as_ref().map(|d| {
        format!(
            "{shown} ends at tick {last}: {} ({})",
            d.kind.name(),
            d.detail
        )
    });
    match &damaged {
        Some(why) => eprintln!("[mpl] warning: {why}; replaying up to tick {last}"),
        None if last < p.recorded_ticks => eprintln!(
            "[mpl] {shown} ends at tick {last} of the recorded run's {}: replaying up to it",
            p.recorded_ticks
        ),
        None => {}
    }
    let run_dir = args.run_dir.unwrap_or_else(|| {
        crate::default_run_dir(
            &chrono::Local::now().format("%Y%m%d-%H%M%S").to_string(),
            p.loaded.file.name.get_ref(),
        )
    });
    let code = crate::run_loaded(
        &p.loaded,
        Some(run_dir.clone()),
        &mut crate::director::OneEpisode { loaded: &p.loaded },
    )?;
    tell_comparison(&run_dir);
    match (damaged, &end.damage) {
        (Some(why), Some(d)) if code == 0 => {
            mark_damaged(&run_dir, &why, last, d);
            eprintln!("error: {why}; the replay stopped there");
            Ok(1)
        }
        _ => Ok(code),
    }
}

/// Says at the end of a replay how the live services compared with the recording and whether
/// the recording was replayed whole; true when everything was equal and nothing missing.
fn tell_comparison(run_dir: &Path) -> bool {
    let path = mpl_config::run_dir::service_report(run_dir, "physics");
    let Some(replay) = std::fs::read_to_string(&path)
        .ok()
        .and_then(|t| serde_json::from_str::<serde_json::Value>(&t).ok())
        .map(|r| r["replay"].clone())
    else {
        eprintln!(
            "[mpl] the replayer left no report ({}): nothing was compared",
            path.display()
        );
        return false;
    };
    let mut equal = Vec::new();
    let mut off = Vec::new();
    for (topic, c) in replay["live"].as_object().into_iter().flatten() {
        let n = |k: &str| c[k].as_u64().unwrap_or(0);
        equal.push(format!("{topic} {}", n("equal")));
        for k in ["differ", "missing", "unrecorded"] {
            if n(k) > 0 {
                off.push(format!("{topic}: {} {k}", n(k)));
            }
        }
    }
    let gaps = replay["state_gaps"].as_u64().unwrap_or(0);
    if gaps > 0 {
        off.push(format!("{gaps} states missing from the recording"));
    }
    if replay["complete"] != serde_json::Value::Bool(true) && gaps == 0 {
        off.push("the recording was not replayed to its end".to_string());
    }
    if off.is_empty() {
        eprintln!(
            "[mpl] replay reproduced the recording: every live message equal ({})",
            if equal.is_empty() {
                "no live service".to_string()
            } else {
                equal.join(", ")
            }
        );
        true
    } else {
        eprintln!(
            "[mpl] replay differs from the recording: {} (equal: {}; per topic in {})",
            off.join("; "),
            equal.join(", "),
            path.display()
        );
        false
    }
}
