"""The Foxglove layouts shipped in docs/view/ are the ones artuga.view.layouts builds (docs/view.md#layouts)."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

pytest.importorskip("foxglove", reason="the view extra is not installed (pip install 'artuga[view]')")
ROOT = Path(__file__).resolve().parents[1]


def layout_topics(name: str) -> set[str]:
    """Every topic a shipped layout names (image, calibration, annotation, 3D and plot topics)."""
    from artuga.view.layouts import LAYOUT_FILES

    found: set[str] = set()

    def walk(node):
        if isinstance(node, dict):
            for key, value in node.items():
                if key in ("imageTopic", "calibrationTopic", "cameraInfoTopic") and value:
                    found.add(value)
                elif key in ("annotations", "topics") and isinstance(value, dict):
                    found.update(value)
                elif key == "value" and isinstance(value, str) and value.startswith("/"):
                    found.add(value.split(".", 1)[0])
                walk(value)
        elif isinstance(node, list):
            for item in node:
                walk(item)

    walk(json.loads((ROOT / "docs" / "view" / LAYOUT_FILES[name]).read_text(encoding="utf-8")))
    return found


@pytest.mark.parametrize("name", ["capture", "dataset", "flights"])
def test_shipped_layout_is_the_built_one(name):
    from artuga.view.layouts import LAYOUT_FILES, layout_text, layouts

    shipped = (ROOT / "docs" / "view" / LAYOUT_FILES[name]).read_text(encoding="utf-8")
    assert shipped == layout_text(layouts()[name]), "rebuild with: python -m artuga.view.layouts docs/view"
    assert json.loads(shipped)["version"] == 1 and layout_topics(name)
