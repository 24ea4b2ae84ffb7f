"""The Python side of the MPL runtime, used by the logger sidecar and by a user's own nodes: the
run's own iceoryx2 configuration, deep subscribers, publishers and the health notices, opened
with exactly the settings the Rust runtime uses (passed in by `mpl service logger`, or in the
environment of a node a launch file declares with `command = [...]`), the schema hash
attribute included."""

import ctypes
import json
import os
import struct
import sys
import time

import iceoryx2 as iox2
import numpy as np

import mpl_schema as schema

SCHEMA_ATTRIBUTE = "mpl.schema"
# Header.source of the logger sidecar and of a user's node (schema SourceId::Logger, ::User).
SOURCE_LOGGER = 8
SOURCE_USER = 9
HEALTH_READY, HEALTH_HEARTBEAT, HEALTH_STOPPING = 1, 2, 3


def run_config(prefix: str, root: str):
    """The run's explicit iceoryx2 configuration (never the machine's global one)."""
    config = iox2.config.default()
    config.global_cfg.prefix = iox2.FileName.new(prefix)
    config.global_cfg.root_path = iox2.Path.new(root.rstrip("/") + "/")
    return config


def _verifier():
    return iox2.AttributeVerifier.new().require(
        iox2.AttributeKey.new(SCHEMA_ATTRIBUTE), iox2.AttributeValue.new(schema.SCHEMA_HASH)
    )


class Port:
    """One topic: its pub/sub service and event service, with the run's settings."""

    def __init__(self, node, topic: str, settings: dict):
        self.topic = topic
        self.type = schema.TOPICS[topic]
        self.settings = settings
        name = iox2.ServiceName.new("mpl/" + topic)
        try:
            self.service = (
                node.service_builder(name)
                .publish_subscribe(self.type)
                .max_publishers(settings["max_publishers"])
                .max_subscribers(settings["max_subscribers"])
                .max_nodes(settings["max_nodes"])
                .subscriber_max_buffer_size(settings["max_buffer"])
                .history_size(settings["history"])
                .enable_safe_overflow(settings["safe_overflow"])
                .open_or_create_with_attributes(_verifier())
            )
        except Exception as e:  # iceoryx2 refuses another schema or layout: one clear line
            raise SystemExit(
                f"error: the run's topic {topic!r} does not accept mpl_schema.py (schema "
                f"{schema.SCHEMA_HASH}, {self.type.__name__} of {ctypes.sizeof(self.type)} bytes): "
                f"{type(e).__name__} {e}; regenerate it with `mpl schema python` from the "
                f"build that runs it"
            ) from None
        self.event = (
            node.service_builder(name)
            .event()
            .max_listeners(settings["max_subscribers"])
            .max_notifiers(settings["max_publishers"])
            .max_nodes(settings["max_nodes"])
            .open_or_create()
        )


class Tap:
    """A deep subscriber (the deepest buffer the topic admits) that counts what it loses."""

    def __init__(self, port: Port):
        self.port = port
        self.sub = port.service.subscriber_builder().buffer_size(port.settings["max_buffer"]).create()
        self.last_seq = {}
        self.received = 0
        self.lost = 0
        self.invalid = 0

    def drain(self, extract=None):
        """Every queued message, oldest first: copied out of shared memory whole, or what
        `extract(address)` reads of it (an object with the message's `header`) before the
        sample is released."""
        out = []
        size = ctypes.sizeof(self.port.type)
        while True:
            sample = self.sub.receive()
            if sample is None:
                return out
            if extract is None:
                msg = self.port.type.from_buffer_copy(ctypes.string_at(sample.payload_ptr, size))
            else:
                msg = extract(sample.payload_ptr)
            sample.delete()
            if msg is None:  # refused by `extract` (out of bounds): counted, never used
                self.invalid += 1
                continue
            h = msg.header
            last = self.last_seq.get(h.source)
            # From the first message seen of each source, as the recorder counts (what a
            # source sent before this subscriber existed, e.g. the ready notice of a service
            # started before the logger, was never queued for it); a restarted source (its
            # sequence starts again) lost what came before the message seen.
            if last is not None:
                self.lost += h.seq - last - 1 if h.seq > last else h.seq
            self.last_seq[h.source] = h.seq
            self.received += 1
            out.append(msg)


_HEADER_SIZE = ctypes.sizeof(schema.Header)


class Headed:
    """What the logger keeps of a message it only times: its header."""

    __slots__ = ("header",)

    def __init__(self, header):
        self.header = header


def header_only(address: int) -> Headed:
    """The header of the message at `address`."""
    return Headed(schema.Header.from_buffer_copy(ctypes.string_at(address, _HEADER_SIZE)))


class StateRow:
    """What the logger keeps of a `State`: header, sim time, counts, the robots' positions
    and velocities (numpy (n, 3) each) and the measured behaviour (4 floats)."""

    __slots__ = ("header", "sim_time", "n_robots", "collision_events", "pos", "vel", "behaviour")


_ROBOTS = schema.State.robots.offset
_BEHAVIOUR = schema.State.behaviour.offset
_ROBOT_SLOTS = ctypes.sizeof(schema.RobotState) // 8  # f64 slots per robot
_PREFIX = struct.Struct("=dII")  # sim_time, n_robots, collision_events after the header
_MAX_ROBOTS = schema.MAX_ROBOTS


def state_row(address: int) -> StateRow | None:
    """The parts of the `State` at `address` the logger draws (only the robots in use are
    read: a few hundred bytes of a 155,904-byte message); None when n_robots is out of
    bounds."""
    head = ctypes.string_at(address, _HEADER_SIZE + _PREFIX.size)
    r = StateRow()
    r.header = schema.Header.from_buffer_copy(head)
    r.sim_time, n, r.collision_events = _PREFIX.unpack_from(head, _HEADER_SIZE)
    if n > _MAX_ROBOTS:
        return None
    r.n_robots = n
    robots = np.frombuffer(ctypes.string_at(address + _ROBOTS, n * _ROBOT_SLOTS * 8), dtype=np.float64)
    robots = robots.reshape(n, _ROBOT_SLOTS)
    r.pos, r.vel = robots[:, 0:3], robots[:, 3:6]
    r.behaviour = np.frombuffer(ctypes.string_at(address + _BEHAVIOUR, 32), dtype=np.float64)
    return r


class Waker:
    """Waits for a topic's publish notices (iceoryx2 event listener), at most `timeout_s`:
    a publisher that does not notify (busy-poll wakeup) is still read every `timeout_s`."""

    def __init__(self, port: Port, timeout_s: float):
        self.listener = port.event.listener_builder().create()
        self.timeout = iox2.Duration.from_secs_f64(timeout_s)

    def wait(self) -> bool:
        """True when woken by a notice (every pending one is consumed)."""
        try:
            return bool(self.listener.timed_wait(self.timeout))
        except iox2.ListenerWaitError:  # a signal (SIGTERM: the stop) interrupted the wait
            return False


class Health:
    """The sidecar's health notices, as the Rust runtime sends them."""

    def __init__(self, port: Port, name: str, source: int = SOURCE_LOGGER):
        self.pub = port.service.publisher_builder().create()
        self.notifier = port.event.notifier_builder().create()
        self.name = name.encode()[: schema.ID_LEN]
        self.source = source
        self.seq = 0
        self.last = 0.0

    def send(self, state: int, ticks: int):
        h = schema.Health()
        now = time.monotonic_ns()
        h.header.tick, h.header.seq = ticks, self.seq
        h.header.publish_ns = h.header.origin_ns = now
        h.header.source = self.source
        h.state, h.pid, h.ticks = state, os.getpid(), ticks
        ctypes.memmove(h.name, self.name, len(self.name))
        self.pub.send_copy(h)
        self.notifier.notify()
        self.seq += 1
        self.last = time.monotonic()

    def beat_if_due(self, ticks: int):
        if time.monotonic() - self.last >= 1.0:
            self.send(HEALTH_HEARTBEAT, ticks)


class Publisher:
    """Publishes messages of one topic with the header the Rust runtime writes (tick, sequence,
    publish and origin stamps on CLOCK_MONOTONIC, source) and wakes its subscribers."""

    def __init__(self, port: Port, source: int = SOURCE_USER):
        self.type = port.type
        self.pub = port.service.publisher_builder().create()
        self.notifier = port.event.notifier_builder().create()
        self.source = source
        self.seq = 0

    def send(self, msg, tick: int, origin_ns: int) -> int:
        """Stamps `msg` (a ctypes message of this topic) and sends a copy of it; returns the
        moment it was sent (visible to subscribers), before the notify."""
        now = time.monotonic_ns()
        h = msg.header
        h.tick, h.seq, h.publish_ns, h.origin_ns, h.source = tick, self.seq, now, origin_ns, self.source
        self.pub.send_copy(msg)
        sent = time.monotonic_ns()
        self.notifier.notify()
        self.seq += 1
        return sent


_RUN_ENV = [
    "MPL_RUN_ID",
    "MPL_RUN_DIR",
    "MPL_NODE_NAME",
    "MPL_IOX_PREFIX",
    "MPL_IOX_ROOT",
    "MPL_TOPIC_SETTINGS",
    "MPL_SCHEMA_HASH",
    "MPL_TICK_S",
    "MPL_MODE",
]


class RunEnv:
    """What `mpl launch` tells a user's node in its environment: the run, its iceoryx2 prefix
    and root, the topic settings and schema hash, the node's name, the tick and the mode."""

    def __init__(self, environ=os.environ):
        missing = [k for k in _RUN_ENV if k not in environ]
        if missing:
            raise SystemExit(
                f"error: {', '.join(missing)} not set: a node of your own is started by "
                f"`mpl launch` from a launch file's [services.NAME] command"
            )
        self.run_id = environ["MPL_RUN_ID"]
        self.run_dir = environ["MPL_RUN_DIR"]
        self.name = environ["MPL_NODE_NAME"]
        self.prefix = environ["MPL_IOX_PREFIX"]
        self.root = environ["MPL_IOX_ROOT"]
        self.settings = json.loads(environ["MPL_TOPIC_SETTINGS"])
        self.schema_hash = environ["MPL_SCHEMA_HASH"]
        self.tick_s = float(environ["MPL_TICK_S"])
        self.mode = environ["MPL_MODE"]
        if self.schema_hash != schema.SCHEMA_HASH:
            raise SystemExit(
                f"error: mpl_schema.py is schema {schema.SCHEMA_HASH} but the run is schema "
                f"{self.schema_hash}; regenerate it with `mpl schema python`"
            )

    def node(self):
        """This node's iceoryx2 node in the run."""
        return open_node(self.prefix, self.root, self.name)

    def port(self, node, topic: str) -> Port:
        """The port of `topic` with the run's settings."""
        return Port(node, topic, self.settings[topic])


def open_node(prefix: str, root: str, name: str = "logger"):
    """A node in the run (the logger's, by default)."""
    return (
        iox2.NodeBuilder.new()
        .name(iox2.NodeName.new(name))
        .config(run_config(prefix, root))
        .signal_handling_mode(iox2.SignalHandlingMode.Disabled)
        .create(iox2.ServiceType.Ipc)
    )


def answer_every_state(output: str, answer) -> int:
    """The loop of a user's node that answers states: opens the run from the environment
    (`RunEnv`), reports ready, and for every `state` (lockstep) or the newest one (real time)
    publishes `answer(state)`, a message of topic `output` stamped with the state's tick;
    heartbeats, and stops on SIGTERM or SIGINT. Returns the number of states answered."""
    import signal

    stopping = []
    for sig in (signal.SIGTERM, signal.SIGINT):
        signal.signal(sig, lambda _s, _f: stopping.append(True))
    env = RunEnv()
    node = env.node()
    states = Tap(env.port(node, "state"))
    out = Publisher(env.port(node, output))
    health = Health(env.port(node, "health"), env.name, SOURCE_USER)
    health.send(HEALTH_READY, 0)
    answered = 0
    while not stopping:
        got = states.drain()
        if env.mode == "realtime":
            got = got[-1:]
        for st in got:
            # A state sent again (physics waits for a restarted peer) gets the same answer.
            out.send(answer(st), st.header.tick, st.header.publish_ns)
            answered += 1
        health.beat_if_due(answered)
        if not got:
            time.sleep(0.0005)
    health.send(HEALTH_STOPPING, answered)
    print(f"{env.name}: answered {answered} states", file=sys.stderr)
    return answered
