"""The simulated ArTuga sensor rig behind `artuga synth`: it writes a raw capture.

Owns: the rig (rig.py), a frame's world (scene.py, textures.py, raycast.py), rendering
the three sensors (render.py), calibration captures (calibration.py), the driver
(generate.py, options.py) and the preview grid (preview.py).
May import: artuga.core, artuga.geometry (camera, SE(3), the marker, calibration.yaml)
and the file owners of artuga.datasets; never artuga.fusion or the command layer.
"""
