//! The services a host's tunnel relays, held open by the tunnel process: every topic of the
//! run (with the run's settings and schema attribute, so that a service the tunnel mirrors
//! is one every process of the host may open) and the hosts' own two services.

use iceoryx2::node::Node;
use iceoryx2::port::publisher::Publisher;
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::prelude::*;
use iceoryx2::service::port_factory::publish_subscribe::PortFactory;
use iceoryx2::service::port_factory::PortFactory as _;
use iceoryx2::service::service_hash::ServiceHash;
use mpl_runtime::topic::Held;
use mpl_runtime::{Runtime, RuntimeError};
use mpl_schema::*;

use crate::error::HostsError;
use crate::note::{FileChunk, Note, FILE_SERVICE, NOTE_SERVICE};

/// Holds every topic's services; `state_period` also holds the state's periodic wake (the
/// planner's). Returns the holds and the event service names (the tunnel wakes on them).
pub fn hold_all(rt: &Runtime, state_period: u64) -> Result<(Vec<Held>, Vec<String>), RuntimeError> {
    let mut held = Vec::new();
    for t in Topic::ALL {
        let period = (t == Topic::State).then_some(state_period);
        held.push(match t {
            Topic::Scene => rt.hold_topic::<Scene>(t, period),
            Topic::State => rt.hold_topic::<State>(t, period),
            Topic::Plan => rt.hold_topic::<Plan>(t, period),
            Topic::Command => rt.hold_topic::<Command>(t, period),
            Topic::Instruction => rt.hold_topic::<Instruction>(t, period),
            Topic::Preference => rt.hold_topic::<Preference>(t, period),
            Topic::Truth => rt.hold_topic::<Truth>(t, period),
            Topic::Episode => rt.hold_topic::<Episode>(t, period),
            Topic::Health => rt.hold_topic::<Health>(t, period),
            Topic::Observed => rt.hold_topic::<Observed>(t, period),
        }?);
    }
    let events = Topic::ALL.iter().map(|t| t.service_name()).collect();
    Ok((held, events))
}

/// Samples a hosts' service keeps for each subscriber (a host's files are handed over in
/// chunks faster than one subscriber takes them).
const BUFFER: usize = 256;

/// One of the hosts' services: its factory, kept open.
pub struct HostService<T: ZeroCopySend + core::fmt::Debug + 'static> {
    factory: PortFactory<ipc::Service, T, ()>,
}

impl<T: ZeroCopySend + core::fmt::Debug + 'static> HostService<T> {
    fn open(node: &Node<ipc::Service>, name: &str) -> Result<Self, HostsError> {
        let service_name: ServiceName = name
            .try_into()
            .map_err(|e| HostsError::transport("host service name", e))?;
        let factory = node
            .service_builder(&service_name)
            .publish_subscribe::<T>()
            .max_publishers(8)
            .max_subscribers(8)
            .max_nodes(32)
            .subscriber_max_buffer_size(BUFFER)
            .history_size(0)
            .enable_safe_overflow(true)
            .open_or_create()
            .map_err(|e| HostsError::transport("open a host service", e))?;
        Ok(Self { factory })
    }

    /// Its hash (to check that the tunnel bridges it).
    pub fn hash(&self) -> ServiceHash {
        *self.factory.service_hash()
    }

    /// A publisher.
    pub fn publisher(&self) -> Result<Publisher<ipc::Service, T, ()>, HostsError> {
        self.factory
            .publisher_builder()
            .create()
            .map_err(|e| HostsError::transport("publish on a host service", e))
    }

    /// A subscriber with the deepest buffer.
    pub fn subscriber(&self) -> Result<Subscriber<ipc::Service, T, ()>, HostsError> {
        self.factory
            .subscriber_builder()
            .buffer_size(BUFFER)
            .create()
            .map_err(|e| HostsError::transport("subscribe to a host service", e))
    }
}

/// The tunnels' notes.
pub fn notes(node: &Node<ipc::Service>) -> Result<HostService<Note>, HostsError> {
    HostService::open(node, NOTE_SERVICE)
}

/// The files hosts hand over.
pub fn files(node: &Node<ipc::Service>) -> Result<HostService<FileChunk>, HostsError> {
    HostService::open(node, FILE_SERVICE)
}
