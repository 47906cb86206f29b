"""Stochastic fog with a physical model per modality.

One fog field is drawn per image and acts on all three sensors (a fog bank in
one corner of the view is there for every sensor):

* density: ``m(x) = 1 + SPREAD * (2 n(x) - 1)``, where ``n`` is smooth noise
  in [0, 1] (a few random grid values upsampled with cv2.resize, two octaves),
  so the local optical depth is ``tau(x) = tau_mean * m(x)`` with
  ``tau_mean = -ln(1 - (1 - T_MIN) * f)`` for fog intensity ``f`` in [0, 1]:
  the mean transmission is about ``1 - f`` (``T_MIN`` at ``f = 1``).
* visual (Koschmieder): ``I = J t + A (1 - t)``, ``t = exp(-tau)``, with the
  airlight ``A`` drawn in AIRLIGHT (bright grey): contrast falls towards the
  fog's own brightness.
* thermal: long-wave infrared is scattered far less by fog droplets and haze
  than visible light, so ``t_th = exp(-THERMAL_RATIO * tau)``, and the scene is
  pulled towards the ambient level (the fog is at air temperature; the
  channel's mean stands for it): ``I = J t_th + mean(J) (1 - t_th)``.
* LiDAR: zero pixels are "no return". A return of strength ``s`` in [0, 1]
  survives with probability ``exp(-tau_l (0.5 + (1 - s)))``,
  ``tau_l = LIDAR_RATIO * tau`` (two-way attenuation: weak and far returns are
  lost first); survivors get Gaussian noise ``sigma = LIDAR_NOISE (1 - t_l)
  (0.5 + (1 - s))`` grey levels (kept >= 1), and droplets near the sensor add
  false returns at rate ``FALSE_RETURN_RATE (1 - t_l)`` per pixel with low
  values in NEAR_VALUES (weak and near). ``s = v / 255`` when the channel
  renders intensity, ``1 - v / 255`` when it renders range or depth.

Boxes are never changed.
"""

from __future__ import annotations

from collections.abc import Sequence

import cv2
import numpy as np
from artuga.augment.channels import CHANNELS, channel_index

T_MIN = 0.02
SPREAD = 0.6
AIRLIGHT = (0.78 * 255.0, 0.95 * 255.0)
THERMAL_RATIO = 0.3
LIDAR_RATIO = 0.5
LIDAR_NOISE = 24.0
FALSE_RETURN_RATE = 0.01
NEAR_VALUES = (1, 48)
LIDAR_ENCODINGS = ("intensity", "range", "depth")


def smooth_noise(height: int, width: int, rng: np.random.Generator, cells: int = 4) -> np.ndarray:
    """Smooth random field ``(H, W)`` float32, min-max scaled to [0, 1].

    Two octaves of uniform random grids (``cells+1`` and ``2*cells+1`` nodes a
    side) are upsampled bicubically to a quarter of the size and then
    bilinearly to full size (cheap, and smooth at fog scale).
    """
    sh, sw = max(2, height // 4), max(2, width // 4)
    g1 = rng.random((cells + 1, cells + 1), dtype=np.float32)
    g2 = rng.random((2 * cells + 1, 2 * cells + 1), dtype=np.float32)
    small = cv2.resize(g1, (sw, sh), interpolation=cv2.INTER_CUBIC) * np.float32(2 / 3)
    small += cv2.resize(g2, (sw, sh), interpolation=cv2.INTER_CUBIC) * np.float32(1 / 3)
    lo, hi = float(small.min()), float(small.max())
    small = (small - lo) * np.float32(1.0 / max(hi - lo, 1e-6))
    return cv2.resize(small, (width, height), interpolation=cv2.INTER_LINEAR)


def optical_depth(height: int, width: int, rng: np.random.Generator, intensity: float) -> np.ndarray:
    """Visible-light optical depth ``tau`` ``(H, W)`` float32 of fog ``intensity`` in [0, 1]."""
    f = float(np.clip(intensity, 0.0, 1.0))
    tau_mean = -np.log1p(-(1.0 - T_MIN) * f)
    n = smooth_noise(height, width, rng)
    return (n * np.float32(2 * SPREAD * tau_mean) + np.float32((1 - SPREAD) * tau_mean)).astype(np.float32)


def _to_u8(x: np.ndarray) -> np.ndarray:
    return np.clip(x + np.float32(0.5), 0, 255).astype(np.uint8)


def fog_visual(plane: np.ndarray, tau: np.ndarray, airlight: float) -> np.ndarray:
    """Koschmieder: ``J t + A (1 - t)``; plane ``(H, W)`` uint8 -> uint8."""
    t = cv2.exp(-tau)
    a = np.float32(airlight)
    return _to_u8((plane.astype(np.float32) - a) * t + a)


def fog_thermal(plane: np.ndarray, tau: np.ndarray) -> np.ndarray:
    """Contrast attenuated ``exp(-THERMAL_RATIO tau)`` towards the channel mean; ``(H, W)`` uint8."""
    t = cv2.exp(tau * np.float32(-THERMAL_RATIO))
    ambient = np.float32(cv2.mean(plane)[0])
    return _to_u8((plane.astype(np.float32) - ambient) * t + ambient)


def fog_lidar(plane: np.ndarray, tau: np.ndarray, rng: np.random.Generator, encoding: str = "intensity"
              ) -> np.ndarray:
    """Thin, perturb and add near false returns to a LiDAR rendering ``(H, W)`` uint8."""
    if encoding not in LIDAR_ENCODINGS:
        raise ValueError(f"lidar encoding must be one of {LIDAR_ENCODINGS}, got {encoding!r}")
    out = plane.copy()
    flat_out = out.reshape(-1)
    tau_l = tau.reshape(-1) * np.float32(LIDAR_RATIO)
    idx = np.flatnonzero(plane)
    if idx.size:
        v = plane.reshape(-1)[idx].astype(np.float32)
        tl = tau_l[idx]
        if encoding == "intensity":
            weight = np.float32(1.5) - v * np.float32(1 / 255)
        else:
            weight = v * np.float32(1 / 255) + np.float32(0.5)
        t = np.exp(-tl * weight)  # survival probability of each return
        keep = rng.random(idx.size, dtype=np.float32) < t
        sigma = np.float32(LIDAR_NOISE) * (1.0 - np.exp(-tl)) * weight
        noisy = v + sigma * rng.standard_normal(idx.size, dtype=np.float32)
        flat_out[idx] = np.where(keep, np.clip(noisy + np.float32(0.5), 1, 255), 0).astype(np.uint8)
    # near false returns, rate FALSE_RETURN_RATE * (1 - t_l) per pixel: thinning of a uniform process
    n = flat_out.size
    top = float(FALSE_RETURN_RATE * (1.0 - np.exp(-float(tau_l.max()))))
    k = int(rng.binomial(n, top)) if top > 0 else 0
    if k:
        pos = rng.integers(0, n, size=k)
        rate = np.float32(FALSE_RETURN_RATE) * (1.0 - np.exp(-tau_l[pos]))
        pos = pos[rng.random(k, dtype=np.float32) * np.float32(top) < rate]
        flat_out[pos] = rng.integers(NEAR_VALUES[0], NEAR_VALUES[1] + 1, size=pos.size, dtype=np.uint8)
    return out


def fog(image: np.ndarray, boxes: np.ndarray, rng: np.random.Generator, percent: float = 50.0,
        channels: Sequence[str] = CHANNELS, lidar_encoding: str = "intensity"
        ) -> tuple[np.ndarray, np.ndarray, str]:
    """Apply fog of intensity ``percent`` (0-100) to every modality.

    image ``(H, W, 3)`` uint8 -> new ``(H, W, 3)`` uint8; boxes ``(N, 4)``
    returned unchanged. Channels not named visual/thermal/lidar are left as they are.
    """
    h, w = image.shape[:2]
    tau = optical_depth(h, w, rng, percent / 100.0)
    airlight = float(rng.uniform(*AIRLIGHT))
    planes = list(cv2.split(image))
    names = list(channels)
    if "visual" in names:
        i = channel_index(names, "visual")
        planes[i] = fog_visual(planes[i], tau, airlight)
    if "thermal" in names:
        i = channel_index(names, "thermal")
        planes[i] = fog_thermal(planes[i], tau)
    if "lidar" in names:
        i = channel_index(names, "lidar")
        planes[i] = fog_lidar(planes[i], tau, rng, lidar_encoding)
    return cv2.merge(planes), np.array(boxes, dtype=np.float64).reshape(-1, 4), f"fog({percent:.1f}%)"
