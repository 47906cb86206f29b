"""Render one scene through the three sensors of the rig.

visual: 8-bit BGR (H, W, 3); thermal: 16-bit centi-kelvin (H, W); LiDAR: points
(N, 3) float32 in the LiDAR frame with (N,) intensity (Ouster-like reflectivity:
0..100 for diffuse surfaces, up to 255 for retro-reflectors).
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np
from artuga.datasets.synth.raycast import GROUND, OBJECT0, PAD_SIDE, PAD_TOP, SKY, Hits, Solid, cast, dot3
from artuga.datasets.synth.rig import Rig
from artuga.datasets.synth.scene import PAD, Scene, sensor_pose, world_to_sensor
from artuga.datasets.synth.textures import sample
from artuga.geometry import marker
from artuga.geometry.camera import CameraModel
from artuga.geometry.se3 import mat3

_RAY_CACHE: dict[tuple, np.ndarray] = {}
SUN_HEATING_K = 14.0  # temperature rise of a black surface in full sun


def camera_rays(cam: CameraModel) -> np.ndarray:
    """(H * W, 3) float32 unit rays in the camera frame through each pixel centre, distortion undone."""
    key = (cam.width, cam.height, cam.K.tobytes(), np.asarray(cam.dist, float).tobytes())
    if key not in _RAY_CACHE:
        xn, yn = cam.pixel_grid_rays()
        rays = np.stack([xn, yn, np.ones(len(xn))], 1)
        rays /= np.linalg.norm(rays, axis=1, keepdims=True)
        if len(_RAY_CACHE) >= 4:  # a rig has two cameras; keep memory flat across rigs
            _RAY_CACHE.clear()
        _RAY_CACHE[key] = rays.astype(np.float32)
    return _RAY_CACHE[key]


def _cull(cam: CameraModel, R: np.ndarray, C: np.ndarray, solids: list[Solid]) -> list[np.ndarray | None]:
    """Per solid, the flat indices of the pixels whose rays may hit it (None: all).

    The solid's hull points are projected with the pinhole model; the margin covers the
    (small) lens distortion of the rig's cameras.
    """
    W, H = cam.width, cam.height
    margin = 0.03 * W + 2
    out: list[np.ndarray | None] = []
    for s in solids:
        pc = world_to_sensor(s.hull_points(), R, C)
        if (pc[:, 2] <= 0.05).any():
            out.append(None)
            continue
        u, v = cam.pinhole_project(pc)
        u0, u1 = int(max(0, u.min() - margin)), int(min(W, u.max() + margin + 1))
        v0, v1 = int(max(0, v.min() - margin)), int(min(H, v.max() + margin + 1))
        if u0 >= u1 or v0 >= v1:
            out.append(np.zeros(0, np.int64))
            continue
        out.append((np.arange(v0, v1)[:, None] * W + np.arange(u0, u1)[None]).ravel())
    return out


def cast_camera(scene: Scene, cam: CameraModel, T_visual_cam: np.ndarray) -> tuple[Hits, np.ndarray]:
    """Hits of every pixel ray of ``cam``; also returns the world ray directions (N, 3)."""
    R, C = sensor_pose(scene.pose, T_visual_cam)
    d = mat3(camera_rays(cam), R.T)
    solids = [PAD, *scene.solids]
    return cast(C, d, PAD, scene.solids, _cull(cam, R, C, solids)), d


@dataclass
class SurfaceProps:
    """Per-hit material: albedo (N, 3), gloss (N,), sun visibility (N,), normals (N, 3)."""

    albedo: np.ndarray
    gloss: np.ndarray
    lit: np.ndarray
    normal: np.ndarray


def _marker_lookup(tex: list[np.ndarray], level: int, pts: np.ndarray) -> np.ndarray:
    col, row = marker.pad_texel_coords(pts[:, 0], pts[:, 1], tex[0].shape[0], level)
    return sample(tex[level], col, row, cv2.BORDER_REPLICATE)


def _groups(hits: Hits) -> dict[str, np.ndarray]:
    return {"top": np.flatnonzero(hits.sid == PAD_TOP),
            "side": np.flatnonzero(hits.sid == PAD_SIDE), "obj": np.flatnonzero(hits.sid >= OBJECT0)}


def _footprint_level(hits: Hits, idx: np.ndarray, focal: float) -> int:
    if len(idx) == 0:
        return 0
    return marker.marker_textures().level_for(float(np.median(hits.t[idx])) / focal)


def _vignette(cam: CameraModel) -> np.ndarray:
    key = ("vignette", cam.width, cam.height)
    if key not in _RAY_CACHE:
        yy, xx = np.mgrid[0:cam.height, 0:cam.width].astype(np.float32)
        r2 = ((xx - cam.width / 2) ** 2 + (yy - cam.height / 2) ** 2) / (cam.width / 2) ** 2
        _RAY_CACHE[key] = (1 - 0.18 * r2)[..., None]
    return _RAY_CACHE[key]


def render_visual(scene: Scene, rig: Rig, rng: np.random.Generator) -> tuple[np.ndarray, Hits]:
    """(H, W, 3) uint8 BGR image and the per-pixel hits."""
    cam = rig.visual
    hits, d = cast_camera(scene, cam, np.eye(4))
    g = _groups(hits)
    maps, light = scene.ground, scene.lighting
    # Ground maps are sampled at every hit point (pad-top pixels need the sun visibility there
    # too); the pad and the objects then overwrite their own, smaller, sets of pixels.
    col, row = maps.grid.texel(hits.point[:, 0], hits.point[:, 1])
    albedo = sample(maps.albedo, col, row)
    gloss = sample(maps.gloss, col, row)
    lit = sample(maps.lit, col, row)
    normal = hits.normal
    if scene.surface == "sea":
        slope = sample(maps.slope, col, row)
        nn = np.concatenate([-slope, np.ones((len(slope), 1), np.float32)], 1)
        nn /= np.sqrt(dot3(nn, nn))[:, None]
        normal = np.where((hits.sid == GROUND)[:, None], nn, normal)
    tex = marker.marker_textures()
    top = g["top"]
    level = _footprint_level(hits, top, float(cam.K[0, 0]))
    albedo[top] = _marker_lookup(tex.albedo, level, hits.point[top])[:, None]
    gloss[top] = 0.12
    albedo[g["side"]] = 0.2
    gloss[g["side"]] = 0.0
    obj = g["obj"]
    if len(scene.clutter):
        obj_k = hits.sid[obj] - OBJECT0
        table = np.array([c.albedo for c in scene.clutter], np.float32)
        albedo[obj] = table[obj_k] * (1 + 0.04 * rng.standard_normal((len(obj_k), 1), dtype=np.float32))
        gloss[obj] = np.array([0.3 if c.name in ("vehicle", "sign") else 0.05 for c in scene.clutter],
                              np.float32)[obj_k]
        lit[obj] = 1.0
    s = light.sun_dir.astype(np.float32)
    ndots = dot3(normal, s)
    irr = light.ambient * (0.6 + 0.4 * np.clip(normal[:, 2], 0, 1)) + light.sun * np.clip(ndots, 0, None) * lit
    radiance = albedo * irr[:, None]
    if light.sun > 0:
        refl_dir = 2 * ndots[:, None] * normal - s
        c = np.clip(-dot3(refl_dir, d), 0, None)
        for _ in range(4):  # c ** 16 by squaring, then c ** 80 = c ** 16 * (c ** 16) ** 4: plain multiplies
            c = c * c      # give the same bytes on every CPU, np.power's SIMD kernels do not
        spec = c * np.square(np.square(c))
        radiance += (gloss * light.sun * lit * spec * 6.0)[:, None]
    luminance = float(np.mean(radiance))
    gain = np.clip(0.32 / max(luminance, 1e-4), 0.3, 14.0) * light.exposure_bias
    img = radiance.reshape(cam.height, cam.width, 3)
    img *= _vignette(cam) * np.float32(gain)
    img = cv2.GaussianBlur(img, (3, 3), 0.6)
    img = np.sqrt(np.clip(img, 0, 4)) * np.float32(235.0)  # display gamma 2
    sigma = np.float32(1.2 + 3.0 * (gain / 14.0) ** 2) + np.float32(0.01) * img
    img += sigma * rng.standard_normal(img.shape, dtype=np.float32)
    return np.clip(img + 0.5, 0, 255).astype(np.uint8), hits


def render_thermal(scene: Scene, rig: Rig, rng: np.random.Generator, heater_dk: float) -> np.ndarray:
    """(H, W) uint16 apparent temperature in centi-kelvin."""
    cam = rig.thermal
    hits, _ = cast_camera(scene, cam, rig.T_visual_thermal)
    g = _groups(hits)
    light, maps = scene.lighting, scene.ground
    n = len(hits.t)
    col, row = maps.grid.texel(hits.point[:, 0], hits.point[:, 1])
    temp = sample(maps.temp_k, col, row)  # ground everywhere, then the pad and objects overwrite theirs
    temp[hits.sid == SKY] = light.t_sky
    emis = np.full(n, {"sea": 0.98, "deck": 0.9}.get(scene.surface, 0.95), np.float32)
    tex = marker.marker_textures()
    top = g["top"]
    level = _footprint_level(hits, top, float(cam.K[0, 0]))
    heat = _marker_lookup(tex.heat, level, hits.point[top])
    alb = _marker_lookup(tex.albedo, level, hits.point[top])
    lit_top = sample(maps.lit, col[top], row[top])
    emis[top] = 0.95
    emis[g["side"]] = 0.95
    # the sun warms dark paint and rubber more than white paint; the heaters add their own rise
    temp[top] = light.t_air + SUN_HEATING_K * light.sun * lit_top * (1.0 - alb) + heat * heater_dk
    temp[g["side"]] = light.t_air + 3.0 * light.sun
    if len(scene.clutter):
        obj_k = hits.sid[g["obj"]] - OBJECT0
        base = np.array([c.temp_k for c in scene.clutter], np.float32)[obj_k]
        facing = np.clip(mat3(hits.normal[g["obj"]], light.sun_dir), 0, None)
        temp[g["obj"]] = base + 3.0 * light.sun * facing
        emis[g["obj"]] = np.array([c.emissivity for c in scene.clutter], np.float32)[obj_k]
    apparent = emis * temp + (1 - emis) * light.t_sky
    img = apparent.reshape(cam.height, cam.width)
    img = cv2.GaussianBlur(img, (0, 0), 0.8)
    img += rig.thermal_netd_k * rng.standard_normal(img.shape, dtype=np.float32)
    img += 0.03 * rng.standard_normal((1, cam.width), dtype=np.float32)  # column fixed-pattern noise
    return np.clip(np.round(img * 100.0), 0, 65535).astype(np.uint16)


def render_lidar(scene: Scene, rig: Rig, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Points (N, 3) float32 in the LiDAR frame, intensity (N,) float32, and (N,) bool: the return is
    from the pad top."""
    lid = rig.lidar
    dirs = lid.directions().astype(np.float32)
    R, C = sensor_pose(scene.pose, rig.T_visual_lidar)
    d = mat3(dirs, R.T)
    masks: list[np.ndarray | None] = []
    for s in [PAD, *scene.solids]:  # cone culling: rays within the solid's bounding sphere
        v = np.asarray(s.centre) - C
        dist = float(np.linalg.norm(v))
        r = s.bounding_radius()
        masks.append(None if dist <= r * 1.05 else dot3(d, v / dist) > np.sqrt(1 - (r / dist) ** 2) - 1e-3)
    hits = cast(C, d, PAD, scene.solids, masks)
    g = _groups(hits)
    n = len(hits.t)
    maps = scene.ground
    col, row = maps.grid.texel(hits.point[:, 0], hits.point[:, 1])
    refl = sample(maps.refl, col, row)  # ground everywhere, as for the cameras; the rest overwrite theirs
    refl[hits.sid == SKY] = 0.0
    top = g["top"]
    tex = marker.marker_textures()
    level = tex.level_for(float(np.median(hits.t[top])) * 0.003) if len(top) else 0
    refl[top] = _marker_lookup(tex.refl, level, hits.point[top])
    refl[g["side"]] = 0.1
    if len(scene.clutter):
        refl[g["obj"]] = np.array([c.refl for c in scene.clutter], np.float32)[hits.sid[g["obj"]] - OBJECT0]
    cos_inc = np.abs(dot3(hits.normal, d))
    intensity = np.where(refl > 1.0, 100.0 * refl, 100.0 * refl * cos_inc)
    intensity *= 1 + 0.05 * rng.standard_normal(n, dtype=np.float32)
    p_drop = lid.dropout + 0.8 * (refl < 0.04) + 0.5 * (cos_inc < 0.08)
    rng_noise = lid.range_noise_m * rng.standard_normal(n, dtype=np.float32)
    r = hits.t + rng_noise
    keep = np.isfinite(hits.t) & (r >= lid.min_range_m) & (r <= lid.max_range_m) & (rng.random(n) >= p_drop)
    pts = dirs[keep] * r[keep, None]
    return pts.astype(np.float32), np.clip(intensity[keep], 0, 255).astype(np.float32), (hits.sid == PAD_TOP)[keep]
