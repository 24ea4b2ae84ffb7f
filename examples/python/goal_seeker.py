"""A user's own node in Python that replaces flocking: every robot flies toward one goal at a
fixed speed, keeping apart from its neighbours. It reads `state` and answers every state with
a `command` of the same tick, so it runs in lockstep as in real time.

Declare it in a launch file in place of `[services.flocking]`:

    [services.seeker]
    command = ["{python}", "examples/python/goal_seeker.py", "--goal", "200", "150", "10"]
    inputs = ["state"]
    outputs = ["command"]
    depends_on = ["physics"]

`mpl launch` starts it with the run in its environment (transport.RunEnv) and `{python}` is the
project's Python environment, which has iceoryx2 and the generated schema mirror
(`mpl schema python`). It reports ready, heartbeats and stops on SIGTERM like every service."""

import argparse
import math
import sys

import mpl_schema as schema
import transport


def steer(state, goal, speed, apart):
    """Desired velocity per robot: toward `goal` at `speed`, plus a push away from any
    neighbour closer than `apart` (measured positions, as a robot knows them)."""
    n = state.n_robots
    pos = [state.robots[i].meas_pos for i in range(n)]
    out = []
    for i in range(n):
        d = [goal[k] - pos[i][k] for k in range(3)]
        norm = math.sqrt(sum(x * x for x in d)) or 1.0
        v = [speed * x / norm if norm > 1.0 else x for x in d]
        for j in range(n):
            if j == i:
                continue
            s = [pos[i][k] - pos[j][k] for k in range(3)]
            dist = math.sqrt(sum(x * x for x in s))
            if 0.0 < dist < apart:
                v = [v[k] + speed * (apart - dist) / apart * s[k] / dist for k in range(3)]
        out.append(v)
    return out


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--goal", type=float, nargs=3, default=[200.0, 200.0, 10.0])
    ap.add_argument("--speed", type=float, default=4.0, help="m/s")
    ap.add_argument("--apart", type=float, default=3.0, help="m")
    a = ap.parse_args()

    def command(state):
        cmd = schema.Command()
        v = steer(state, a.goal, a.speed, a.apart)
        cmd.n_robots = len(v)
        for i, vi in enumerate(v):
            for k in range(3):
                cmd.v_desired[i][k] = vi[k]
        return cmd

    transport.answer_every_state("command", command)
    return 0


if __name__ == "__main__":
    sys.exit(main())
