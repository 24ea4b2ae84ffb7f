//! The methods `mpl eval` compares: the paper's (maml, fomaml, reptile, pooled, pooled-tuned,
//! scratch) and issue 24's — meta-training tasks that follow the online protocol (`-online`),
//! Meta-SGD (`metasgd`, learned per-parameter step sizes) and the learner's per-situation
//! buffer (`-sit`).

use mpl_learner::online::BufferPolicy;
use mpl_learner::{Algo, TaskKind};

/// Every method name `mpl eval` knows.
pub const METHODS: [&str; 14] = [
    "maml",
    "fomaml",
    "reptile",
    "pooled",
    "pooled-tuned",
    "scratch",
    "maml-online",
    "metasgd",
    "metasgd-online",
    "maml-sit",
    "reptile-sit",
    "maml-online-sit",
    "metasgd-sit",
    "metasgd-online-sit",
];

/// What a method name means.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Method {
    /// The training algorithm.
    pub algo: Algo,
    /// The meta-training tasks.
    pub tasks: TaskKind,
    /// The learner's buffer policy online.
    pub buffer: BufferPolicy,
    /// α tuned on the validation users (`-tuned`).
    pub tuned: bool,
}

impl Method {
    /// The method of a name in [`METHODS`].
    pub fn parse(name: &str) -> Option<Self> {
        if !METHODS.contains(&name) {
            return None;
        }
        let (rest, buffer) = match name.strip_suffix("-sit") {
            Some(r) => (r, BufferPolicy::PerSituation),
            None => (name, BufferPolicy::Last),
        };
        let (rest, tuned) = match rest.strip_suffix("-tuned") {
            Some(r) => (r, true),
            None => (rest, false),
        };
        let (rest, tasks) = match rest.strip_suffix("-online") {
            Some(r) => (r, TaskKind::Online),
            None => (rest, TaskKind::Iid),
        };
        Some(Self {
            algo: Algo::from_name(rest)?,
            tasks,
            buffer,
            tuned,
        })
    }

    /// The model file's stem: the algorithm, and `-online` for online-protocol tasks (the
    /// tuned and the per-situation variants share their base method's weights).
    pub fn file_stem(&self) -> String {
        match self.tasks {
            TaskKind::Iid => self.algo.name().to_string(),
            TaskKind::Online => format!("{}-online", self.algo.name()),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_name_parses_and_the_paper_names_mean_what_they_did() {
        for n in METHODS {
            assert!(Method::parse(n).is_some(), "{n}");
        }
        let m = Method::parse("maml").unwrap();
        assert_eq!(
            (m.algo, m.tasks, m.buffer, m.tuned),
            (Algo::Maml, TaskKind::Iid, BufferPolicy::Last, false)
        );
        let m = Method::parse("metasgd-online-sit").unwrap();
        assert_eq!(
            (m.algo, m.tasks, m.buffer, m.file_stem().as_str()),
            (
                Algo::MetaSgd,
                TaskKind::Online,
                BufferPolicy::PerSituation,
                "metasgd-online"
            )
        );
        assert!(Method::parse("pooled-tuned").unwrap().tuned);
        assert_eq!(Method::parse("reptile-online"), None);
        assert_eq!(Method::parse("maml-sit-online"), None);
    }
}
