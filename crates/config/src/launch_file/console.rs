//! `[console]`: the supervisor's web console (`[services.console]`), where a person gives the
//! instructions.

use std::net::IpAddr;
use std::path::Path;

use serde::de::Error as _;
use serde::{Deserialize, Deserializer};
use toml::Spanned;

use super::ConfigError;

/// `[console]`.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ConsoleSection {
    /// The address the page is served on: `127.0.0.1` (this machine only, the default) or
    /// another address of this host (`0.0.0.0`: every interface) for a remote supervisor.
    #[serde(default = "default_bind", deserialize_with = "bind")]
    pub bind: IpAddr,
    /// The port.
    #[serde(default = "default_port", deserialize_with = "port")]
    pub port: u16,
    /// The token every request must carry (none: a fresh one per run, printed with the URL).
    #[serde(default)]
    pub token: Option<Spanned<String>>,
    /// Most frames a second streamed to a page.
    #[serde(default = "default_rate")]
    pub max_rate_hz: Spanned<f64>,
}

impl Default for ConsoleSection {
    fn default() -> Self {
        Self {
            bind: default_bind(),
            port: default_port(),
            token: None,
            max_rate_hz: default_rate(),
        }
    }
}

fn default_bind() -> IpAddr {
    IpAddr::from([127, 0, 0, 1])
}
fn default_port() -> u16 {
    8640
}
fn default_rate() -> Spanned<f64> {
    Spanned::new(0..0, 20.0)
}

fn bind<'de, D: Deserializer<'de>>(d: D) -> Result<IpAddr, D::Error> {
    let text = String::deserialize(d)?;
    text.parse().map_err(|_| {
        D::Error::custom(format!(
            "console.bind = {text:?} is not an IP address; allowed: \"127.0.0.1\" (this machine), \
             an address of this host, or \"0.0.0.0\" (every interface)"
        ))
    })
}

fn port<'de, D: Deserializer<'de>>(d: D) -> Result<u16, D::Error> {
    match toml::Value::deserialize(d)? {
        toml::Value::Integer(n) if (1..=65535).contains(&n) => Ok(n as u16),
        other => Err(D::Error::custom(format!(
            "console.port = {other} is not allowed: use a port number 1..=65535"
        ))),
    }
}

impl ConsoleSection {
    /// Checks the token and the rate.
    pub(crate) fn validate(&self, path: &Path, text: &str) -> Result<(), ConfigError> {
        if let Some(t) = &self.token {
            let ok = (16..=128).contains(&t.get_ref().len())
                && t.get_ref()
                    .chars()
                    .all(|c| c.is_ascii_alphanumeric() || c == '-' || c == '_');
            if !ok {
                return Err(ConfigError::at(
                    path,
                    text,
                    t.span(),
                    "console.token",
                    "use 16 to 128 letters, digits, '-' or '_' (or leave it out: a fresh token \
                     per run)"
                        .into(),
                ));
            }
        }
        let r = *self.max_rate_hz.get_ref();
        if !(r.is_finite() && (1.0..=60.0).contains(&r)) {
            return Err(ConfigError::at(
                path,
                text,
                self.max_rate_hz.span(),
                "console.max_rate_hz",
                format!("{r} is out of range; allowed 1..=60"),
            ));
        }
        Ok(())
    }

    /// The page's URL with `token` (an unspecified bind address is shown as this host's
    /// loopback; from another machine use this host's name).
    pub fn url(&self, token: &str) -> String {
        let host = match self.bind {
            a if a.is_unspecified() => "127.0.0.1".to_string(),
            IpAddr::V6(a) => format!("[{a}]"),
            a => a.to_string(),
        };
        format!("http://{host}:{}/?token={token}", self.port)
    }
}
