"""Rows buffered per entity and sent to rerun with `rr.send_columns`, on the timelines `tick`
and `sim_time`. A call costs about as much for 8 rows as for 256 (a few hundred µs, measured
in docs/recording.md), so the logger buffers every entity's rows and sends them in large
batches: `take` hands the buffered rows over as one callable per `send_columns` call, which
the logger makes one at a time between its passes (so that no pass holds the pipeline up for
long), `flush` sends them at once."""

import numpy as np
import pyarrow as pa
import rerun as rr

_STRIP_TYPE = rr.components.LineStrip3DBatch._ARROW_DATATYPE


class Rows:
    """The index of the rows buffered for one or more entities logged together."""

    def __init__(self):
        self.ticks: list = []
        self.times: list = []

    def __len__(self) -> int:
        return len(self.ticks)

    def _row(self, tick: int, sim_time: float):
        self.ticks.append(tick)
        self.times.append(sim_time)

    def _index(self) -> list:
        return [
            rr.TimeColumn("tick", sequence=np.asarray(self.ticks, dtype=np.int64)),
            rr.TimeColumn("sim_time", duration=np.asarray(self.times, dtype=np.float64)),
        ]

    def take(self, recording) -> list:
        """The buffered rows (forgotten here) as callables, each sending one entity's
        columns to `recording`."""
        if not self.ticks:
            return []
        sends = self._sends(self._index(), recording)
        self._clear()
        return sends

    def _clear(self):
        self.ticks, self.times = [], []


class Scalars(Rows):
    """One `Scalars` row per added row for each of `entities` (values given together)."""

    def __init__(self, entities: list):
        super().__init__()
        self.entities = entities
        self.values: list = []

    def add(self, tick: int, sim_time: float, values):
        """One value per entity (a sequence of len(entities) numbers)."""
        self._row(tick, sim_time)
        self.values.append(values)

    def _sends(self, index, recording) -> list:
        v = np.asarray(self.values, dtype=np.float64).reshape(len(self.ticks), len(self.entities))

        def send(e, col):
            return lambda: rr.send_columns(e, indexes=index, columns=rr.Scalars.columns(scalars=col), recording=recording)

        return [send(e, v[:, i]) for i, e in enumerate(self.entities)]

    def _clear(self):
        super()._clear()
        self.values = []


class Texts(Rows):
    """`TextLog` rows of one entity."""

    def __init__(self, entity: str):
        super().__init__()
        self.entity = entity
        self.texts: list = []
        self.levels: list = []

    def add(self, tick: int, sim_time: float, text: str, level: str):
        self._row(tick, sim_time)
        self.texts.append(text)
        self.levels.append(level)

    def _sends(self, index, recording) -> list:
        entity, text, level = self.entity, self.texts, self.levels
        return [
            lambda: rr.send_columns(
                entity, indexes=index, columns=rr.TextLog.columns(text=text, level=level), recording=recording
            )
        ]

    def _clear(self):
        super()._clear()
        self.texts, self.levels = [], []


class Team(Rows):
    """The robots of every state: `world/robots` (points) and `world/robots/velocity`
    (arrows), one row each per state; `(n, 3)` arrays per row."""

    def __init__(self, points: str, arrows: str):
        super().__init__()
        self.points, self.arrows = points, arrows
        self.pos: list = []
        self.vel: list = []

    def add(self, tick: int, sim_time: float, pos, vel):
        self._row(tick, sim_time)
        self.pos.append(pos)
        self.vel.append(vel)

    def _sends(self, index, recording) -> list:
        lengths = [len(p) for p in self.pos]
        pos = np.concatenate(self.pos)
        vel = np.concatenate(self.vel)
        points, arrows = self.points, self.arrows
        return [
            lambda: rr.send_columns(
                points, indexes=index, columns=rr.Points3D.columns(positions=pos).partition(lengths), recording=recording
            ),
            lambda: rr.send_columns(
                arrows,
                indexes=index,
                columns=rr.Arrows3D.columns(origins=pos, vectors=vel).partition(lengths),
                recording=recording,
            ),
        ]

    def _clear(self):
        super()._clear()
        self.pos, self.vel = [], []


class Strips(Rows):
    """`LineStrips3D` rows of one entity: each row an `(n, length, 3)` array (n strips of
    the same length)."""

    def __init__(self, entity: str):
        super().__init__()
        self.entity = entity
        self.rows: list = []

    def add(self, tick: int, sim_time: float, strips):
        self._row(tick, sim_time)
        self.rows.append(strips)

    def _sends(self, index, recording) -> list:
        rows = self.rows
        entity = self.entity

        def send():
            # The strips as one Arrow array (rerun converts a list of arrays strip by strip,
            # about 15 times slower).
            points = np.concatenate([r.reshape(-1, 3) for r in rows]).astype(np.float32)
            ends = np.cumsum([r.shape[1] for r in rows for _ in range(r.shape[0])], dtype=np.int32)
            offsets = pa.array(np.concatenate([[0], ends]).astype(np.int32))
            flat = pa.FixedSizeListArray.from_arrays(pa.array(points.ravel()), 3)
            strips = pa.ListArray.from_arrays(offsets, flat).cast(_STRIP_TYPE)
            rr.send_columns(
                entity,
                indexes=index,
                columns=rr.LineStrips3D.columns(strips=strips).partition([len(r) for r in rows]),
                recording=recording,
            )

        return [send]

    def _clear(self):
        super()._clear()
        self.rows = []


class Ellipsoids(Rows):
    """`Ellipsoids3D` rows of one entity, one ellipsoid a row."""

    def __init__(self, entity: str):
        super().__init__()
        self.entity = entity
        self.centers: list = []
        self.half_sizes: list = []
        self.quaternions: list = []

    def add(self, tick: int, sim_time: float, center, half_sizes, xyzw):
        self._row(tick, sim_time)
        self.centers.append(center)
        self.half_sizes.append(half_sizes)
        self.quaternions.append(xyzw)

    def _sends(self, index, recording) -> list:
        entity = self.entity
        c, h, q = (np.asarray(x, dtype=np.float32) for x in (self.centers, self.half_sizes, self.quaternions))
        return [
            lambda: rr.send_columns(
                entity,
                indexes=index,
                columns=rr.Ellipsoids3D.columns(centers=c, half_sizes=h, quaternions=q),
                recording=recording,
            )
        ]

    def _clear(self):
        super()._clear()
        self.centers, self.half_sizes, self.quaternions = [], [], []


class Buffers:
    """Every entity's buffered rows, by name; flushed together."""

    def __init__(self):
        self.all: dict = {}
        self.calls = 0
        self.flushes = 0

    def add(self, name: str, rows: Rows) -> Rows:
        self.all[name] = rows
        return rows

    def take(self, recording) -> list:
        """Every entity's buffered rows as `send_columns` callables for `recording`."""
        sends = [s for r in self.all.values() for s in r.take(recording)]
        self.calls += len(sends)
        self.flushes += 1
        return sends
