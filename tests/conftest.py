"""Shared fixtures: the real public data folder and a CLI runner."""

from __future__ import annotations

import os
from pathlib import Path

import pytest
from artuga.app import main


@pytest.fixture(scope="session")
def test_data() -> Path:
    """The shared real-data folder ($ARTUGA_TEST_DATA); tests skip without it."""
    root = os.environ.get("ARTUGA_TEST_DATA")
    if not root or not Path(root).is_dir():
        pytest.skip("ARTUGA_TEST_DATA is not set to the shared real-data folder (.ci/run sets it "
                    "when ../shared/data exists)")
    return Path(root)


@pytest.fixture
def cli(capsys):
    """Run ``artuga ARGS`` in-process; return (exit_code, stdout, stderr)."""

    def run(*args: str) -> tuple[int, str, str]:
        with pytest.raises(SystemExit) as exc:
            main([str(a) for a in args])
        out, err = capsys.readouterr()
        code = exc.value.code
        return (0 if code is None else int(code)), out, err

    return run
