"""The 40-frame capture at seed 11 that test_golden pins and test_synth checks: one ``artuga synth``
command line (every option it does not spell out is the default), run once per test session by
conftest's ``synth_capture_40`` and read by both."""

from __future__ import annotations

from pathlib import Path

SYNTH = ["synth", "--frames", "40", "--seed", "11", "--workers", "2"]


def build(folder: Path) -> None:
    """``artuga synth SYNTH --out folder/capture``, in this process."""
    from artuga.app import run

    assert run(["--quiet", *SYNTH, "--out", str(folder / "capture")]) == 0
