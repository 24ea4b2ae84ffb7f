//! `[hosts.NAME]` and `services.X.host`: the machines one launch file spreads its services
//! over (docs/hosts.md). Each host lists the zenoh endpoints it listens on; the others connect
//! there. The host of physics owns the run.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use serde::Deserialize;
use toml::Spanned;

use super::{ConfigError, LaunchFile, Loaded};

/// `[hosts.NAME]`: one machine of the deployment.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct HostSection {
    /// zenoh endpoints this host listens on, `tcp/ADDRESS:PORT` or `tls/ADDRESS:PORT`.
    pub listen: Spanned<Vec<String>>,
    /// `[hosts.NAME.tls]`: the files of mutual TLS (needed by `tls/` endpoints).
    #[serde(default)]
    pub tls: Option<TlsSection>,
}

/// `[hosts.NAME.tls]`: PEM files, relative to the launch file's folder.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TlsSection {
    /// The lab's certificate authority: peers must present a certificate it signed.
    pub root_ca: Spanned<PathBuf>,
    /// This host's certificate.
    pub cert: Spanned<PathBuf>,
    /// This host's private key.
    pub key: Spanned<PathBuf>,
}

/// Protocols an endpoint may use.
const PROTOCOLS: [&str; 2] = ["tcp", "tls"];

/// Checks `[hosts]` and every `services.X.host` against it.
pub(super) fn validate(path: &Path, text: &str, f: &LaunchFile) -> Result<(), ConfigError> {
    let err = |span: std::ops::Range<usize>, field: &str, msg: String| {
        ConfigError::at(path, text, span, field, msg)
    };
    let names = || {
        f.hosts
            .keys()
            .map(|k| k.get_ref().as_str())
            .collect::<Vec<_>>()
            .join(", ")
    };
    for (name, host) in &f.hosts {
        let n = name.get_ref();
        let valid = !n.is_empty()
            && n.len() <= 32
            && n.bytes()
                .all(|b| b.is_ascii_lowercase() || b.is_ascii_digit() || b == b'_' || b == b'-');
        if !valid {
            return Err(err(
                name.span(),
                "hosts",
                format!("'{n}' is not a host name; allowed: 1 to 32 of a-z, 0-9, '_' and '-'"),
            ));
        }
        let field = format!("hosts.{n}.listen");
        let listen = host.listen.get_ref();
        if listen.is_empty() || listen.len() > 8 {
            return Err(err(
                host.listen.span(),
                &field,
                format!(
                    "{} endpoints; allowed 1 to 8, e.g. [\"tcp/10.0.0.2:7447\"]",
                    listen.len()
                ),
            ));
        }
        for e in listen {
            let Some((proto, address)) = e.split_once('/') else {
                return Err(err(
                    host.listen.span(),
                    &field,
                    format!(
                        "'{e}' is not an endpoint; allowed: tcp/ADDRESS:PORT or tls/ADDRESS:PORT"
                    ),
                ));
            };
            if !PROTOCOLS.contains(&proto) {
                return Err(err(
                    host.listen.span(),
                    &field,
                    format!("'{e}': protocol '{proto}' is not allowed; allowed: tcp, tls"),
                ));
            }
            if address.parse::<std::net::SocketAddr>().is_err() {
                return Err(err(
                    host.listen.span(),
                    &field,
                    format!(
                        "'{e}': '{address}' is not ADDRESS:PORT (an IP address and a port, e.g. \
                         10.0.0.2:7447 or [fd00::2]:7447): the tunnel binds exactly there"
                    ),
                ));
            }
            if proto == "tls" && host.tls.is_none() {
                return Err(err(
                    host.listen.span(),
                    &field,
                    format!("'{e}' uses TLS but [hosts.{n}.tls] is missing (root_ca, cert, key)"),
                ));
            }
        }
    }
    for (svc, section) in &f.services {
        let Some(h) = &section.host else { continue };
        if !f.hosts.keys().any(|k| k.get_ref() == h.get_ref()) {
            let allowed = match f.hosts.is_empty() {
                true => "none: declare it with [hosts.NAME] listen = [\"tcp/ADDRESS:PORT\"]".into(),
                false => names(),
            };
            return Err(err(
                h.span(),
                &format!("services.{}.host", svc.get_ref()),
                format!("unknown host '{}'; declared: {allowed}", h.get_ref()),
            ));
        }
    }
    if f.hosts.is_empty() {
        return Ok(());
    }
    let physics = f
        .services
        .iter()
        .find(|(k, _)| k.get_ref() == "physics")
        .and_then(|(_, s)| s.host.as_ref());
    if physics.is_none() {
        return Err(err(
            0..0,
            "services.physics.host",
            format!(
                "with [hosts], physics names its host (the one that owns the run's end and \
                 summary.json); declared: {}",
                names()
            ),
        ));
    }
    for name in f.hosts.keys() {
        let runs_one = f
            .services
            .iter()
            .any(|(k, s)| f.enabled(k.get_ref()) && host_of(f, s) == name.get_ref());
        if !runs_one {
            return Err(err(
                name.span(),
                &format!("hosts.{}", name.get_ref()),
                "no service runs on this host: give one `host` here, or remove the host".into(),
            ));
        }
    }
    if f.replay.is_some() {
        return Err(err(
            0..0,
            "replay",
            "a replay runs on one host: remove [hosts] (mpl replay does so itself)".into(),
        ));
    }
    Ok(())
}

/// The host of service `name`: its own `host`, else physics'.
fn host_of<'a>(f: &'a LaunchFile, s: &'a super::ServiceSection) -> &'a str {
    let physics = || {
        f.services
            .iter()
            .find(|(k, _)| k.get_ref() == "physics")
            .and_then(|(_, s)| s.host.as_ref())
            .map_or("", |h| h.get_ref().as_str())
    };
    match &s.host {
        Some(h) => h.get_ref(),
        None => physics(),
    }
}

impl Loaded {
    /// The declared hosts, by name (empty: one host).
    pub fn hosts(&self) -> &BTreeMap<Spanned<String>, HostSection> {
        &self.file.hosts
    }

    /// The host of service `name` (None: the launch file declares no hosts).
    pub fn host_of(&self, name: &str) -> Option<&str> {
        if self.file.hosts.is_empty() {
            return None;
        }
        let section = self
            .file
            .services
            .iter()
            .find(|(k, _)| k.get_ref() == name)?
            .1;
        Some(host_of(&self.file, section))
    }

    /// The host that owns the run (physics'), when hosts are declared.
    pub fn owner_host(&self) -> Option<&str> {
        self.host_of("physics")
    }

    /// The host named `name`, with `path`s resolved against the launch file's folder.
    pub fn host(&self, name: &str) -> Option<(Vec<String>, Option<[PathBuf; 3]>)> {
        let (_, h) = self.file.hosts.iter().find(|(k, _)| k.get_ref() == name)?;
        let tls = h
            .tls
            .as_ref()
            .map(|t| [&t.root_ca, &t.cert, &t.key].map(|p| self.base_dir.join(p.get_ref())));
        Some((h.listen.get_ref().clone(), tls))
    }
}
