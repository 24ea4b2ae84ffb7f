//! The raw iceoryx2 baseline: the same ping/pong with the plain iceoryx2 API and no runtime.

use std::time::{Duration, Instant};

use anyhow::anyhow;
use iceoryx2::port::listener::Listener;
use iceoryx2::port::notifier::Notifier;
use iceoryx2::prelude::*;
use mpl_runtime::RunSpec;
use mpl_schema::Message;

use super::{stats, Stats, STOP};

type Pub<T> = iceoryx2::port::publisher::Publisher<ipc::Service, T, ()>;
type Sub<T> = iceoryx2::port::subscriber::Subscriber<ipc::Service, T, ()>;

struct Ends<T: Message> {
    _node: Node<ipc::Service>,
    publisher: Pub<T>,
    subscriber: Sub<T>,
    notifier: Notifier<ipc::Service>,
    listener: Listener<ipc::Service>,
    busy: bool,
}

fn open<T: Message>(run_id: &str, busy: bool, send: &str, recv: &str) -> anyhow::Result<Ends<T>> {
    // The same quality of service as the runtime's ports, so only the API layer differs.
    let qos = mpl_runtime::settings(super::PING);
    let config = RunSpec::new(run_id, mpl_runtime::Wakeup::Event)?.iceoryx_config()?;
    let node = NodeBuilder::new()
        .config(&config)
        .create::<ipc::Service>()
        .map_err(|e| anyhow!("{e:?}"))?;
    let svc = |name: &str| -> anyhow::Result<_> {
        let n: ServiceName = name.try_into().map_err(|e| anyhow!("{e:?}"))?;
        let ps = node
            .service_builder(&n)
            .publish_subscribe::<T>()
            .max_publishers(qos.max_publishers)
            .max_subscribers(qos.max_subscribers)
            .max_nodes(qos.max_nodes)
            .subscriber_max_buffer_size(qos.max_buffer)
            .history_size(qos.history)
            .enable_safe_overflow(qos.safe_overflow)
            .open_or_create()
            .map_err(|e| anyhow!("{e:?}"))?;
        let ev = node
            .service_builder(&n)
            .event()
            .open_or_create()
            .map_err(|e| anyhow!("{e:?}"))?;
        Ok((ps, ev))
    };
    let (ps_out, ev_out) = svc(send)?;
    let (ps_in, ev_in) = svc(recv)?;
    Ok(Ends {
        publisher: ps_out
            .publisher_builder()
            .create()
            .map_err(|e| anyhow!("{e:?}"))?,
        notifier: ev_out
            .notifier_builder()
            .create()
            .map_err(|e| anyhow!("{e:?}"))?,
        subscriber: ps_in
            .subscriber_builder()
            .buffer_size(qos.pipeline_buffer)
            .create()
            .map_err(|e| anyhow!("{e:?}"))?,
        listener: ev_in
            .listener_builder()
            .create()
            .map_err(|e| anyhow!("{e:?}"))?,
        _node: node,
        busy,
    })
}

impl<T: Message> Ends<T> {
    /// Sends `tick` (a copy of `from` if given). A ping is stamped with its publish time; an
    /// echo (`received_ns`: when its ping arrived) carries the ping's publish stamp in
    /// `origin_ns` and its arrival in `publish_ns`, so the pinger gets the one-way latency.
    fn send(&self, tick: u64, from: Option<&T>, received_ns: Option<u64>) -> anyhow::Result<()> {
        let s = self.publisher.loan_uninit().map_err(|e| anyhow!("{e:?}"))?;
        // SAFETY: as in the runtime publisher: the chunk is initialised shared memory and any
        // bytes are a valid `T`.
        let mut s = unsafe { s.assume_init() };
        if let Some(m) = from {
            *s.payload_mut() = *m;
        }
        let h = s.payload_mut().header_mut();
        h.tick = tick;
        h.source = mpl_schema::SourceId::Tool as u32;
        match received_ns {
            Some(at) => {
                h.origin_ns = h.publish_ns;
                h.publish_ns = at;
            }
            None => h.publish_ns = mpl_runtime::monotonic_ns(),
        }
        s.send().map_err(|e| anyhow!("{e:?}"))?;
        if !self.busy {
            self.notifier.notify().map_err(|e| anyhow!("{e:?}"))?;
        }
        Ok(())
    }

    fn recv(
        &self,
        limit: Duration,
    ) -> anyhow::Result<Option<iceoryx2::sample::Sample<ipc::Service, T, ()>>> {
        let t0 = Instant::now();
        loop {
            if let Some(s) = self.subscriber.receive().map_err(|e| anyhow!("{e:?}"))? {
                return Ok(Some(s));
            }
            if t0.elapsed() > limit {
                return Ok(None);
            }
            if self.busy {
                core::hint::spin_loop();
            } else {
                self.listener
                    .timed_wait(|_| {}, Duration::from_millis(10))
                    .map_err(|e| anyhow!("{e:?}"))?;
            }
        }
    }
}

/// Ping side of the raw baseline: round-trip and one-way (ping published to ping received)
/// times; `pause` is slept after every round trip (zero: back to back).
pub fn ping<T: Message>(
    case: &str,
    size: usize,
    run_id: &str,
    iters: u64,
    pause: Duration,
) -> anyhow::Result<(Stats, Stats)> {
    let busy = case.ends_with("busy");
    let result = (|| {
        let ends = open::<T>(run_id, busy, "bench/ping", "bench/pong")?;
        let mut peer = super::spawn_peer(case, size, run_id)?;
        let mut k = 0;
        loop {
            ends.send(k, None, None)?;
            // Drain stale answers until the one for k arrives or 50 ms pass.
            let t0 = Instant::now();
            let mut answered = false;
            while let Some(s) = ends.recv(Duration::from_millis(50).saturating_sub(t0.elapsed()))? {
                if s.payload().header().tick == k {
                    answered = true;
                    break;
                }
            }
            if answered {
                break;
            }
            k += 1;
        }
        let mut samples = Vec::with_capacity(iters as usize);
        let mut one_way = Vec::with_capacity(iters as usize);
        for i in 0..iters {
            let tick = k + 1 + i;
            let t0 = Instant::now();
            ends.send(tick, None, None)?;
            loop {
                let s = ends
                    .recv(Duration::from_secs(5))?
                    .ok_or_else(|| anyhow!("the echo peer stopped answering"))?;
                let h = s.payload().header();
                if h.tick == tick {
                    one_way.push(Duration::from_nanos(
                        h.publish_ns.saturating_sub(h.origin_ns),
                    ));
                    break;
                }
            }
            samples.push(t0.elapsed());
            if !pause.is_zero() {
                std::thread::sleep(pause);
            }
        }
        ends.send(STOP, None, None)?;
        peer.wait()?;
        anyhow::Ok((stats(samples), stats(one_way)))
    })();
    RunSpec::new(run_id, mpl_runtime::Wakeup::Event)?.remove_resources();
    result
}

/// Echo side of the raw baseline.
pub fn echo<T: Message>(case: &str, run_id: &str) -> anyhow::Result<i32> {
    let ends = open::<T>(run_id, case.ends_with("busy"), "bench/pong", "bench/ping")?;
    loop {
        let Some(m) = ends.recv(Duration::from_secs(30))? else {
            return Ok(1);
        };
        let received_ns = mpl_runtime::monotonic_ns();
        let tick = m.payload().header().tick;
        if tick == STOP {
            return Ok(0);
        }
        ends.send(tick, Some(m.payload()), Some(received_ns))?;
    }
}
