//! A topic's iceoryx2 services: the pub/sub service with the run's settings and the
//! schema-hash check, its event service, and the periodic event service of readers that need
//! one message in a period.

use core::time::Duration;

use iceoryx2::node::Node;
use iceoryx2::prelude::*;
use iceoryx2::service::builder::publish_subscribe::{
    PublishSubscribeOpenError, PublishSubscribeOpenOrCreateError,
};
use mpl_schema::{schema_hash, Message, Topic};

use crate::error::RuntimeError;
use crate::settings::settings;

pub(crate) type PubSubFactory<T> =
    iceoryx2::service::port_factory::publish_subscribe::PortFactory<ipc::Service, T, ()>;

/// Attribute key under which every service carries the schema hash.
pub const SCHEMA_ATTRIBUTE: &str = "mpl.schema";

/// Opens (or creates) the pub/sub and event services of `topic` with the run's settings and
/// the schema-hash check.
pub(crate) fn open_topic<T: Message>(
    node: &Node<ipc::Service>,
    topic: Topic,
) -> Result<
    (
        PubSubFactory<T>,
        iceoryx2::service::port_factory::event::PortFactory<ipc::Service>,
    ),
    RuntimeError,
> {
    let s = settings(topic);
    let name_text = topic.service_name();
    let name: ServiceName = name_text
        .as_str()
        .try_into()
        .map_err(|e| RuntimeError::transport("name", topic.name(), e))?;
    let key = SCHEMA_ATTRIBUTE
        .try_into()
        .map_err(|e| RuntimeError::transport("attribute", topic.name(), e))?;
    let value = schema_hash()
        .try_into()
        .map_err(|e| RuntimeError::transport("attribute", topic.name(), e))?;
    let verifier = AttributeVerifier::new()
        .require(&key, &value)
        .map_err(|e| RuntimeError::transport("attribute", topic.name(), e))?;
    let mut tries = 0;
    let pubsub = loop {
        let result = node
            .service_builder(&name)
            .publish_subscribe::<T>()
            .max_publishers(s.max_publishers)
            .max_subscribers(s.max_subscribers)
            .max_nodes(s.max_nodes)
            .subscriber_max_buffer_size(s.max_buffer)
            .history_size(s.history)
            .enable_safe_overflow(s.safe_overflow)
            .open_or_create_with_attributes(&verifier);
        match result {
            Ok(f) => break f,
            Err(PublishSubscribeOpenOrCreateError::PublishSubscribeOpenError(
                PublishSubscribeOpenError::IncompatibleAttributes
                | PublishSubscribeOpenError::IncompatibleTypes,
            )) => return Err(schema_error(node, topic, &name)),
            // Another process of the run is creating or removing the service right now.
            Err(
                e @ (PublishSubscribeOpenOrCreateError::SystemInFlux
                | PublishSubscribeOpenOrCreateError::PublishSubscribeOpenError(
                    PublishSubscribeOpenError::IsMarkedForDestruction
                    | PublishSubscribeOpenError::HangsInCreation
                    | PublishSubscribeOpenError::DoesNotExist,
                )),
            ) => {
                tries += 1;
                if tries > 50 {
                    return Err(RuntimeError::transport("open", topic.name(), e));
                }
                std::thread::sleep(Duration::from_millis(20));
            }
            Err(e) => return Err(RuntimeError::transport("open", topic.name(), e)),
        }
    };
    let event = node
        .service_builder(&name)
        .event()
        .max_listeners(s.max_subscribers)
        .max_notifiers(s.max_publishers)
        .max_nodes(s.max_nodes)
        .open_or_create()
        .map_err(|e| RuntimeError::transport("open event", topic.name(), e))?;
    Ok((pubsub, event))
}

/// Opens (or creates) the event service of `topic` that is notified only on the ticks that
/// are multiples of `period` (and whenever a tick repeats or jumps): a reader that needs one
/// message in `period` listens to it instead of being woken by every message.
pub(crate) fn open_periodic_event(
    node: &Node<ipc::Service>,
    topic: Topic,
    period: u64,
) -> Result<iceoryx2::service::port_factory::event::PortFactory<ipc::Service>, RuntimeError> {
    let s = settings(topic);
    let name_text = format!("{}/every/{period}", topic.service_name());
    let name: ServiceName = name_text
        .as_str()
        .try_into()
        .map_err(|e| RuntimeError::transport("name", topic.name(), e))?;
    node.service_builder(&name)
        .event()
        .max_listeners(s.max_subscribers)
        .max_notifiers(s.max_publishers)
        .max_nodes(s.max_nodes)
        .open_or_create()
        .map_err(|e| RuntimeError::transport("open periodic event", topic.name(), e))
}

/// Drains a relayed topic's watcher: (a sample came from the node, one was due a periodic wake).
type Watch = dyn FnMut(&iceoryx2::identifiers::UniqueNodeId) -> (bool, bool);

/// A topic's services kept open with the run's settings and the schema attribute, without a
/// port: a process that only relays the topic (the hosts' tunnel) holds them, so that the
/// services it mirrors carry the attribute every other process of the run checks. It also
/// watches what the relay publishes and wakes this host's readers for it ([`Held::wake_for`]).
pub struct Held {
    /// The topic's pub/sub service and event service, by iceoryx2's hash.
    pub hashes: Vec<iceoryx2::service::service_hash::ServiceHash>,
    /// Drains the watcher: whether a sample came from the given node, and whether one of
    /// them was of a tick the periodic wake is due on.
    watch: Box<Watch>,
    notifier: iceoryx2::port::notifier::Notifier<ipc::Service>,
    /// The periodic wake's notifier, with its period.
    periodic: Option<iceoryx2::port::notifier::Notifier<ipc::Service>>,
    _events: Vec<iceoryx2::service::port_factory::event::PortFactory<ipc::Service>>,
}

impl Held {
    /// Opens (or creates) `topic`'s services and, with `period`, its periodic event service.
    pub(crate) fn open<T: Message + 'static>(
        node: &Node<ipc::Service>,
        topic: Topic,
        period: Option<u64>,
    ) -> Result<Self, RuntimeError> {
        let (pubsub, event) = open_topic::<T>(node, topic)?;
        let mut hashes = vec![*pubsub.service_hash(), *event.service_hash()];
        let subscriber = pubsub
            .subscriber_builder()
            .buffer_size(settings(topic).max_buffer)
            .create()
            .map_err(|e| RuntimeError::transport("watch", topic.name(), e))?;
        let notifier = event
            .notifier_builder()
            .create()
            .map_err(|e| RuntimeError::transport("create notifier", topic.name(), e))?;
        let mut events = vec![event];
        let mut periodic = None;
        if let Some(p) = period {
            let e = open_periodic_event(node, topic, p.max(1))?;
            hashes.push(*e.service_hash());
            periodic = Some(
                e.notifier_builder()
                    .create()
                    .map_err(|e| RuntimeError::transport("create notifier", topic.name(), e))?,
            );
            events.push(e);
        }
        let every = period.unwrap_or(0).max(1);
        let watch = Box::new(move |from: &iceoryx2::identifiers::UniqueNodeId| {
            let (mut any, mut due) = (false, false);
            while let Ok(Some(s)) = subscriber.receive() {
                if s.header().node_id() == *from {
                    any = true;
                    due |= s.payload().header().tick.is_multiple_of(every);
                }
            }
            (any, due)
        });
        Ok(Self {
            hashes,
            watch,
            notifier,
            periodic,
            _events: events,
        })
    }

    /// Notifies the topic's readers on this host when a sample published by node `relay`
    /// (the tunnel's link) arrived since the last call: the link relays a sample and its
    /// notification separately, and a notification that overtakes its sample would leave a
    /// reader asleep beside it until its wait's next slice. True when it notified.
    pub fn wake_for(
        &mut self,
        relay: &iceoryx2::identifiers::UniqueNodeId,
    ) -> Result<bool, RuntimeError> {
        let (any, due) = (self.watch)(relay);
        let notify = |n: &iceoryx2::port::notifier::Notifier<ipc::Service>| {
            n.notify()
                .map(|_| ())
                .map_err(|e| RuntimeError::transport("notify", "relayed topic", e))
        };
        if due {
            if let Some(p) = &self.periodic {
                notify(p)?;
            }
        }
        if any {
            notify(&self.notifier)?;
        }
        Ok(any)
    }
}

/// Builds the error for a topic whose existing service does not match this build.
fn schema_error(node: &Node<ipc::Service>, topic: Topic, name: &ServiceName) -> RuntimeError {
    let theirs = ipc::Service::details(name, node.config(), MessagingPattern::PublishSubscribe)
        .ok()
        .flatten()
        .and_then(|d| {
            let key = SCHEMA_ATTRIBUTE.try_into().ok()?;
            d.static_details
                .attributes()
                .key_value(&key, 0)
                .map(|v| v.to_string())
        })
        .unwrap_or_else(|| "<none: not an mpl process>".to_string());
    RuntimeError::SchemaMismatch {
        topic: topic.name().to_string(),
        ours: schema_hash().to_string(),
        theirs,
    }
}
