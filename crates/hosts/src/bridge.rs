//! The tunnel itself: iceoryx2's [`Link`] over the zenoh carrier, restricted to the run's
//! services, driven by a wait set that wakes on the peers' data (the tunnel's reactive
//! listener) and on this host's publications (a listener on each relayed topic's event
//! service), and on an interval for discovery.

use core::time::Duration;
use std::ops::ControlFlow;
use std::time::Instant;

use iceoryx2::node::Node;
use iceoryx2::port::listener::Listener;
use iceoryx2::prelude::*;
use iceoryx2_integrations_zenoh_link_carrier::ZenohCarrier;
use iceoryx2_link::Link;
use iceoryx2_link_tunnel::Tunnel;

use crate::error::HostsError;

/// The link type: iceoryx2's tunnel over zenoh.
pub type ZenohLink = Link<ipc::Service, Tunnel<ZenohCarrier>>;

/// How often the tunnel looks for services that appeared or went.
pub const DISCOVERY: Duration = Duration::from_millis(50);

/// True for the services a run's tunnel relays: the run's topics (`mpl/...`) and the hosts'
/// own (`mpl-hosts/...`).
pub fn relayed(name: &str) -> bool {
    name.starts_with("mpl/") || name.starts_with("mpl-hosts/")
}

/// The tunnel of one host.
pub struct Bridge {
    link: ZenohLink,
    wake: Listener<iceoryx2_link_backend::WakeService>,
    local: Vec<Listener<ipc::Service>>,
    /// How often it looks for services that appeared or went ([`DISCOVERY`] until `each` of
    /// [`Bridge::run`] sets another).
    period: Duration,
    /// What discovery cost so far.
    pub stats: DiscoveryStats,
}

/// What the tunnel's discovery cycles cost: while one runs nothing is relayed.
#[derive(Debug, Clone, Copy, Default)]
pub struct DiscoveryStats {
    /// Cycles run.
    pub discoveries: u64,
    /// Their total time, ns.
    pub discovery_ns_sum: u64,
    /// The longest, ns.
    pub discovery_ns_max: u64,
}

impl Bridge {
    /// Opens the zenoh session of `zenoh` (binding its endpoints), and a link on `node` that
    /// relays the run's services; `wake_on` names the local event services whose
    /// notifications wake it.
    pub fn open(
        node: Node<ipc::Service>,
        iceoryx: &iceoryx2::config::Config,
        zenoh: zenoh::Config,
        wake_on: &[String],
    ) -> Result<Self, HostsError> {
        use zenoh::Wait;
        let session = zenoh::open(zenoh)
            .wait()
            .map_err(|e| HostsError::Start(format!("zenoh session: {e}")))?;
        let carrier = ZenohCarrier::open(session)
            .map_err(|e| HostsError::Start(format!("zenoh carrier: {e:?}")))?;
        let mut local = Vec::new();
        for name in wake_on {
            let service_name: ServiceName = name
                .as_str()
                .try_into()
                .map_err(|e| HostsError::transport("event name", e))?;
            let event = node
                .service_builder(&service_name)
                .event()
                .open()
                .map_err(|e| HostsError::transport("open a topic's event service", e))?;
            local.push(
                event
                    .listener_builder()
                    .create()
                    .map_err(|e| HostsError::transport("listen to a topic", e))?,
            );
        }
        let mut link = Link::new(node, Tunnel::new(carrier, iceoryx))
            .with_filter(|name: &ServiceName| relayed(name.as_str()));
        let wake = link
            .listener()
            .map_err(|e| HostsError::transport("the tunnel's wake listener", e))?;
        Ok(Self {
            link,
            wake,
            local,
            period: DISCOVERY,
            stats: DiscoveryStats::default(),
        })
    }

    /// Relays until `each` breaks: waits for work (at most `slice`), moves what is pending,
    /// looks for new services every discovery period, then calls `each` with the link and
    /// that period. A discovery cycle holds every relay while it runs, so once every relayed
    /// service is bridged `each` may lengthen the period: a run's services stay (a restarted
    /// process opens ports on the same services).
    pub fn run<B>(
        &mut self,
        slice: Duration,
        mut each: impl FnMut(&mut ZenohLink, &mut Duration) -> ControlFlow<B>,
    ) -> Result<B, HostsError> {
        let Self {
            link,
            wake,
            local,
            period,
            stats,
        } = self;
        let waitset = WaitSetBuilder::new()
            .signal_handling_mode(SignalHandlingMode::Disabled)
            .create::<ipc::Service>()
            .map_err(|e| HostsError::transport("the tunnel's wait set", e))?;
        let _wake = waitset
            .attach_notification(&*wake)
            .map_err(|e| HostsError::transport("attach the tunnel's listener", e))?;
        let mut guards = Vec::new();
        for l in local.iter() {
            guards.push(
                waitset
                    .attach_notification(l)
                    .map_err(|e| HostsError::transport("attach a topic's listener", e))?,
            );
        }
        let mut discovered = Instant::now() - DISCOVERY;
        loop {
            if discovered.elapsed() >= *period {
                // A failed cycle leaves the link usable; iceoryx2 logs what failed.
                let t = Instant::now();
                let _ = link.discover();
                stats.discoveries += 1;
                stats.discovery_ns_max = stats.discovery_ns_max.max(t.elapsed().as_nanos() as u64);
                stats.discovery_ns_sum += t.elapsed().as_nanos() as u64;
                discovered = Instant::now();
            }
            let _ = link.propagate();
            if let ControlFlow::Break(b) = each(link, period) {
                return Ok(b);
            }
            let _ = waitset.wait_and_process_once_with_timeout(
                |_| CallbackProgression::Continue,
                slice.min(*period),
            );
            let _ = wake.try_wait(|_| {});
            for l in local.iter() {
                let _ = l.try_wait(|_| {});
            }
        }
    }
}
