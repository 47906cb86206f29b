"""Detection metrics (docs/metrics.md) and COCO evaluation, in pure numpy.

``evaluate(labels, predictions, conf=0.5, iou=0.5, alpha=0.5, w=0.5) -> dict`` gives
TPR, TNR, recall, precision, F1, AP50, AP50:95, acc_obj, acc_box, acc (see
``artuga.metrics.detection``; ``evaluate_arrays`` takes numpy arrays instead of
DataFrames); ``artuga.metrics.coco`` is a vectorized COCOeval (bbox) with
pycocotools' exact semantics. Importing this package imports numpy only.
"""

from artuga.metrics.detection import EVAL_JSON_KEYS, evaluate, evaluate_arrays

__all__ = ["EVAL_JSON_KEYS", "evaluate", "evaluate_arrays"]
