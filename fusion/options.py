"""Options of `artuga fuse`, `project` and `calibrate` (one declaration each: the commands read their defaults here).

Light on purpose (no numpy, no OpenCV): the command module imports it at load time.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass
from typing import Any

FIT_MODES = ("letterbox", "crop", "stretch")
THERMAL_DEPTHS = ("plane", "lidar")
THERMAL_MODES = ("ambient", "fixed", "percentile")  # artuga.fusion.thermal
RENDER_MODES = ("intensity", "range", "depth")  # what a LiDAR image's pixel holds (fusion/lidar_render.py)
DEFAULT_MAX_RANGE = 80.0  # metres mapped to the largest code (range/depth rendering)


@dataclass(frozen=True)
class RenderConfig:
    """How `artuga project` renders a projected cloud (:func:`artuga.fusion.lidar_render.render`).

    mode: RENDER_MODES; bits: 8 or 16; max_range: metres mapped to the largest code;
    intensity_max: intensity mapped to the largest code (None: 1, 255 or 65535 by the data);
    densify: fill empty pixels from the nearest return within this many pixels (0: off).
    """

    mode: str = "intensity"
    bits: int = 8
    max_range: float = DEFAULT_MAX_RANGE
    intensity_max: float | None = None
    densify: int = 0


@dataclass(frozen=True)
class FuseConfig:
    """How a capture is fused (docs/fusion.md).

    size: output images are size x size; fit: FIT_MODES; thermal_mode: THERMAL_MODES (how
    kelvin become grey levels, artuga.fusion.thermal); thermal_range_k: the fixed mode's kelvin
    mapped onto 0-255 (None: the percentile mode); thermal_span_k: the ambient mode's kelvin
    around the frame's median mapped onto 0-255; thermal_depth: THERMAL_DEPTHS (scene depth of
    the thermal registration); thermal_densify: nearest-return dilation (px) of the per-pixel
    LiDAR depth; lidar_render: RENDER_MODES; lidar_intensity_max: intensity mapped to 255;
    lidar_max_range: metres mapped to 255 (range/depth); lidar_densify: nearest-return dilation
    of the LiDAR channel in output pixels.
    """

    size: int = 160
    fit: str = "letterbox"
    thermal_range_k: tuple[float, float] | None = (273.15, 333.15)  # None: per-frame 1-99 % stretch
    thermal_depth: str = "plane"
    thermal_densify: int = 3
    lidar_render: str = "intensity"
    lidar_intensity_max: float = 255.0
    lidar_max_range: float = DEFAULT_MAX_RANGE
    lidar_densify: int = 1
    thermal_mode: str = "ambient"
    thermal_span_k: tuple[float, float] = (-10.0, 30.0)

    def to_dict(self) -> dict[str, Any]:
        """The options as dataset.yaml's ``fuse`` block records them: the thermal mode and span
        only in the ambient mode, so a fixed or percentile dataset is recorded exactly as before
        the modes existed (``thermal_range_k`` a list, or null)."""
        d = asdict(self)
        d["thermal_range_k"] = None if self.thermal_range_k is None else list(self.thermal_range_k)
        if self.thermal_mode == "ambient":
            d["thermal_range_k"] = None
            d["thermal_span_k"] = list(self.thermal_span_k)
        else:
            if self.thermal_mode == "percentile":
                d["thermal_range_k"] = None
            del d["thermal_mode"], d["thermal_span_k"]
        return d


INTRINSIC_MODELS = ("k5", "k4", "rational")
KITTI_CAMERA = "P2"  # the KITTI projection matrix `calibrate import --kitti` reads by default


@dataclass(frozen=True)
class IntrinsicsConfig:
    """How `artuga calibrate intrinsics` solves a camera (:func:`artuga.fusion.intrinsics.calibrate_intrinsics`).

    board: inner corners COLSxROWS of a chessboard (ChArUco: squares); dictionary: ArUco dictionary of
    a ChArUco board; fix_aspect: force fx = fy; model: INTRINSIC_MODELS (k5: k1 k2 p1 p2 k3,
    k4: k3 = 0, rational: 8 coefficients).
    """

    board: str = "9x6"
    dictionary: str = "DICT_4X4_50"
    fix_aspect: bool = False
    model: str = "k5"
