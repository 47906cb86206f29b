"""Sensor calibration and early fusion of the three modalities into one image.

Owns: `artuga fuse` (options.py, fit.py, register.py, frame.py, fuse.py, fuse_preview.py),
rendering projected LiDAR points (lidar_render.py), calibration import/export
(calib_import.py), camera intrinsics (intrinsics.py), and `artuga calibrate extrinsics`
with the ArTuga marker detectors it is built on (marker_visual.py: ArUco ids and corners;
marker_thermal.py: the heater pattern; marker_lidar.py: the pad plane and reflective
pattern; marker_pose.py: their results; extrinsics_solve.py, extrinsics.py).
May import: artuga.core, artuga.geometry and artuga.datasets; never the simulator
(artuga.datasets.synth) nor the command layer.
"""
