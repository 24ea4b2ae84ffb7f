//! Which hosts a run has, where each listens, and the zenoh configuration of one of them.

use std::path::PathBuf;

use crate::error::HostsError;

/// zenoh TLS with mutual authentication: every host presents a certificate signed by the
/// lab's authority and accepts only peers that do.
#[derive(Debug, Clone, PartialEq)]
pub struct Tls {
    /// The authority's certificate (PEM).
    pub root_ca: PathBuf,
    /// This host's certificate (PEM).
    pub cert: PathBuf,
    /// This host's private key (PEM).
    pub key: PathBuf,
}

/// One host of the run.
#[derive(Debug, Clone, PartialEq)]
pub struct HostPlan {
    /// Its name (`[hosts.NAME]`).
    pub name: String,
    /// The zenoh endpoints it listens on (`tcp/10.0.0.1:7447`, `tls/...`).
    pub listen: Vec<String>,
    /// Its TLS files (for `tls/` endpoints).
    pub tls: Option<Tls>,
}

/// The hosts of one run, seen from one of them.
#[derive(Debug, Clone, PartialEq)]
pub struct Plan {
    /// This host.
    pub host: String,
    /// The host that runs physics: it owns the run's end and `summary.json`.
    pub owner: String,
    /// Every host, this one included.
    pub hosts: Vec<HostPlan>,
    /// FNV-1a of the launch file's text as used: every host must run the same.
    pub launch_hash: u64,
}

impl Plan {
    /// This host's entry.
    pub fn this(&self) -> Option<&HostPlan> {
        self.hosts.iter().find(|h| h.name == self.host)
    }

    /// The other hosts' names.
    pub fn others(&self) -> Vec<String> {
        self.hosts
            .iter()
            .filter(|h| h.name != self.host)
            .map(|h| h.name.clone())
            .collect()
    }

    /// True when this host owns the run.
    pub fn owns(&self) -> bool {
        self.host == self.owner
    }

    /// The zenoh configuration of this host: a peer that listens on its own endpoints and
    /// connects to every other host's, with multicast scouting off (it talks to the hosts the
    /// launch file names, and gossips only with them), retrying a lost connection
    /// within a second.
    pub fn zenoh_config(&self) -> Result<zenoh::Config, HostsError> {
        let me = self
            .this()
            .ok_or_else(|| HostsError::Start(format!("no host '{}' in the plan", self.host)))?;
        let connect: Vec<&String> = self
            .hosts
            .iter()
            .filter(|h| h.name != self.host)
            .flat_map(|h| h.listen.iter())
            .collect();
        let mut settings: Vec<(&str, String)> = vec![
            ("mode", json("peer")),
            ("scouting/multicast/enabled", "false".into()),
            ("listen/endpoints", json(&me.listen)),
            ("listen/exit_on_failure", "true".into()),
            ("connect/endpoints", json(&connect)),
            // Do not wait for a host that is not up yet: it connects to us when it starts,
            // and zenoh keeps retrying ours.
            ("connect/timeout_ms", "0".into()),
            ("connect/exit_on_failure", "false".into()),
            (
                "connect/retry",
                "{ period_init_ms: 100, period_max_ms: 1000, period_increase_factor: 2 }".into(),
            ),
        ];
        if let Some(tls) = &me.tls {
            let path = |p: &PathBuf| json(&p.display().to_string());
            settings.extend([
                ("transport/link/tls/root_ca_certificate", path(&tls.root_ca)),
                ("transport/link/tls/listen_certificate", path(&tls.cert)),
                ("transport/link/tls/listen_private_key", path(&tls.key)),
                ("transport/link/tls/connect_certificate", path(&tls.cert)),
                ("transport/link/tls/connect_private_key", path(&tls.key)),
                ("transport/link/tls/enable_mtls", "true".into()),
                // Hosts are named by address in a lab; the authority vouches for them.
                ("transport/link/tls/verify_name_on_connect", "false".into()),
            ]);
        }
        let mut config = zenoh::Config::default();
        for (key, value) in settings {
            config
                .insert_json5(key, &value)
                .map_err(|e| HostsError::Config {
                    key: key.into(),
                    value: value.clone(),
                    detail: e.to_string(),
                })?;
        }
        Ok(config)
    }
}

/// JSON text of a plain value, for zenoh's `insert_json5`.
fn json<T: serde::Serialize + ?Sized>(v: &T) -> String {
    serde_json::to_string(v).unwrap_or_default()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn plan() -> Plan {
        let host = |n: &str, port: u16| HostPlan {
            name: n.into(),
            listen: vec![format!("tcp/127.0.0.1:{port}")],
            tls: None,
        };
        Plan {
            host: "ground".into(),
            owner: "robot".into(),
            hosts: vec![host("robot", 7447), host("ground", 7448)],
            launch_hash: 1,
        }
    }

    #[test]
    fn a_host_listens_on_its_own_endpoints_and_connects_to_the_others() {
        let p = plan();
        assert_eq!(p.others(), vec!["robot".to_string()]);
        assert!(!p.owns());
        let c = p.zenoh_config().unwrap();
        let text = format!("{c}");
        assert!(text.contains("tcp/127.0.0.1:7448"), "{text}");
        assert!(text.contains("tcp/127.0.0.1:7447"), "{text}");
    }

    #[test]
    fn an_unknown_host_is_an_error() {
        let mut p = plan();
        p.host = "nowhere".into();
        assert!(p.zenoh_config().is_err());
    }
}
