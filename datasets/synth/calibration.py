"""`artuga synth --calibration`: captures of the ArTuga pad seen from many poses, for
solving the rig's extrinsics (``artuga calibrate extrinsics``) and measuring the error.

Every frame has the whole pad in view of the visual and thermal cameras, at 2-5 m
altitude with the camera tilted by up to TILT_LIMIT_DEG in roll and pitch (so the
pad is seen from varied directions and the extrinsic problem is well conditioned),
in daylight, over a dry surface, with at most MAX_CLUTTER clutter objects and no tarp.

The capture's ``calibration.yaml`` holds the true intrinsics but only the nominal
mounting extrinsics (the LiDAR's mounting rotation with zero translation, and the
identity for the thermal camera); ``calibration_truth.yaml`` holds the true rig.
"""

from __future__ import annotations

import math

import numpy as np
from artuga.datasets.synth.rig import R_CAMERA_FROM_LIDAR_MOUNT, Rig
from artuga.datasets.synth.scene import (
    PAD,
    Lighting,
    Pose,
    Scene,
    footprint_grid,
    ray_to_ground,
    sample_clutter,
    sensor_pose,
    shadow_map,
    world_to_sensor,
)
from artuga.datasets.synth.textures import ground_maps
from artuga.geometry import marker
from artuga.geometry.calibration import Calibration
from artuga.geometry.se3 import rigid

TRUTH_FILE = "calibration_truth.yaml"
ALTITUDE_RANGE = (2.2, 5.0)
TILT_LIMIT_DEG = 25.0
MAX_CLUTTER = 2
IN_VIEW_MARGIN = 0.04  # the pad outline stays this fraction of the image size inside every edge


def nominal_calibration(rig: Rig) -> Calibration:
    """True intrinsics, nominal (as-designed) extrinsics: what one knows before calibrating."""
    return Calibration(rig.visual, rig.thermal, rigid(R_CAMERA_FROM_LIDAR_MOUNT, [0.0, 0.0, 0.0]), np.eye(4))


def _outline_inside(pose: Pose, rig: Rig) -> bool:
    """True when the pad-top outline projects inside both cameras with IN_VIEW_MARGIN."""
    pts = marker.marker_outline(per_edge=4)
    for cam, T in ((rig.visual, np.eye(4)), (rig.thermal, rig.T_visual_thermal)):
        R, C = sensor_pose(pose, T)
        pc = world_to_sensor(pts, R, C)
        if (pc[:, 2] <= 0.3).any():
            return False
        uv = cam.project(pc)
        mx, my = IN_VIEW_MARGIN * cam.width, IN_VIEW_MARGIN * cam.height
        if (uv[:, 0] < mx).any() or (uv[:, 0] > cam.width - mx).any() or (uv[:, 1] < my).any() \
                or (uv[:, 1] > cam.height - my).any():
            return False
    return True


def sample_calibration_pose(rng: np.random.Generator, rig: Rig) -> Pose:
    """A pose with the whole pad in view of both cameras, tilted by up to TILT_LIMIT_DEG."""
    W, H = rig.visual.width, rig.visual.height
    for _ in range(400):
        alt = float(rng.uniform(*ALTITUDE_RANGE))
        yaw = float(rng.uniform(0, 360))
        roll, pitch = (float(v) for v in rng.uniform(-TILT_LIMIT_DEG, TILT_LIMIT_DEG, 2))
        u, v = rng.uniform(0.35, 0.65) * W, rng.uniform(0.35, 0.65) * H
        hit = ray_to_ground(Pose(0.0, 0.0, alt, yaw, roll, pitch), rig, u, v, marker.PAD_HEIGHT)
        if hit is None:
            continue
        pose = Pose(float(-hit[0]), float(-hit[1]), alt, yaw, roll, pitch)
        if _outline_inside(pose, rig):
            return pose
    return Pose(0.0, 0.0, 3.5, 0.0, 0.0, 0.0)


def sample_calibration_scene(rng: np.random.Generator, rig: Rig) -> Scene:
    """A calibration frame's scene: daylight, a dry surface, few clutter objects, no tarp."""
    el, az = math.radians(float(rng.uniform(40, 70))), float(rng.uniform(0, 2 * np.pi))
    sun_dir = np.array([math.cos(el) * math.cos(az), math.cos(el) * math.sin(az), math.sin(el)])
    lighting = Lighting("day", sun_dir, 1.0, 0.3, float(2 ** rng.uniform(-0.3, 0.3)), float(rng.uniform(285, 300)))
    surface = str(rng.choice(["concrete", "grass", "deck"]))
    pose = sample_calibration_pose(rng, rig)
    grid = footprint_grid(pose, rig)
    maps = ground_maps(rng, surface, grid, lighting.sun, lighting.t_air)
    clutter = sample_clutter(rng, grid, pose, lighting, "calibration")[:MAX_CLUTTER]
    maps.lit = shadow_map(grid, [PAD, *[c.solid for c in clutter]], lighting.sun_dir).astype(np.float32)
    maps.temp_k -= (1.0 - maps.lit) * 6.0 * lighting.sun
    return Scene(pose, lighting, surface, maps, clutter, "calibration", [])
