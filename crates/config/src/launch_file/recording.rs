//! `[recorder]`, `[logger]` and `[replay]`: the MCAP recorder, the rerun logger sidecar and
//! the replay of a recording in place of physics.

use serde::Deserialize;
use toml::Spanned;

/// `[recorder]`: the MCAP recorder, started when `[services.recorder]` is listed.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RecorderSection {
    /// `false` runs without the recorder even when `[services.recorder]` is listed.
    #[serde(default = "yes")]
    pub enabled: bool,
}

impl Default for RecorderSection {
    fn default() -> Self {
        Self { enabled: true }
    }
}

/// `[logger]`: the rerun sidecar, started when `[services.logger]` is listed.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LoggerSection {
    /// `false` runs without the logger (and without Python) even when it is listed.
    #[serde(default = "yes")]
    pub enabled: bool,
}

impl Default for LoggerSection {
    fn default() -> Self {
        Self { enabled: true }
    }
}

fn yes() -> bool {
    true
}

/// `[replay]` (written by `mpl replay`): physics is replaced by a replayer that publishes the
/// recorded topics of a recording tick by tick.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ReplaySection {
    /// The `.mcap` recording (relative to the launch file).
    pub file: Spanned<String>,
    /// Topics published from the recording (the services that produce them are not started).
    pub topics: Vec<Spanned<String>>,
    /// Pace: `speed` times the recorded tick rate; 0 = as fast as the pipeline takes it.
    #[serde(default)]
    pub speed: f64,
}

/// Moves the recorder and the logger to the front of the start order (unless they wait for
/// another service) so that they see every message from tick 0.
pub fn observers_first(order: &mut Vec<String>, file: &super::LaunchFile) {
    let free = |n: &str| {
        file.services
            .iter()
            .any(|(k, s)| k.get_ref() == n && s.depends_on.is_empty())
    };
    for name in ["logger", "recorder"] {
        if let Some(i) = order.iter().position(|n| n == name && free(n)) {
            let n = order.remove(i);
            order.insert(0, n);
        }
    }
}
