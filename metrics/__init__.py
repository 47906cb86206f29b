"""Detection metrics (SPEC section 3) and COCO evaluation, in pure numpy.

``evaluate(labels, predictions, conf=0.5, iou=0.5, alpha=0.5, w=0.5) -> dict`` gives
TPR, TNR, recall, precision, F1, AP50, AP50:95, acc_obj, acc_box, acc (see
``artuga.metrics.detection``); ``artuga.metrics.coco`` is a vectorized COCOeval
(bbox) with pycocotools' exact semantics. Only numpy and pandas are imported.
"""

from artuga.metrics.detection import SPEC_KEYS, evaluate

__all__ = ["SPEC_KEYS", "evaluate"]
