//! What each service is, declared once: its name, the source id it stamps, the topics it
//! reads and publishes, whether it only observes, and the files in the run directory that
//! serve its restarts. The launch-file parser, the launcher, replay, the service processes
//! (their source ids) and the CLI (`mpl service --help`) read it from here. A launch file adds
//! a user's own node beside these (`[services.NAME] command = [...]`, see [`UserNode`]).

use mpl_schema::{SourceId, Topic};

/// A built-in service of `mpl service NAME`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct BuiltIn {
    /// The name in `[services.NAME]` and `mpl service NAME`.
    pub name: &'static str,
    /// The source id in the header of what it publishes.
    pub source: SourceId,
    /// What it does, in a few words (`mpl service --help`, errors).
    pub about: &'static str,
    /// The topics it reads.
    pub inputs: &'static [Topic],
    /// The topics it publishes (besides `health`).
    pub outputs: &'static [Topic],
    /// It only observes the pipeline: when it dies for good the run goes on without it.
    pub observer: bool,
    /// Files under the run directory's `services/` that serve its restarts within one run
    /// (besides its journal); the launcher removes them before a run.
    pub restart_files: &'static [&'static str],
}

/// Every built-in service, in its natural start order.
pub const BUILT_IN: [BuiltIn; 8] = [
    BuiltIn {
        name: "physics",
        source: SourceId::Physics,
        about: "the world: integrates the team, detects contacts, senses its behaviour",
        inputs: &[Topic::Command, Topic::Truth, Topic::Episode],
        outputs: &[Topic::State, Topic::Scene],
        observer: false,
        restart_files: &[],
    },
    BuiltIn {
        name: "planner",
        source: SourceId::Planner,
        about: "A* waypoints, IRIS region and preference bounds every planning period",
        inputs: &[Topic::State, Topic::Scene, Topic::Preference],
        outputs: &[Topic::Plan],
        observer: false,
        restart_files: &[],
    },
    BuiltIn {
        name: "flocking",
        source: SourceId::Flocking,
        about: "the flocking law: desired velocities for every state",
        inputs: &[Topic::State, Topic::Scene, Topic::Plan, Topic::Preference],
        outputs: &[Topic::Command],
        observer: false,
        restart_files: &[FLOCKING_ROUTE],
    },
    BuiltIn {
        name: "learner",
        source: SourceId::Learner,
        about: "the preference model: adapts to the instructions, Ĥ for every state",
        inputs: &[Topic::State, Topic::Instruction, Topic::Episode],
        outputs: &[Topic::Preference],
        observer: false,
        restart_files: &[LEARNER_CHECKPOINT],
    },
    BuiltIn {
        name: "oracle",
        source: SourceId::Oracle,
        about: "the simulated supervisor: h* every tick, an instruction every period",
        inputs: &[Topic::State, Topic::Preference, Topic::Episode],
        outputs: &[Topic::Instruction, Topic::Truth],
        observer: false,
        restart_files: &[],
    },
    BuiltIn {
        name: "console",
        source: SourceId::Console,
        about: "the supervisor's web console: a person's instruction every period",
        inputs: &[Topic::State, Topic::Scene, Topic::Plan, Topic::Preference],
        outputs: &[Topic::Instruction],
        observer: false,
        restart_files: &[CONSOLE_LOG],
    },
    BuiltIn {
        name: "logger",
        source: SourceId::Logger,
        about: "the rerun sidecar (Python), writes recording.rrd",
        inputs: &Topic::ALL,
        outputs: &[],
        observer: true,
        restart_files: &[],
    },
    BuiltIn {
        name: "recorder",
        source: SourceId::Recorder,
        about: "writes recording.mcap",
        inputs: &Topic::ALL,
        outputs: &[],
        observer: true,
        restart_files: &[],
    },
];

/// Flocking's position on its route (`services/flocking.route`).
pub const FLOCKING_ROUTE: &str = "flocking.route";
/// The console's intervention log (`services/console-log.json`).
pub const CONSOLE_LOG: &str = "console-log.json";
/// The learner's adapted user (`services/learner-checkpoint.json`).
pub const LEARNER_CHECKPOINT: &str = "learner-checkpoint.json";

/// The built-in service `name`, if it is one.
pub fn built_in(name: &str) -> Option<&'static BuiltIn> {
    BUILT_IN.iter().find(|s| s.name == name)
}

/// The names of the built-in services, comma separated (for messages).
pub fn built_in_names() -> String {
    BUILT_IN.map(|s| s.name).join(", ")
}

/// A user's own node, declared in the launch file: the program to run and its topics.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct UserNode {
    /// The program and its arguments (`{python}`: the interpreter of the project's Python
    /// environment, which has iceoryx2 and the schema mirror).
    pub command: Vec<String>,
    /// The topics it reads.
    pub inputs: Vec<Topic>,
    /// The topics it publishes (besides `health`).
    pub outputs: Vec<Topic>,
    /// It only observes: when it dies for good the run goes on without it.
    pub observer: bool,
}

/// Topics the launcher publishes (`episode`) or every process does (`health`).
pub const FROM_THE_LAUNCHER: [Topic; 2] = [Topic::Episode, Topic::Health];

/// What the built-in observers (and the launcher, for a dropped one) publish besides health:
/// their acknowledgements, never replayed.
pub const FROM_THE_OBSERVERS: [Topic; 1] = [Topic::Observed];

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_topic_has_one_built_in_publisher_and_every_input_a_source() {
        for t in Topic::ALL {
            let publishers: Vec<&str> = BUILT_IN
                .iter()
                .filter(|s| s.outputs.contains(&t))
                .map(|s| s.name)
                .collect();
            match FROM_THE_LAUNCHER.contains(&t) || FROM_THE_OBSERVERS.contains(&t) {
                true => assert!(publishers.is_empty(), "{t:?}: {publishers:?}"),
                // The supervisor: simulated or a person (a launch file runs one of them).
                false if t == Topic::Instruction => {
                    assert_eq!(publishers, ["oracle", "console"])
                }
                false => assert_eq!(publishers.len(), 1, "{t:?}: {publishers:?}"),
            }
        }
        let sources = BUILT_IN.iter().map(|s| s.source as u32);
        assert_eq!(
            sources.collect::<std::collections::BTreeSet<_>>().len(),
            BUILT_IN.len()
        );
        for s in BUILT_IN.iter().filter(|s| s.observer) {
            assert!(s.outputs.is_empty(), "{} observes only", s.name);
        }
    }
}
