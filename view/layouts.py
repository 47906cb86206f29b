"""The Foxglove layouts shipped in docs/view/ (capture, dataset, flights), built with the SDK's layout
classes (``foxglove.layouts``) from the topics the views publish (docs/view.md#layouts).

``python -m artuga.view.layouts docs/view`` writes them; tests/test_view_layouts.py checks that the
shipped files are these and that every topic they name is one a view publishes.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import foxglove.layouts as fl

LAYOUT_FILES = {"capture": "capture-layout.json", "dataset": "dataset-layout.json", "flights": "flights-layout.json"}
SENSOR_LAYERS = ("ground_truth", "proposal", "visual", "thermal", "lidar")


def _split(direction: str, *items: tuple[float, object]):
    return fl.SplitContainer(direction=direction, items=[fl.SplitItem(proportion=p, content=c) for p, c in items])


def _image(title: str, topic: str, calibration: str | None = None, annotations: tuple[str, ...] = ()):
    settings = {a: fl.ImageAnnotationSettings(visible=True) for a in annotations}
    return fl.ImagePanel(title=title, config=fl.ImageConfig(image_mode=fl.ImageModeConfig(
        image_topic=topic, calibration_topic=calibration, annotations=settings or None)))


def capture_layout() -> fl.Layout:
    """Visual image with the ground truth and annotate layers, thermal display image, thermal 16-bit,
    and a 3D view of the LiDAR cloud (intensity colour map) and the rig's frames, seen from behind
    the rig along the camera's z axis (the ground ahead; the app's default view has it edge-on)."""
    layers = tuple(f"/visual/annotations/{layer}" for layer in SENSOR_LAYERS)
    camera = fl.ThreeDeeCameraState(phi=179.0, theta_offset=0.0, distance=12.0)
    three_d = fl.ThreeDeePanel(title="LiDAR and rig", config=fl.ThreeDeeConfig(
        follow_tf="visual", camera_state=camera, topics={
        "/lidar/points": fl.BaseRendererPointCloudTopicSettings(visible=True, color_mode="colormap",
                                                                color_field="intensity", color_map="turbo",
                                                                point_size=3.0),
        "/visual/image": fl.BaseRendererImageTopicSettings(visible=False, camera_info_topic="/visual/calibration")}))
    return fl.Layout(content=_split(
        "row",
        (2, _image("visual + labels", "/visual/image", "/visual/calibration", layers)),
        (1, _split("column", (1, _image("thermal (display)", "/thermal/colour", "/thermal/calibration")),
                   (1, _image("thermal (16-bit)", "/thermal/image", "/thermal/calibration")))),
        (2, three_d)))


def dataset_layout() -> fl.Layout:
    """The fused stack with labels and predictions, and each channel on its own."""
    layers = ("/fused/annotations/label", "/fused/annotations/prediction")
    return fl.Layout(content=_split(
        "row",
        (2, _image("fused stack + labels + predictions", "/fused/stack", annotations=layers)),
        (1, _split("column", *((1, _image(c, f"/fused/{c}", annotations=layers)) for c in ("visual", "thermal",
                                                                                          "lidar"))))))


def flights_layout() -> fl.Layout:
    """The flight scene in the pad frame, the camera with ViTAL's box, and the UAV's altitude and position."""
    scene = fl.ThreeDeePanel(title="flight", config=fl.ThreeDeeConfig(follow_tf="pad", topics={
        "/flight/scene": fl.BaseRendererSceneUpdateTopicSettings(visible=True)}))
    plot = fl.PlotPanel(title="UAV position (m)", config=fl.PlotConfig(paths=[
        fl.PlotSeries(value=f"/flight/pose.pose.position.{axis}") for axis in ("x", "y", "z")]))
    return fl.Layout(content=_split(
        "row", (3, scene),
        (2, _split("column", (1, _image("camera + ViTAL", "/flight/camera",
                                        annotations=("/flight/camera/detection",))), (1, plot)))))


def layouts() -> dict[str, fl.Layout]:
    return {"capture": capture_layout(), "dataset": dataset_layout(), "flights": flights_layout()}


def layout_text(layout: fl.Layout) -> str:
    """The layout as the shipped file holds it: the SDK's JSON, indented, with a final newline."""
    return json.dumps(json.loads(layout.to_json()), indent=2) + "\n"


def write_layouts(folder: str | Path) -> list[Path]:
    from artuga.core.io import write_text_atomic

    out = []
    for name, layout in layouts().items():
        path = Path(folder) / LAYOUT_FILES[name]
        write_text_atomic(path, layout_text(layout))
        out.append(path)
    return out


if __name__ == "__main__":  # pragma: no cover
    for p in write_layouts(sys.argv[1] if len(sys.argv) > 1 else "docs/view"):
        print(p)
