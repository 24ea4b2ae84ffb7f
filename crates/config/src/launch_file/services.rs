//! `[services.NAME]`: each names a built-in service of the registry, or declares a user's own
//! node (`command`, `inputs`, `outputs`). Checked here: names, topics, and that every topic has
//! one publisher at most.

use std::collections::BTreeMap;
use std::path::Path;

use mpl_schema::{SourceId, Topic};

use super::{ConfigError, LaunchFile, Loaded, ServiceSection};
use crate::registry::{self, UserNode};

/// Names no node may take: the launcher's own (its latency file and health notices).
const RESERVED: [&str; 1] = ["launcher"];

/// The user nodes of a launch file, by name, checked.
pub(super) fn user_nodes(
    path: &Path,
    text: &str,
    f: &LaunchFile,
) -> Result<BTreeMap<String, UserNode>, ConfigError> {
    let err = |span: std::ops::Range<usize>, field: &str, msg: String| {
        ConfigError::at(path, text, span, field, msg)
    };
    let mut nodes = BTreeMap::new();
    for (svc, section) in &f.services {
        let n = svc.get_ref().as_str();
        if section.max_restarts > 100 {
            return Err(err(
                svc.span(),
                &format!("services.{n}.max_restarts"),
                format!("{} is out of range; allowed 0..=100", section.max_restarts),
            ));
        }
        if registry::built_in(n).is_some() {
            let declared = [
                ("command", section.command.as_ref().map(|c| c.span())),
                ("inputs", section.inputs.as_ref().map(|c| c.span())),
                ("outputs", section.outputs.as_ref().map(|c| c.span())),
                ("observer", section.observer.as_ref().map(|c| c.span())),
            ];
            if let Some((key, Some(span))) = declared.into_iter().find(|(_, s)| s.is_some()) {
                return Err(err(
                    span,
                    &format!("services.{n}.{key}"),
                    format!(
                        "{n} is a built-in service, whose topics are fixed; `{key}` declares a \
                         user's own node: give it a name of its own (not one of {})",
                        registry::built_in_names()
                    ),
                ));
            }
            continue;
        }
        let Some(command) = section.command.as_ref() else {
            return Err(err(
                svc.span(),
                "services",
                format!(
                    "unknown service '{n}'; allowed: {}, or a user's own node with \
                     command = [\"PROGRAM\", ...], inputs = [...] and outputs = [...]",
                    registry::built_in_names()
                ),
            ));
        };
        let valid_name = !n.is_empty()
            && n.len() <= mpl_schema::ID_LEN
            && n.bytes()
                .all(|b| b.is_ascii_lowercase() || b.is_ascii_digit() || b == b'_' || b == b'-');
        if RESERVED.contains(&n) {
            return Err(err(
                svc.span(),
                "services",
                format!("'{n}' is reserved; allowed: any other name"),
            ));
        }
        if !valid_name {
            return Err(err(
                svc.span(),
                "services",
                format!(
                    "'{n}' is not a node name; allowed: 1 to {} of a-z, 0-9, '_' and '-'",
                    mpl_schema::ID_LEN
                ),
            ));
        }
        if command
            .get_ref()
            .first()
            .is_none_or(|p| p.trim().is_empty())
        {
            return Err(err(
                command.span(),
                &format!("services.{n}.command"),
                "empty; allowed: [\"PROGRAM\", \"ARG\", ...] (\"{python}\" runs the project's \
                 Python environment)"
                    .into(),
            ));
        }
        let topics = |key: &str, list: &Option<toml::Spanned<Vec<String>>>, outputs: bool| {
            let mut out = Vec::new();
            let Some(list) = list else {
                return Ok(out);
            };
            for name in list.get_ref() {
                let field = format!("services.{n}.{key}");
                let Some(t) = Topic::from_name(name) else {
                    return Err(err(
                        list.span(),
                        &field,
                        format!("unknown topic '{name}'; allowed: {}", Topic::allowed()),
                    ));
                };
                if outputs && registry::FROM_THE_LAUNCHER.contains(&t) {
                    return Err(err(
                        list.span(),
                        &field,
                        format!(
                            "'{name}' is not published by nodes (the launcher announces \
                             episodes; every process reports its own health)"
                        ),
                    ));
                }
                if !out.contains(&t) {
                    out.push(t);
                }
            }
            Ok(out)
        };
        let node = UserNode {
            command: command.get_ref().clone(),
            inputs: topics("inputs", &section.inputs, false)?,
            outputs: topics("outputs", &section.outputs, true)?,
            observer: section.observer.as_ref().is_some_and(|o| *o.get_ref()),
        };
        if let (true, Some(o)) = (node.observer && !node.outputs.is_empty(), &section.observer) {
            return Err(err(
                o.span(),
                &format!("services.{n}.observer"),
                "an observer publishes nothing (the run goes on without it, so nobody may wait \
                 for what it publishes); allowed: observer = true with no outputs"
                    .into(),
            ));
        }
        nodes.insert(n.to_string(), node);
    }
    // One publisher per topic: two stages answering the same state would race.
    let mut publisher: BTreeMap<Topic, &str> = BTreeMap::new();
    for (svc, _) in f.services.iter().filter(|(k, _)| f.enabled(k.get_ref())) {
        let n = svc.get_ref().as_str();
        for t in outputs(f, n, &nodes) {
            if let Some(other) = publisher.insert(t, n) {
                let why = match (t, [n, other]) {
                    (Topic::Instruction, ["console", "oracle"] | ["oracle", "console"]) => {
                        "a person at the console replaces the simulated supervisor: remove \
                         [services.oracle], or keep it as a silent shadow that only logs h* for \
                         comparison with [oracle] shadow = true"
                            .to_string()
                    }
                    _ => format!(
                        "list only one of them (a node that replaces {other} takes its place)"
                    ),
                };
                return Err(err(
                    svc.span(),
                    &format!("services.{n}"),
                    format!("{n} and {other} both publish '{}'; {why}", t.name()),
                ));
            }
        }
    }
    // A node waiting for a topic nobody publishes would wait for ever (a replay publishes
    // the recorded topics in place of their services).
    let replayed = |t: Topic| {
        f.replay
            .as_ref()
            .is_some_and(|r| r.topics.iter().any(|n| n.get_ref() == t.name()))
    };
    for (n, node) in &nodes {
        let Some(section) = f.services.iter().find(|(k, _)| k.get_ref() == n) else {
            continue;
        };
        for t in &node.inputs {
            let published = publisher.contains_key(t)
                || registry::FROM_THE_LAUNCHER.contains(t)
                || replayed(*t);
            if !published {
                let span = section.1.inputs.as_ref().map_or(0..0, |i| i.span());
                return Err(err(
                    span,
                    &format!("services.{n}.inputs"),
                    format!(
                        "nothing in this launch file publishes '{}'; published here: {}",
                        t.name(),
                        publisher
                            .keys()
                            .map(|t| t.name())
                            .collect::<Vec<_>>()
                            .join(", ")
                    ),
                ));
            }
        }
    }
    Ok(nodes)
}

/// The topics service `name` publishes: a built-in's from the registry (a shadow oracle only
/// its truth), a user node's as declared.
fn outputs(f: &LaunchFile, name: &str, nodes: &BTreeMap<String, UserNode>) -> Vec<Topic> {
    match registry::built_in(name) {
        Some(_) if name == "oracle" && f.oracle.shadow => vec![Topic::Truth],
        Some(b) => b.outputs.to_vec(),
        None => nodes
            .get(name)
            .map(|u| u.outputs.clone())
            .unwrap_or_default(),
    }
}

impl Loaded {
    /// Settings of service `name`, if listed and enabled.
    pub fn service(&self, name: &str) -> Option<&ServiceSection> {
        if !self.file.enabled(name) {
            return None;
        }
        self.file
            .services
            .iter()
            .find(|(k, _)| k.get_ref() == name)
            .map(|(_, v)| v)
    }

    /// True when `name` is listed (and enabled).
    pub fn has(&self, name: &str) -> bool {
        self.service(name).is_some()
    }

    /// The user's own node `name`, if the launch file declares one.
    pub fn user_node(&self, name: &str) -> Option<&UserNode> {
        self.user_nodes.get(name)
    }

    /// The topics service `name` publishes (besides health).
    pub fn outputs_of(&self, name: &str) -> Vec<Topic> {
        outputs(&self.file, name, &self.user_nodes)
    }

    /// True when service `name` only observes: its death for good does not stop the run.
    pub fn is_observer(&self, name: &str) -> bool {
        match registry::built_in(name) {
            Some(b) => b.observer,
            None => self.user_node(name).is_some_and(|u| u.observer),
        }
    }

    /// The source ids of the running services that acknowledge on `observed` what they have
    /// taken; in lockstep the state's publisher waits for them (at most `OBSERVER_WINDOW`
    /// states ahead): the built-in observers, which must miss nothing, and the console, which
    /// averages every state of a period as the oracle does.
    pub fn acknowledgers(&self) -> Vec<SourceId> {
        self.order
            .iter()
            .filter_map(|s| registry::built_in(s))
            .filter(|b| b.observer || b.name == "console")
            .map(|b| b.source)
            .collect()
    }

    /// The running service that publishes `topic`, if one does.
    pub fn publisher_of(&self, topic: Topic) -> Option<&str> {
        self.order
            .iter()
            .find(|s| self.outputs_of(s).contains(&topic))
            .map(String::as_str)
    }

    /// True when `topic` reaches its readers: a running service (built-in or a user's node)
    /// publishes it, or a replay publishes it from the recording.
    pub fn reaches(&self, topic: Topic) -> bool {
        self.publisher_of(topic).is_some() || self.replays(topic)
    }

    /// True when a replay publishes `topic` from the recording.
    pub fn replays(&self, topic: Topic) -> bool {
        self.file
            .replay
            .as_ref()
            .is_some_and(|r| r.topics.iter().any(|n| n.get_ref() == topic.name()))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn parse(services: &str) -> Result<Loaded, ConfigError> {
        let text = format!("[services.physics]\n{services}\n");
        super::super::parse(Path::new("launch.toml"), &text, Path::new("."))
    }

    const NODE: &str = "[services.steer]\ncommand = [\"{python}\", \"steer.py\"]\n\
                        inputs = [\"state\"]\noutputs = [\"command\"]";

    #[test]
    fn a_user_node_is_one_declaration_that_takes_the_place_of_flocking() {
        let l = parse(NODE).unwrap();
        let node = l.user_node("steer").unwrap();
        assert_eq!(node.command, ["{python}", "steer.py"]);
        assert_eq!(node.inputs, [Topic::State]);
        assert_eq!(l.outputs_of("steer"), [Topic::Command]);
        assert_eq!(l.publisher_of(Topic::Command), Some("steer"));
        assert_eq!(l.publisher_of(Topic::State), Some("physics"));
        assert_eq!(l.publisher_of(Topic::Truth), None);
        assert!(!l.is_observer("steer") && l.is_observer("recorder"));
        assert_eq!(l.order, ["physics", "steer"]);
        let watcher =
            parse("[services.watch]\ncommand = [\"watch\"]\ninputs = [\"state\"]\nobserver = true")
                .unwrap();
        assert!(watcher.is_observer("watch"));
        assert!(watcher.outputs_of("watch").is_empty());
    }

    #[test]
    fn bad_declarations_name_the_field_and_the_allowed_values() {
        let cases: [(&str, &str, &str); 10] = [
            (
                "[services.steer]\ninputs = [\"state\"]",
                "services",
                "command = [",
            ),
            (
                "[services.flocking]\ncommand = [\"x\"]",
                "services.flocking.command",
                "built-in",
            ),
            (
                "[services.steer]\ncommand = [\"x\"]\ninputs = [\"stat\"]",
                "services.steer.inputs",
                "allowed: scene, state",
            ),
            (
                "[services.steer]\ncommand = [\"x\"]\noutputs = [\"health\"]",
                "services.steer.outputs",
                "own health",
            ),
            (
                "[services.steer]\ncommand = []",
                "services.steer.command",
                "PROGRAM",
            ),
            ("[services.Steer]\ncommand = [\"x\"]", "services", "a-z"),
            (
                "[services.launcher]\ncommand = [\"x\"]",
                "services",
                "reserved",
            ),
            (
                "[services.w]\ncommand = [\"x\"]\noutputs = [\"command\"]\nobserver = true",
                "services.w.observer",
                "no outputs",
            ),
            (
                "[services.steer]\ncommand = [\"x\"]\ninputs = [\"plan\"]",
                "services.steer.inputs",
                "nothing in this launch file publishes 'plan'",
            ),
            (
                &format!("{NODE}\n[services.flocking]"),
                "services.steer",
                "both publish 'command'",
            ),
        ];
        for (text, field, says) in cases {
            let e = parse(text).unwrap_err();
            assert_eq!(e.field, field, "{text}: {e}");
            assert!(e.to_string().contains(says), "{text}: {e}");
        }
    }
}
