//! `[recorder]`, `[logger]` and `[replay]`: the MCAP recorder, the rerun logger sidecar and
//! the replay of a recording in place of physics.

use std::path::Path;

use serde::de::Error as _;
use serde::{Deserialize, Deserializer};
use toml::Spanned;

use super::ConfigError;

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
    /// `true` also serves the recording live: rerun's gRPC server and web viewer on
    /// 127.0.0.1 (the `.rrd` is still written).
    #[serde(default, deserialize_with = "serve_flag")]
    pub serve: bool,
    /// Port of the gRPC server (`serve`).
    #[serde(default = "default_grpc_port", deserialize_with = "grpc_port")]
    pub grpc_port: u16,
    /// Port of the web viewer's page (`serve`).
    #[serde(default = "default_web_port", deserialize_with = "web_port")]
    pub web_port: u16,
}

impl Default for LoggerSection {
    fn default() -> Self {
        Self {
            enabled: true,
            serve: false,
            grpc_port: default_grpc_port(),
            web_port: default_web_port(),
        }
    }
}

impl LoggerSection {
    /// The live view's URL (the web viewer's page, connected to the gRPC server).
    pub fn live_url(&self) -> String {
        format!(
            "http://{LIVE_ADDRESS}:{}/?url=rerun%2Bhttp%3A%2F%2F{LIVE_ADDRESS}%3A{}%2Fproxy",
            self.web_port, self.grpc_port
        )
    }

    /// The two ports differ (when serving).
    pub(crate) fn validate(&self, path: &Path) -> Result<(), ConfigError> {
        if self.serve && self.grpc_port == self.web_port {
            return Err(ConfigError::at(
                path,
                "",
                0..0,
                "logger.web_port",
                format!(
                    "{} is also logger.grpc_port: the web viewer and the gRPC server need two ports",
                    self.web_port
                ),
            ));
        }
        Ok(())
    }
}

/// The address the live view binds (`logger.serve`).
pub const LIVE_ADDRESS: &str = "127.0.0.1";

fn default_grpc_port() -> u16 {
    9876
}
fn default_web_port() -> u16 {
    9090
}

fn serve_flag<'de, D: Deserializer<'de>>(d: D) -> Result<bool, D::Error> {
    match toml::Value::deserialize(d)? {
        toml::Value::Boolean(b) => Ok(b),
        other => Err(D::Error::custom(format!(
            "logger.serve = {other} is not allowed: use true or false"
        ))),
    }
}

fn port<'de, D: Deserializer<'de>>(d: D, key: &str) -> Result<u16, D::Error> {
    match toml::Value::deserialize(d)? {
        toml::Value::Integer(n) if (1..=65535).contains(&n) => Ok(n as u16),
        other => Err(D::Error::custom(format!(
            "{key} = {other} is not allowed: use a port number 1..=65535"
        ))),
    }
}

fn grpc_port<'de, D: Deserializer<'de>>(d: D) -> Result<u16, D::Error> {
    port(d, "logger.grpc_port")
}

fn web_port<'de, D: Deserializer<'de>>(d: D) -> Result<u16, D::Error> {
    port(d, "logger.web_port")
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
