"""Annotation of captures and datasets: auto-annotation from the marker's three signatures
(visual ArUco, thermal heaters, LiDAR retro-reflection) cross-checked through calibration.yaml,
the review page, a person's edits, the exchange formats (COCO, YOLO, Pascal VOC, Label Studio)
and dataset statistics.

May import artuga.core, artuga.geometry (the marker's one definition, the camera model and
projector), artuga.fusion (the marker detectors), artuga.datasets and artuga.metrics; never the
command layer. The one box format inside is float xyxy in continuous pixels (docs/formats.md#conventions);
each exchange module converts at its edge.
"""
