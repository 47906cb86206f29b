"""The ViTAL detector: architecture, training, the one inference path, evaluation, export.

Owns ``vital`` (the network), ``losses``/``box_ops`` (the maths), ``data`` (dataset images
for torch), ``train`` (the paper's recipe; it only trains), ``inference`` (load a checkpoint
or ONNX model, the exact training preprocessing, batching, boxes and scores: every
prediction goes through it), ``evaluation`` (conditions, ablation, weather), ``predict``,
``export``, ``bench``, ``checkpoint``, and the plumbing ``options`` (the typed options with
their defaults, torch-free), ``runs`` (run folders), ``device`` (device, torchrun, AMP),
``results`` (results.csv/png). May import artuga.core, artuga.datasets, artuga.metrics,
artuga.augment and artuga.fusion (predict --capture), never the command layer.
"""
