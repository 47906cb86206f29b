"""The geometry core shared by the simulator, fusion, calibration and annotation.

Owns: the camera model and the one projector (camera.py: intrinsics, OpenCV distortion,
project / undistort), rigid transforms (se3.py), projecting a cloud into an image
(projection.py), the rig and its calibration.yaml (calibration.py) and the ArTuga
marker's definition (marker.py: sizes, ArUco ids, heaters, reflective parts).
May import: artuga.core only (plus numpy, OpenCV, PyYAML); every other folder may import it.
"""
