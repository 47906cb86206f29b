"""/tf_static -> rigid transforms between sensor frames (docs/formats.md#conventions: T_a_b maps b to a).

A ``geometry_msgs/TransformStamped`` with ``header.frame_id = parent`` and
``child_frame_id = child`` is the child's pose in the parent: ``T_parent_child``. The
messages form a tree; :meth:`TransformTree.lookup` composes the path between any two frames
(through their common ancestor, inverting the edges walked upwards). Camera images are
stamped with their optical frame (REP 103: x right, y down, z forward), which is the
OpenCV camera frame artuga uses, so ``lookup(visual_frame, lidar_frame)`` is
``T_visual_lidar``. Quaternions go through scipy's Rotation (normalised there).
"""

from __future__ import annotations

from collections import deque
from typing import Any

import numpy as np

TF_TYPES = ("tf2_msgs/msg/TFMessage", "tf/msg/tfMessage")


def _strip(frame: str) -> str:
    return frame.lstrip("/")  # ROS 1 tf allowed a leading slash


def transform_matrix(translation: Any, rotation: Any) -> np.ndarray:
    """4x4 from a geometry_msgs Vector3 and Quaternion (x, y, z, w)."""
    from scipy.spatial.transform import Rotation

    T = np.eye(4)
    T[:3, :3] = Rotation.from_quat([rotation.x, rotation.y, rotation.z, rotation.w]).as_matrix()
    T[:3, 3] = [translation.x, translation.y, translation.z]
    return T


class TransformTree:
    """The static transforms of a bag: parent -> child edges, each T_parent_child (4, 4)."""

    def __init__(self) -> None:
        self.edges: dict[tuple[str, str], np.ndarray] = {}

    def add_message(self, msg: Any) -> None:
        """Add every transform of a tf2_msgs/TFMessage (a later one for the same edge replaces it)."""
        for t in msg.transforms:
            tr = t.transform
            self.edges[(_strip(t.header.frame_id), _strip(t.child_frame_id))] = \
                transform_matrix(tr.translation, tr.rotation)

    @property
    def frames(self) -> list[str]:
        return sorted({f for edge in self.edges for f in edge})

    def lookup(self, target: str, source: str) -> np.ndarray | None:
        """T_target_source (4, 4), or None when the two frames are not connected."""
        target, source = _strip(target), _strip(source)
        if target == source:
            return np.eye(4)
        neighbours: dict[str, list[tuple[str, np.ndarray]]] = {}
        for (parent, child), T in self.edges.items():
            neighbours.setdefault(parent, []).append((child, T))  # T_parent_child: child -> parent
            neighbours.setdefault(child, []).append((parent, np.linalg.inv(T)))
        # breadth-first from the source; acc maps the source frame into the frame reached
        seen = {source: np.eye(4)}
        queue = deque([source])
        while queue:
            frame = queue.popleft()
            for nxt, T_frame_nxt in neighbours.get(frame, []):
                if nxt in seen:
                    continue
                seen[nxt] = np.linalg.inv(T_frame_nxt) @ seen[frame]
                if nxt == target:
                    return seen[nxt]
                queue.append(nxt)
        return None
