"""Channel-aware augmentation and weather transforms for stacked (visual, thermal, LiDAR) images.

Every op is a pure function ``op(image, boxes, rng, **params) -> (image, boxes, description)``
on a uint8 ``(H, W, 3)`` image whose channel i is modality i (dataset.yaml ``channels``) and
float xyxy boxes ``(N, 4)`` in continuous pixel coordinates.

Owns the transforms (flips, zoom, brightness, fog, salt-and-pepper, modality dropout), the named
weather conditions of the paper's Table III and `artuga augment` on a dataset folder. May
import numpy, cv2, artuga.core, artuga.datasets (the dataset format, the channel list and
its zero rule for a switched-off modality), artuga.geometry.marker (when a cut marker is still a
positive) and artuga.metrics.boxes (box geometry); never torch, artuga.model or the command layer.
"""

from artuga.augment.channels import CHANNELS
from artuga.augment.compose import OPS, AugmentConfig, Pipeline, Step, apply_op, build_pipeline
from artuga.augment.conditions import (
    CONDITIONS,
    WEATHER_CONDITIONS,
    apply_condition,
    condition_label,
    condition_pipeline,
)
from artuga.augment.dropout import drop_modalities, random_drop
from artuga.augment.fog import fog, smooth_noise
from artuga.augment.geometric import flip_boxes, hflip, vflip, zoom, zoom_boxes
from artuga.augment.noise import salt_pepper
from artuga.augment.photometric import brightness

__all__ = [
    "CHANNELS", "CONDITIONS", "OPS", "WEATHER_CONDITIONS", "AugmentConfig", "Pipeline", "Step",
    "apply_condition", "apply_op", "brightness", "build_pipeline", "condition_label", "condition_pipeline",
    "drop_modalities", "flip_boxes", "fog", "hflip", "random_drop", "salt_pepper", "smooth_noise", "vflip",
    "zoom", "zoom_boxes",
]
