"""What the logger writes to the recording, per message type: entities on the timelines
`tick` and `sim_time`. One message at a time with `rr.log`, or a backlog of states at once
with `rr.send_columns` (about 20 times faster)."""

import ctypes
import itertools
import math
from collections import deque

import numpy as np
import rerun as rr

import mpl_schema as schema
from blueprint import BEHAVIOURS

TRAIL = 100  # positions kept per robot for its trail
TARGET_COLOURS = {1: (255, 200, 0), 2: (255, 60, 20)}  # victim, fire


def _time(tick: int, sim_time: float | None = None):
    rr.set_time("tick", sequence=int(tick))
    if sim_time is not None:
        rr.set_time("sim_time", duration=float(sim_time))


class Content:
    """Turns messages into rerun entities; remembers what trails and spans need."""

    def __init__(self, tick_s: float):
        self.tick_s = tick_s
        self.trails: deque = deque(maxlen=TRAIL)
        self.collisions = 0
        self.intervening_since = None
        self.rows = 0

    def sim_time(self, tick: int) -> float:
        return tick * self.tick_s

    # -- site ---------------------------------------------------------------------------
    def scene(self, m):
        b = list(m.bounds)
        corners = [[b[0], b[1], 0], [b[2], b[1], 0], [b[2], b[3], 0], [b[0], b[3], 0], [b[0], b[1], 0]]
        rr.log("world/site/bounds", rr.LineStrips3D([corners]), static=True)
        rr.log("world/site/start", rr.Points3D([list(m.start)], radii=2.0, colors=(80, 200, 80)), static=True)
        obs = m.obstacles[: m.n_obstacles]
        if obs:
            rr.log(
                "world/site/buildings",
                rr.Boxes3D(
                    centers=[list(o.center) for o in obs],
                    half_sizes=[list(o.half_extents) for o in obs],
                    rotation_axis_angles=[rr.RotationAxisAngle(axis=(0, 0, 1), radians=o.yaw) for o in obs],
                    colors=(150, 150, 160),
                    fill_mode="solid",
                ),
                static=True,
            )
        tg = m.targets[: m.n_targets]
        if tg:
            rr.log(
                "world/site/targets",
                rr.Points3D(
                    [list(t.pos) for t in tg],
                    radii=3.0,
                    colors=[TARGET_COLOURS.get(t.kind, (255, 255, 255)) for t in tg],
                    labels=["victim" if t.kind == 1 else "fire" for t in tg],
                ),
                static=True,
            )

    # -- states -------------------------------------------------------------------------
    def states(self, batch):
        """Logs a list of states: per message when few, as columns when a backlog built."""
        if len(batch) >= 8:
            self._state_columns(batch)
        else:
            for m in batch:
                self._state(m)
        self.rows += len(batch)

    def _robots(self, m):
        """Positions and velocities of the robots in use (views of the message's bytes)."""
        n = m.n_robots
        width = ctypes.sizeof(schema.RobotState) // 8  # f64 slots per robot
        r = np.frombuffer(m.robots, dtype=np.float64, count=n * width).reshape(n, width)
        return r[:, 0:3].copy(), r[:, 3:6].copy()

    def _state(self, m):
        _time(m.header.tick, m.sim_time)
        pos, vel = self._robots(m)
        self.trails.append(pos)
        rr.log("world/robots", rr.Points3D(pos, radii=0.6, colors=(40, 120, 255)))
        rr.log("world/robots/velocity", rr.Arrows3D(origins=pos, vectors=vel))
        rr.log("world/robots/trails", rr.LineStrips3D(np.stack(list(self.trails), axis=1)))
        for i, b in enumerate(BEHAVIOURS):
            rr.log(f"behaviour/{b}/measured", rr.Scalars(float(m.behaviour[i])))
        self._collisions(m)

    def _state_columns(self, batch):
        ticks = np.array([m.header.tick for m in batch], dtype=np.int64)
        times = np.array([m.sim_time for m in batch], dtype=np.float64)
        index = [rr.TimeColumn("tick", sequence=ticks), rr.TimeColumn("sim_time", duration=times)]
        robots = [self._robots(m) for m in batch]
        lengths = [len(p) for p, _ in robots]
        pos = np.concatenate([p for p, _ in robots])
        vel = np.concatenate([v for _, v in robots])
        rr.send_columns(
            "world/robots",
            indexes=index,
            columns=rr.Points3D.columns(positions=pos, radii=np.full(len(pos), 0.6, dtype=np.float32)).partition(lengths),
        )
        rr.send_columns(
            "world/robots/velocity",
            indexes=index,
            columns=rr.Arrows3D.columns(origins=pos, vectors=vel).partition(lengths),
        )
        beh = np.array([list(m.behaviour) for m in batch])
        for i, b in enumerate(BEHAVIOURS):
            rr.send_columns(f"behaviour/{b}/measured", indexes=index, columns=rr.Scalars.columns(scalars=beh[:, i]))
        for p, _ in robots:
            self.trails.append(p)
        # The trail of the newest state, one row for the batch.
        _time(batch[-1].header.tick, batch[-1].sim_time)
        rr.log("world/robots/trails", rr.LineStrips3D(np.stack(list(self.trails), axis=1)))
        for m in batch:
            if m.collision_events != self.collisions:
                self._collisions(m)

    def _collisions(self, m):
        if m.collision_events != self.collisions:
            _time(m.header.tick, m.sim_time)
            rr.log("events/collisions", rr.Scalars(float(m.collision_events)))
            rr.log(
                "supervisor/events",
                rr.TextLog(f"tick {m.header.tick}: collision events {self.collisions} -> {m.collision_events}", level="WARN"),
            )
            self.collisions = m.collision_events

    # -- the supervisor loop ------------------------------------------------------------
    def preference(self, m):
        _time(m.header.tick, self.sim_time(m.header.tick))
        for i, b in enumerate(BEHAVIOURS):
            rr.log(f"behaviour/{b}/preference", rr.Scalars(float(m.h[i])))
        self._latency("state_to_preference", m)

    def truth(self, m):
        _time(m.header.tick, self.sim_time(m.header.tick))
        for i, b in enumerate(BEHAVIOURS):
            rr.log(f"behaviour/{b}/truth", rr.Scalars(float(m.h_star[i])))
        self._latency("state_to_truth", m)

    def command(self, m):
        _time(m.header.tick, self.sim_time(m.header.tick))
        self._latency("state_to_command", m)

    def instruction(self, m):
        k = m.header.tick
        _time(k, self.sim_time(k))
        ins = list(m.ins)
        for i, b in enumerate(BEHAVIOURS):
            if m.judged >> i & 1:
                rr.log(f"behaviour/{b}/instruction", rr.Scalars(float(ins[i])))
        words = ", ".join(f"{b} {'+' if v > 0 else ''}{v}" for b, v in zip(BEHAVIOURS, ins) if v)
        rr.log(
            "supervisor/instructions",
            rr.TextLog(f"tick {k}: {words or 'fine'}", level="INFO" if m.intervening else "DEBUG"),
        )
        rr.log("supervisor/intervening", rr.Scalars(float(m.intervening)))
        if m.intervening and self.intervening_since is None:
            self.intervening_since = k
            rr.log("supervisor/interventions", rr.TextLog(f"intervention starts at tick {k}", level="WARN"))
        elif not m.intervening and self.intervening_since is not None:
            start, self.intervening_since = self.intervening_since, None
            rr.log(
                "supervisor/interventions",
                rr.TextLog(
                    f"intervention from tick {start} to {k}: {(k - start) * self.tick_s:.2f} s",
                    level="WARN",
                ),
            )

    def plan(self, m):
        _time(m.header.tick, self.sim_time(m.header.tick))
        w = [list(p) for p in m.waypoints[: m.n_waypoints]]
        if w:
            rr.log("world/plan/route", rr.LineStrips3D([w], colors=(255, 140, 0)))
        edges = region_edges(
            np.array([list(r) for r in m.region_a[: m.n_faces]]),
            np.array(list(m.region_b[: m.n_faces])),
        )
        if edges:
            rr.log("world/plan/region", rr.LineStrips3D(edges, colors=(60, 160, 255)))
        c = np.array([list(r) for r in m.ellipsoid_c])
        if np.all(np.isfinite(c)) and np.any(c):
            # {C u + d : |u| <= 1}: the axes are C's left singular vectors, scaled.
            u, s, _ = np.linalg.svd(c)
            if np.linalg.det(u) < 0:
                u[:, 2] = -u[:, 2]
            rr.log(
                "world/plan/ellipsoid",
                rr.Ellipsoids3D(
                    centers=[list(m.ellipsoid_center)],
                    half_sizes=[list(s)],
                    quaternions=[rr.Quaternion(xyzw=_quaternion(u))],
                ),
            )

    def _latency(self, hop: str, m):
        ms = (m.header.publish_ns - m.header.origin_ns) / 1e6
        if math.isfinite(ms) and ms >= 0:
            rr.log(f"latency/{hop}", rr.Scalars(ms))


# The most faces whose region is drawn (64 faces: about 0.1 s of numpy per plan).
MAX_REGION_FACES = 64


def region_edges(a, b, tol=1e-7):
    """Edges of the bounded polytope {x : a x <= b} (IRIS region) as segments [[p, q], ...].

    Vertices are the feasible intersections of three faces; two vertices are joined when
    they share two faces. Empty when the polytope is empty, unbounded or degenerate, and
    above MAX_REGION_FACES faces (the triples grow as n^3; the ellipsoid is still drawn).
    """
    n = len(b)
    if n < 4 or n > MAX_REGION_FACES or a.shape != (n, 3) or not (np.all(np.isfinite(a)) and np.all(np.isfinite(b))):
        return []
    tri = np.array(list(itertools.combinations(range(n), 3)))
    scale = 1.0 + np.abs(b).max()
    corners = []
    for block in np.array_split(tri, max(1, len(tri) // 20000)):
        m = a[block]
        ok = np.abs(np.linalg.det(m)) > 1e-12
        if not ok.any():
            continue
        v = np.linalg.solve(m[ok], b[block[ok]][..., None])[..., 0]
        corners.append(v[np.all(v @ a.T <= b + tol * scale, axis=1)])
    if not corners or sum(len(c) for c in corners) == 0:
        return []
    v = np.concatenate(corners)
    # The same corner reached by several triples of faces counts once.
    _, first = np.unique(np.round(v / (1e-6 * scale)), axis=0, return_index=True)
    v = v[first]
    active = (np.abs(v @ a.T - b) <= tol * scale).astype(np.int32)
    shared = np.triu(active @ active.T >= 2, k=1)
    return [[v[i].tolist(), v[j].tolist()] for i, j in np.argwhere(shared)]


def _quaternion(r):
    """xyzw of the rotation matrix r."""
    w = math.sqrt(max(0.0, 1 + r[0, 0] + r[1, 1] + r[2, 2])) / 2
    x = math.copysign(math.sqrt(max(0.0, 1 + r[0, 0] - r[1, 1] - r[2, 2])) / 2, r[2, 1] - r[1, 2])
    y = math.copysign(math.sqrt(max(0.0, 1 - r[0, 0] + r[1, 1] - r[2, 2])) / 2, r[0, 2] - r[2, 0])
    z = math.copysign(math.sqrt(max(0.0, 1 - r[0, 0] - r[1, 1] + r[2, 2])) / 2, r[1, 0] - r[0, 1])
    return [x, y, z, w]
