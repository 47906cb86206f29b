"""Real ROS bags for the ingest tests and benchmark, written with rosbags' own writers.

:func:`write_capture_bag` turns a capture folder (docs/formats.md#capture) into a ROS 1 .bag,
a ROS 2 sqlite3 bag or a ROS 2 mcap bag, the way a recorder on a real rig would: header
stamps from frames.csv (plus per-sensor jitter), log times later than the stamps by a
random transport delay (so the bag's order is not the stamps' order), dropped messages,
CameraInfo beside each image topic and the rig's extrinsics on /tf_static through a
``base_link``. :class:`BagSpec` says what to write; the returned :class:`BagTruth` says
which sets are complete and which stamps went in.

Nothing here is artuga code: the message layouts are built from rosbags' typestores, and
the decoding under test lives in artuga.ingest.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import cv2
import numpy as np
import yaml
from rosbags.rosbag1 import Writer as Writer1
from rosbags.rosbag2 import StoragePlugin
from rosbags.rosbag2 import Writer as Writer2
from rosbags.rosbag2.enums import CompressionFormat, CompressionMode
from rosbags.typesys import Stores, get_types_from_msg, get_typestore
from scipy.spatial.transform import Rotation

BASE_NS = 1_700_000_000 * 10**9
VISUAL_TOPIC = "/rig/visual/image_raw"
THERMAL_TOPIC = "/rig/thermal/image_raw"
LIDAR_TOPIC = "/rig/lidar/points"
IMAGE = "sensor_msgs/msg/Image"
COMPRESSED = "sensor_msgs/msg/CompressedImage"
CLOUD = "sensor_msgs/msg/PointCloud2"
INFO = "sensor_msgs/msg/CameraInfo"
TF = "tf2_msgs/msg/TFMessage"
FRAME_IDS = {"visual": "visual_optical", "thermal": "thermal_optical", "lidar": "lidar"}
# T_base_visual: a nadir camera under a drone body (x forward, z up): rotate 180 deg about x
T_BASE_VISUAL = np.array([[1.0, 0, 0, 0.10], [0, -1.0, 0, 0.0], [0, 0, -1.0, -0.05], [0, 0, 0, 1.0]])

# PointCloud2 layouts: field name -> (offset, datatype, count); point_step; row padding
#   datatype: 1 INT8 2 UINT8 3 INT16 4 UINT16 5 INT32 6 UINT32 7 FLOAT32 8 FLOAT64
LAYOUTS: dict[str, dict[str, Any]] = {
    "packed": {"fields": {"x": (0, 7), "y": (4, 7), "z": (8, 7), "intensity": (12, 7)}, "point_step": 16},
    # Ouster-like: a 4-byte gap after z, more fields after intensity, 48-byte points
    "ouster": {"fields": {"x": (0, 7), "y": (4, 7), "z": (8, 7), "intensity": (16, 7), "t": (20, 6),
                          "reflectivity": (24, 4), "ring": (26, 4), "ambient": (28, 4), "range": (32, 6)},
               "point_step": 48},
    "float64": {"fields": {"intensity": (0, 7), "x": (8, 8), "y": (16, 8), "z": (24, 8)}, "point_step": 32},
}
DTYPES = {1: "i1", 2: "u1", 3: "i2", 4: "u2", 5: "i4", 6: "u4", 7: "f4", 8: "f8"}


@dataclass
class BagSpec:
    """What to write. ``drop`` maps a modality to the capture frame indices whose message is left out."""

    storage: str = "ros1"  # ros1 | sqlite3 | mcap
    visual_encoding: str = "bgr8"  # bgr8 | rgb8 | mono8 | jpeg | png
    thermal_encoding: str = "mono16"  # mono16 | 16UC1 | 32FC1 (kelvin) | 32FC1C (Celsius) | png
    cloud_layout: str = "ouster"
    cloud_bigendian: bool = False
    cloud_rows: int = 1  # > 1: an organised cloud with padded rows
    image_row_padding: int = 0  # bytes after each image row (step > width * bpp)
    jitter_ms: float = 8.0  # |header stamp - visual stamp| of thermal and LiDAR, at most
    delay_ms: float = 250.0  # log time = stamp + uniform(0, delay_ms)
    late: dict[str, int] = field(default_factory=dict)  # modality -> frame recorded 3 s late
    drop: dict[str, set[int]] = field(default_factory=dict)
    camera_info: bool = True
    tf_static: bool = True
    tf_missing: str | None = None  # 'lidar' or 'thermal': leave that transform out
    seed: int = 0
    frames: Iterable[int] | None = None  # capture frames to write (default all)
    repeat: int = 1  # write the capture's frames this many times over (benchmark)
    compression: str | None = None  # ros1: 'lz4' or 'bz2' chunks; ros2: 'message' or 'file' (zstd)


@dataclass
class BagTruth:
    """What went in: stamps (ns) per modality and frame, and the complete sets in stamp order."""

    stamps: dict[str, dict[int, int]]
    logs: dict[str, dict[int, int]]
    complete: list[int]  # message indices (frame index * repeat) with all three present
    source: list[int]  # capture frame of each written visual message index
    incomplete: list[int]


_SYNTH: dict[tuple, Path] = {}


def synth_capture(tmp_path_factory, frames: int = 6, size: tuple[int, int] = (320, 240), seed: int = 5,
                  calibration: bool = False) -> Path:
    """A small `artuga synth` capture, made once per test session for each set of arguments."""
    from artuga.datasets.synth.generate import SynthConfig, generate_capture

    key = (frames, size, seed, calibration)
    if key not in _SYNTH:
        out = tmp_path_factory.mktemp("ingest_synth") / "capture"
        generate_capture(out, SynthConfig(frames=frames, seed=seed, visual_size=size, calibration=calibration),
                         workers=2 if calibration else 1)
        _SYNTH[key] = out
    return _SYNTH[key]


def typestore_for(storage: str):
    if storage == "ros1":
        store = get_typestore(Stores.ROS1_NOETIC)
        store.register(get_types_from_msg("geometry_msgs/TransformStamped[] transforms", TF))
        return store
    return get_typestore(Stores.ROS2_HUMBLE)


def _header(store, stamp_ns: int, frame_id: str):
    T = store.types
    kwargs = {"stamp": T["builtin_interfaces/msg/Time"](sec=stamp_ns // 10**9, nanosec=stamp_ns % 10**9),
              "frame_id": frame_id}
    if "seq" in T["std_msgs/msg/Header"].__dataclass_fields__:
        kwargs["seq"] = 0
    return T["std_msgs/msg/Header"](**kwargs)


def image_msg(store, img: np.ndarray, encoding: str, stamp_ns: int, frame_id: str, row_padding: int = 0,
              big_endian: bool = False):
    """sensor_msgs/Image of ``img`` (H, W[, C]) already in ``encoding``'s channel order and dtype."""
    h, w = img.shape[:2]
    arr = np.ascontiguousarray(img)
    if arr.dtype.itemsize > 1:
        arr = arr.astype(arr.dtype.newbyteorder(">" if big_endian else "<"))
    rows = arr.reshape(h, -1).view(np.uint8)
    if row_padding:
        rows = np.concatenate([rows, np.full((h, row_padding), 0xAB, np.uint8)], axis=1)
    return store.types[IMAGE](header=_header(store, stamp_ns, frame_id), height=h, width=w, encoding=encoding,
                              is_bigendian=int(big_endian), step=rows.shape[1], data=rows.reshape(-1))


def compressed_msg(store, img: np.ndarray, fmt: str, stamp_ns: int, frame_id: str):
    ok, buf = cv2.imencode("." + fmt, img, [cv2.IMWRITE_JPEG_QUALITY, 95] if fmt == "jpeg" else [])
    assert ok
    label = {"jpeg": "bgr8; jpeg compressed bgr8", "png": "mono16; png compressed "}[fmt]
    return store.types[COMPRESSED](header=_header(store, stamp_ns, frame_id), format=label,
                                   data=buf.reshape(-1))


def cloud_msg(store, xyz: np.ndarray, intensity: np.ndarray, stamp_ns: int, frame_id: str,
              layout: str = "ouster", big_endian: bool = False, rows: int = 1):
    """sensor_msgs/PointCloud2 with the named field layout (see LAYOUTS), rows > 1 padded by 8 bytes a row."""
    spec = LAYOUTS[layout]
    n = len(xyz)
    order = ">" if big_endian else "<"
    names = list(spec["fields"])
    dtype = np.dtype({"names": names, "formats": [order + DTYPES[d] for _, d in spec["fields"].values()],
                      "offsets": [o for o, _ in spec["fields"].values()], "itemsize": spec["point_step"]})
    width = -(-n // rows)
    rec = np.zeros(width * rows, dtype)
    rec["x"][:n], rec["y"][:n], rec["z"][:n] = xyz[:, 0], xyz[:, 1], xyz[:, 2]
    rec["intensity"][:n] = intensity
    if n < width * rows:  # organised clouds fill their last row with no-return points
        for a in "xyz":
            rec[a][n:] = np.nan
    for extra in names[4:]:
        rec[extra] = np.arange(width * rows) % 200
    raw = rec.view(np.uint8).reshape(rows, width * spec["point_step"])
    pad = 8 if rows > 1 else 0
    if pad:
        raw = np.concatenate([raw, np.zeros((rows, pad), np.uint8)], axis=1)
    T = store.types
    fields = [T["sensor_msgs/msg/PointField"](name=k, offset=o, datatype=d, count=1)
              for k, (o, d) in spec["fields"].items()]
    return T[CLOUD](header=_header(store, stamp_ns, frame_id), height=rows, width=width, fields=fields,
                    is_bigendian=big_endian, point_step=spec["point_step"], row_step=raw.shape[1],
                    data=raw.reshape(-1), is_dense=False)


def camera_info_msg(store, cam: dict, stamp_ns: int, frame_id: str):
    """CameraInfo from a calibration.yaml camera entry (plumb_bob for 5 coefficients, else rational_polynomial)."""
    T = store.types
    cls = T[INFO]
    upper = "K" in cls.__dataclass_fields__
    K = np.asarray(cam["K"], float)
    P = np.hstack([K, np.zeros((3, 1))])
    dist = np.asarray(cam["dist"], float)
    values = {"D": dist, "K": K.ravel(), "R": np.eye(3).ravel(), "P": P.ravel()}
    roi = T["sensor_msgs/msg/RegionOfInterest"](x_offset=0, y_offset=0, height=0, width=0, do_rectify=False)
    return cls(header=_header(store, stamp_ns, frame_id), height=cam["height"], width=cam["width"],
               distortion_model="plumb_bob" if dist.size == 5 else "rational_polynomial",
               **{(k if upper else k.lower()): v for k, v in values.items()},
               binning_x=0, binning_y=0, roi=roi)


def tf_msg(store, transforms: list[tuple[str, str, np.ndarray]], stamp_ns: int):
    """tf2_msgs/TFMessage of (parent, child, T_parent_child 4x4)."""
    T = store.types
    out = []
    for parent, child, M in transforms:
        qx, qy, qz, qw = Rotation.from_matrix(M[:3, :3]).as_quat()
        tr = T["geometry_msgs/msg/Transform"](
            translation=T["geometry_msgs/msg/Vector3"](x=M[0, 3], y=M[1, 3], z=M[2, 3]),
            rotation=T["geometry_msgs/msg/Quaternion"](x=qx, y=qy, z=qz, w=qw))
        out.append(T["geometry_msgs/msg/TransformStamped"](header=_header(store, stamp_ns, parent),
                                                            child_frame_id=child, transform=tr))
    return T[TF](transforms=out)


class BagWriter:
    """One writer for the three storages: ``add(topic, type)`` then ``write(topic, log_ns, message)``."""

    def __init__(self, path: Path, storage: str, compression: str | None = None) -> None:
        self.storage = storage
        self.store = typestore_for(storage)
        if storage == "ros1":
            self.writer = Writer1(path)
            if compression:
                self.writer.set_compression(getattr(Writer1.CompressionFormat, compression.upper()))
        else:
            plugin = {"sqlite3": StoragePlugin.SQLITE3, "mcap": StoragePlugin.MCAP}[storage]
            self.writer = Writer2(path, version=9, storage_plugin=plugin)
            if compression:
                self.writer.set_compression(getattr(CompressionMode, compression.upper()), CompressionFormat.ZSTD)
        self.connections: dict[str, Any] = {}

    def __enter__(self) -> BagWriter:
        self.writer.open()
        return self

    def __exit__(self, *exc: object) -> None:
        self.writer.close()

    def add(self, topic: str, msgtype: str) -> None:
        self.connections[topic] = (self.writer.add_connection(topic, msgtype, typestore=self.store), msgtype)

    def serialize(self, message: Any, msgtype: str) -> memoryview:
        if self.storage == "ros1":
            return self.store.serialize_ros1(message, msgtype)
        return self.store.serialize_cdr(message, msgtype)

    def write(self, topic: str, log_ns: int, message: Any) -> None:
        conn, msgtype = self.connections[topic]
        self.writer.write(conn, log_ns, self.serialize(message, msgtype))

    def write_raw(self, topic: str, log_ns: int, data: bytes) -> None:
        self.writer.write(self.connections[topic][0], log_ns, data)


def read_capture_frame(capture: Path, frame: str) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """(visual, thermal, xyz (N, 3) float32, intensity (N,) float32) of one capture frame, as stored."""
    vis = cv2.imread(str(capture / "visual" / f"{frame}.png"), cv2.IMREAD_UNCHANGED)
    th = cv2.imread(str(capture / "thermal" / f"{frame}.png"), cv2.IMREAD_UNCHANGED)
    blob = (capture / "lidar" / f"{frame}.pcd").read_bytes()
    start = blob.index(b"DATA binary\n") + len(b"DATA binary\n")
    rec = np.frombuffer(blob[start:], "<f4").reshape(-1, 4)
    return vis, th, rec[:, :3].copy(), rec[:, 3].copy()


def _visual_message(bw: BagWriter, vis: np.ndarray, spec: BagSpec, stamp: int):
    enc = spec.visual_encoding
    fid = FRAME_IDS["visual"]
    if enc in ("jpeg", "png"):
        return COMPRESSED, compressed_msg(bw.store, vis, enc, stamp, fid)
    if enc == "rgb8":
        vis = vis[..., ::-1]
    elif enc == "mono8" and vis.ndim == 3:
        vis = cv2.cvtColor(vis, cv2.COLOR_BGR2GRAY)
    return IMAGE, image_msg(bw.store, vis, enc, stamp, fid, spec.image_row_padding)


def _thermal_message(bw: BagWriter, th: np.ndarray, spec: BagSpec, stamp: int):
    enc = spec.thermal_encoding
    fid = FRAME_IDS["thermal"]
    if enc == "png":
        return COMPRESSED, compressed_msg(bw.store, th, "png", stamp, fid)
    if enc == "32FC1":
        return IMAGE, image_msg(bw.store, th.astype(np.float32) / 100.0, "32FC1", stamp, fid)
    if enc == "32FC1C":
        return IMAGE, image_msg(bw.store, th.astype(np.float32) / 100.0 - 273.15, "32FC1", stamp, fid)
    return IMAGE, image_msg(bw.store, th, enc, stamp, fid, spec.image_row_padding)


def write_capture_bag(capture: Path, bag: Path, spec: BagSpec,
                      transform: Callable[[str, Any], Any] | None = None) -> BagTruth:
    """Write ``capture``'s frames into ``bag`` as ``spec`` says; return what went in.

    Messages are built one at a time in log-time order (the capture's frames are read once and
    kept), so a long benchmark bag needs no more memory than a short one.
    ``transform(topic, message)`` may replace a message before it is written (bad-input tests).
    """
    frames_csv = (capture / "frames.csv").read_text().splitlines()[1:]
    times = [round(float(line.split(",")[1]) * 1e9) for line in frames_csv]
    calib = yaml.safe_load((capture / "calibration.yaml").read_text())
    rng = np.random.default_rng(spec.seed)
    wanted = list(range(len(times))) if spec.frames is None else list(spec.frames)
    period = (times[1] - times[0]) if len(times) > 1 else 10**8
    span = period * len(times)
    stamps: dict[str, dict[int, int]] = {"visual": {}, "thermal": {}, "lidar": {}}
    logs: dict[str, dict[int, int]] = {"visual": {}, "thermal": {}, "lidar": {}}
    source: list[int] = []
    events: list[tuple[int, str, int, int]] = []  # (log time, modality, message index, stamp)
    for rep in range(spec.repeat):
        for j, f in enumerate(wanted):
            k = rep * len(wanted) + j
            source.append(f)
            for modality in ("visual", "thermal", "lidar"):
                if f in spec.drop.get(modality, set()):
                    continue
                jitter = 0 if modality == "visual" else int(rng.uniform(-1, 1) * spec.jitter_ms * 1e6)
                stamp = BASE_NS + rep * span + times[f] + jitter
                stamps[modality][k] = stamp
                log = stamp + int(rng.uniform(0, spec.delay_ms) * 1e6)
                if spec.late.get(modality) == f:
                    log += 3 * 10**9
                logs[modality][k] = log
                events.append((log, modality, k, stamp))
    topics = {"visual": VISUAL_TOPIC, "thermal": THERMAL_TOPIC, "lidar": LIDAR_TOPIC}
    cache: dict[int, tuple] = {}

    def sensor_message(bw: BagWriter, modality: str, k: int, stamp: int) -> tuple[str, Any]:
        f = source[k]
        if f not in cache:
            cache[f] = read_capture_frame(capture, f"{f:06d}")
        vis, th, xyz, inten = cache[f]
        if modality == "visual":
            return _visual_message(bw, vis, spec, stamp)
        if modality == "thermal":
            return _thermal_message(bw, th, spec, stamp)
        return CLOUD, cloud_msg(bw.store, xyz, inten, stamp, FRAME_IDS["lidar"], spec.cloud_layout,
                                spec.cloud_bigendian, spec.cloud_rows)

    first = min(e[0] for e in events)
    with BagWriter(bag, spec.storage, spec.compression) as bw:
        for modality, topic in topics.items():
            probe = next(e for e in events if e[1] == modality)
            bw.add(topic, sensor_message(bw, modality, probe[2], probe[3])[0])
        extra: list[tuple[int, str, Any]] = []
        if spec.camera_info:
            for modality in ("visual", "thermal"):
                topic = topics[modality].rsplit("/", 1)[0] + "/camera_info"
                bw.add(topic, INFO)
                for i in range(3):
                    t = first + i * 10**9
                    extra.append((t, topic, camera_info_msg(bw.store, calib[modality], t, FRAME_IDS[modality])))
        if spec.tf_static:
            bw.add("/tf_static", TF)
            T_vl = np.asarray(calib["T_visual_lidar"], float)
            T_vt = np.asarray(calib["T_visual_thermal"], float)
            tfs = [("base_link", FRAME_IDS["visual"], T_BASE_VISUAL)]
            if spec.tf_missing != "lidar":
                tfs.append(("base_link", FRAME_IDS["lidar"], T_BASE_VISUAL @ T_vl))
            if spec.tf_missing != "thermal":  # the thermal camera hangs under the visual one
                tfs.append((FRAME_IDS["visual"], FRAME_IDS["thermal"], T_vt))
            extra.append((first, "/tf_static", tf_msg(bw.store, tfs, first)))
        merged = sorted([(e[0], 1, i) for i, e in enumerate(events)] + [(e[0], 0, i) for i, e in enumerate(extra)])
        for log, is_sensor, i in merged:
            if is_sensor:
                _, modality, k, stamp = events[i]
                topic, msg = topics[modality], sensor_message(bw, modality, k, stamp)[1]
            else:
                _, topic, msg = extra[i]
            if transform is not None:
                msg = transform(topic, msg)
            bw.write(topic, log, msg)
    n = len(source)
    complete = [k for k in range(n) if all(k in stamps[m] for m in stamps)]
    return BagTruth(stamps, logs, complete, source, [k for k in range(n) if k not in complete])
