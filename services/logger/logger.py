"""The MPL logger sidecar: subscribes to every topic of a run through iceoryx2 and writes
`<run dir>/recording.rrd` with rerun, laid out by the shipped blueprint (in a series, one
`mission-NNN-<user>.rrd` per mission); with `--serve` also serves it live.

Started by `mpl service logger` (which `mpl launch` runs): it reports ready on `health` once
every port is open, the recording file is created (and the live view listens); it wakes on
each state's publish notice, drains everything pending, acknowledges the newest state taken
(lockstep: physics waits for that), buffers the rows and sends them to rerun in large column
batches; on SIGTERM/SIGINT it flushes the recording and writes its report (counts, losses,
time per stage) to `<run dir>/services/logger.json` (folded into summary.json)."""

import argparse
import json
import os
import signal
import socket
import sys
import time
from collections import deque

import mpl_schema as schema
import transport
from content import Content
from recording import ADDRESS, Live, Recordings
from spans import SpanLog

# Topics in the order they are drained on each wakeup: `episode` first (everything published
# before a mission's start is queued by then), then causes before effects. `health` and
# `observed` (the observers' acknowledgements, which the logger publishes) are not logged.
ORDER = ["episode", "scene", "state", "plan", "preference", "command", "instruction", "truth"]
# What is kept of the large or merely timed messages (the rest is copied whole).
EXTRACT = {
    "state": transport.state_row,
    "command": transport.header_only,
}
FLUSH_ROWS = 512  # states buffered before the rows go to rerun ...
FLUSH_S = 0.5  # ... or this long after the first one was buffered
WAIT_S = 0.002  # the longest wait for a state's publish notice when idle
SETTLE_S = 0.001  # the sleep after a pass that took states
EPISODE_START = 1
NONE_TAKEN = 2**64 - 1  # state_seq / episode_seq of an acknowledgement: none taken yet
HELLO_EVERY_S = 0.1  # how often an observer that has taken no state yet says so

stopping = False


def _stop(_sig, _frame):
    global stopping
    stopping = True


class Stages:
    """CPU time of the logger's thread per stage of the loop (`time.thread_time`: what a
    stage costs, not the time the scheduler gave others meanwhile), for the report; rerun's
    own threads (encoding, compression, file writes) count only in the process total."""

    def __init__(self):
        self.s: dict = {}
        self.calls: dict = {}

    def add(self, name: str, since: float) -> float:
        now = time.thread_time()
        self.s[name] = self.s.get(name, 0.0) + now - since
        self.calls[name] = self.calls.get(name, 0) + 1
        return now

    def report(self, states: int) -> dict:
        per = max(states, 1)
        return {
            k: {"s": round(v, 4), "calls": self.calls[k], "us_per_state": round(v / per * 1e6, 2)}
            for k, v in sorted(self.s.items(), key=lambda kv: -kv[1])
        }


class Logger:
    """The loop's state: ports, the recordings, the content, the counters.

    Stages of a pass (CPU time in the report): `drain` (take every pending message out of
    shared memory), `log` (turn them into buffered rows), `ack` (acknowledge the newest
    state), `take` (hand the buffered rows over as send_columns calls), `send` (one such
    call), `wait` (sleep or wait for a notice)."""

    def __init__(self, a, live):
        self.a, self.live = a, live
        settings = json.loads(a.settings)
        node = transport.open_node(a.prefix, a.root)
        ports = {t: transport.Port(node, t, settings[t]) for t in ORDER + ["health", "observed"]}
        self.taps = {t: transport.Tap(ports[t]) for t in ORDER}
        self.health = transport.Health(ports["health"], "logger")
        # Lockstep back-pressure: physics waits for the acknowledgement of what was taken.
        self.acks = transport.Publisher(ports["observed"], transport.SOURCE_LOGGER)
        self.waker = transport.Waker(ports["state"], WAIT_S)
        self.recordings = Recordings(a.run_dir, a.run_id, live)
        self.content = Content(a.tick_s)
        self.content.begin(self.recordings.open_run())
        self.stages = Stages()
        self.mission = None  # (user_id, user_index, seed, method) of the running mission
        self.mission_since = 0  # publish stamp of its start
        self.missions = 0
        self.late = 0  # messages of a finished mission that came after the next one began
        self.wakeups = self.largest_backlog = 0
        self.first_buffered = None
        self.outbox: deque = deque()  # send_columns calls of rows taken, made one a pass
        self.newest_state = None  # header of the newest state taken
        self.newest_episode = None  # sequence number of the newest episode notice taken
        self.hello_at = 0.0  # when the last acknowledgement went out before any state
        self.spans = None if a.trace_dir is None else SpanLog(a.trace_dir)
        self.slept = (0, 0)  # the last wait on state notices: (start, end) ns

    def run(self):
        """Until a stop is requested: drain, log, acknowledge, flush when due, wait."""
        st = self.stages
        while True:
            last = stopping
            t = time.thread_time()
            pending = {topic: self.taps[topic].drain(EXTRACT.get(topic)) for topic in ORDER}
            t = st.add("drain", t)
            if self.spans is not None:
                self._trace_receipts(pending)
            states = pending["state"]
            if states:
                self.largest_backlog = max(self.largest_backlog, len(states))
            episodes = pending.pop("episode")
            starts = [e for e in episodes if self._new_start(e)] if self.a.series else []
            for e in starts:
                cut = e.header.publish_ns
                before = {k: [m for m in v if m.header.origin_ns < cut] for k, v in pending.items()}
                pending = {k: [m for m in v if m.header.origin_ns >= cut] for k, v in pending.items()}
                self._log(before)
                self._begin_mission(e)
            self._log(pending)
            t = st.add("log", t)
            if self._acknowledge(states, episodes):
                t = st.add("ack", t)
            if self.content.buffered() and self.first_buffered is None:
                self.first_buffered = time.monotonic()
            if last:
                self._flush()
            elif not self.outbox and self._flush_due():
                self.outbox.extend(self.content.take())
                self.first_buffered = None
                t = st.add("take", t)
            self.wakeups += 1
            self.health.beat_if_due(self.content.rows)
            if self.live is not None and not stopping:
                self.live.check()
            if last:
                return
            if self.outbox:
                # One send_columns call per pass: the queues are drained in between.
                self.outbox.popleft()()
                st.add("send", t)
            elif states:
                # Busy (lockstep at full speed): a short sleep gathers a few states per pass
                # (measured: fewer, fuller passes leave the pipeline more of the CPUs).
                w0 = time.monotonic_ns()
                time.sleep(SETTLE_S)
                st.add("wait", t)
                if self.spans is not None:
                    self.spans.waited("sleep", w0, time.monotonic_ns())
            else:
                w0 = time.monotonic_ns()
                self.waker.wait()
                st.add("wait", t)
                self.slept = (w0, time.monotonic_ns())
                if self.spans is not None:
                    self.spans.waited("wait", *self.slept, "state")

    def _trace_receipts(self, pending: dict):
        """A receive span per state taken in this pass (the other topics' receipts are left
        out: in Python each costs about a µs, which in lockstep the pipeline waits for); a
        state published while the logger slept on state notices woke it at that sleep's end."""
        states = pending.get("state")
        if not states:
            return
        now = time.monotonic_ns()
        start, end = self.slept
        for m in states:
            h = m.header
            self.spans.received("state", h, end if start <= h.publish_ns <= end else None, now)
        self.spans.tick = states[-1].header.tick

    def _acknowledge(self, states, episodes) -> bool:
        """Says what was taken: every topic was drained after the newest state and episode
        notice, so what was queued before them is in (lockstep: physics waits for the state's;
        in a series a mission's first state for its notice). Before any state, says so every
        HELLO_EVERY_S: the logger takes the states from the next one on."""
        if states:
            self.newest_state = states[-1].header
        if episodes:
            self.newest_episode = episodes[-1].header.seq
        hello = self.newest_state is None and time.monotonic() - self.hello_at >= HELLO_EVERY_S
        if not (states or episodes or hello):
            return False
        h = self.newest_state
        ack = schema.Observed()
        ack.observer = transport.SOURCE_LOGGER
        ack.state_seq = NONE_TAKEN if h is None else h.seq
        ack.episode_seq = NONE_TAKEN if self.newest_episode is None else self.newest_episode
        ack.lost = sum(tap.lost for tap in self.taps.values())
        start = time.monotonic_ns()
        sent = self.acks.send(ack, 0 if h is None else h.tick, 0 if h is None else h.origin_ns)
        if self.spans is not None:
            self.spans.published("observed", self.acks.seq - 1, start, sent, time.monotonic_ns())
        if h is None:
            self.hello_at = time.monotonic()
        return True

    def _new_start(self, e) -> bool:
        if e.kind != EPISODE_START:
            return False
        key = (bytes(e.user_id), e.user_index, e.seed, e.method)
        new = key != self.mission
        self.mission = key
        return new

    def _log(self, pending: dict):
        c = self.content
        for topic, msgs in pending.items():
            if not msgs:
                continue
            if self.a.series and self.mission is not None and topic != "scene":
                n = len(msgs)
                msgs = [m for m in msgs if m.header.origin_ns >= self.mission_since]
                self.late += n - len(msgs)
            handler = getattr(c, topic)
            for m in msgs:
                handler(m)

    def _begin_mission(self, e):
        """Finishes the current file and starts the mission's (`recording.py`)."""
        self._flush()
        user = bytes(e.user_id).rstrip(b"\0").decode("utf-8", "replace")
        self.content.begin(self.recordings.open_mission(e.user_index, user))
        self.mission_since = e.header.publish_ns
        self.missions += 1

    def _flush_due(self) -> bool:
        n = self.content.buffered()
        return n >= FLUSH_ROWS or (n > 0 and time.monotonic() - self.first_buffered >= FLUSH_S)

    def _flush(self):
        """Sends everything queued and buffered to the current recording now."""
        t = time.thread_time()
        while self.outbox:
            self.outbox.popleft()()
        self.content.flush()
        self.first_buffered = None
        self.stages.add("send", t)

    def report(self, wall_s: float, cpu_s: float) -> dict:
        c, taps = self.content, self.taps
        b = c.buffers
        return {
            "service": "logger",
            "file": self.recordings.files[0]["file"],
            "recordings": self.recordings.files,
            "missions": self.missions,
            "states_logged": c.rows,
            "states_repeated": c.repeated,
            "messages_lost": sum(tap.lost for tap in taps.values()),
            "messages_invalid": sum(tap.invalid for tap in taps.values()),
            "late_for_mission": self.late,
            "topics": {t: {"received": taps[t].received, "lost": taps[t].lost} for t in ORDER},
            "wakeups": self.wakeups,
            "largest_backlog": self.largest_backlog,
            "flushes": b.flushes,
            "send_columns_calls": b.calls,
            "wall_s": round(wall_s, 3),
            "cpu_s": round(cpu_s, 3),
            "cpu_us_per_state": round(cpu_s / max(c.rows, 1) * 1e6, 1),
            "stages": self.stages.report(c.rows),
            "serve": None if self.live is None else {"grpc": self.live.grpc_url, "web": self.live.web_url},
        }


def _wait_listening(port: int, timeout_s: float = 20.0):
    """Returns once ADDRESS:port accepts connections (the web viewer child is up)."""
    end = time.monotonic() + timeout_s
    while True:
        try:
            socket.create_connection((ADDRESS, port), timeout=0.2).close()
            return
        except OSError:
            if time.monotonic() > end:
                raise SystemExit(f"error: rerun's web viewer did not listen on {ADDRESS}:{port} within {timeout_s:.0f} s") from None
            time.sleep(0.05)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--run-dir", required=True)
    ap.add_argument("--run-id", required=True)
    ap.add_argument("--prefix", required=True, help="the run's iceoryx2 prefix")
    ap.add_argument("--root", required=True, help="the run's iceoryx2 root directory")
    ap.add_argument("--settings", required=True, help="JSON: topic settings of the runtime")
    ap.add_argument("--schema-hash", required=True)
    ap.add_argument("--tick-s", type=float, default=0.05)
    ap.add_argument("--series", action="store_true", help="one file per mission (run.series)")
    ap.add_argument("--serve", action="store_true", help="also serve the live view (logger.serve)")
    ap.add_argument("--trace-dir", help="write spans there (run.trace)")
    ap.add_argument("--grpc-port", type=int, default=9876)
    ap.add_argument("--web-port", type=int, default=9090)
    a = ap.parse_args()
    signal.signal(signal.SIGTERM, _stop)
    signal.signal(signal.SIGINT, _stop)
    if a.schema_hash != schema.SCHEMA_HASH:
        print(
            f"error: mpl_schema.py is schema {schema.SCHEMA_HASH} but the run is schema "
            f"{a.schema_hash}; regenerate it with `mpl schema python`",
            file=sys.stderr,
        )
        return 2
    wall, cpu = time.monotonic(), time.process_time()
    live = Live(a.grpc_port, a.web_port) if a.serve else None
    try:
        lg = Logger(a, live)
        if live is not None:
            _wait_listening(a.web_port)
            live.announce()
        lg.health.send(transport.HEALTH_READY, 0)
        lg.run()
        if lg.spans is not None:
            lg.spans.flush()
        lg.recordings.close()
    finally:
        if live is not None:
            live.close()
    report = lg.report(time.monotonic() - wall, time.process_time() - cpu)
    out = os.path.join(a.run_dir, "services", "logger.json")
    with open(out + ".tmp", "w") as f:
        json.dump(report, f, indent=2)
    os.replace(out + ".tmp", out)
    lg.health.send(transport.HEALTH_STOPPING, lg.content.rows)
    return 0


if __name__ == "__main__":
    profile = os.environ.get("MPL_LOGGER_PROFILE")
    if profile:  # a developer's cProfile of the whole sidecar (docs/recording.md)
        import cProfile

        code = []
        cProfile.runctx("code.append(main())", globals(), {"main": main, "code": code}, profile)
        sys.exit(code[0] if code else 1)
    sys.exit(main())
