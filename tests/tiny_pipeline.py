"""The tiny `artuga pipeline` run that the pipeline tests share (test_pipeline, test_pipeline_guard,
test_pipeline_dialect): its settings, how it is run and how the shared run is built. The finished
run is the session fixture ``tiny_pipeline`` (tests/conftest.py), built once; a test that changes it
works on a copy.

``python tests/tiny_pipeline.py FOLDER`` builds the shared run into FOLDER under the same lock as the
fixture: the first xdist worker starts it in the background when it collects a user, so the run is
ready (or under way) when the first user asks, and no worker sits idle waiting for it to be built.
"""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

#: Every stage but the condition tables and perception, at miniature size, in today's spellings.
CONFIG = {"frames": 8, "test_frames": 4, "epochs": 3, "copies": 1, "workers": 2, "ablation": False,
          "weather": False, "lander_episodes": 20, "lander_trials": 3, "lander_perception_trials": 0,
          "extra": {"synth": ["--image-size", "240x180"], "synth_test": ["--image-size", "240x180"]}}


def pipeline(*args: str | Path, timeout: float = 900) -> subprocess.CompletedProcess:
    """``artuga pipeline ARGS`` in a new interpreter (stdout, stderr captured as text)."""
    return subprocess.run([sys.executable, "-m", "artuga", "pipeline", *[str(a) for a in args]],
                          capture_output=True, text=True, timeout=timeout)


def build(folder: Path) -> None:
    """The shared run in ``folder``: tiny.yaml (CONFIG), run/ (``--json``), summary.json, stderr.txt."""
    import yaml

    (folder / "tiny.yaml").write_text(yaml.safe_dump(CONFIG))
    done = pipeline(folder / "tiny.yaml", "--out", folder / "run", "--json")
    assert done.returncode == 0, done.stderr
    (folder / "summary.json").write_text(done.stdout)
    (folder / "stderr.txt").write_text(done.stderr)


if __name__ == "__main__":
    from build_once import build_locked

    build_locked(Path(sys.argv[1]), build)
