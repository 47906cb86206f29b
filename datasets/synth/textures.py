"""Procedural ground maps: what each sensor sees of the ground, in world XY.

Every map covers one rectangle of the ground plane (``GroundGrid``) at one
resolution, so the visual, thermal and LiDAR renderers all sample the same world:
albedo (BGR reflectance), temperature (K), LiDAR reflectivity, specular gloss,
wave slopes (sea) and the sun-visibility (shadow) map.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np
from artuga.geometry import marker

SURFACES = ("concrete", "grass", "sea", "deck")


@dataclass(frozen=True)
class GroundGrid:
    """A ground rectangle [x0, x1] x [y0, y1] (m) sampled by ``shape`` = (rows, cols) texels."""

    x0: float
    y0: float
    x1: float
    y1: float
    shape: tuple[int, int]

    @property
    def res(self) -> float:
        return (self.x1 - self.x0) / self.shape[1]

    def axes(self) -> tuple[np.ndarray, np.ndarray]:
        """World x (m) of each texel column (cols,) and world y of each row (rows,), float32 centres."""
        x = self.x0 + (np.arange(self.shape[1], dtype=np.float32) + 0.5) * self.res
        y = self.y1 - (np.arange(self.shape[0], dtype=np.float32) + 0.5) * self.res
        return x.astype(np.float32), y.astype(np.float32)

    def texel(self, x: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """World x, y (m) -> (col, row) float32 texel coordinates (row 0 is north)."""
        col = (x - self.x0) / self.res - 0.5
        row = (self.y1 - y) / self.res - 0.5
        return col.astype(np.float32), row.astype(np.float32)

    def world_to_px(self, xy: np.ndarray) -> np.ndarray:
        """(N, 2) world points -> (N, 2) int32 pixel points for cv2 drawing."""
        col = (xy[:, 0] - self.x0) / self.res
        row = (self.y1 - xy[:, 1]) / self.res
        return np.round(np.stack([col, row], 1) * 16).astype(np.int32)  # 4 fractional bits


def sample(img: np.ndarray, cols: np.ndarray, rows: np.ndarray, border: int = cv2.BORDER_REFLECT) -> np.ndarray:
    """Bilinear lookup of ``img`` at float texel coordinates; returns an array shaped like ``cols``
    (plus the channel axis of ``img`` if any)."""
    shape = cols.shape
    n = cols.size
    if n == 0:
        return np.zeros((*shape, *img.shape[2:]), img.dtype)
    width = min(n, 4096)  # cv2.remap wants maps under 32767 on each side
    rows_n = -(-n // width)
    pad = rows_n * width - n
    c = np.pad(cols.ravel(), (0, pad)).reshape(rows_n, width)
    r = np.pad(rows.ravel(), (0, pad)).reshape(rows_n, width)
    out = cv2.remap(img, c, r, cv2.INTER_LINEAR, borderMode=border)
    return out.reshape(rows_n * width, *img.shape[2:])[:n].reshape(*shape, *img.shape[2:])


def noise(rng: np.random.Generator, grid: GroundGrid, scale_m: float) -> np.ndarray:
    """Smooth zero-mean noise with features of about ``scale_m`` metres, (rows, cols) float32."""
    rows, cols = grid.shape
    gx = int(min(cols, max(2, (grid.x1 - grid.x0) / scale_m + 2)))
    gy = int(min(rows, max(2, (grid.y1 - grid.y0) / scale_m + 2)))
    g = rng.standard_normal((gy, gx), dtype=np.float32)
    if (gy, gx) == (rows, cols):
        return g
    return cv2.resize(g, (cols, rows), interpolation=cv2.INTER_CUBIC)


@dataclass
class GroundMaps:
    """All ground maps of one frame; arrays are (rows, cols[, 3]) float32."""

    grid: GroundGrid
    albedo: np.ndarray  # BGR reflectance 0..1
    temp_k: np.ndarray  # kinetic temperature
    refl: np.ndarray  # LiDAR reflectivity (Lambertian 0..1, retro-reflective > 1)
    gloss: np.ndarray  # specular strength 0..1
    slope: np.ndarray  # (rows, cols, 2) surface slope dz/dx, dz/dy (waves)
    lit: np.ndarray  # 1 in sun, 0 in full shadow


def _fbm(rng: np.random.Generator, grid: GroundGrid, scales: list[tuple[float, float]]) -> np.ndarray:
    out = np.zeros(grid.shape, np.float32)
    for scale, amp in scales:
        if scale >= grid.res * 1.5:
            out += amp * noise(rng, grid, scale)
        else:  # below the texel size: per-texel grain
            out += amp * rng.standard_normal(grid.shape, dtype=np.float32)
    return out


def ground_maps(rng: np.random.Generator, surface: str, grid: GroundGrid, sun: float, t_air: float) -> GroundMaps:
    """Procedural maps for one ``surface`` of SURFACES; ``sun`` is the sun strength 0..1."""
    rows, cols = grid.shape
    slope = np.zeros((rows, cols, 2), np.float32)
    gloss = np.zeros(grid.shape, np.float32)
    if surface == "concrete":
        g = 0.5 + _fbm(rng, grid, [(2.5, 0.07), (0.4, 0.05), (0.06, 0.035), (0.0, 0.02)])
        stains = noise(rng, grid, 1.2)
        g = np.where(stains > 1.1, g * 0.72, g)
        g = _cracks(rng, grid, g)
        albedo = np.clip(g, 0.05, 0.95)[..., None] * np.array([0.96, 1.0, 1.04], np.float32)
        temp = t_air + sun * 14.0 * (1.0 - g) + 1.2 * noise(rng, grid, 3.0)  # as SUN_HEATING_K
        refl = 0.30 + 0.25 * (g - 0.5)
        gloss[:] = 0.04
    elif surface == "grass":
        v = _fbm(rng, grid, [(1.5, 0.22), (0.15, 0.2), (0.0, 0.18)])
        dry = np.clip(noise(rng, grid, 3.0) * 0.6, 0, 1)[..., None]
        green = np.array([0.16, 0.40, 0.24], np.float32)
        straw = np.array([0.28, 0.50, 0.56], np.float32)
        albedo = np.clip((green * (1 - dry) + straw * dry) * (1 + v[..., None]), 0.02, 0.95)
        temp = t_air + sun * 5.0 + 0.8 * noise(rng, grid, 2.0) + 1.5 * dry[..., 0] * sun
        refl = np.clip(0.55 + 0.15 * v, 0.1, 0.9)
    elif surface == "sea":
        wx, wy = grid.axes()
        height = np.zeros(grid.shape, np.float32)
        for _ in range(4):
            ang = rng.uniform(0, np.pi)
            lam = rng.uniform(0.6, 3.5)
            amp = 0.02 * lam
            k = 2 * np.pi / lam
            # phase = kx x + ky y + phi is separable: sin/cos of it from 1-D sin/cos (outer products)
            ax = k * np.cos(ang) * wx + rng.uniform(0, 2 * np.pi)
            ay = k * np.sin(ang) * wy
            sx, cx, sy, cy = np.sin(ax)[None], np.cos(ax)[None], np.sin(ay)[:, None], np.cos(ay)[:, None]
            height += amp * (sx * cy + cx * sy)
            cos_phase = cx * cy - sx * sy
            slope[..., 0] += amp * k * np.cos(ang) * cos_phase
            slope[..., 1] += amp * k * np.sin(ang) * cos_phase
        height += 0.03 * noise(rng, grid, 0.5)
        foam = np.clip((height / max(float(height.std()), 1e-6) - 1.8) * 2.0, 0, 1)
        foam *= np.clip(noise(rng, grid, 0.3) + 0.5, 0, 1)
        water = np.array([0.33, 0.24, 0.10], np.float32) * (1 + 0.1 * noise(rng, grid, 1.0))[..., None]
        albedo = water * (1 - foam[..., None]) + 0.8 * foam[..., None]
        temp = t_air - 2.5 + 0.25 * noise(rng, grid, 4.0)
        refl = 0.02 + 0.4 * foam
        gloss = 0.9 * (1 - foam)
    elif surface == "deck":
        albedo, temp, refl = _deck(rng, grid, sun, t_air)
        gloss[:] = 0.06
    else:  # pragma: no cover - guarded by the sampler
        raise ValueError(surface)
    return GroundMaps(grid, albedo.astype(np.float32), np.asarray(temp, np.float32),
                      np.asarray(refl, np.float32), gloss, slope, np.ones(grid.shape, np.float32))


def _cracks(rng: np.random.Generator, grid: GroundGrid, g: np.ndarray) -> np.ndarray:
    img = np.ones(grid.shape, np.float32)
    area = (grid.x1 - grid.x0) * (grid.y1 - grid.y0)
    for _ in range(int(min(40, 1 + area / 4))):
        p = np.array([rng.uniform(grid.x0, grid.x1), rng.uniform(grid.y0, grid.y1)])
        pts = [p]
        ang = rng.uniform(0, 2 * np.pi)
        for _ in range(8):
            ang += rng.normal(0, 0.5)
            p = p + rng.uniform(0.1, 0.5) * np.array([np.cos(ang), np.sin(ang)])
            pts.append(p)
        thick = max(1, int(round(0.006 / grid.res)))
        cv2.polylines(img, [grid.world_to_px(np.array(pts))], False, 0.55, thick, cv2.LINE_AA, shift=4)
    return g * img


def _deck(rng: np.random.Generator, grid: GroundGrid, sun: float,
          t_air: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    rows, cols = grid.shape
    base = np.array([0.42, 0.44, 0.40], np.float32) * rng.uniform(0.8, 1.15)
    wx, wy = grid.axes()  # world x of each column, y of each row: the deck's layout is separable
    plate = (np.floor(wx / 2.0)[None] * 7 + np.floor(wy)[:, None] * 13) % 5
    tint = (1 + 0.05 * (plate - 2))[..., None].astype(np.float32)
    seam = (np.abs(wx / 2.0 - np.round(wx / 2.0)) * 2.0 < 0.01)[None] | (np.abs(wy - np.round(wy)) < 0.01)[:, None]
    grain = _fbm(rng, grid, [(1.0, 0.04), (0.05, 0.03), (0.0, 0.015)])[..., None]
    albedo = base * tint * (1 + grain)
    albedo[seam] *= 0.5
    rust = np.clip(noise(rng, grid, 0.8) - 1.3, 0, 1)[..., None]
    albedo = albedo * (1 - rust) + np.array([0.10, 0.22, 0.38], np.float32) * rust
    refl = np.full(grid.shape, 0.22, np.float32)
    for _ in range(rng.integers(1, 4)):  # painted safety lines
        colour = np.array([0.08, 0.72, 0.85] if rng.random() < 0.5 else [0.85, 0.85, 0.85], np.float32)
        along_x = rng.random() < 0.5
        c = rng.uniform(grid.y0, grid.y1) if along_x else rng.uniform(grid.x0, grid.x1)
        width = rng.uniform(0.08, 0.2)
        band = np.abs((wy if along_x else wx) - c) < width / 2
        if along_x:
            albedo[band] = colour
            refl[band] = 0.75
        else:
            albedo[:, band] = colour
            refl[:, band] = 0.75
    g = albedo.mean(-1)
    temp = t_air + sun * 20.0 * (1 - g) + 0.8 * noise(rng, grid, 2.0)
    return albedo, temp, refl


def paint_decoys(rng: np.random.Generator, maps: GroundMaps, sun: float, avoid_radius: float) -> list[str]:
    """Paint per-modality distractors into the ground maps; returns their names.

    - printed look-alikes: ArUco markers of other ids and checkerboards (visual);
    - sun-heated dark plates and hot exhaust stains (thermal);
    - retro-reflective road markings (LiDAR intensity).
    Nothing is painted within ``avoid_radius`` of the pad centre.
    """
    grid = maps.grid
    names: list[str] = []

    def place(size: float) -> np.ndarray | None:
        for _ in range(20):
            c = np.array([rng.uniform(grid.x0, grid.x1), rng.uniform(grid.y0, grid.y1)])
            if np.hypot(*c) > avoid_radius + size:
                return c
        return None

    def quad(c: np.ndarray, sx: float, sy: float, ang: float) -> np.ndarray:
        ca, sa = np.cos(ang), np.sin(ang)
        pts = np.array([[-sx, -sy], [sx, -sy], [sx, sy], [-sx, sy]]) / 2
        return c + pts @ np.array([[ca, sa], [-sa, ca]])

    span = max(grid.x1 - grid.x0, grid.y1 - grid.y0)
    if rng.random() < 0.45:  # printed look-alike pattern
        size = rng.uniform(0.3, 0.9)
        c = place(size)
        if c is not None:
            names.append("lookalike")
            corners = quad(c, size, size, rng.uniform(0, 2 * np.pi))
            if rng.random() < 0.7:
                pattern = cv2.aruco.generateImageMarker(marker.aruco_dictionary(), int(rng.integers(10, 50)), 70)
            else:
                pattern = (np.indices((6, 6)).sum(0) % 2 * 255).astype(np.uint8)
                pattern = cv2.resize(pattern, (72, 72), interpolation=cv2.INTER_NEAREST)
            pattern = cv2.copyMakeBorder(pattern, 10, 10, 10, 10, cv2.BORDER_CONSTANT, value=255)
            _warp_into(maps.albedo, grid, pattern.astype(np.float32) / 255 * 0.8 + 0.04, corners, channels=3)
    for _ in range(int(rng.integers(0, 3))):  # sun-heated dark plates
        size = rng.uniform(0.4, 1.5)
        c = place(size)
        if c is None:
            continue
        names.append("hot_plate")
        poly = grid.world_to_px(quad(c, size, size * rng.uniform(0.5, 1), rng.uniform(0, np.pi)))
        mask = np.zeros(grid.shape, np.uint8)
        cv2.fillConvexPoly(mask, poly, 1, cv2.LINE_AA, shift=4)
        m = mask.astype(bool)
        maps.albedo[m] = 0.08
        maps.temp_k[m] += 8.0 + 25.0 * sun
        maps.refl[m] = 0.08
    if rng.random() < 0.3:  # hot exhaust stain (thermal only)
        c = place(0.5)
        if c is not None:
            names.append("hot_stain")
            col, row = grid.texel(np.array([c[0]]), np.array([c[1]]))
            blob = np.zeros(grid.shape, np.float32)
            cv2.circle(blob, (int(col[0]), int(row[0])), max(2, int(0.3 / grid.res)), 1.0, -1)
            blob = cv2.GaussianBlur(blob, (0, 0), max(1.0, 0.15 / grid.res))
            maps.temp_k += rng.uniform(15, 45) * blob
    if rng.random() < 0.35:  # retro-reflective road marking / sign lying flat
        c = place(1.0)
        if c is not None:
            names.append("reflective_marking")
            poly = grid.world_to_px(quad(c, rng.uniform(0.8, min(4.0, span)), rng.uniform(0.1, 0.3),
                                         rng.uniform(0, np.pi)))
            mask = np.zeros(grid.shape, np.uint8)
            cv2.fillConvexPoly(mask, poly, 1, cv2.LINE_AA, shift=4)
            m = mask.astype(bool)
            maps.albedo[m] = np.array([0.8, 0.82, 0.84], np.float32)
            maps.refl[m] = rng.uniform(1.5, 2.5)
    return names


def _warp_into(target: np.ndarray, grid: GroundGrid, pattern: np.ndarray, corners: np.ndarray,
               channels: int) -> None:
    h, w = pattern.shape[:2]
    src = np.array([[0, 0], [w, 0], [w, h], [0, h]], np.float32)
    dst = grid.world_to_px(corners).astype(np.float32) / 16
    H = cv2.getPerspectiveTransform(src, dst)
    size = (grid.shape[1], grid.shape[0])
    warped = cv2.warpPerspective(pattern, H, size, flags=cv2.INTER_AREA, borderValue=-1.0)
    m = warped >= 0
    if channels == 3:
        target[m] = warped[m][:, None]
    else:
        target[m] = warped[m]
