"""Which message types each sensor topic may carry, and one decode call per (role, type).

visual and thermal: sensor_msgs/Image or sensor_msgs/CompressedImage; lidar:
sensor_msgs/PointCloud2. :func:`decode` turns a deserialised message into what the capture
stores: an image array, or a :class:`~artuga.ingest.pointcloud2.DecodedCloud`.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from artuga.ingest import images, pointcloud2

IMAGE = "sensor_msgs/msg/Image"
COMPRESSED = "sensor_msgs/msg/CompressedImage"
POINTCLOUD2 = "sensor_msgs/msg/PointCloud2"
ROLES = ("visual", "thermal", "lidar")
ACCEPTED = {"visual": (IMAGE, COMPRESSED), "thermal": (IMAGE, COMPRESSED), "lidar": (POINTCLOUD2,)}
OPTION = {"visual": "--visual-topic", "thermal": "--thermal-topic", "lidar": "--lidar-topic"}


def decode(role: str, msgtype: str, msg: Any, topic: str, bag: Path, thermal_units: str = "kelvin",
           intensity_field: str | None = None) -> Any:
    """The capture's array (visual / thermal) or DecodedCloud (lidar) of one message."""
    if role == "lidar":
        return pointcloud2.decode_cloud(msg, topic, bag, intensity_field)
    if role == "visual":
        return images.visual_from_image(msg, topic, bag) if msgtype == IMAGE else \
            images.visual_from_compressed(msg, topic, bag)
    return images.thermal_from_image(msg, topic, bag, thermal_units) if msgtype == IMAGE else \
        images.thermal_from_compressed(msg, topic, bag)


def describe(role: str, msgtype: str, msg: Any) -> dict[str, Any]:
    """What capture.yaml records about a topic's first message (encoding / format / fields)."""
    if role == "lidar":
        return {"fields": pointcloud2.field_names(msg), "point_step": int(msg.point_step),
                "height": int(msg.height), "is_bigendian": bool(msg.is_bigendian)}
    if msgtype == IMAGE:
        return {"encoding": str(msg.encoding), "width": int(msg.width), "height": int(msg.height)}
    return {"format": str(msg.format)}
