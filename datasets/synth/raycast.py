"""Analytic ray casting against the simulated world.

The world is the ground plane z = 0, the landing pad (an axis-aligned box) and
clutter objects: yawed boxes, vertical cylinders and yawed ellipsoids. Rays are
(N, 3) float arrays in the world frame; a miss has t = inf and surface id 0.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from artuga.geometry.se3 import mat3

SKY, GROUND, PAD_TOP, PAD_SIDE, OBJECT0 = 0, 1, 2, 3, 10
EPS = 1e-6


def dot3(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Row-wise dot product of (N, 3) arrays (b may be (3,)); faster than (a * b).sum(1)."""
    b = np.asarray(b, a.dtype)
    if b.ndim == 1:
        return a[:, 0] * b[0] + a[:, 1] * b[1] + a[:, 2] * b[2]
    return a[:, 0] * b[:, 0] + a[:, 1] * b[:, 1] + a[:, 2] * b[:, 2]


@dataclass(frozen=True)
class Solid:
    """A clutter object or the pad.

    kind: 'box' (size = full extents, centre = box centre), 'cylinder' (size =
    (r, r, h), centre at the middle of the axis) or 'ellipsoid' (size = semi-axes);
    yaw in radians about the vertical axis.
    """

    kind: str
    centre: tuple[float, float, float]
    size: tuple[float, float, float]
    yaw: float = 0.0

    def bounding_radius(self) -> float:
        s = np.asarray(self.size)
        if self.kind == "box":
            return float(np.linalg.norm(s) / 2)
        if self.kind == "cylinder":
            return float(np.hypot(s[0], s[2] / 2))
        return float(s.max())

    def hull_points(self) -> np.ndarray:
        """(M, 3) points whose convex hull contains the solid (for shadows and culling)."""
        c, s = np.asarray(self.centre), np.asarray(self.size)
        if self.kind == "box":
            local = np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)]) * s / 2
        else:
            a = np.linspace(0, 2 * np.pi, 16, endpoint=False)
            if self.kind == "cylinder":
                ring = np.stack([np.cos(a) * s[0], np.sin(a) * s[1]], 1)
                local = np.concatenate([np.c_[ring, np.full(16, -s[2] / 2)], np.c_[ring, np.full(16, s[2] / 2)]])
            else:
                rings = [np.c_[np.cos(a) * s[0] * np.cos(e), np.sin(a) * s[1] * np.cos(e), np.full(16,
                                                                                                  s[2] * np.sin(e))]
                         for e in np.linspace(-1.2, 1.2, 5)]
                local = np.concatenate(rings + [np.array([[0, 0, s[2]], [0, 0, -s[2]]])])
        cy, sy = np.cos(self.yaw), np.sin(self.yaw)
        R = np.array([[cy, -sy, 0], [sy, cy, 0], [0, 0, 1]])
        return mat3(local, R.T) + c


def _to_local(solid: Solid, o: np.ndarray, d: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    cy, sy = np.cos(solid.yaw), np.sin(solid.yaw)
    R = np.array([[cy, -sy, 0], [sy, cy, 0], [0, 0, 1]], np.float32)  # local -> world
    return mat3(o - np.asarray(solid.centre, np.float32), R), mat3(d, R), R


def intersect(solid: Solid, o: np.ndarray, d: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Nearest hit of rays o + t d with ``solid``.

    o: (3,) or (N, 3); d: (N, 3). Returns t (N,) (inf on a miss) and unit
    world normals (N, 3).
    """
    ol, dl, R = _to_local(solid, np.asarray(o, np.float32), np.asarray(d, np.float32))
    ol = np.broadcast_to(ol, dl.shape)
    s = np.asarray(solid.size, np.float32)
    n = len(dl)
    normal = np.zeros((n, 3), np.float32)
    if solid.kind == "box":
        half = s / 2
        with np.errstate(divide="ignore", invalid="ignore"):
            inv = 1.0 / np.where(np.abs(dl) < EPS, EPS, dl)
            t1 = (-half - ol) * inv
            t2 = (half - ol) * inv
        tnear = np.minimum(t1, t2)
        tfar = np.maximum(t1, t2)
        tmin = np.maximum(np.maximum(tnear[:, 0], tnear[:, 1]), tnear[:, 2])
        tmax = np.minimum(np.minimum(tfar[:, 0], tfar[:, 1]), tfar[:, 2])
        hit = (tmax >= tmin) & (tmin > EPS)
        t = np.where(hit, tmin, np.inf).astype(np.float32)
        axis = tnear.argmax(1)
        idx = np.arange(n)
        normal[idx, axis] = -np.sign(dl[idx, axis])
    elif solid.kind == "cylinder":
        r, h2 = s[0], s[2] / 2
        a = dl[:, 0] ** 2 + dl[:, 1] ** 2
        b = 2 * (ol[:, 0] * dl[:, 0] + ol[:, 1] * dl[:, 1])
        c = ol[:, 0] ** 2 + ol[:, 1] ** 2 - r * r
        disc = b * b - 4 * a * c
        with np.errstate(invalid="ignore", divide="ignore"):
            ts = (-b - np.sqrt(disc)) / (2 * a)
        zs = ol[:, 2] + ts * dl[:, 2]
        side_ok = (disc >= 0) & (a > EPS) & (ts > EPS) & (np.abs(zs) <= h2)
        ts = np.where(side_ok, ts, np.inf)
        with np.errstate(divide="ignore", invalid="ignore"):
            tc = np.where(dl[:, 2] < 0, (h2 - ol[:, 2]) / dl[:, 2], (-h2 - ol[:, 2]) / dl[:, 2])
        xc, yc = ol[:, 0] + tc * dl[:, 0], ol[:, 1] + tc * dl[:, 1]
        cap_ok = (tc > EPS) & (xc * xc + yc * yc <= r * r)
        tc = np.where(cap_ok, tc, np.inf)
        t = np.minimum(ts, tc).astype(np.float32)
        p = ol + np.where(np.isfinite(t), t, 0)[:, None] * dl
        use_cap = tc < ts
        normal[:, 0] = np.where(use_cap, 0, p[:, 0] / r)
        normal[:, 1] = np.where(use_cap, 0, p[:, 1] / r)
        normal[:, 2] = np.where(use_cap, -np.sign(dl[:, 2]), 0)
    elif solid.kind == "ellipsoid":
        os_, ds = ol / s, dl / s
        a = dot3(ds, ds)
        b = 2 * dot3(os_, ds)
        c = dot3(os_, os_) - 1
        disc = b * b - 4 * a * c
        with np.errstate(invalid="ignore"):
            t = (-b - np.sqrt(disc)) / (2 * a)
        t = np.where((disc >= 0) & (t > EPS), t, np.inf).astype(np.float32)
        p = ol + np.where(np.isfinite(t), t, 0)[:, None] * dl
        normal = p / (s * s)
        normal /= np.maximum(np.sqrt(dot3(normal, normal)), EPS)[:, None]
    else:  # pragma: no cover
        raise ValueError(solid.kind)
    return t, mat3(normal, R.T).astype(np.float32)


def _slab_candidates(box: Solid, o: np.ndarray, d: np.ndarray) -> np.ndarray:
    """Mask of rays (N, 3) from ``o`` whose segment between the box's top and bottom planes
    overlaps its footprint: a cheap, exact pre-filter for an axis-aligned, unrotated box."""
    c, s = np.asarray(box.centre, np.float32), np.asarray(box.size, np.float32) / 2
    z0, z1 = c[2] - s[2], c[2] + s[2]
    if z0 <= o[2] <= z1 or abs(o[2]) < EPS:
        return np.ones(len(d), bool)
    with np.errstate(divide="ignore", invalid="ignore"):
        ta, tb = (z1 - o[2]) / d[:, 2], (z0 - o[2]) / d[:, 2]
    ok = np.isfinite(ta) & np.isfinite(tb) & (np.maximum(ta, tb) > 0)
    ta, tb = np.where(ok, np.maximum(ta, 0), 0), np.where(ok, np.maximum(tb, 0), 0)
    for axis in (0, 1):
        pa, pb = o[axis] + ta * d[:, axis], o[axis] + tb * d[:, axis]
        ok &= (np.minimum(pa, pb) <= c[axis] + s[axis]) & (np.maximum(pa, pb) >= c[axis] - s[axis])
    return ok


@dataclass
class Hits:
    """Ray hits: t (N,), surface id (N,) int16, unit normals (N, 3), points (N, 3)."""

    t: np.ndarray
    sid: np.ndarray
    normal: np.ndarray
    point: np.ndarray


def cast(o: np.ndarray, d: np.ndarray, pad: Solid, objects: list[Solid], masks: list[np.ndarray | None] | None = None,
         ) -> Hits:
    """Cast rays from one origin ``o`` (3,) along ``d`` (N, 3) against ground, pad and objects.

    ``masks`` optionally gives, per solid in [pad, *objects], a boolean (N,) mask
    (or index array) of the rays that may hit it (view-frustum culling); None tests all rays.
    """
    o = np.asarray(o, np.float32)
    n = len(d)
    with np.errstate(divide="ignore"):
        t = np.where(d[:, 2] < -EPS, -o[2] / d[:, 2], np.inf).astype(np.float32)
    sid = np.where(np.isfinite(t), GROUND, SKY).astype(np.int16)
    normal = np.zeros((n, 3), np.float32)
    normal[:, 2] = 1.0
    solids = [pad, *objects]
    for k, solid in enumerate(solids):
        sel = None if masks is None else masks[k]
        if sel is None:
            idx = np.arange(n)
        elif sel.dtype == bool:
            idx = np.flatnonzero(sel)
        else:
            idx = sel
        if k == 0 and solid.kind == "box" and solid.yaw == 0.0 and len(idx):
            idx = idx[_slab_candidates(solid, o, d[idx])]
        if len(idx) == 0:
            continue
        tk, nk = intersect(solid, o, d[idx])
        closer = tk < t[idx]
        if not closer.any():
            continue
        j = idx[closer]
        t[j] = tk[closer]
        normal[j] = nk[closer]
        if k == 0:
            sid[j] = np.where(nk[closer][:, 2] > 0.5, PAD_TOP, PAD_SIDE)
        else:
            sid[j] = OBJECT0 + k - 1
    finite = np.isfinite(t)
    point = o + np.where(finite, t, 0)[:, None] * d
    return Hits(t, sid, normal, point.astype(np.float32))
