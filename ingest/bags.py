"""Opening ROS bags and saying what is in them.

rosbags' ``AnyReader`` reads ROS 1 ``.bag`` files (several split files at once) and ROS 2
bags (a folder with metadata.yaml, or a bare ``.db3`` / ``.mcap`` file) without a ROS
installation. This module opens them with every rosbags failure turned into a
:class:`~artuga.core.errors.DataError` naming the bag, lists topics (type, count, mean
rate, time span), finds a topic's connections (an unknown topic lists the topics there
are; a wrong type names the types accepted) and reads the ``std_msgs/Header`` at the start
of a raw message without deserialising the rest.

Header layout: ROS 1 serialises ``uint32 seq, uint32 sec, uint32 nsec, string frame_id``
(little-endian); ROS 2 CDR has a 4-byte encapsulation header (byte 1: 1 = little-endian)
then ``int32 sec, uint32 nanosec, string frame_id`` (length counts a trailing NUL).
"""

from __future__ import annotations

import contextlib
import struct
from collections.abc import Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from artuga.core.errors import DataError, UsageError

ROS2_SUFFIXES = (".db3", ".mcap")


@dataclass(frozen=True)
class TopicSummary:
    """One topic of the opened bags. rate_hz is count / the bags' span (a mean, not a measured period)."""

    topic: str
    msgtype: str
    count: int
    rate_hz: float

    def to_dict(self) -> dict[str, Any]:
        return {"topic": self.topic, "type": self.msgtype, "count": self.count, "rate_hz": round(self.rate_hz, 3)}


def bag_kind(paths: Sequence[Path]) -> str:
    """'ros1' (only .bag files) or 'ros2' (folders, .db3 or .mcap); UsageError when mixed or missing."""
    if not paths:
        raise UsageError("give at least one --bag")
    for p in paths:
        if not p.exists():
            raise DataError("bag not found", p)
    ros1 = [p.is_file() and p.suffix == ".bag" for p in paths]
    if all(ros1):
        return "ros1"
    if any(ros1):
        raise UsageError("--bag: ROS 1 .bag files and ROS 2 bags cannot be read together")
    return "ros2"


def _bag_error(paths: Sequence[Path], exc: BaseException) -> DataError:
    text = " ".join(str(a) for a in getattr(exc, "args", ()) if a) or type(exc).__name__
    where = paths[0] if len(paths) == 1 else ", ".join(str(p) for p in paths)
    return DataError(f"not a readable ROS bag ({text.splitlines()[0][:200]})", where)


@contextlib.contextmanager
def open_bags(paths: Sequence[Path]) -> Iterator[Any]:
    """Open the bags with rosbags' AnyReader; yield the open reader. Errors name the bag."""
    from rosbags.highlevel import AnyReader
    from rosbags.typesys import Stores, get_typestore

    paths = [Path(p) for p in paths]
    kind = bag_kind(paths)
    for p in paths:
        if kind == "ros2" and p.is_file() and p.suffix not in ROS2_SUFFIXES:
            raise DataError(f"not a ROS bag (a ROS 1 bag ends in .bag; a ROS 2 bag is a folder with "
                            f"metadata.yaml, a .db3 or an .mcap file; got {p.suffix or 'no suffix'!r})", p)
    # bags recorded without message definitions (ROS 2 before Iron) are read with the stock types
    typestore = get_typestore(Stores.ROS1_NOETIC if kind == "ros1" else Stores.LATEST)
    try:
        reader = AnyReader(paths, default_typestore=typestore)
        reader.open()
    except Exception as exc:  # noqa: BLE001 - rosbags raises many types for a file that is not a bag
        raise _bag_error(paths, exc) from exc
    try:
        yield reader
    finally:
        with contextlib.suppress(Exception):
            reader.close()


def bag_path(connection: Any) -> Path:
    """The bag file or folder a connection belongs to."""
    return Path(connection.owner.path)


def list_topics(reader: Any) -> list[TopicSummary]:
    """Every topic with its type, message count and mean rate over the bags' span."""
    span_s = max(reader.duration, 1) / 1e9
    out = []
    for topic, info in sorted(reader.topics.items()):
        msgtype = info.msgtype or "/".join(sorted({c.msgtype for c in info.connections}))
        rate = (info.msgcount - 1) / span_s if info.msgcount > 1 else 0.0
        out.append(TopicSummary(topic, msgtype, int(info.msgcount), rate))
    return out


def time_span(reader: Any) -> dict[str, Any]:
    """The bags' first and last log time (seconds since the epoch) and duration (s)."""
    return {"start_s": reader.start_time / 1e9, "end_s": reader.end_time / 1e9,
            "duration_s": reader.duration / 1e9, "messages": int(reader.message_count)}


def topic_connections(reader: Any, topic: str, accepted: Sequence[str], option: str) -> list[Any]:
    """Connections of ``topic``; DataError listing the topics there are, or naming the accepted types."""
    conns = [c for c in reader.connections if c.topic == topic]
    where = bag_path(reader.connections[0]) if reader.connections else Path(reader.paths[0])
    if not conns:
        there = ", ".join(f"{s.topic} ({s.msgtype})" for s in list_topics(reader))
        raise DataError(f"{option} {topic}: no such topic; the topics there are: {there or 'none'}", where)
    bad = sorted({c.msgtype for c in conns if c.msgtype not in accepted})
    if bad:
        raise DataError(f"{topic}: message type {', '.join(bad)} cannot be read as {option} "
                        f"(accepted: {', '.join(accepted)})", bag_path(conns[0]))
    return conns


def topics_of_type(reader: Any, msgtypes: Sequence[str]) -> dict[str, list[Any]]:
    """topic -> connections, for topics whose type is one of ``msgtypes``."""
    out: dict[str, list[Any]] = {}
    for c in reader.connections:
        if c.msgtype in msgtypes:
            out.setdefault(c.topic, []).append(c)
    return out


def read_header(raw: bytes | memoryview, ros2: bool) -> tuple[int, str]:
    """(stamp in ns, frame_id) of the std_msgs/Header a raw message starts with."""
    if ros2:
        order = "<" if raw[1] == 1 else ">"
        sec, nsec, n = struct.unpack_from(order + "iII", raw, 4)
        frame = bytes(raw[16:16 + max(n - 1, 0)])
    else:
        sec, nsec, n = struct.unpack_from("<III", raw, 4)
        frame = bytes(raw[16:16 + n])
    return sec * 1_000_000_000 + nsec, frame.decode("utf-8", errors="replace")


def iter_raw(reader: Any, connections: Sequence[Any]) -> Iterator[tuple[Any, int, memoryview]]:
    """(connection, log time ns, raw bytes) in log-time order; a corrupt bag raises DataError naming it."""
    it = reader.messages(connections=list(connections))
    while True:
        try:
            item = next(it)
        except StopIteration:
            return
        except Exception as exc:  # noqa: BLE001 - rosbags' reader errors (truncated chunk, bad index, ...)
            raise _bag_error(list(reader.paths), exc) from exc
        yield item


def deserialize(reader: Any, connection: Any, raw: bytes | memoryview) -> Any:
    """The message object; a message that does not match its type raises DataError naming bag and topic."""
    try:
        return reader.deserialize(raw, connection.msgtype)
    except Exception as exc:  # noqa: BLE001 - rosbags' serde errors
        raise DataError(f"{connection.topic}: cannot decode a {connection.msgtype} message ({exc})",
                        bag_path(connection)) from exc
