"""File formats on disk, one owner each, and the simulator that writes captures.

Owns: the raw capture folder (capture.py: layout, frame listing, ground_truth.csv, CSV
tables), point-cloud files (clouds.py; pcd.py the one PCD reader/writer), the fused
dataset (fused.py: dataset.yaml, labels.csv), labels as arrays (labels_arrays.py),
predictions (predictions.py), the split (split.py); synth/ is the simulated rig.
May import: artuga.core and artuga.geometry; never artuga.fusion, the model or the
command layer.
"""
