"""The ArTuga landing marker: an ArUco pattern with heated elements and
retro-reflective parts, printed on the top of a slightly raised pad.

The one definition of the marker: the simulator renders it, ``calibrate extrinsics``
detects it, auto-annotation looks for it. Pad frame: origin at the pad centre on the
ground, x east, y north, z up; the pad top is the plane z = PAD_HEIGHT.

Layout (pad coordinates in metres, origin at the pad centre, x east, y north):

- pad top: PAD_SIZE square, dark rubber;
- white field of FIELD_SIZE with the outer ArUco marker (DICT_5X5_50, id
  OUTER_ID, BIG_SIZE wide); its centre cell is white and carries the inner
  marker (id INNER_ID) so that the pattern stays detectable from 8 m down to
  below 1 m;
- retro-reflective parts (high LiDAR intensity): the white field is printed on white
  retro-reflective sheeting, and a grey retro-reflective ring runs between the white
  field and the pad edge, so the pattern itself shows in the LiDAR intensity;
- five heated elements: one in each corner of the ring and one in the middle of
  the +x edge (the asymmetric one gives the orientation in thermal).

When a frame shows the marker (its label, docs/formats.md#capture): POSITIVE_MIN_FRACTION of the
pad top's projected area is seen, or the seen part covers that share of the image. The simulator
labels its ground truth by it and auto-annotation decides by it.

Object points for pose estimation (:func:`aruco_object_points`, :func:`heater_object_points`,
:func:`pad_grid_points`) and the pad-top maps (:func:`marker_textures`: visual albedo,
heater coverage, LiDAR reflectivity) are given in the pad frame.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass

import cv2
import numpy as np

PAD_SIZE = 1.2
PAD_HEIGHT = 0.08
FIELD_SIZE = 1.0
BIG_SIZE = 0.84
DICTIONARY = cv2.aruco.DICT_5X5_50
DICTIONARY_NAME = "DICT_5X5_50"
OUTER_ID = 0
INNER_ID = 3
MARKER_IDS = (OUTER_ID, INNER_ID)
HEATER_SIZE = 0.08
RING_WIDTH = 0.06  # the grey retro-reflective ring between the white field and the pad edge
TEXTURE_PX = 2048
# a frame is a positive when at least this share of the pad top's projected area is seen in the visual
# image, or the seen part covers at least this share of the image (very low frames)
POSITIVE_MIN_FRACTION = 0.3

# albedo (visual reflectance, 0..1), LiDAR reflectivity (0..1 Lambertian, > 1 retro-reflective)
ALBEDO_PAD, ALBEDO_WHITE, ALBEDO_BLACK, ALBEDO_HEATER, ALBEDO_RING = 0.16, 0.86, 0.045, 0.35, 0.55
REFL_PAD, REFL_WHITE, REFL_BLACK, REFL_RING, REFL_HEATER = 0.10, 1.6, 0.05, 2.4, 0.30


def heater_centres() -> np.ndarray:
    """(5, 2) centres of the heated elements in pad coordinates (m)."""
    c = (FIELD_SIZE + PAD_SIZE) / 4.0
    return np.array([[c, c], [-c, c], [-c, -c], [c, -c], [c, 0.0]])


def aruco_dictionary() -> cv2.aruco.Dictionary:
    return cv2.aruco.getPredefinedDictionary(DICTIONARY)


def inner_marker_size() -> float:
    """Side (m) of the inner marker INNER_ID, printed in the outer marker's white centre cell."""
    return 0.72 * (BIG_SIZE / (aruco_dictionary().markerSize + 2))


def aruco_object_points() -> dict[int, np.ndarray]:
    """Per ArUco id, the (4, 3) pad-frame corners in OpenCV order (TL, TR, BR, BL of the marker image).

    Texture rows run north-up, so the marker image's top-left corner is at (-s/2, +s/2).
    """
    out = {}
    for mid, side in ((OUTER_ID, BIG_SIZE), (INNER_ID, inner_marker_size())):
        h = side / 2.0
        out[mid] = np.array([[-h, h, 0], [h, h, 0], [h, -h, 0], [-h, -h, 0]], float) + [0, 0, PAD_HEIGHT]
    return out


def heater_object_points() -> np.ndarray:
    """(5, 3) pad-frame centres of the heated elements on the pad top (the fifth is the asymmetric one)."""
    c = heater_centres()
    return np.concatenate([c, np.full((5, 1), PAD_HEIGHT)], 1)


def pad_grid_points() -> np.ndarray:
    """(13, 3) pad-top points (corners, edge middles, a ring of 4 and the centre) for 3D-3D fits."""
    h, q = PAD_SIZE / 2, PAD_SIZE / 4
    xy = [(sx * h, sy * h) for sx in (-1, 1) for sy in (-1, 1)] + [(h, 0), (-h, 0), (0, h), (0, -h)]
    xy += [(sx * q, sy * q) for sx in (-1, 1) for sy in (-1, 1)] + [(0, 0)]
    return np.array([[x, y, PAD_HEIGHT] for x, y in xy])


@dataclass(frozen=True)
class MarkerTextures:
    """Pad-top maps at several resolutions (level 0 = TEXTURE_PX square over PAD_SIZE).

    albedo: list of (n, n) float32; heat: (n, n) float32 in 0..1 (heater coverage);
    black: (n, n) float32 in 0..1 (black-paint coverage, warms in the sun);
    refl: (n, n) float32 LiDAR reflectivity.
    """

    albedo: list[np.ndarray]
    heat: list[np.ndarray]
    black: list[np.ndarray]
    refl: list[np.ndarray]

    def level_for(self, metres_per_pixel: float) -> int:
        """The pyramid level whose texel is closest to (not larger than 2x) the pixel footprint."""
        texel = PAD_SIZE / TEXTURE_PX
        level = int(np.floor(np.log2(max(metres_per_pixel / texel, 1.0))))
        return min(level, len(self.albedo) - 1)


def _to_px(v: float, n: int) -> int:
    return int(round((v / PAD_SIZE + 0.5) * n))


@functools.lru_cache(maxsize=2)
def marker_textures(n: int = TEXTURE_PX) -> MarkerTextures:
    """Build (deterministically) the pad-top texture pyramid."""
    dictionary = aruco_dictionary()
    albedo = np.full((n, n), ALBEDO_PAD, np.float32)
    refl = np.full((n, n), REFL_PAD, np.float32)
    black = np.zeros((n, n), np.float32)
    heat = np.zeros((n, n), np.float32)

    f0, f1 = _to_px(-FIELD_SIZE / 2, n), _to_px(FIELD_SIZE / 2, n)
    r0, r1 = _to_px(-(FIELD_SIZE / 2 + RING_WIDTH), n), _to_px(FIELD_SIZE / 2 + RING_WIDTH, n)
    refl[r0:r1, r0:r1] = REFL_RING
    albedo[r0:r1, r0:r1] = ALBEDO_RING  # grey retro-reflective tape
    albedo[f0:f1, f0:f1] = ALBEDO_WHITE
    refl[f0:f1, f0:f1] = REFL_WHITE

    cells = dictionary.markerSize + 2
    b0, b1 = _to_px(-BIG_SIZE / 2, n), _to_px(BIG_SIZE / 2, n)
    big = cv2.aruco.generateImageMarker(dictionary, OUTER_ID, cells)
    big = cv2.resize(big, (b1 - b0, b1 - b0), interpolation=cv2.INTER_NEAREST)
    is_black = big < 128
    inner = inner_marker_size()
    i0, i1 = _to_px(-inner / 2, n), _to_px(inner / 2, n)
    small = cv2.aruco.generateImageMarker(dictionary, INNER_ID, cells)
    small = cv2.resize(small, (i1 - i0, i1 - i0), interpolation=cv2.INTER_NEAREST) < 128
    is_black[i0 - b0:i1 - b0, i0 - b0:i1 - b0] = small
    region = (slice(b0, b1), slice(b0, b1))
    albedo[region] = np.where(is_black, ALBEDO_BLACK, ALBEDO_WHITE)
    refl[region] = np.where(is_black, REFL_BLACK, REFL_WHITE)
    black[region] = is_black.astype(np.float32)

    hs = HEATER_SIZE / 2
    for cx, cy in heater_centres():
        # image rows grow with -y (north up in the texture), columns with +x
        x0, x1 = _to_px(cx - hs, n), _to_px(cx + hs, n)
        y0, y1 = _to_px(-cy - hs, n), _to_px(-cy + hs, n)
        heat[y0:y1, x0:x1] = 1.0
        albedo[y0:y1, x0:x1] = ALBEDO_HEATER
        refl[y0:y1, x0:x1] = REFL_HEATER
    heat = cv2.GaussianBlur(heat, (0, 0), n * 0.012)  # heat spreads into the pad around each element

    levels: dict[str, list[np.ndarray]] = {"albedo": [albedo], "heat": [heat], "black": [black], "refl": [refl]}
    while levels["albedo"][-1].shape[0] > 32:
        for key in levels:
            levels[key].append(cv2.pyrDown(levels[key][-1]))
    return MarkerTextures(**levels)


def retroreflective_map(n: int = 512) -> np.ndarray:
    """(n, n) float32 map of the pad top, 1 on its retro-reflective parts (white field and ring: LiDAR
    reflectivity > 1, the high-intensity returns), 0 elsewhere; texels as :func:`pad_texel_coords`."""
    return (marker_textures(n).refl[0] > 1.0).astype(np.float32)


def pad_texel_coords(x: np.ndarray, y: np.ndarray, size: int, level: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """Pad coordinates (m) -> texel coordinates (col, row), float32, of pyramid ``level`` of a
    texture whose level 0 is ``size`` texels square.

    Level 0 texel i is centred on (i + 0.5) / size of the pad; ``cv2.pyrDown`` centres level-L
    texel i on level-0 texel 2^L i, so level-L coordinates are level-0 coordinates / 2^L.
    """
    scale = 1.0 / (1 << level)
    col = ((x / PAD_SIZE + 0.5) * size - 0.5) * scale
    row = ((-y / PAD_SIZE + 0.5) * size - 0.5) * scale
    return col.astype(np.float32), row.astype(np.float32)


def marker_outline(z: float = PAD_HEIGHT, per_edge: int = 16) -> np.ndarray:
    """(4 * per_edge, 3) points along the edge of the pad top, world frame (pad at origin)."""
    h = PAD_SIZE / 2
    s = np.linspace(-h, h, per_edge, endpoint=False)
    edges = [np.stack([s, np.full_like(s, -h)], 1), np.stack([np.full_like(s, h), s], 1),
             np.stack([-s, np.full_like(s, h)], 1), np.stack([np.full_like(s, -h), -s], 1)]
    xy = np.concatenate(edges)
    return np.concatenate([xy, np.full((len(xy), 1), z)], 1)
