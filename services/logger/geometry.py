"""Geometry the logger draws from a plan: the IRIS region's edges and the ellipsoid's
orientation."""

import itertools
import math

import numpy as np

# The most faces whose region is drawn (the triples of faces grow as n^3: 64 faces, 41,664
# triples, take about 0.1 s).
MAX_REGION_FACES = 64
_TRIPLES: dict = {}


def region_edges(a, b, tol=1e-7) -> np.ndarray:
    """Edges of the bounded polytope {x : a x <= b} (IRIS region) as segments, an (k, 2, 3)
    array.

    Vertices are the feasible intersections of three faces; two vertices are joined when
    they share two faces. Empty when the polytope is empty, unbounded or degenerate, and
    above MAX_REGION_FACES faces (the ellipsoid is still drawn).
    """
    none = np.zeros((0, 2, 3))
    n = len(b)
    if n < 4 or n > MAX_REGION_FACES or a.shape != (n, 3) or not (np.all(np.isfinite(a)) and np.all(np.isfinite(b))):
        return none
    tri = _TRIPLES.get(n)
    if tri is None:
        tri = _TRIPLES[n] = np.array(list(itertools.combinations(range(n), 3)))
    scale = 1.0 + np.abs(b).max()
    m = a[tri]
    ok = np.abs(np.linalg.det(m)) > 1e-12
    if not ok.any():
        return none
    v = np.linalg.solve(m[ok], b[tri[ok]][..., None])[..., 0]
    v = v[np.all(v @ a.T <= b + tol * scale, axis=1)]
    if len(v) == 0:
        return none
    # The same corner reached by several triples of faces counts once.
    _, first = np.unique(np.round(v / (1e-6 * scale)), axis=0, return_index=True)
    v = v[first]
    active = (np.abs(v @ a.T - b) <= tol * scale).astype(np.int32)
    i, j = np.nonzero(np.triu(active @ active.T >= 2, k=1))
    return np.stack([v[i], v[j]], axis=1)


def quaternion(r):
    """xyzw of the rotation matrix r."""
    w = math.sqrt(max(0.0, 1 + r[0, 0] + r[1, 1] + r[2, 2])) / 2
    x = math.copysign(math.sqrt(max(0.0, 1 + r[0, 0] - r[1, 1] - r[2, 2])) / 2, r[2, 1] - r[1, 2])
    y = math.copysign(math.sqrt(max(0.0, 1 - r[0, 0] + r[1, 1] - r[2, 2])) / 2, r[0, 2] - r[2, 0])
    z = math.copysign(math.sqrt(max(0.0, 1 - r[0, 0] - r[1, 1] + r[2, 2])) / 2, r[1, 0] - r[0, 1])
    return [x, y, z, w]
