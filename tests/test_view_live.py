"""`artuga view --live`: the SDK's WebSocket server on 127.0.0.1, watched by a WebSocket client that
subscribes to every advertised channel and decodes what it receives (docs/view.md#live-view)."""

from __future__ import annotations

import json
import os
import selectors
import struct
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from fresh_imports import imported_by
from view_decode import image_array
from ws_client import WebSocket

pytest.importorskip("foxglove", reason="the view extra is not installed (pip install 'artuga[view]')")
FRAMES = 3
DEADLINE_S = 60.0  # the whole exchange; the command itself ends after its last frame


@pytest.fixture(scope="module")
def capture(tmp_path_factory) -> Path:
    from artuga.datasets.synth.generate import SynthConfig, generate_capture

    root = tmp_path_factory.mktemp("viewlive") / "capture"
    generate_capture(root, SynthConfig(frames=FRAMES, seed=8, visual_size=(96, 72)), workers=1)
    return root


def _port_line(proc: subprocess.Popen, deadline: float) -> int:
    """The port the command prints on stderr ('live view on ws://127.0.0.1:PORT ...')."""
    sel = selectors.DefaultSelector()
    sel.register(proc.stderr, selectors.EVENT_READ)
    text = b""
    while time.monotonic() < deadline:
        if sel.select(timeout=0.5):
            chunk = os.read(proc.stderr.fileno(), 4096)
            if not chunk:
                break
            text += chunk
            if b"ws://127.0.0.1:" in text and b" " in text.split(b"ws://127.0.0.1:", 1)[1]:
                return int(text.split(b"ws://127.0.0.1:", 1)[1].split(b" ", 1)[0])
    raise AssertionError(f"no live view line: {text!r}")


def _decoder(channel: dict):
    import base64

    from google.protobuf import descriptor_pb2, descriptor_pool, message_factory

    pool = descriptor_pool.DescriptorPool()
    for fd in descriptor_pb2.FileDescriptorSet.FromString(base64.b64decode(channel["schema"])).file:
        pool.Add(fd)
    return message_factory.GetMessageClass(pool.FindMessageTypeByName(channel["schemaName"]))


def watch(args: list[str], limit: int) -> tuple[dict, list[tuple[str, int, object]], int]:
    """Run ``artuga ARGS --live --port 0 --json``, subscribe to every advertised channel and receive until
    the server closes, ``limit`` messages or the deadline; (the command's --json, the messages, the port)."""
    deadline = time.monotonic() + DEADLINE_S
    proc = subprocess.Popen([sys.executable, "-m", "artuga", *args, "--live", "--port", "0", "--json"],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    try:
        port = _port_line(proc, deadline)
        ws = WebSocket("127.0.0.1", port, "foxglove.sdk.v1", timeout=DEADLINE_S)
        ops = [json.loads(ws.receive()[1]) for _ in range(2)]
        assert [o["op"] for o in ops] == ["serverInfo", "advertise"] and ops[0]["name"] == "artuga"
        channels = {c["id"]: c for c in ops[1]["channels"]}
        ws.send_json({"op": "subscribe", "subscriptions": [{"id": cid, "channelId": cid} for cid in channels]})
        decoders = {cid: _decoder(c) for cid, c in channels.items()}
        received: list[tuple[str, int, object]] = []
        while len(received) < limit and time.monotonic() < deadline:
            try:
                opcode, payload = ws.receive()
            except (ConnectionError, OSError):
                break
            if opcode == 8:
                break
            if opcode == 2 and payload[0] == 1:
                sub, t = struct.unpack("<IQ", payload[1:13])
                received.append((channels[sub]["topic"], t, decoders[sub].FromString(payload[13:])))
        ws.close()
        out, err = proc.communicate(timeout=max(deadline - time.monotonic(), 1.0))
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert proc.returncode == 0, err.decode()
    return json.loads(out), received, port


@pytest.mark.slow
def test_a_client_watches_the_capture_live(capture):
    import cv2
    from artuga.datasets.capture import CaptureLayout, read_frames

    summary, received, port = watch(["view", "--capture", str(capture)], 10_000)
    assert summary["out"] is None and summary["port"] == port
    assert {topic for topic, _, _ in received} >= {"/visual/image", "/thermal/image", "/lidar/points", "/tf"}
    assert len(received) == summary["messages"] == FRAMES * len(summary["topics"])
    layout = CaptureLayout(capture)
    table = read_frames(layout.frames)
    stamps = [round(t * 1e9) for t in table.timestamp]
    images = [(t, m) for topic, t, m in received if topic == "/visual/image"]
    assert [t for t, _ in images] == stamps
    for (_, msg), frame in zip(images, table.frame, strict=True):
        assert msg.data == layout.visual(frame).read_bytes()
    thermal = [m for topic, _, m in received if topic == "/thermal/image"]
    for msg, frame in zip(thermal, table.frame, strict=True):
        np.testing.assert_array_equal(image_array(msg), cv2.imread(str(layout.thermal(frame)), cv2.IMREAD_UNCHANGED))


@pytest.mark.slow
def test_a_client_watches_a_flight_live(lander_policy_file):
    """One low flight (a few seconds of flight time, sent in real time)."""
    summary, received, _ = watch(["land", "sim", "--policy", str(lander_policy_file), "--trials", "1",
                                  "--start-z", "1-1.5"], 10_000)
    record = summary["record"]
    assert len(received) == record["messages"] > 0 and summary["trials"] == 1
    poses = [m for topic, _, m in received if topic == "/flight/pose"]
    assert len(poses) == record["topics"]["/flight/pose"] and all(p.frame_id == "pad" for p in poses)
    assert poses[-1].pose.position.z == 0.0 or summary["outcomes"].get("landed", 0) == 0  # touch-down on the ground


@pytest.mark.slow
def test_help_does_not_import_the_sdk():
    _, _, modules = imported_by(["--help"], ["view", "--help"], ["land", "sim", "--help"])
    assert sorted(m for m in modules if m.split(".")[0] in ("foxglove", "mcap")) == []
