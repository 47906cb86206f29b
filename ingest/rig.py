"""The capture's calibration.yaml: from --calibration, or from the bag (CameraInfo + /tf_static).

With ``--calibration`` the file is validated (docs/formats.md#calibration) and copied as it
is. Without it, the intrinsics come from the CameraInfo beside each image topic and the
extrinsics from /tf_static: ``T_visual_lidar`` from the visual image's frame to the cloud's
frame and ``T_visual_thermal`` from the visual to the thermal image's frame (header
frame_ids of the first messages; the CameraInfo's frame_id when an image has none). What
is missing stops the run (exit 1) with a message naming it and pointing at the ways to
give it: ``--calibration``, made with ``artuga calibrate``.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from artuga.core.errors import DataError
from artuga.ingest.camera_info import camera_from_info
from artuga.ingest.capture_io import Calibration, CameraModel, calibration_from_dict, load_calibration
from artuga.ingest.scan import TF_STATIC, Scan

HINT = ("give --calibration calibration.yaml (made with `artuga calibrate import`, `artuga calibrate intrinsics` "
        "or `artuga calibrate extrinsics`)")


def from_file(path: Path) -> tuple[Calibration, str]:
    """The validated calibration and the file's text (copied as it is)."""
    calib = load_calibration(path)
    return calib, Path(path).read_text(encoding="utf-8")


def _camera(scan: Scan, role: str) -> tuple[CameraModel, str, str]:
    """(model, camera_info topic, frame id) of one camera."""
    ts = scan.topics[role]
    found = scan.camera_info[role]
    if found is None:
        raise DataError(f"{ts.topic}: no sensor_msgs/CameraInfo topic beside it (looked for camera_info up its "
                        f"namespace); {HINT}", ts.bag)
    topic, msg = found
    width, height, K, D = camera_from_info(msg, topic, ts.bag)
    frame = ts.frame_id or str(msg.header.frame_id)
    return CameraModel(width, height, K, D), topic, frame


def from_bag(scan: Scan) -> tuple[Calibration, dict[str, Any]]:
    """Calibration from CameraInfo and /tf_static; DataError naming what is missing. -> (calibration, record)."""
    visual, v_info, v_frame = _camera(scan, "visual")
    thermal, t_info, t_frame = _camera(scan, "thermal")
    lidar = scan.topics["lidar"]
    l_frame = lidar.frame_id
    bag = scan.topics["visual"].bag
    transforms = {}
    for key, target, source, src_topic in (("T_visual_lidar", v_frame, l_frame, lidar.topic),
                                           ("T_visual_thermal", v_frame, t_frame, scan.topics["thermal"].topic)):
        if not source:
            raise DataError(f"{src_topic}: messages have an empty header frame_id, so {key} cannot be looked up "
                            f"in {TF_STATIC}; {HINT}", bag)
        T = scan.tf.lookup(target, source)
        if T is None:
            where = f"{TF_STATIC} has {scan.tf_messages} message(s), frames: {', '.join(scan.tf.frames) or 'none'}"
            raise DataError(f"no transform from {source!r} ({src_topic}) to {target!r} "
                            f"({scan.topics['visual'].topic}) for {key}; {where}; {HINT}", bag)
        transforms[key] = T
    # through the calibration.yaml validator, as if read from the file it becomes
    calib = calibration_from_dict(Calibration(visual, thermal, transforms["T_visual_lidar"],
                                              transforms["T_visual_thermal"]).to_dict(), bag)
    record = {"source": "bag", "camera_info": {"visual": v_info, "thermal": t_info},
              "frames": {"visual": v_frame, "thermal": t_frame, "lidar": l_frame}, "tf": TF_STATIC}
    return calib, record
