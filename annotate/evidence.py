"""From per-sensor findings of the pad to one label: box, agreement, confidence and status.

Every sensor's finding is a pad pose carried into the visual camera through calibration.yaml
(``T_visual_pad``). The box is the bounding box of the *whole marker* (the projected edge of
the pad top, from the marker's known geometry), clipped to the image, in continuous pixel
coordinates (docs/formats.md#conventions): never the bounding box of the pattern's pixels.

Rules (docs/annotate.md#how-a-frame-is-decided):

- two findings *agree* when their boxes differ by at most ``max(AGREE_PX, AGREE_REL * size)``
  in every coordinate (size: the square root of the box area) and their unclipped pad corners
  by at most AGREE_REL of the pad's projected size (LOOSE_REL for the inner ArUco marker);
  findings whose pad lies outside the visual image agree when their projected corners do;
- the consensus is the group of agreeing findings (one per sensor) with the highest
  confidence ``1 - prod(1 - weight_s * quality_s)``; its box is the one of its most precise
  sensor (visual on the outer ArUco marker, then LiDAR, thermal, visual on the inner marker);
- the frame is positive when the consensus pad has at least ``marker.POSITIVE_MIN_FRACTION`` of its
  area in the image, or covers that share of the image (the marker's labelling rule, the one the
  simulator labels by); when the
  consensus' findings disagree on that, the most precise positive one is proposed for review;
- ``auto-accepted``: positive with confidence >= min_confidence, no contradicting finding in
  the image and not at the visibility threshold; ``empty``: no finding puts the pad in the
  image; everything else ``needs-review``, with the reason.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import cv2
import numpy as np
from artuga.geometry import marker
from artuga.geometry.camera import CameraModel
from artuga.geometry.projection import pixel_box
from artuga.geometry.se3 import apply

SENSORS = ("visual", "thermal", "lidar")
AGREE_PX = 4.0
AGREE_REL = 0.05
# the inner ArUco marker is 1/14 of the pad: its pose, carried out to the pad's edge, is looser
LOOSE_REL = {"visual_inner": 0.2}
# weight of one finding in the confidence (a single sensor never reaches 0.9, any two agreeing do)
WEIGHTS = {"visual": 0.8, "visual_inner": 0.7, "thermal": 0.7, "lidar": 0.7}
PRECISION_ORDER = ("visual", "lidar", "thermal", "visual_inner")
OUT_OF_VIEW_AGREE = 0.1  # findings outside the image agree when their corners are this share of the width apart
BORDER_MARGIN = 0.05  # visible fractions this close to the rule are left to a person
STATUSES = ("auto-accepted", "needs-review", "empty", "reviewed")


@dataclass(frozen=True)
class Finding:
    """One sensor's pad pose in the visual camera frame.

    kind: 'visual' (outer ArUco), 'visual_inner' (inner ArUco alone), 'thermal' or 'lidar';
    quality: 0..1, the sensor's own fit quality; detail: a short human-readable line.
    """

    kind: str
    T_visual_pad: np.ndarray
    quality: float
    detail: str

    @property
    def sensor(self) -> str:
        return self.kind.split("_")[0]


@dataclass
class Decision:
    """The label of one frame and why."""

    status: str
    objectness: int  # 1 positive, 0 negative
    box: np.ndarray | None  # (4,) xyxy, for a positive (or a positive proposal under review)
    confidence: float
    sensors: tuple[str, ...] = ()  # sensors whose findings make the consensus
    spread_px: float = float("nan")
    visible: float = 0.0  # share of the pad's projected area inside the image
    reasons: list[str] = field(default_factory=list)
    pose: np.ndarray | None = None  # (4, 4) T_visual_pad of the consensus' most precise finding


def projected_outline(T_visual_pad: np.ndarray, cam: CameraModel) -> np.ndarray | None:
    """(M, 2) OpenCV pixels (centres at integers) of the pad top's edge, or None when part of it is behind
    the camera."""
    pts = apply(T_visual_pad, marker.marker_outline())
    if (pts[:, 2] <= 0.05).any():
        return None
    return cam.project(pts)


def box_and_visibility(T_visual_pad: np.ndarray, cam: CameraModel) -> tuple[np.ndarray | None, float, float]:
    """(the marker's box, clipped, or None; share of the pad's area in the image; share of the image it covers).

    The box is geometry's ``pixel_box`` of the projected pad-top edge, as the simulator's ground truth.
    """
    uv = projected_outline(T_visual_pad, cam)
    if uv is None:
        return None, 0.0, 0.0
    W, H = cam.width, cam.height
    box = pixel_box(uv, W, H)
    poly = (uv + 0.5).astype(np.float32)  # continuous coordinates, where the image is [0, W] x [0, H]
    full = abs(cv2.contourArea(poly))
    clip = np.array([[0, 0], [W, 0], [W, H], [0, H]], np.float32)
    inter, _ = cv2.intersectConvexConvex(cv2.convexHull(poly), clip)
    if box is None or inter <= 0:
        return None, 0.0, 0.0
    return box, float(inter / max(full, 1e-9)), float(inter / (W * H))


def corner_spread(a: np.ndarray, b: np.ndarray, cam: CameraModel) -> float:
    """Largest pixel distance between the projected pad corners of two poses (any quarter turn)."""
    ca = cam.project(apply(a, marker.marker_outline(per_edge=1)))
    cb = cam.project(apply(b, marker.marker_outline(per_edge=1)))
    return float(min(np.linalg.norm(ca - np.roll(cb, k, axis=0), axis=1).max() for k in range(4)))


def box_spread(a: np.ndarray | None, b: np.ndarray | None) -> float:
    """Largest coordinate difference of two boxes (inf when only one exists)."""
    if a is None and b is None:
        return 0.0
    if a is None or b is None:
        return float("inf")
    return float(np.abs(a - b).max())


def tolerance(box: np.ndarray | None, kind: str) -> float:
    """Pixels two boxes may differ by and still agree, for a finding of ``kind`` with this box."""
    if box is None:
        return AGREE_PX
    rel = LOOSE_REL.get(kind, AGREE_REL)
    return max(AGREE_PX, rel * float(np.sqrt((box[2] - box[0]) * (box[3] - box[1]))))


def pad_size_px(T_visual_pad: np.ndarray, cam: CameraModel) -> float:
    """Square root of the projected pad top's area (unclipped), pixels; inf when it is behind the camera."""
    uv = projected_outline(T_visual_pad, cam)
    return float("inf") if uv is None else float(np.sqrt(abs(cv2.contourArea(uv.astype(np.float32)))))


def _agree(fa: Finding, ba: np.ndarray | None, fb: Finding, bb: np.ndarray | None, cam: CameraModel) -> bool:
    """The clipped boxes agree, and so do the unclipped pad corners (relative to the pad's projected size):
    near the ground both boxes are the whole image however far apart the two poses put the pad."""
    corners = corner_spread(fa.T_visual_pad, fb.T_visual_pad, cam)
    if ba is None and bb is None:
        return corners <= OUT_OF_VIEW_AGREE * cam.width
    rel = max(LOOSE_REL.get(fa.kind, AGREE_REL), LOOSE_REL.get(fb.kind, AGREE_REL))
    size = min(pad_size_px(fa.T_visual_pad, cam), pad_size_px(fb.T_visual_pad, cam))
    return box_spread(ba, bb) <= max(tolerance(ba, fa.kind), tolerance(bb, fb.kind)) and \
        corners <= max(AGREE_PX, rel * size)


def confidence(findings: list[Finding]) -> float:
    miss = 1.0
    for f in findings:
        miss *= 1.0 - WEIGHTS[f.kind] * float(np.clip(f.quality, 0.0, 1.0))
    return 1.0 - miss


def _groups(findings: list[Finding], boxes: list[np.ndarray | None], cam: CameraModel) -> list[list[int]]:
    """For each finding, the best group of agreeing findings (one per sensor) that contains it."""
    out = []
    for i in range(len(findings)):
        group = [i]
        for j in sorted(range(len(findings)), key=lambda j: -WEIGHTS[findings[j].kind] * findings[j].quality):
            if j == i or any(findings[k].sensor == findings[j].sensor for k in group):
                continue
            if all(_agree(findings[k], boxes[k], findings[j], boxes[j], cam) for k in group):
                group.append(j)
        out.append(group)
    return out


def decide(findings: list[Finding], cam: CameraModel, min_confidence: float,
           min_visible: float = marker.POSITIVE_MIN_FRACTION) -> Decision:
    """The label of a frame from its findings (see the module docstring for the rules)."""
    if not findings:
        return Decision("empty", 0, None, 1.0, reasons=["no sensor found the marker"])
    measured = [box_and_visibility(f.T_visual_pad, cam) for f in findings]
    boxes = [m[0] for m in measured]
    groups = _groups(findings, boxes, cam)
    best = max(groups, key=lambda g: (confidence([findings[k] for k in g]), len(g)))
    members = [findings[k] for k in best]
    conf = confidence(members)
    def is_positive(k: int) -> bool:
        return measured[k][0] is not None and (measured[k][1] >= min_visible or measured[k][2] >= min_visible)

    reasons: list[str] = []
    lead = min(best, key=lambda k: PRECISION_ORDER.index(findings[k].kind))
    says_positive = [k for k in best if is_positive(k)]
    if says_positive and len(says_positive) < len(best):  # propose the box, and let a person decide
        reasons.append("the agreeing sensors disagree on whether enough of the marker is in view")
        lead = min(says_positive, key=lambda k: PRECISION_ORDER.index(findings[k].kind))
    box, visible, cover = measured[lead]
    positive = is_positive(lead)
    sensors = tuple(s for s in SENSORS if any(f.sensor == s for f in members))
    in_group = set(best)
    spread = max((box_spread(boxes[a], boxes[b]) for a in best for b in best if a < b), default=0.0)
    others = [k for k in range(len(findings)) if k not in in_group and boxes[k] is not None
              and not _agree(findings[k], boxes[k], findings[lead], box, cam)]
    for k in others:
        f = findings[k]
        reasons.append(f"{f.sensor} puts the marker elsewhere ({box_spread(boxes[k], box):.0f} px away: {f.detail})")
    pose = findings[lead].T_visual_pad
    if not positive:
        if others or reasons:
            return Decision("needs-review", 0, None, 1.0 - conf, sensors, spread, visible, reasons, pose)
        why = "the marker is outside the visual image" if box is None else \
            f"only {visible:.0%} of the marker is in view (the rule is {min_visible:.0%})"
        near = abs(visible - min_visible) < BORDER_MARGIN and box is not None
        status = "needs-review" if near else "empty"
        return Decision(status, 0, None, conf, sensors, spread, visible,
                        [f"{why}, found by {' and '.join(sensors)}"], pose)
    if abs(visible - min_visible) < BORDER_MARGIN and cover < min_visible + BORDER_MARGIN:
        reasons.append(f"{visible:.0%} of the marker is in view, at the {min_visible:.0%} rule")
    if len(members) == 1:
        silent = [s for s in SENSORS if not any(f.sensor == s for f in findings)]
        reasons.append(f"only {members[0].sensor} supports this box" +
                       (f" ({' and '.join(silent)} found no marker)" if silent else ""))
    if conf < min_confidence:
        reasons.append(f"confidence {conf:.2f} is below {min_confidence:.2f}")
    status = "needs-review" if reasons else "auto-accepted"
    return Decision(status, 1, box, conf, sensors, spread, visible, reasons, pose)
