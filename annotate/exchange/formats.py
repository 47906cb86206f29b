"""Export and import by format name (one module per format does the work)."""

from __future__ import annotations

from pathlib import Path
from typing import Any

from artuga.annotate.exchange.items import read_dataset
from artuga.annotate.options import EXPORT_FORMATS, IMPORT_FORMATS, check_format
from artuga.core.errors import OutputError


def export_dataset(data: str | Path, fmt: str, out: str | Path, overwrite: bool = False) -> dict[str, Any]:
    """Write the dataset's labels in ``fmt`` (coco/labelstudio: a JSON file; yolo/voc: a folder)."""
    from artuga.annotate.exchange import coco, labelstudio, voc, yolo

    check_format(fmt, EXPORT_FORMATS)
    ds = read_dataset(data)
    out = Path(out)
    if fmt in ("coco", "labelstudio"):
        if out.exists() and (out.is_dir() or not overwrite):
            raise OutputError("exists (use --overwrite to replace the file)" if out.is_file() else
                              "is a folder (coco and labelstudio write one JSON file)", out)
        summary = coco.export_coco(ds, out) if fmt == "coco" else labelstudio.export_labelstudio(ds, out)
    else:
        summary = (yolo.export_yolo if fmt == "yolo" else voc.export_voc)(ds, out, overwrite=overwrite)
    return {"data": str(ds.root), "format": fmt, "out": str(out), **summary}


def import_dataset(data: str | Path, fmt: str, src: str | Path) -> dict[str, Any]:
    """Read labels in ``fmt`` from ``src`` into the dataset's labels.csv."""
    from artuga.annotate.exchange import coco, voc, yolo

    check_format(fmt, IMPORT_FORMATS)
    ds = read_dataset(data)
    reader = {"coco": coco.import_coco, "yolo": yolo.import_yolo, "voc": voc.import_voc}[fmt]
    return {"format": fmt, **reader(ds, src)}
