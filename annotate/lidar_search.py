"""Find the ArTuga pad in a LiDAR cloud without a prior pose, and score a pad pose by its pattern.

The pad's white field and ring are retro-reflective: in the cloud they are a flat, 1.12 m
square patch of high-intensity returns with the ArUco pattern's dark cells cut out of it.
Candidates are the connected patches of high returns (voxel-thinned, then linked within
CLUSTER_EPS_M) of a pad-like extent; each gives a starting pose (the patch's plane, centre
and minimum-area-rectangle axes) for the extrinsics' LiDAR detector
(``artuga.fusion.marker_lidar.fit_lidar``: plane refit,
in-plane pose by matching the reflectivity map). A pose is then *scored*: the share of the
returns on the pad top whose high/low intensity agrees with the pad's reflectivity map, best
of the four quarter turns. A true pad scores about 0.95; look-alikes (road markings, signs,
railings, reflector posts) stay well below, because none carries the ArUco pattern.

Shapes: ``xyz`` (N, 3) float64 LiDAR-frame points, ``intensity`` (N,).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np
from artuga.fusion.marker_lidar import HIGH_INTENSITY, fit_lidar
from artuga.geometry import marker
from artuga.geometry.se3 import apply, invert, rigid

CLUSTER_EPS_M = 0.2  # high returns closer than this belong to one patch
VOXEL_M = 0.05  # patches are found on one return per voxel
MIN_PATCH_POINTS = 30
PATCH_SIDE_M = (0.25, 1.8)  # extent of a patch that may be (part of) the pad
MAX_FIT_POINTS = 1500  # returns handed to the pose fit (a stride subset above this)
MIN_SCORE = 0.88  # pattern agreement below this is not the pad (look-alikes stay under ~0.7)
ON_PLANE_M = 0.045
MAP_TEXELS = 512
_SCORE_BLUR_M = 0.01


@dataclass(frozen=True)
class LidarFinding:
    """A pad pose in the LiDAR frame and how well the returns on it match the pad's pattern."""

    T_lidar_pad: np.ndarray  # (4, 4)
    score: float  # share of pad-top returns agreeing with the reflectivity map, 0..1
    n_points: int  # returns on the pad top
    plane_rms_m: float


def _high_map_blurred() -> np.ndarray:
    if "map" not in _CACHE:
        sigma = _SCORE_BLUR_M / (marker.PAD_SIZE / MAP_TEXELS)
        _CACHE["map"] = cv2.GaussianBlur(marker.retroreflective_map(MAP_TEXELS), (0, 0), sigma)
    return _CACHE["map"]


_CACHE: dict[str, np.ndarray] = {}


def _quarter_turn(k: int) -> np.ndarray:
    c, s = round(math.cos(k * math.pi / 2)), round(math.sin(k * math.pi / 2))
    return rigid(np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]], float), np.zeros(3))


def pattern_score(T_lidar_pad: np.ndarray, xyz: np.ndarray, intensity: np.ndarray) -> tuple[float, int, np.ndarray]:
    """(score, returns on the pad top, the pose turned to the best of its four quarter turns).

    A return is on the pad top when it lies within ON_PLANE_M of the top plane and inside the
    pad square; it agrees when it is high (intensity > HIGH_INTENSITY) exactly where the pad's
    reflectivity map is retro-reflective.
    """
    p = apply(invert(T_lidar_pad), xyz)
    on = (np.abs(p[:, 2] - marker.PAD_HEIGHT) < ON_PLANE_M) & (np.abs(p[:, :2]).max(1) < marker.PAD_SIZE / 2)
    n = int(on.sum())
    if n == 0:
        return 0.0, 0, T_lidar_pad
    xy, high = p[on, :2], intensity[on] > HIGH_INTENSITY
    best = (-1.0, T_lidar_pad)
    img = _high_map_blurred()
    for k in range(4):
        R = _quarter_turn(k)
        q = xy @ R[:2, :2]  # pad coordinates in the frame turned by k quarter turns
        col, row = marker.pad_texel_coords(q[:, 0], q[:, 1], MAP_TEXELS)
        m = cv2.remap(img, col.reshape(1, -1), row.reshape(1, -1), cv2.INTER_LINEAR,
                      borderMode=cv2.BORDER_CONSTANT, borderValue=0.0).ravel()
        s = float(np.mean(high == (m > 0.5)))
        if s > best[0]:
            best = (s, T_lidar_pad @ R)
    return best[0], n, best[1]


def high_patches(xyz: np.ndarray, intensity: np.ndarray) -> list[np.ndarray]:
    """Connected patches of high returns: a list of (M, 3) point arrays, largest first."""
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components
    from scipy.spatial import cKDTree

    pts = xyz[intensity > HIGH_INTENSITY]
    if len(pts) < MIN_PATCH_POINTS:
        return []
    keys = np.floor(pts / VOXEL_M).astype(np.int64)
    _, first, inverse = np.unique(keys, axis=0, return_index=True, return_inverse=True)
    reps = pts[first]
    pairs = cKDTree(reps).query_pairs(CLUSTER_EPS_M, output_type="ndarray")
    graph = coo_matrix((np.ones(len(pairs)), (pairs[:, 0], pairs[:, 1])), shape=(len(reps), len(reps)))
    _, rep_label = connected_components(graph, directed=False)
    label = rep_label[inverse.ravel()]
    sizes = np.bincount(label)
    return [pts[label == k] for k in np.argsort(-sizes) if sizes[k] >= MIN_PATCH_POINTS]


def patch_guess(pts: np.ndarray) -> tuple[np.ndarray, tuple[float, float]]:
    """A starting pad pose (4, 4) from a patch (M, 3) and the patch's in-plane extent (m, m)."""
    c = pts.mean(0)
    _, _, vt = np.linalg.svd(pts - c, full_matrices=False)
    n = vt[2] if vt[2] @ c < 0 else -vt[2]  # the normal towards the sensor
    e1 = vt[0]
    e2 = np.cross(n, e1)
    q = np.stack([(pts - c) @ e1, (pts - c) @ e2], 1).astype(np.float32)
    (rx, ry), (w, h), ang = cv2.minAreaRect(q)
    a = math.radians(ang)
    ax = math.cos(a) * e1 + math.sin(a) * e2
    centre = c + rx * e1 + ry * e2
    return rigid(np.stack([ax, np.cross(n, ax), n], 1), centre - marker.PAD_HEIGHT * n), (float(w), float(h))


def merged_patch_guesses(pts: np.ndarray, seeds: int = 3) -> list[np.ndarray]:
    """Starting poses inside a patch too large for the pad (the pad touching a road marking or a
    sign): the densest spots of the patch (most high returns within a pad's inner radius), each
    at least a pad size from the others, posed from the returns around them."""
    from scipy.spatial import cKDTree

    c = pts.mean(0)
    _, _, vt = np.linalg.svd(pts - c, full_matrices=False)
    q = np.stack([(pts - c) @ vt[0], (pts - c) @ vt[1]], 1)
    tree = cKDTree(q)
    density = np.array([len(n) for n in tree.query_ball_point(q[:: max(1, len(q) // 400)], 0.4 * marker.PAD_SIZE)])
    spots = q[:: max(1, len(q) // 400)]
    out: list[np.ndarray] = []
    taken: list[np.ndarray] = []
    for k in np.argsort(-density):
        if len(out) == seeds:
            break
        if any(np.linalg.norm(spots[k] - t) < marker.PAD_SIZE for t in taken):
            continue
        local = pts[np.linalg.norm(q - spots[k], axis=1) < 0.55 * marker.PAD_SIZE]
        if len(local) >= MIN_PATCH_POINTS:
            taken.append(spots[k])
            out.append(patch_guess(local)[0])
    return out


def _near(xyz: np.ndarray, intensity: np.ndarray, T_guess: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The returns within 1.2 pad sizes of the guessed pad centre, thinned to MAX_FIT_POINTS."""
    centre = T_guess[:3, 3] + marker.PAD_HEIGHT * T_guess[:3, 2]
    idx = np.flatnonzero(np.linalg.norm(xyz - centre, axis=1) < 1.2 * marker.PAD_SIZE)
    if len(idx) > MAX_FIT_POINTS:
        idx = idx[:: int(math.ceil(len(idx) / MAX_FIT_POINTS))]
    return xyz[idx], intensity[idx]


def fit_from_guess(xyz: np.ndarray, intensity: np.ndarray, T_guess: np.ndarray, seed: int) -> LidarFinding | None:
    """Refine a guessed pad pose on the cloud (``fit_lidar``, its RANSAC seeded with ``seed``) and score it;
    None when the fit fails."""
    pts, inten = _near(xyz, intensity, T_guess)
    fit, _ = fit_lidar(pts, inten, T_guess, seed)
    if fit is None:
        return None
    score, n, T = pattern_score(fit.T_lidar_pad, pts, inten)
    return LidarFinding(T, score, n, fit.plane_rms_m)


def search(xyz: np.ndarray, intensity: np.ndarray, seed: int,
           guesses: tuple[np.ndarray, ...] = ()) -> list[LidarFinding]:
    """Pad poses found in the cloud, best score first: from each guess (e.g. the visual pose carried
    into the LiDAR frame) and from each pad-sized patch of high returns (a patch where a pad of
    score >= MIN_SCORE was already found is not fitted again). ``seed`` seeds every fit's plane
    RANSAC (the frame's key, :func:`artuga.fusion.frame.frame_seed`): the same cloud gives the same
    poses bit for bit."""
    xyz = np.asarray(xyz, np.float64)
    intensity = np.asarray(intensity, np.float64)
    found: list[LidarFinding] = []

    def covered(T: np.ndarray) -> bool:
        return any(f.score >= MIN_SCORE and np.linalg.norm(f.T_lidar_pad[:3, 3] - T[:3, 3]) < 0.5 * marker.PAD_SIZE
                   for f in found)

    def fit(T: np.ndarray) -> None:
        f = fit_from_guess(xyz, intensity, T, seed)
        if f is not None and not any(np.linalg.norm(f.T_lidar_pad[:3, 3] - g.T_lidar_pad[:3, 3]) < 0.1
                                     and abs(f.score - g.score) < 0.02 for g in found):
            found.append(f)

    for T in guesses:
        fit(T)
    for patch in high_patches(xyz, intensity):
        T, (w, h) = patch_guess(patch)
        if min(w, h) < PATCH_SIDE_M[0]:
            continue  # a strip or a post
        for start in [T] if max(w, h) <= PATCH_SIDE_M[1] else merged_patch_guesses(patch):
            if not covered(start):
                fit(start)
    return sorted(found, key=lambda f: -f.score)
