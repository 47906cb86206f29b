"""The README's commands, run as written, top to bottom, in one temporary folder, at miniature sizes.

Which blocks run: every fenced block in README.md whose language is empty, bash, sh, shell or
console and that has a line starting with ``artuga``, ``torchrun``, ``scripts/`` or ``.venv/``
(so a block a later section adds is picked up by itself). Each block is one bash script
(``set -euo pipefail``), run in order in the same folder (later blocks use what earlier ones
wrote, as a reader following the README would), with this environment's ``artuga`` first on PATH
and a copy of ``configs/``.

Not run: a block preceded (blank lines allowed) by ``<!-- readme-test: skip REASON -->``;
write the reason. Use it only for a block that cannot run here (hardware, a file no test can make).

Miniature sizes: each command line is changed as MINIATURE says, nothing else:

- ``scripts/setup.sh [--dev] &&`` -> ``true &&``: this suite runs in the environment the set-up made
  (.ci/run runs the Quick start's set-up itself, on a fresh clone, before the suite);
  ``.venv/bin/X`` -> ``X`` (this environment is on PATH); ``python -m pytest ...`` -> ``true``
  (it is this suite);
- ``--frames N`` -> at most 12, ``--test-frames N`` -> at most 4, ``--epochs E`` -> 1,
  ``--copies K`` -> at most 1, ``--episodes N`` -> at most 20, ``--trials N`` -> at most 5,
  ``--image-size WxH`` (and its old spelling ``--resolution``) -> 320x240 when larger;
- ``--lander-episodes N`` -> at most 20, ``--lander-trials N`` -> at most 5, ``--perception-trials N`` and
  ``--condition-trials N`` -> at most 1;
- ``artuga pipeline`` without ``--frames`` gets ``--frames 12 --test-frames 4 --epochs 1``, without
  ``--lander-episodes`` ``--lander-episodes 20``, without ``--lander-trials`` ``--lander-trials 5``,
  without ``--perception-trials`` ``--perception-trials 1``, without ``--condition-trials``
  ``--condition-trials 1`` and without ``--conditions`` ``--conditions Thermal`` (its lander trains for up
  to 600 episodes and its lander stages fly 1000 + 1000 + 20 landings and one per condition by default,
  the perception ones rendered);
  ``artuga land train`` without ``--episodes`` gets ``--episodes 20``;
  ``artuga train`` without ``--epochs`` or ``--resume`` gets ``--epochs 1``, and trains the tiny
  preset where the line says ``--preset paper`` (the same code, 40x fewer parameters);
- ``artuga bench`` times the tiny preset once, without the ViT-B/16 baseline
  (``--preset tiny --runs 1 --batch-runs 1 --warmup 0 --no-baseline``).

Files the README assumes the reader brings are written, small and valid, into the folder first:
a COCO ground truth and results (INPUTS), a reviewer's edits.csv (EDITS) and a recorded ROS 1 bag
(``flight.bag``, written by rosbags' own writer from a small synth capture).
"""

from __future__ import annotations

import json
import os
import re
import shutil
import subprocess
import sys
from dataclasses import dataclass
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
README = ROOT / "README.md"
SKIP = re.compile(r"<!--\s*readme-test:\s*skip\b\s*(.*?)\s*-->")
COMMAND_START = re.compile(r"^(?:(?:artuga|torchrun)\b|scripts/|\.venv/)")
LANGUAGES = {"", "bash", "sh", "shell", "console"}
INPUTS = {  # files the README assumes the reader brings: small valid ones (a COCO ground truth and results)
    "instances.json": {"images": [{"id": 1, "width": 64, "height": 48}, {"id": 2, "width": 64, "height": 48}],
                       "categories": [{"id": 1, "name": "marker"}],
                       "annotations": [{"id": 1, "image_id": 1, "category_id": 1, "bbox": [10, 8, 20, 16],
                                        "area": 320, "iscrowd": 0}]},
    "results.json": [{"image_id": 1, "category_id": 1, "bbox": [11, 8, 20, 15], "score": 0.9},
                     {"image_id": 2, "category_id": 1, "bbox": [30, 20, 10, 10], "score": 0.3}],
}
CAPS = {"--frames": 12, "--test-frames": 4, "--copies": 1, "--episodes": 20, "--trials": 5, "--lander-trials": 5,
        "--perception-trials": 1, "--condition-trials": 1, "--lander-episodes": 20}
#: what a README `artuga pipeline` line gets when it does not say (and .ci/run's step 1 uses)
PIPELINE_MINIATURE = {"--frames": f"{CAPS['--frames']} --test-frames {CAPS['--test-frames']} --epochs 1",
                      "--lander-episodes": str(CAPS["--lander-episodes"]),
                      "--lander-trials": str(CAPS["--lander-trials"]),
                      "--perception-trials": str(CAPS["--perception-trials"]),
                      "--condition-trials": str(CAPS["--condition-trials"]), "--conditions": "Thermal"}


@dataclass
class Block:
    heading: str
    line: int  # 1-based line of the opening fence
    text: str
    skip: str | None  # the reason, when marked not to run

    @property
    def id(self) -> str:
        slug = re.sub(r"[^a-z0-9]+", "-", self.heading.lower()).strip("-")
        return f"L{self.line}-{slug or 'top'}"


def readme_blocks(text: str) -> list[Block]:
    """The command blocks of a README, in order."""
    blocks: list[Block] = []
    heading, pending = "", None
    lines = text.splitlines()
    i = 0
    while i < len(lines):
        line = lines[i]
        mark = SKIP.search(line)
        fence = re.match(r"^```\s*([A-Za-z]*)\s*$", line)
        if mark:
            pending = mark.group(1) or "marked not runnable"
        elif fence:
            start, body = i + 1, []
            i += 1
            while i < len(lines) and not lines[i].startswith("```"):
                body.append(lines[i])
                i += 1
            if fence.group(1).lower() in LANGUAGES and any(COMMAND_START.match(b.strip()) for b in body):
                blocks.append(Block(heading, start, "\n".join(body), pending))
            pending = None
        elif line.strip():
            if line.startswith("#"):
                heading = line.lstrip("#").strip().replace("`", "")
            pending = None
        i += 1
    return blocks


def _strip_comment(line: str) -> tuple[str, str]:
    """Split off a trailing shell comment (a # after a blank, outside quotes)."""
    quote = None
    for i, ch in enumerate(line):
        if quote:
            quote = None if ch == quote else quote
        elif ch in "'\"":
            quote = ch
        elif ch == "#" and (i == 0 or line[i - 1].isspace()):
            return line[:i].rstrip(), line[i:]
    return line.rstrip(), ""


def _segment(seg: str) -> str:
    """MINIATURE for one simple command (its surrounding blanks kept)."""
    core = seg.strip()
    lead, trail = seg[: len(seg) - len(seg.lstrip())], seg[len(seg.rstrip()):]
    words = core.split()
    if not words:
        return seg
    if words[0] == "scripts/setup.sh" or ("pytest" in words and "-m" in words):
        return f"{lead}true{trail}"
    sub = words[words.index("artuga") + 1] if "artuga" in words[:-1] else ""
    if sub == "pipeline":
        core += "".join(f" {flag} {value}" for flag, value in PIPELINE_MINIATURE.items()
                        if not re.search(rf"{re.escape(flag)}(\s|=)", core))
    if sub == "train":
        core = re.sub(r"--preset\s+paper", "--preset tiny", core)
        if "--epochs" not in core and "--resume" not in core:
            core += " --epochs 1"
    if sub == "land" and words[words.index("land") + 1:2 + words.index("land")] == ["train"] \
            and "--episodes" not in core:
        core += f" --episodes {CAPS['--episodes']}"
    if sub == "bench":
        core = re.sub(r"\s*--preset\s+\S+", "", core)
        core += " --preset tiny --runs 1 --batch-runs 1 --warmup 0 --no-baseline"
    return f"{lead}{core}{trail}"


def miniature(line: str) -> str:
    """A README command line as the test runs it (see the module docstring)."""
    code, _comment = _strip_comment(line)
    if not code.strip():
        return code
    code = code.replace(".venv/bin/", "")
    for flag, cap in CAPS.items():
        code = re.sub(rf"({re.escape(flag)})(\s+|=)(\d+)", lambda m, c=cap: f"{m[1]}{m[2]}{min(int(m[3]), c)}",
                      code)
    code = re.sub(r"(--epochs)(\s+|=)\d+", r"\g<1>\g<2>1", code)

    def smaller(m: re.Match) -> str:
        w, h = int(m[3]), int(m[4])
        return f"{m[1]}{m[2]}320x240" if w * h > 320 * 240 else m[0]

    code = re.sub(r"(--image-size|--resolution)(\s+|=)(\d+)x(\d+)", smaller, code)
    parts = re.split(r"(&&|\|\||;)", code)
    return "".join(p if p in ("&&", "||", ";") else _segment(p) for p in parts)


BLOCKS = readme_blocks(README.read_text(encoding="utf-8"))
#: the Quick start: the first block that is not marked skip (.ci/run's step 1 runs it, not this test)
QUICK = next(b for b in BLOCKS if not b.skip)
RUN = [b for b in BLOCKS if b is not QUICK]


def test_readme_has_command_blocks():
    assert "pipeline --out demo" in QUICK.text and QUICK.heading == "Quick start"
    assert "scripts/test.sh" in QUICK.text  # the README's test command is what .ci/run runs
    assert "scripts/test.sh" in (ROOT / ".ci" / "run").read_text()


def test_ci_runs_the_quick_start_at_the_readme_tests_miniature_size():
    """.ci/run's step 1 (the Quick start on a runtime-only install) uses the sizes this test gives it."""
    quick = miniature(next(ln for ln in QUICK.text.splitlines() if "artuga pipeline" in ln))
    flags = " ".join(quick.split("pipeline --out demo", 1)[1].split())
    ci = " ".join((ROOT / ".ci" / "run").read_text().replace("\\\n", " ").split())
    assert flags and flags in ci


def test_miniature_rules():
    assert miniature("scripts/setup.sh && .venv/bin/artuga pipeline --out demo      # set up") == \
        "true && artuga pipeline --out demo --frames 12 --test-frames 4 --epochs 1 --lander-episodes 20 " \
        "--lander-trials 5 --perception-trials 1 --condition-trials 1 --conditions Thermal"
    assert miniature("artuga pipeline --out d --frames 40 --lander-trials 200 --perception-trials=0 "
                     "--condition-trials 3 --conditions all") == \
        "artuga pipeline --out d --frames 12 --lander-trials 5 --perception-trials=0 --condition-trials 1 " \
        "--conditions all --lander-episodes 20"
    assert miniature("scripts/setup.sh --dev && .venv/bin/python -m pytest -q") == "true && true"
    assert miniature("artuga synth --out c --frames 914 --resolution 1440x1080") == \
        "artuga synth --out c --frames 12 --resolution 320x240"
    assert miniature("artuga synth --out c --frames 914 --image-size 1440x1080") == \
        "artuga synth --out c --frames 12 --image-size 320x240"
    assert miniature("artuga train --data d --out runs/t") == "artuga train --data d --out runs/t --epochs 1"
    assert miniature("artuga train --out runs/t --resume   # continues") == "artuga train --out runs/t --resume"
    assert miniature("artuga land train --out lander.pt") == "artuga land train --out lander.pt --episodes 20"
    assert miniature("artuga land train --out l.pt --episodes 900") == "artuga land train --out l.pt --episodes 20"
    assert miniature("artuga land sim --policy l.pt --trials 50") == "artuga land sim --policy l.pt --trials 5"
    assert "--preset tiny" in miniature("artuga bench --preset paper --json")
    marked = readme_blocks("<!-- readme-test: skip needs a GPU -->\n\n```bash\nartuga train --device cuda\n```\n"
                           "```\nartuga_cli/   the package\n```\n```bash\nartuga split\n```\n")
    assert [(b.text, b.skip) for b in marked] == [("artuga train --device cuda", "needs a GPU"),
                                                  ("artuga split", None)]


#: A reviewer's decisions, as the review page downloads them (the ingested capture's first frame).
EDITS = "frame,decision,xmin,ymin,xmax,ymax\n000000,accept,,,,\n"


def write_flight_bag(root: Path, tmp_path_factory) -> None:
    """flight.bag: the recording a reader brings, here a ROS 1 bag written with rosbags' own writer
    from a small synth capture (topics /rig/visual/image_raw, /rig/thermal/image_raw,
    /rig/lidar/points, CameraInfo and /tf_static; tests/ingest_bags.py)."""
    from ingest_bags import BagSpec, synth_capture, write_capture_bag

    capture = synth_capture(tmp_path_factory, frames=4, size=(320, 240), seed=21)
    write_capture_bag(capture, root / "flight.bag", BagSpec(storage="ros1"))


@pytest.fixture(scope="module")
def folder(tmp_path_factory) -> Path:
    root = tmp_path_factory.mktemp("readme")
    shutil.copytree(ROOT / "configs", root / "configs")
    for name, content in INPUTS.items():
        (root / name).write_text(json.dumps(content))
    (root / "edits.csv").write_text(EDITS)
    write_flight_bag(root, tmp_path_factory)
    return root


def run_group(cmd: list[str], cwd: Path, env: dict[str, str], timeout: float) -> subprocess.CompletedProcess:
    """``cmd`` in its own process group; on timeout the whole group is killed (the shell's
    children too, which subprocess.run's timeout would leave running) and the test fails."""
    import signal

    proc = subprocess.Popen(cmd, cwd=cwd, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            start_new_session=True)
    try:
        out, err = proc.communicate(timeout=timeout)
    except subprocess.TimeoutExpired:
        os.killpg(proc.pid, signal.SIGKILL)
        out, err = proc.communicate()
        pytest.fail(f"{cmd[-1][:200]!r}... ran past {timeout:.0f} s (killed)\n--- stderr (end) ---\n{err[-3000:]}")
    return subprocess.CompletedProcess(cmd, proc.returncode, out, err)


@pytest.mark.slow
@pytest.mark.parametrize("block", RUN, ids=[b.id for b in RUN])
def test_readme_block_runs(block, folder):
    """Every block after the Quick start (which .ci/run's step 1 runs at this test's miniature size on
    a runtime-only install, as test_ci_runs_the_quick_start_at_the_readme_tests_miniature_size checks)."""
    if block.skip:
        pytest.skip(f"README line {block.line}: {block.skip}")
    script = "set -euo pipefail\n" + "\n".join(miniature(ln) for ln in block.text.splitlines()) + "\n"
    env = {**os.environ, "PATH": f"{Path(sys.executable).parent}{os.pathsep}{os.environ.get('PATH', '')}"}
    done = run_group(["bash", "-c", script], folder, env, timeout=900)
    assert done.returncode == 0, (f"README block at line {block.line} ({block.heading}) failed "
                                  f"(exit {done.returncode}) as run:\n{script}\n--- stderr (end) ---\n"
                                  f"{done.stderr[-3000:]}")
