"""The MPL logger sidecar: subscribes to every topic of a run through iceoryx2 and writes
`<run dir>/recording.rrd` with rerun, laid out by the shipped blueprint.

Started by `mpl service logger` (which `mpl launch` runs): it reports ready on `health` once
every port is open and the recording file is created, drains everything pending on each
wakeup, counts what its deep subscribers lost, and on SIGTERM/SIGINT flushes the recording
and writes its report to `<run dir>/services/logger.json` (folded into summary.json)."""

import argparse
import json
import os
import signal
import sys
import time

import rerun as rr

import mpl_schema as schema
import transport
from blueprint import blueprint
from content import Content

FILE_NAME = "recording.rrd"
# Topics in the order they are drained on each wakeup (causes before effects).
# The episode notices come first: in a series a mission's first state waits until the logger
# acknowledged the mission's notice, so what the other queues hold then is of the mission before.
ORDER = [
    "episode", "scene", "state", "plan", "preference", "command", "instruction", "truth", "health",
    "observed",
]
NONE_TAKEN = 2**64 - 1  # state_seq / episode_seq of an acknowledgement: none taken yet
HELLO_EVERY_S = 0.1  # how often an observer that has taken no state yet says so

stopping = False


def _stop(_sig, _frame):
    global stopping
    stopping = True


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--run-dir", required=True)
    ap.add_argument("--run-id", required=True)
    ap.add_argument("--prefix", required=True, help="the run's iceoryx2 prefix")
    ap.add_argument("--root", required=True, help="the run's iceoryx2 root directory")
    ap.add_argument("--settings", required=True, help="JSON: topic settings of the runtime")
    ap.add_argument("--schema-hash", required=True)
    ap.add_argument("--tick-s", type=float, default=0.05)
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
    settings = json.loads(a.settings)
    # A restarted logger keeps what its predecessor wrote and goes on in a new file.
    path = os.path.join(a.run_dir, FILE_NAME)
    n = 1
    while os.path.exists(path) and os.path.getsize(path) > 0:
        path = os.path.join(a.run_dir, f"recording.{n}.rrd")
        n += 1
    # Fail before ready when the run directory is not writable.
    try:
        with open(path, "wb"):
            pass
    except OSError as e:
        print(f"error: cannot create the recording {path}: {e}", file=sys.stderr)
        return 1
    rr.init("mpl", recording_id=a.run_id, spawn=False)
    rr.save(path, default_blueprint=blueprint())
    rr.log("world", rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)

    node = transport.open_node(a.prefix, a.root)
    ports = {t: transport.Port(node, t, settings[t]) for t in ORDER}
    taps = {t: transport.Tap(ports[t]) for t in ORDER}
    health = transport.Health(ports["health"], "logger")
    # Lockstep back-pressure: physics waits for the acknowledgement of what was taken.
    acks = transport.Publisher(ports["observed"], transport.SOURCE_LOGGER)
    content = Content(a.tick_s)
    health.send(transport.HEALTH_READY, 0)
    print(f"logger: recording {path}", file=sys.stderr, flush=True)

    stats = {"wakeups": 0, "column_batches": 0, "largest_backlog": 0}
    newest, episode, hello_at = None, None, 0.0
    while True:
        last = stopping
        got = 0
        fresh = False
        for t in ORDER:
            msgs = taps[t].drain()
            if not msgs:
                continue
            got += len(msgs)
            if t == "state":
                stats["largest_backlog"] = max(stats["largest_backlog"], len(msgs))
                stats["column_batches"] += len(msgs) >= 8
                content.states(msgs)
                newest, fresh = msgs[-1].header, True
            elif t == "episode":
                episode, fresh = msgs[-1].header.seq, True
            elif t in ("health", "observed"):
                continue
            else:
                handler = getattr(content, t)
                for m in msgs:
                    handler(m)
        # Every topic was drained after the newest state and episode notice: what was queued
        # before them is in. Before any state, say so every HELLO_EVERY_S (it takes the states
        # from the next one on).
        hello = newest is None and time.monotonic() - hello_at >= HELLO_EVERY_S
        if fresh or hello:
            ack = schema.Observed()
            ack.observer = transport.SOURCE_LOGGER
            ack.state_seq = NONE_TAKEN if newest is None else newest.seq
            ack.episode_seq = NONE_TAKEN if episode is None else episode
            ack.lost = sum(tap.lost for tap in taps.values())
            acks.send(ack, 0 if newest is None else newest.tick, 0 if newest is None else newest.origin_ns)
            hello_at = time.monotonic()
        stats["wakeups"] += 1
        health.beat_if_due(content.rows)
        if last:
            break
        if not got:
            time.sleep(0.002)
    rr.disconnect()
    report = {
        "service": "logger",
        "file": path,
        "states_logged": content.rows,
        "messages_lost": sum(tap.lost for tap in taps.values()),
        "topics": {t: {"received": taps[t].received, "lost": taps[t].lost} for t in ORDER},
        **stats,
    }
    out = os.path.join(a.run_dir, "services", "logger.json")
    with open(out + ".tmp", "w") as f:
        json.dump(report, f, indent=2)
    os.replace(out + ".tmp", out)
    health.send(transport.HEALTH_STOPPING, content.rows)
    return 0


if __name__ == "__main__":
    sys.exit(main())
