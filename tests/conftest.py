"""Shared fixtures: the real public data folder, a CLI runner, and the data several test files read.

The shared data is built once per test session (session scope, defined here so that every module
gets the same instance; under pytest-xdist once for all workers, through ``built_once``) and is
read-only for the tests: a test that changes it copies it first. Each keeps the seeds and sizes its
tests were written against, so its bytes are what they were.
"""

from __future__ import annotations

import os
import pickle
import shutil
import signal
import subprocess
import sys
from collections.abc import Callable
from pathlib import Path

import pytest
from artuga.app import main
from build_once import build_locked

#: Session fixtures that take a while to build (built_once), and the xdist group of their users.
SHARED_GROUPS = {"annotated": "shared-annotate", "raw_capture": "shared-annotate",
                 "lander_policy_file": "shared-lander"}


def pytest_collection_modifyitems(config, items) -> None:
    """Where xdist sends each test (addopts ``--dist loadgroup``): a test that uses a module- or
    class-scoped fixture goes to the worker of its module's group, so the fixture is built once; a
    test that uses a slow session fixture of SHARED_GROUPS goes to that fixture's group; the others
    (and every test of a module that sets ``XDIST_SPREAD = True``) go to any free worker."""
    for item in items:
        module = getattr(item, "module", None)
        shared = next((group for name, group in SHARED_GROUPS.items() if name in item.fixturenames), None)
        if shared:  # its users on one worker: the other does not sit waiting for the lock while it builds
            item.add_marker(pytest.mark.xdist_group(shared))
            continue
        if module is None or getattr(module, "XDIST_SPREAD", False):
            continue
        defs = getattr(getattr(item, "_fixtureinfo", None), "name2fixturedefs", {})
        if any(d.scope in ("module", "class", "package") for fixdefs in defs.values() for d in fixdefs):
            item.add_marker(pytest.mark.xdist_group(module.__name__))


#: A session fixture that takes minutes and whose users are spread over the workers: the first worker
#: starts its build in the background as soon as it collects a user (tests/tiny_pipeline.py), so
#: both workers run other tests meanwhile instead of one building while the other waits on the lock.
PREBUILT = {"tiny_pipeline": ("tiny-pipeline", "tiny_pipeline.py")}
_prebuilds: list[subprocess.Popen] = []


def pytest_collection_finish(session) -> None:
    """Start the PREBUILT builds that the selected tests (after ``-m`` and ``-k``) use."""
    if os.environ.get("PYTEST_XDIST_WORKER") != "gw0":  # one starter; without xdist nobody waits
        return
    for fixture, (name, script) in PREBUILT.items():
        if any(fixture in getattr(item, "fixturenames", ()) for item in session.items):
            folder = _shared_root(session.config._tmp_path_factory) / f"shared-{name}"
            _prebuilds.append(subprocess.Popen(
                [sys.executable, str(Path(__file__).with_name(script)), str(folder)],
                stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True))


def pytest_sessionfinish(session, exitstatus) -> None:
    """A background build outlives no session: awaited when the session went well (the other worker
    may still be reading it), else killed with its process group."""
    for proc in _prebuilds:
        if exitstatus == 0:
            proc.wait()
        elif proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()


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


def _shared_root(tmp_path_factory) -> Path:
    """The folder every xdist worker of this session sees: the parent of their base temporary folders."""
    root = tmp_path_factory.getbasetemp()
    return root.parent if os.environ.get("PYTEST_XDIST_WORKER") else root


def built_once(tmp_path_factory, name: str, build: Callable[[Path], None]) -> Path:
    """The folder ``name``, filled by ``build(folder)`` once per test session, for every xdist worker.

    The workers of one session share the parent of their base temporary folders; the first to take
    the lock builds, the others wait and reuse (tests/build_once.py).
    """
    return build_locked(_shared_root(tmp_path_factory) / f"shared-{name}", build)


@pytest.fixture
def cli_one_worker(cli):
    """``cli`` with ``--workers 1`` added to a command that does not give ``--workers``: a process
    pool costs seconds to start, and a test that is not about workers needs none (the commands
    write the same bytes with any number of workers)."""

    def run(*args):
        return cli(*args) if "--workers" in args else cli(*args, "--workers", "1")

    return run


@pytest.fixture(scope="session")
def synth_capture_40(tmp_path_factory) -> Path:
    """The 40-frame `artuga synth` capture at seed 11, default sizes, that test_golden pins (tests/synth40.py)."""
    from synth40 import build

    return built_once(tmp_path_factory, "synth40", build) / "capture"


@pytest.fixture(scope="session")
def raw_capture(tmp_path_factory) -> Path:
    """A 12-frame simulated capture (10 positives, 2 negatives, the simulator's decoys), with its truth."""
    from annotate_fixtures import CAPTURE_FRAMES, CAPTURE_SEED
    from artuga.datasets.synth.generate import SynthConfig, generate_capture

    def build(folder: Path) -> None:
        generate_capture(folder / "raw", SynthConfig(frames=CAPTURE_FRAMES, seed=CAPTURE_SEED), workers=2)

    return built_once(tmp_path_factory, "annotate-raw", build) / "raw"


@pytest.fixture(scope="session")
def annotated(raw_capture, tmp_path_factory):
    """(raw_capture auto-annotated with its ground truth removed, the removed truth, the run's summary)."""

    def build(folder: Path) -> None:
        from artuga.annotate.auto import annotate_capture
        from artuga.annotate.options import AutoOptions
        from artuga.datasets.capture import read_ground_truth

        cap = folder / "cap"
        shutil.copytree(raw_capture, cap)
        truth = read_ground_truth(cap)
        (cap / "ground_truth.csv").unlink()
        summary = annotate_capture(cap, AutoOptions(workers=2))
        (folder / "truth_and_summary.pickle").write_bytes(pickle.dumps((truth, summary)))

    folder = built_once(tmp_path_factory, "annotated", build)
    truth, summary = pickle.loads((folder / "truth_and_summary.pickle").read_bytes())
    return folder / "cap", truth, summary


@pytest.fixture(scope="session")
def tiny_pipeline(tmp_path_factory) -> tuple[Path, Path, dict, str]:
    """The finished tiny pipeline (tests/tiny_pipeline.py CONFIG), run once with ``--json``:
    (its config file, its output folder, its --json summary, its stderr)."""
    import json

    from tiny_pipeline import build

    folder = built_once(tmp_path_factory, "tiny-pipeline", build)
    return (folder / "tiny.yaml", folder / "run", json.loads((folder / "summary.json").read_text()),
            (folder / "stderr.txt").read_text())


@pytest.fixture(scope="session")
def lander_policy_file(tmp_path_factory) -> Path:
    """``artuga land train`` with every default (seed 0): lander.pt and its episode CSV and figure."""

    def build(folder: Path) -> None:
        from artuga.app import run

        assert run(["land", "train", "--out", str(folder / "lander.pt"), "--quiet"]) == 0

    return built_once(tmp_path_factory, "lander", build) / "lander.pt"
