//! Topic names of a run. Every topic lives under the run's own iceoryx2 prefix, so runs and
//! tests never see each other.

/// How many topics there are.
pub const TOPIC_COUNT: usize = 10;

/// The topics of the pipeline (design section 2).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum Topic {
    /// The site, once, with history.
    Scene,
    /// Physics truth and measurements, every tick.
    State,
    /// Planner output.
    Plan,
    /// Desired velocities.
    Command,
    /// Supervisor instructions.
    Instruction,
    /// Learner preference Ĥ.
    Preference,
    /// Oracle ground truth h* (evaluation only).
    Truth,
    /// Episode control.
    Episode,
    /// Service health.
    Health,
    /// Observers' acknowledgements (lockstep back-pressure).
    Observed,
}

// `Topic::index` is the discriminant: `ALL` lists the variants in declaration order.
const _: () = {
    let mut i = 0;
    while i < TOPIC_COUNT {
        assert!(Topic::ALL[i] as usize == i);
        i += 1;
    }
};

impl Topic {
    /// Every topic.
    pub const ALL: [Topic; TOPIC_COUNT] = [
        Topic::Scene,
        Topic::State,
        Topic::Plan,
        Topic::Command,
        Topic::Instruction,
        Topic::Preference,
        Topic::Truth,
        Topic::Episode,
        Topic::Health,
        Topic::Observed,
    ];

    /// Topic name, e.g. `state`; the iceoryx2 service is `mpl/<name>`.
    pub fn name(self) -> &'static str {
        match self {
            Topic::Scene => "scene",
            Topic::State => "state",
            Topic::Plan => "plan",
            Topic::Command => "command",
            Topic::Instruction => "instruction",
            Topic::Preference => "preference",
            Topic::Truth => "truth",
            Topic::Episode => "episode",
            Topic::Health => "health",
            Topic::Observed => "observed",
        }
    }

    /// The iceoryx2 service name of this topic.
    pub fn service_name(self) -> String {
        format!("mpl/{}", self.name())
    }

    /// The topic with this name, if any.
    pub fn from_name(name: &str) -> Option<Topic> {
        let name = name.strip_prefix("mpl/").unwrap_or(name);
        Self::ALL.into_iter().find(|t| t.name() == name)
    }

    /// The Rust struct carried by this topic.
    pub fn message_name(self) -> &'static str {
        match self {
            Topic::Scene => "Scene",
            Topic::State => "State",
            Topic::Plan => "Plan",
            Topic::Command => "Command",
            Topic::Instruction => "Instruction",
            Topic::Preference => "Preference",
            Topic::Truth => "Truth",
            Topic::Episode => "Episode",
            Topic::Health => "Health",
            Topic::Observed => "Observed",
        }
    }

    /// The topic's position in [`Topic::ALL`] (the index of its counters in `Health`).
    pub fn index(self) -> usize {
        self as usize
    }

    /// The topic at position `i` of [`Topic::ALL`], if any.
    pub fn from_index(i: usize) -> Option<Topic> {
        Self::ALL.get(i).copied()
    }

    /// All topic names, comma separated (for error messages).
    pub fn allowed() -> String {
        Self::ALL.map(|t| t.name()).join(", ")
    }
}
