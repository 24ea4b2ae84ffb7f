//! The panels of the percentile figure: which hops are drawn together. Each `hop` row goes to
//! one group (run control, observers, state fan-out, answers back to physics, between
//! stages, in that order of precedence), every `end_to_end` row to "end to end"; rows of
//! other kinds are not drawn (and counted). A group of more than [`MAX_CURVES`] rows is split
//! into balanced panels, largest p99 first; nothing is left out.

use std::collections::BTreeSet;
use std::path::Path;

use mpl_runtime::latency::table::Row;
use mpl_runtime::latency::Kind;
use mpl_schema::{SourceId, Topic};

/// The most curves one panel holds (the palette has more colours than that).
pub const MAX_CURVES: usize = 6;

/// A set of hops drawn together.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord)]
pub enum Group {
    /// `state` from physics to the pipeline's stages.
    StateFanOut,
    /// What the stages send to physics (`command`, `truth`).
    ToPhysics,
    /// The other hops among stages (`plan`, `preference`, `instruction`, `scene`).
    BetweenStages,
    /// Hops to or from a service that only observes (its acknowledgements on `observed`),
    /// but its health.
    Observers,
    /// State published to the message received (kind `end_to_end`).
    EndToEnd,
    /// Hops to or from the launcher (`episode`, everyone's `health`), last: the least read.
    RunControl,
}

impl Group {
    /// The panel title.
    pub fn title(self) -> &'static str {
        match self {
            Group::StateFanOut => "state fan-out: physics' state to the stages, publish to receive",
            Group::ToPhysics => "answers back to physics: publish to receive",
            Group::BetweenStages => "between stages: publish to receive",
            Group::Observers => "observers: to and from them, publish to receive",
            Group::RunControl => "run control: to and from the launcher, publish to receive",
            Group::EndToEnd => "end to end: the causing state published to this message received",
        }
    }
}

/// One panel: a group's rows (all of them, or one part of a split group), largest p99 first.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Panel {
    /// Its group.
    pub group: Group,
    /// Which part of the group, from 1.
    pub part: usize,
    /// How many panels the group takes.
    pub parts: usize,
    /// Indices into the rows given to [`layout`].
    pub rows: Vec<usize>,
}

impl Panel {
    /// The title, with the part when the group is split.
    pub fn title(&self) -> String {
        match self.parts {
            1 => self.group.title().to_string(),
            n => format!(
                "{} ({} of {n}, largest p99 first)",
                self.group.title(),
                self.part
            ),
        }
    }
}

/// The panels of a figure and the rows it does not draw.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Layout {
    /// In group order; empty groups have none.
    pub panels: Vec<Panel>,
    /// Rows of a kind other than `hop` and `end_to_end` (indices).
    pub not_drawn: Vec<usize>,
}

/// The group of `row`, `None` for a kind this figure does not draw. `observers` names the
/// services that only observe.
pub fn group_of(row: &Row, observers: &BTreeSet<String>) -> Option<Group> {
    if row.kind == Kind::EndToEnd.name() {
        return Some(Group::EndToEnd);
    }
    if row.kind != Kind::Hop.name() {
        return None;
    }
    let ends = [row.publisher.as_str(), row.subscriber.as_str()];
    let physics = SourceId::Physics.name();
    Some(if ends.contains(&SourceId::Launcher.name()) {
        Group::RunControl
    } else if ends.iter().any(|s| observers.contains(*s)) {
        Group::Observers
    } else if row.topic == Topic::State.name() && row.publisher == physics {
        Group::StateFanOut
    } else if row.subscriber == physics {
        Group::ToPhysics
    } else {
        Group::BetweenStages
    })
}

/// The panels of `rows`: each group's rows by p99, largest first, in balanced panels of at
/// most [`MAX_CURVES`].
pub fn layout(rows: &[&Row], observers: &BTreeSet<String>) -> Layout {
    let mut groups: Vec<(Group, Vec<usize>)> = Vec::new();
    let mut not_drawn = Vec::new();
    for (i, row) in rows.iter().enumerate() {
        let Some(g) = group_of(row, observers) else {
            not_drawn.push(i);
            continue;
        };
        match groups.iter_mut().find(|(h, _)| *h == g) {
            Some((_, members)) => members.push(i),
            None => groups.push((g, vec![i])),
        }
    }
    groups.sort_by_key(|(g, _)| *g);
    let mut panels = Vec::new();
    for (group, mut members) in groups {
        members.sort_by_key(|&i| std::cmp::Reverse(rows[i].p.p99_ns));
        let parts = members.len().div_ceil(MAX_CURVES);
        let mut rest = members.as_slice();
        for part in 0..parts {
            // The first `len % parts` panels take one row more.
            let size = members.len() / parts + usize::from(part < members.len() % parts);
            let (these, others) = rest.split_at(size);
            panels.push(Panel {
                group,
                part: part + 1,
                parts,
                rows: these.to_vec(),
            });
            rest = others;
        }
    }
    Layout { panels, not_drawn }
}

/// The services among `rows`' publishers and subscribers that only observe, and a note when
/// the run's launch file, which declares the user's own nodes, could not be read. Built-ins
/// are known from the registry; the launch file is read only for another name.
pub fn observers(run_dir: &Path, rows: &[&Row]) -> (BTreeSet<String>, Option<String>) {
    let names: BTreeSet<&str> = rows
        .iter()
        .flat_map(|r| [r.publisher.as_str(), r.subscriber.as_str()])
        .collect();
    let mut found = BTreeSet::new();
    let mut others = Vec::new();
    for name in names {
        match mpl_config::registry::built_in(name) {
            Some(b) if b.observer => {
                found.insert(name.to_string());
            }
            Some(_) => {}
            // Sources that are no service of the launch file.
            None if SourceId::from_name(name).is_some() => {}
            None => others.push(name),
        }
    }
    if others.is_empty() {
        return (found, None);
    }
    let path = mpl_config::run_dir::launch_file(run_dir);
    match mpl_config::launch_file::load_with_base(&path, &[], run_dir) {
        Ok(loaded) => {
            found.extend(
                others
                    .iter()
                    .filter(|n| loaded.is_observer(n))
                    .map(|n| n.to_string()),
            );
            (found, None)
        }
        Err(e) => (
            found,
            Some(format!(
                "{} drawn as stages: the run's launch file, which says whether they observe, \
                 could not be read ({e})",
                others.join(", ")
            )),
        ),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use mpl_runtime::latency::table::Percentiles;

    fn row(kind: &str, topic: &str, publisher: &str, subscriber: &str, p99_us: u64) -> Row {
        Row {
            kind: kind.to_string(),
            topic: topic.to_string(),
            publisher: publisher.to_string(),
            subscriber: subscriber.to_string(),
            p: Percentiles {
                count: 400,
                p50_ns: 1_000,
                p90_ns: 2_000,
                p99_ns: p99_us * 1_000,
                p999_ns: p99_us * 2_000,
                max_ns: p99_us * 3_000,
                mean_ns: 1_500.0,
            },
        }
    }

    /// The rows of a lockstep run of launch.toml (its latency table), a console and a user
    /// node beside them, and two rows of kinds this figure does not draw.
    fn a_run() -> Vec<Row> {
        let mut rows = vec![
            row("hop", "command", "flocking", "physics", 499),
            row("hop", "episode", "launcher", "learner", 2722),
            row("hop", "episode", "launcher", "physics", 353),
            row("hop", "instruction", "oracle", "learner", 3437),
            row("hop", "instruction", "console", "learner", 900),
            row("hop", "observed", "logger", "physics", 25800),
            row("hop", "observed", "recorder", "physics", 68620),
            row("hop", "plan", "planner", "flocking", 1675),
            row("hop", "preference", "learner", "flocking", 827),
            row("hop", "preference", "learner", "oracle", 549),
            row("hop", "preference", "learner", "planner", 25940),
            row("hop", "scene", "physics", "flocking", 124130),
            row("hop", "scene", "physics", "planner", 148770),
            row("hop", "truth", "oracle", "physics", 542),
            row("transport", "state", "physics", "flocking", 20),
            row("queue", "command", "flocking", "physics", 30),
        ];
        for (i, s) in [
            "flocking", "learner", "oracle", "planner", "console", "seeker", "logger",
        ]
        .iter()
        .enumerate()
        {
            rows.push(row("hop", "state", "physics", s, 100 * (i as u64 + 1)));
        }
        for s in [
            "flocking", "learner", "logger", "oracle", "physics", "planner", "recorder",
        ] {
            rows.push(row("hop", "health", s, "launcher", 2000));
        }
        for (topic, publisher, subscriber) in [
            ("command", "flocking", "physics"),
            ("instruction", "oracle", "learner"),
            ("observed", "logger", "physics"),
            ("observed", "recorder", "physics"),
            ("plan", "planner", "flocking"),
            ("preference", "learner", "flocking"),
            ("preference", "learner", "oracle"),
            ("preference", "learner", "planner"),
            ("truth", "oracle", "physics"),
        ] {
            rows.push(row("end_to_end", topic, publisher, subscriber, 1744));
        }
        rows
    }

    #[test]
    fn every_hop_is_in_one_panel_of_its_group_and_no_panel_is_crowded() {
        let rows = a_run();
        let refs: Vec<&Row> = rows.iter().collect();
        let observers: BTreeSet<String> = ["logger", "recorder"].map(String::from).into();
        let layout = layout(&refs, &observers);
        let mut seen: Vec<usize> = layout.panels.iter().flat_map(|p| p.rows.clone()).collect();
        seen.extend(&layout.not_drawn);
        seen.sort();
        assert_eq!(
            seen,
            (0..rows.len()).collect::<Vec<_>>(),
            "each row exactly once"
        );
        let kinds: BTreeSet<&str> = layout.not_drawn.iter().map(|&i| &*rows[i].kind).collect();
        assert_eq!(kinds, ["queue", "transport"].into());

        let members = |g: Group| -> BTreeSet<String> {
            let panels = layout.panels.iter().filter(|p| p.group == g);
            panels
                .flat_map(|p| &p.rows)
                .map(|&i| {
                    let r = &rows[i];
                    format!("{} {}>{}", r.topic, r.publisher, r.subscriber)
                })
                .collect()
        };
        let set = |v: &[&str]| v.iter().map(|s| s.to_string()).collect::<BTreeSet<_>>();
        assert_eq!(
            members(Group::StateFanOut),
            set(&[
                "state physics>flocking",
                "state physics>learner",
                "state physics>oracle",
                "state physics>planner",
                "state physics>console",
                "state physics>seeker",
            ])
        );
        assert_eq!(
            members(Group::ToPhysics),
            set(&["command flocking>physics", "truth oracle>physics"])
        );
        assert_eq!(
            members(Group::BetweenStages),
            set(&[
                "instruction oracle>learner",
                "instruction console>learner",
                "plan planner>flocking",
                "preference learner>flocking",
                "preference learner>oracle",
                "preference learner>planner",
                "scene physics>flocking",
                "scene physics>planner",
            ])
        );
        assert_eq!(
            members(Group::Observers),
            set(&[
                "observed logger>physics",
                "observed recorder>physics",
                "state physics>logger",
            ])
        );
        let control = members(Group::RunControl);
        assert_eq!(control.len(), 9);
        assert!(
            control.contains("health logger>launcher"),
            "an observer's health: {control:?}"
        );
        assert_eq!(members(Group::EndToEnd).len(), 9);

        for p in &layout.panels {
            assert!(!p.rows.is_empty() && p.rows.len() <= MAX_CURVES, "{p:?}");
            let p99: Vec<u64> = p.rows.iter().map(|&i| rows[i].p.p99_ns).collect();
            assert!(
                p99.windows(2).all(|w| w[0] >= w[1]),
                "largest p99 first: {p:?}"
            );
        }
        // Groups in order, each split into balanced parts: 8 between stages are 4 + 4, 9
        // end-to-end rows 5 + 4; the largest p99 in the first part.
        let shape: Vec<(Group, usize, usize, usize)> = layout
            .panels
            .iter()
            .map(|p| (p.group, p.part, p.parts, p.rows.len()))
            .collect();
        assert_eq!(
            shape,
            [
                (Group::StateFanOut, 1, 1, 6),
                (Group::ToPhysics, 1, 1, 2),
                (Group::BetweenStages, 1, 2, 4),
                (Group::BetweenStages, 2, 2, 4),
                (Group::Observers, 1, 1, 3),
                (Group::EndToEnd, 1, 2, 5),
                (Group::EndToEnd, 2, 2, 4),
                (Group::RunControl, 1, 2, 5),
                (Group::RunControl, 2, 2, 4),
            ]
        );
        let first = &layout.panels[2];
        assert!(first.rows.iter().any(|&i| rows[i].topic == "scene"));
        assert_eq!(
            first.title(),
            format!(
                "{} (1 of 2, largest p99 first)",
                Group::BetweenStages.title()
            )
        );
    }

    #[test]
    fn observers_come_from_the_registry_without_reading_a_launch_file() {
        let rows = a_run();
        let refs: Vec<&Row> = rows.iter().collect();
        let missing = Path::new("/nonexistent/run");
        let (found, note) = observers(missing, &refs);
        assert_eq!(found, ["logger", "recorder"].map(String::from).into());
        // "seeker" is no built-in: the launch file would say, and it cannot be read.
        let note = note.expect("a note for the unknown node");
        assert!(note.starts_with("seeker drawn as stages"), "{note}");
        let built_in: Vec<&Row> = refs
            .into_iter()
            .filter(|r| r.subscriber != "seeker")
            .collect();
        assert_eq!(observers(missing, &built_in).1, None);
    }

    #[test]
    fn a_user_node_that_observes_is_read_from_the_run_launch_file() {
        let dir = tempfile::tempdir().unwrap();
        std::fs::write(
            mpl_config::run_dir::launch_file(dir.path()),
            "[services.physics]\n[services.watch]\ncommand = [\"watch\"]\ninputs = [\"state\"]\n\
             observer = true\n[services.steer]\ncommand = [\"steer\"]\ninputs = [\"state\"]\n\
             outputs = [\"command\"]\n",
        )
        .unwrap();
        let rows = [
            row("hop", "state", "physics", "watch", 10),
            row("hop", "state", "physics", "steer", 10),
        ];
        let refs: Vec<&Row> = rows.iter().collect();
        let (found, note) = observers(dir.path(), &refs);
        assert_eq!((found, note), (["watch".to_string()].into(), None));
    }
}
