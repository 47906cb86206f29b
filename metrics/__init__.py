"""Detection metrics (docs/metrics.md), COCO evaluation, curves and tables, in pure numpy.

Owns the metric definitions and their exact semantics: ``evaluate(labels, predictions,
conf=0.5, iou=0.5, alpha=0.5, w=0.5) -> dict`` gives TPR, TNR, recall, precision, F1,
AP50, AP50:95, acc_obj, acc_box, acc (``artuga.metrics.detection``; ``evaluate_arrays``
takes numpy arrays instead of DataFrames); ``artuga.metrics.coco`` is a vectorized
COCOeval (bbox) with pycocotools' exact semantics (``coco_files`` reads the JSON files);
``rows`` builds the rows of one evaluation (thresholds, altitude bands); ``curves``,
``plots``, ``samples`` and ``tables`` turn them into figures and CSV/Markdown/JSON.

May import numpy, ``artuga.core`` and the numpy-only readers of ``artuga.datasets``
(labels.csv, predictions.csv); matplotlib only inside the plotting functions; never
torch, cv2 or open3d, never the command layer. Importing this package imports nothing
(the names below load on first use), so ``artuga.metrics.settings`` stays free even of numpy.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from artuga.metrics.detection import EVAL_JSON_KEYS, evaluate, evaluate_arrays

__all__ = ["EVAL_JSON_KEYS", "evaluate", "evaluate_arrays"]


def __getattr__(name: str) -> Any:
    if name in __all__:
        from artuga.metrics import detection

        return getattr(detection, name)
    raise AttributeError(f"module 'artuga.metrics' has no attribute {name!r}")
