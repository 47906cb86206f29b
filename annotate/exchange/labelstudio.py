"""Label Studio pre-annotation JSON (docs/formats.md#exchange-formats): export.

A list of tasks, one per image:

    {"data": {"image": "/data/local-files/?d=<dataset>/<image>"},
     "predictions": [{"model_version": "artuga", "score": s,
                      "result": [{"id", "type": "rectanglelabels", "from_name": "label", "to_name": "image",
                                  "original_width": W, "original_height": H, "image_rotation": 0,
                                  "value": {"x", "y", "width", "height", "rotation": 0,
                                            "rectanglelabels": ["artuga_marker"]}, "score": s}]}]}

Coordinates are percentages of the image size (x = 100 * xmin / W, width = 100 * (xmax - xmin) / W).
A negative carries a prediction with an empty result (so it is not mistaken for an unseen
image); an unlabelled image has no prediction, for a person to label. ``score`` is the
auto-annotation confidence of the frame when the dataset's source capture has an
annotations.csv (dataset.yaml ``source``), else 1. The image URL is Label Studio's local-files
form, relative to the dataset's parent folder (set LOCAL_FILES_DOCUMENT_ROOT to it).
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

from artuga.annotate.exchange.items import CATEGORY, Dataset
from artuga.core.io import write_text_atomic

MODEL_VERSION = "artuga"
LABEL_CONFIG = f"""<View>
  <Image name="image" value="$image"/>
  <RectangleLabels name="label" toName="image"><Label value="{CATEGORY}"/></RectangleLabels>
</View>"""


def _confidences(ds: Dataset) -> dict[str, float]:
    """Frame -> auto-annotation confidence, from the source capture's annotations.csv (if any)."""
    from artuga.annotate.records import ANNOTATIONS, read_annotations

    source = ds.info.extra.get("source")
    path = Path(str(source)) / ANNOTATIONS if source else None
    if path is None or not path.is_file():
        return {}
    return {r["frame"]: float(r["confidence"]) for r in read_annotations(path)}


def to_tasks(ds: Dataset) -> list[dict[str, Any]]:
    conf = _confidences(ds)
    tasks = []
    for it in ds.items:
        task: dict[str, Any] = {"data": {"image": f"/data/local-files/?d={ds.root.name}/{it.image}"}}
        if it.labelled:
            score = round(conf.get(it.stem, 1.0), 4)
            result = []
            if it.objectness == 1 and it.box is not None:
                x0, y0, x1, y1 = (float(v) for v in it.box)
                W, H = it.width, it.height
                result.append({"id": f"{it.stem}-0", "type": "rectanglelabels", "from_name": "label",
                               "to_name": "image", "original_width": W, "original_height": H,
                               "image_rotation": 0, "score": score,
                               "value": {"x": 100 * x0 / W, "y": 100 * y0 / H, "width": 100 * (x1 - x0) / W,
                                         "height": 100 * (y1 - y0) / H, "rotation": 0,
                                         "rectanglelabels": [CATEGORY]}})
            task["predictions"] = [{"model_version": MODEL_VERSION, "score": score, "result": result}]
        tasks.append(task)
    return tasks


def export_labelstudio(ds: Dataset, out: str | Path) -> dict[str, Any]:
    tasks = to_tasks(ds)
    write_text_atomic(out, json.dumps(tasks, indent=1) + "\n")
    labelled = [it for it in ds.items if it.labelled]
    pos = sum(it.objectness == 1 for it in labelled)
    return {"images": len(tasks), "positives": pos, "negatives": len(labelled) - pos,
            "unlabelled": len(tasks) - len(labelled), "label_config": LABEL_CONFIG}
