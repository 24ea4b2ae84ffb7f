//! `mpl replay FILE`: publishes a recording back into a fresh run (its own run id and run
//! directory), always in lockstep. Physics is replaced by a replayer that publishes the
//! recorded topics tick by tick; the services whose topics are not replayed run live, in
//! lockstep with it, and the replayer compares what they publish with the recording.

use std::path::{Path, PathBuf};

use anyhow::{bail, Context};
use mpl_schema::Topic;
use toml_edit::{value, Array, DocumentMut, Item};

use mpl_record::Recording;

/// Options of `mpl replay`.
pub struct ReplayArgs {
    /// The `.mcap` recording.
    pub file: PathBuf,
    /// `--speed X`: X times the recorded tick rate; 0 = as fast as the services take it.
    pub speed: f64,
    /// `--only a,b`: the topics to publish from the recording (default: all but `episode`
    /// and `health`).
    pub only: Option<Vec<String>>,
    /// `--run-dir DIR`.
    pub run_dir: Option<PathBuf>,
}

/// Topics never replayed: the launcher of the replay announces its own episode, and every
/// process of the replay reports its own health.
const NEVER: [Topic; 2] = [Topic::Episode, Topic::Health];

/// The replayed topics: `--only`, checked, or every topic but episode and health.
fn replayed(only: Option<&[String]>) -> anyhow::Result<Vec<Topic>> {
    let topics = match only {
        None => Topic::ALL
            .into_iter()
            .filter(|t| !NEVER.contains(t))
            .collect(),
        Some(names) => {
            let mut out = Vec::new();
            for n in names.iter().flat_map(|n| n.split(',')).map(str::trim) {
                let t = Topic::from_name(n).with_context(|| {
                    format!("--only: unknown topic '{n}'; allowed: {}", Topic::allowed())
                })?;
                if NEVER.contains(&t) {
                    bail!("--only: '{n}' is never replayed (the replay announces its own episode and health)");
                }
                if !out.contains(&t) {
                    out.push(t);
                }
            }
            out
        }
    };
    if !topics.contains(&Topic::State) {
        bail!("--only must include 'state': the replay stands in for physics");
    }
    Ok(topics)
}

/// The launch file of the replay: the recorded one without the services whose topics are
/// replayed, and with a `[replay]` section (its relative paths resolve against the recorded
/// run's folder, the base the replay is loaded with).
fn replay_launch(
    rec: &Recording,
    file: &Path,
    topics: &[Topic],
    speed: f64,
) -> anyhow::Result<String> {
    let mut doc: DocumentMut = rec
        .launch_text()
        .parse()
        .context("the recording's launch file does not parse")?;
    let base = rec.base_dir();
    // What each recorded service publishes, as the launch file declares it.
    let recorded = mpl_config::launch_file::parse(
        Path::new("<the recording's launch file>"),
        rec.launch_text(),
        &base,
    )
    .context("the recording's launch file")?;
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

/// Runs `mpl replay`; returns the process exit code (that of the launch).
pub fn replay(args: ReplayArgs) -> anyhow::Result<i32> {
    if !(args.speed.is_finite() && (0.0..=1000.0).contains(&args.speed)) {
        bail!(
            "--speed {} is out of range; allowed 0..=1000 (0 = as fast as the services take it)",
            args.speed
        );
    }
    let rec = Recording::open(&args.file)?;
    let topics = replayed(args.only.as_deref())?;
    let text = replay_launch(&rec, &args.file, &topics, args.speed)?;
    let dir = std::env::temp_dir().join(format!("mpl-replay-{}", std::process::id()));
    std::fs::create_dir_all(&dir)?;
    let launch = dir.join("launch.toml");
    std::fs::write(&launch, text).with_context(|| format!("writing {}", launch.display()))?;
    eprintln!(
        "[mpl] replaying {} (run {}): {}",
        args.file.display(),
        rec.run_id(),
        topics
            .iter()
            .map(|t| t.name())
            .collect::<Vec<_>>()
            .join(", ")
    );
    for g in rec.gaps() {
        let get = |k: &str| g.get(k).map_or("?", String::as_str);
        eprintln!(
            "[mpl] the recording marks a restarted publisher on {} (source {}): sequence {} then {}",
            get("topic"),
            get("source"),
            get("last_seq_before"),
            get("first_seq_after")
        );
    }
    // Relative paths (a scene file, a user node's program) resolve as in the recorded run.
    let base = rec.base_dir();
    drop(rec);
    let code = match mpl_config::launch_file::load_with_base(&launch, &[], &base) {
        Ok(loaded) => crate::run_loaded(
            &loaded,
            args.run_dir,
            &mut crate::director::OneEpisode { loaded: &loaded },
        ),
        Err(e) => {
            eprintln!("error: {e}");
            Ok(2)
        }
    };
    let _ = std::fs::remove_dir_all(&dir);
    code
}
