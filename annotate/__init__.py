"""Annotation of captures and datasets: auto-annotation from the marker's three signatures
(visual ArUco, thermal heaters, LiDAR retro-reflection) cross-checked through calibration.yaml,
the review page, a person's edits, the exchange formats (COCO, YOLO, Pascal VOC, Label Studio)
and dataset statistics.

May import artuga.core, artuga.datasets, artuga.fusion and artuga.metrics (and, through the one
seam ``artuga.annotate.marker_seam``, the marker definition and its detectors); never the command
layer. The one box format inside is float xyxy in continuous pixels (docs/formats.md#conventions);
each exchange module converts at its edge.
"""
