"""What the logger writes to a recording, per message type: entities on the timelines `tick`
and `sim_time`. Everything but the site (static, logged as it comes) is buffered in columns
(columns.py) and sent with `rr.send_columns` (`take`, `flush`)."""

import math

import numpy as np
import rerun as rr

from blueprint import BEHAVIOURS
from columns import Buffers, Ellipsoids, Scalars, Strips, Team, Texts
from geometry import quaternion, region_edges

TRAIL = 100  # positions kept per robot for its trail
TRAIL_EVERY = 10  # a trail row every this many ticks (0.5 s at 20 Hz)
TARGET_COLOURS = {1: (255, 200, 0), 2: (255, 60, 20)}  # victim, fire
HOPS = ["state_to_command", "state_to_preference", "state_to_truth"]


def _per_behaviour(kind: str) -> list:
    return [f"behaviour/{b}/{kind}" for b in BEHAVIOURS]


class Content:
    """Turns messages into rerun entities of the current recording (`begin`); remembers
    what trails, collisions and intervention spans need."""

    def __init__(self, tick_s: float):
        self.tick_s = tick_s
        self.rows = 0  # states logged
        self.repeated = 0  # states of a tick already logged (resent to a restarted peer)
        self.scene_msg = None
        self.rec = None
        b = self.buffers = Buffers()
        self.team = b.add("team", Team("world/robots", "world/robots/velocity"))
        self.measured = b.add("measured", Scalars(_per_behaviour("measured")))
        self.collision_count = b.add("collisions", Scalars(["events/collisions"]))
        self.trail_rows = b.add("trails", Strips("world/robots/trails"))
        self.pref = b.add("preference", Scalars(_per_behaviour("preference")))
        self.h_star = b.add("truth", Scalars(_per_behaviour("truth")))
        self.latency = {h: b.add(h, Scalars([f"latency/{h}"])) for h in HOPS}
        self.ins = [b.add(f"ins-{x}", Scalars([e])) for x, e in zip(BEHAVIOURS, _per_behaviour("instruction"))]
        self.intervening = b.add("intervening", Scalars(["supervisor/intervening"]))
        self.ins_log = b.add("instructions", Texts("supervisor/instructions"))
        self.spans = b.add("interventions", Texts("supervisor/interventions"))
        self.events = b.add("events", Texts("supervisor/events"))
        self.route = b.add("route", Strips("world/plan/route"))
        self.region = b.add("region", Strips("world/plan/region"))
        self.ellipsoid = b.add("ellipsoid", Ellipsoids("world/plan/ellipsoid"))
        self._reset()

    def _reset(self):
        self.trail = None  # (TRAIL, n, 3) ring of positions
        self.trail_len = 0
        self.collisions = 0
        self.intervening_since = None
        self.last_tick = -1

    def sim_time(self, tick: int) -> float:
        return tick * self.tick_s

    def begin(self, recording):
        """Logs to `recording` from now on (what is buffered goes to the previous one: call
        `flush` first); a new mission starts with fresh trails and spans, and the site."""
        self.rec = recording
        self._reset()
        rr.log("world", rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True, recording=recording)
        # What every row of an entity shares is logged once.
        rr.log("world/robots", rr.Points3D.from_fields(radii=0.6, colors=(40, 120, 255)), static=True, recording=recording)
        rr.log("world/plan/route", rr.LineStrips3D.from_fields(colors=(255, 140, 0)), static=True, recording=recording)
        rr.log("world/plan/region", rr.LineStrips3D.from_fields(colors=(60, 160, 255)), static=True, recording=recording)
        if self.scene_msg is not None:
            self.scene(self.scene_msg)

    def take(self) -> list:
        """Every buffered row, as `send_columns` callables for the current recording."""
        return self.buffers.take(self.rec)

    def flush(self):
        """Sends every buffered row to the current recording."""
        for send in self.take():
            send()

    def buffered(self) -> int:
        """States buffered, not yet sent."""
        return len(self.team)

    # -- site ---------------------------------------------------------------------------
    def scene(self, m):
        self.scene_msg = m
        rec = self.rec
        b = list(m.bounds)
        corners = [[b[0], b[1], 0], [b[2], b[1], 0], [b[2], b[3], 0], [b[0], b[3], 0], [b[0], b[1], 0]]
        rr.log("world/site/bounds", rr.LineStrips3D([corners]), static=True, recording=rec)
        rr.log("world/site/start", rr.Points3D([list(m.start)], radii=2.0, colors=(80, 200, 80)), static=True, recording=rec)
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
                recording=rec,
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
                recording=rec,
            )

    # -- states -------------------------------------------------------------------------
    def state(self, m):
        """One state (transport.StateRow): a row of every per-tick entity; a state of a tick
        already logged (a resend) is counted and skipped."""
        k = m.header.tick
        if k <= self.last_tick:
            self.repeated += 1
            return
        self.last_tick = k
        t = m.sim_time
        self.team.add(k, t, m.pos, m.vel)
        self.measured.add(k, t, m.behaviour)
        self.collision_count.add(k, t, (m.collision_events,))
        if m.collision_events != self.collisions:
            self.events.add(k, t, f"tick {k}: collision events {self.collisions} -> {m.collision_events}", "WARN")
            self.collisions = m.collision_events
        self._trail(k, t, m.pos)
        self.rows += 1

    def _trail(self, k: int, t: float, pos):
        n = len(pos)
        if self.trail is None or self.trail.shape[1] != n:
            self.trail = np.zeros((TRAIL, n, 3))
            self.trail_len = 0
        self.trail[self.trail_len % TRAIL] = pos
        self.trail_len += 1
        if k % TRAIL_EVERY == 0:
            i = self.trail_len % TRAIL
            ring = np.concatenate([self.trail[i:], self.trail[:i]]) if self.trail_len >= TRAIL else self.trail[: self.trail_len]
            self.trail_rows.add(k, t, np.ascontiguousarray(ring.transpose(1, 0, 2)))

    # -- the supervisor loop ------------------------------------------------------------
    def preference(self, m):
        k = m.header.tick
        self.pref.add(k, self.sim_time(k), m.h)
        self._latency("state_to_preference", m)

    def truth(self, m):
        k = m.header.tick
        self.h_star.add(k, self.sim_time(k), m.h_star)
        self._latency("state_to_truth", m)

    def command(self, m):
        self._latency("state_to_command", m)

    def instruction(self, m):
        k = m.header.tick
        t = self.sim_time(k)
        ins = list(m.ins)
        for i, rows in enumerate(self.ins):
            if m.judged >> i & 1:
                rows.add(k, t, (ins[i],))
        words = ", ".join(f"{b} {'+' if v > 0 else ''}{v}" for b, v in zip(BEHAVIOURS, ins) if v)
        self.ins_log.add(k, t, f"tick {k}: {words or 'fine'}", "INFO" if m.intervening else "DEBUG")
        self.intervening.add(k, t, (float(m.intervening),))
        if m.intervening and self.intervening_since is None:
            self.intervening_since = k
            self.spans.add(k, t, f"intervention starts at tick {k}", "WARN")
        elif not m.intervening and self.intervening_since is not None:
            start, self.intervening_since = self.intervening_since, None
            self.spans.add(k, t, f"intervention from tick {start} to {k}: {(k - start) * self.tick_s:.2f} s", "WARN")

    def _latency(self, hop: str, m):
        ms = (m.header.publish_ns - m.header.origin_ns) / 1e6
        if math.isfinite(ms) and ms >= 0:
            self.latency[hop].add(m.header.tick, self.sim_time(m.header.tick), (ms,))

    # -- plans (one a second) -----------------------------------------------------------
    def plan(self, m):
        k = m.header.tick
        t = self.sim_time(k)
        w = np.ctypeslib.as_array(m.waypoints)[: m.n_waypoints]
        if len(w):
            self.route.add(k, t, w[None].copy())
        edges = region_edges(np.ctypeslib.as_array(m.region_a)[: m.n_faces], np.ctypeslib.as_array(m.region_b)[: m.n_faces])
        if len(edges):
            self.region.add(k, t, edges)
        c = np.ctypeslib.as_array(m.ellipsoid_c)
        if np.all(np.isfinite(c)) and np.any(c):
            # {C u + d : |u| <= 1}: the axes are C's left singular vectors, scaled.
            u, sv, _ = np.linalg.svd(c)
            if np.linalg.det(u) < 0:
                u[:, 2] = -u[:, 2]
            self.ellipsoid.add(k, t, list(m.ellipsoid_center), sv, quaternion(u))
