//! Two hosts on one machine, for the tests and `mpl bench hosts`: two network namespaces
//! joined by a veth pair (made with `ip netns` and `ip link`, as root; removed on drop), or,
//! where namespaces are not allowed, two loopback ports. Each "host" runs its own iceoryx2
//! system either way (its own run id); the namespaces add a real network link between them.

use std::process::{Command, Stdio};

/// Two hosts of one machine.
pub struct Lab {
    /// The namespaces of host 0 and host 1 (None: both on the loopback).
    pub ns: Option<[String; 2]>,
    /// The veth ends, one in each namespace.
    pub veth: [String; 2],
    /// Where each host's tunnel listens.
    pub endpoints: [String; 2],
}

fn quiet(cmd: &mut Command) -> bool {
    cmd.stdout(Stdio::null())
        .stderr(Stdio::null())
        .status()
        .is_ok_and(|s| s.success())
}

fn free_port() -> u16 {
    std::net::TcpListener::bind("127.0.0.1:0")
        .and_then(|l| l.local_addr())
        .map_or(0, |a| a.port())
}

impl Lab {
    /// Makes the namespaces (named after `tag` and this process) or falls back to loopback.
    pub fn new(tag: &str) -> Self {
        let id = std::process::id();
        let ns = [format!("{tag}r{id}"), format!("{tag}g{id}")];
        let veth = [format!("vr{id}"), format!("vg{id}")];
        let (a, b) = (200 + (id % 50), (id / 50) % 250);
        let addr = [format!("10.{a}.{b}.1"), format!("10.{a}.{b}.2")];
        let ip = |args: &[&str]| quiet(Command::new("ip").args(args));
        let made = ip(&["netns", "add", &ns[0]])
            && ip(&["netns", "add", &ns[1]])
            && ip(&[
                "link", "add", &veth[0], "type", "veth", "peer", "name", &veth[1],
            ])
            && (0..2).all(|i| {
                let cidr = format!("{}/30", addr[i]);
                ip(&["link", "set", &veth[i], "netns", &ns[i]])
                    && ip(&["-n", &ns[i], "addr", "add", &cidr, "dev", &veth[i]])
                    && ip(&["-n", &ns[i], "link", "set", &veth[i], "up"])
                    && ip(&["-n", &ns[i], "link", "set", "lo", "up"])
            });
        if made {
            return Self {
                ns: Some(ns),
                veth,
                endpoints: addr.map(|a| format!("tcp/{a}:7447")),
            };
        }
        for n in &ns {
            ip(&["netns", "del", n]);
        }
        Self {
            ns: None,
            veth,
            endpoints: [0, 1].map(|_| format!("tcp/127.0.0.1:{}", free_port())),
        }
    }

    /// What joins the hosts, in words.
    pub fn kind(&self) -> String {
        match &self.ns {
            Some([a, b]) => format!("two network namespaces ({a}, {b}) joined by a veth pair"),
            None => "two loopback ports (network namespaces are not allowed here)".into(),
        }
    }

    /// `program` run on host `i` (in its namespace).
    pub fn command(&self, i: usize, program: &std::path::Path) -> Command {
        match &self.ns {
            Some(ns) => {
                let mut c = Command::new("ip");
                c.args(["netns", "exec", &ns[i]]).arg(program);
                c
            }
            None => Command::new(program),
        }
    }

    /// `tc qdisc add dev VETH root netem ARGS` on both ends; false without namespaces or
    /// where the kernel has no netem.
    pub fn netem(&self, args: &[&str]) -> bool {
        let Some(ns) = &self.ns else { return false };
        (0..2).all(|i| {
            let mut c = Command::new("ip");
            c.args([
                "netns",
                "exec",
                &ns[i],
                "tc",
                "qdisc",
                "add",
                "dev",
                &self.veth[i],
            ]);
            quiet(c.args(["root", "netem"]).args(args))
        })
    }

    /// `text` (a launch file) with `[hosts.robot]` on host 0 and `[hosts.ground]` on host 1,
    /// and each `(service, host)` of `placement` given its `host`. Every placed service
    /// must have its own `[services.NAME]` line in `text`.
    pub fn place(&self, text: &str, placement: &[(&str, &str)]) -> String {
        let mut text = text.to_string();
        for (svc, host) in placement {
            let head = format!("[services.{svc}]\n");
            text = text.replace(&head, &format!("{head}host = \"{host}\"\n"));
        }
        text.push_str(&format!(
            "\n[hosts.robot]\nlisten = [\"{}\"]\n\n[hosts.ground]\nlisten = [\"{}\"]\n",
            self.endpoints[0], self.endpoints[1]
        ));
        text
    }

    /// Cuts the link between the hosts (namespaces only).
    pub fn cut(&self) -> bool {
        let Some(ns) = &self.ns else { return false };
        quiet(Command::new("ip").args(["-n", &ns[0], "link", "set", &self.veth[0], "down"]))
    }
}

impl Drop for Lab {
    fn drop(&mut self) {
        if let Some(ns) = &self.ns {
            for n in ns {
                quiet(Command::new("ip").args(["netns", "del", n]));
            }
        }
    }
}
