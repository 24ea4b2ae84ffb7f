"""A test's second episode director for a series launched by `mpl launch` (whose own
director starts only the first mission): after mission 0 it starts mission 1 for the user
`second/user` (index 1), after mission 1 it stops the series. Run as a node of the launch file
([services.director] command = ["{python}", "series_director.py"], observer = true)."""

import ctypes
import os
import signal
import time

import mpl_schema as schema
import transport

START, STOP = 1, 3

env = transport.RunEnv()
node = env.node()
episodes = transport.Publisher(env.port(node, "episode"))
health = transport.Health(env.port(node, "health"), env.name, transport.SOURCE_USER)
stop = []
signal.signal(signal.SIGTERM, lambda *_: stop.append(True))
health.send(transport.HEALTH_READY, 0)


def done(n: int) -> bool:
    return os.path.exists(os.path.join(env.run_dir, "services", "missions", f"{n:04d}.json"))


sent = 0
while not stop:
    if sent < 2 and done(sent):
        e = schema.Episode()
        if sent == 0:
            e.kind, e.user_index, e.seed = START, 1, 11
            ctypes.memmove(e.user_id, b"second/user", len(b"second/user"))
        else:
            e.kind = STOP
        episodes.send(e, 0, 0)
        sent += 1
    health.beat_if_due(sent)
    time.sleep(0.01)
health.send(transport.HEALTH_STOPPING, sent)
