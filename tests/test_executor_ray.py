"""`--executor ray`: the same bytes as `--executor local`, and nothing of ours left when the driver dies.

One Ray cluster for the module (2 CPUs on 127.0.0.1, `ray start --head --block` in its own temporary
folder, stopped at the end): synth, fuse, augment and annotate auto run in-process with
`--ray-address` and write what the local pool writes, byte for byte. The kill -9 test starts the
command as a real process without an address, so it starts its own local cluster; killing it leaves
no Ray worker of it running, and the rerun (on the module's cluster) resumes and finishes. Without Ray installed
`--executor ray` is one line naming the extra (checked with `ray` hidden from the import system).
"""

from __future__ import annotations

import os
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import pytest
from fresh_imports import imported_by
from procs import count, new_tag, start, tagged, wait_gone
from test_golden import fused_digest, tree_digest

SYNTH = ["synth", "--frames", "4", "--image-size", "160x120", "--seed", "5"]
FUSE = ["fuse", "--image-size", "32"]
AUGMENT = ["augment", "--copies", "2", "--fog", "10-90", "--seed", "1"]


def _has_ray() -> bool:
    try:
        import ray  # noqa: F401
    except ImportError:
        return False
    return True


needs_ray = pytest.mark.skipif(not _has_ray(), reason="ray is not installed (pip install 'artuga[ray]')")


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.fixture(scope="module")
def cluster():
    """The address of a 2-CPU Ray head on loopback, for this module only."""
    if not _has_ray():
        pytest.skip("ray is not installed (pip install 'artuga[ray]')")
    temp = tempfile.mkdtemp(prefix="ray", dir="/tmp")  # short: Ray's socket paths must fit in 107 bytes
    port = _free_port()
    ray_cli = Path(sys.executable).with_name("ray")
    env = {**os.environ, "RAY_USAGE_STATS_ENABLED": "0"}
    env.pop("RAY_ADDRESS", None)
    proc = subprocess.Popen([str(ray_cli), "start", "--head", "--block", "--port", str(port), "--num-cpus", "2",
                             "--node-ip-address", "127.0.0.1", "--include-dashboard", "false",
                             "--disable-usage-stats", "--temp-dir", temp], env=env, stdout=subprocess.PIPE,
                            stderr=subprocess.STDOUT, text=True, start_new_session=True)
    try:
        for line in proc.stdout:  # ready when it says so
            if "Ray runtime started" in line:
                break
        assert proc.poll() is None, "ray start --head failed"
        yield f"127.0.0.1:{port}"
    finally:
        proc.send_signal(signal.SIGTERM)
        try:
            proc.wait(60)
        except subprocess.TimeoutExpired:
            pass
        try:
            os.killpg(proc.pid, signal.SIGKILL)  # whatever of its session is left
        except ProcessLookupError:
            pass
        proc.wait()
        shutil.rmtree(temp, ignore_errors=True)


def _ok(cli, *args) -> str:
    code, out, err = cli(*args, "--quiet")
    assert code == 0, err
    return out


@pytest.fixture(scope="module")
def local_runs(tmp_path_factory) -> Path:
    """The local executor's outputs (2 workers): capture, its dataset (split), the augmented dataset."""
    from artuga.app import run

    root = tmp_path_factory.mktemp("local")
    for args in ([*SYNTH, "--out", root / "capture"], [*FUSE, "--capture", root / "capture", "--out", root / "dataset"],
                 ["split", "--data", root / "dataset", "--seed", "0"],
                 [*AUGMENT, "--data", root / "dataset", "--out", root / "aug"]):
        assert run([*(str(a) for a in args), "--quiet", *(["--workers", "2"] if args[0] != "split" else [])]) == 0
    return root


@pytest.mark.slow
@needs_ray
def test_synth_fuse_augment_on_ray_are_the_local_bytes(cli, cluster, local_runs, tmp_path):
    ray = ["--workers", "2", "--executor", "ray", "--ray-address", cluster]
    _ok(cli, *SYNTH, "--out", tmp_path / "capture", *ray)
    assert tree_digest(tmp_path / "capture") == tree_digest(local_runs / "capture")
    _ok(cli, *FUSE, "--capture", tmp_path / "capture", "--out", tmp_path / "dataset", *ray)
    _ok(cli, "split", "--data", tmp_path / "dataset", "--seed", "0")
    assert fused_digest(tmp_path / "dataset") == fused_digest(local_runs / "dataset")
    _ok(cli, *AUGMENT, "--data", tmp_path / "dataset", "--out", tmp_path / "aug", *ray)
    assert tree_digest(tmp_path / "aug") == tree_digest(local_runs / "aug")


@needs_ray
def test_under_ray_one_worker_still_goes_through_the_pool():
    from artuga.core.workers import runs_in_process, use_executor

    assert runs_in_process(1) and not runs_in_process(2)
    with use_executor("ray", workers=1):  # connects only when a pool opens: none here
        assert not runs_in_process(1)
    assert runs_in_process(1)


@pytest.mark.slow
@needs_ray
def test_one_ray_worker_renders_on_ray_not_in_the_driver(cli, cluster, local_runs, tmp_path):
    from artuga.datasets.synth import generate

    generate._WORKER.clear()  # what the process that renders the frames sets up
    _ok(cli, *SYNTH, "--out", tmp_path / "local", "--workers", "1")
    assert generate._WORKER, "one local worker renders in this process"
    generate._WORKER.clear()
    _ok(cli, *SYNTH, "--out", tmp_path / "capture", "--workers", "1", "--executor", "ray", "--ray-address", cluster)
    assert generate._WORKER == {}, "--executor ray --workers 1 rendered the frames in the driver"
    assert tree_digest(tmp_path / "capture") == tree_digest(local_runs / "capture")


@pytest.mark.slow
@needs_ray
def test_annotate_auto_on_ray_is_the_local_bytes(cli, cluster, local_runs, tmp_path):
    a, b = tmp_path / "a" / "capture", tmp_path / "b" / "capture"
    shutil.copytree(local_runs / "capture", a)
    shutil.copytree(local_runs / "capture", b)
    _ok(cli, "annotate", "auto", "--capture", a, "--overwrite", "--workers", "2")
    _ok(cli, "annotate", "auto", "--capture", b, "--overwrite", "--workers", "2", "--executor", "ray",
        "--ray-address", cluster)
    assert tree_digest(a) == tree_digest(b)


@pytest.mark.slow
@needs_ray
def test_a_failed_frame_on_ray_is_the_one_line_error(cli, cluster, local_runs, tmp_path):
    shutil.copytree(local_runs / "capture", tmp_path / "capture")
    for cloud in (tmp_path / "capture" / "lidar").glob("*.pcd"):
        cloud.write_bytes(b"not a point cloud")
    code, _, err = cli(*FUSE, "--capture", tmp_path / "capture", "--out", tmp_path / "dataset", "--strict",
                       "--workers", "2", "--executor", "ray", "--ray-address", cluster)
    assert code == 1 and len(err.strip().splitlines()) == 1 and "Traceback" not in err, err


@pytest.mark.slow
@needs_ray
def test_a_fleet_ingest_on_ray_is_the_local_bytes(cli, cluster, tmp_path_factory, tmp_path):
    from ingest_bags import LIDAR_TOPIC, THERMAL_TOPIC, VISUAL_TOPIC, BagSpec, write_capture_bag
    from ingest_bags import synth_capture as make_synth_capture

    capture = make_synth_capture(tmp_path_factory, frames=6, size=(160, 120))
    bags = tmp_path / "flights"  # not under local/ or ray/, whose paths the digests replace
    bags.mkdir()
    for i, storage in enumerate(("ros1", "mcap")):
        write_capture_bag(capture, bags / f"flight_{i}{'.bag' if storage == 'ros1' else ''}",
                          BagSpec(storage=storage, drop={"lidar": {i + 1}}, seed=i))
    topics = ["--visual-topic", VISUAL_TOPIC, "--thermal-topic", THERMAL_TOPIC, "--lidar-topic", LIDAR_TOPIC]
    _ok(cli, "ingest", "--bags-from", bags, *topics, "--workers", "2", "--out", tmp_path / "local" / "capture")
    _ok(cli, "ingest", "--bags-from", bags, *topics, "--workers", "2", "--executor", "ray", "--ray-address", cluster,
        "--out", tmp_path / "ray" / "capture")
    assert tree_digest(tmp_path / "local" / "capture") == tree_digest(tmp_path / "ray" / "capture")


def _ray_workers(tag: str, running: bool = False) -> list[int]:
    """Tagged Ray worker processes (their title is ray::<task> or ray::IDLE; the agents are not workers);
    ``running``: only those running our chunks of frames."""
    found = []
    for pid in tagged(tag):
        try:
            title = Path(f"/proc/{pid}/cmdline").read_bytes().split(b"\0")[0]
        except OSError:
            continue
        if title == b"ray::_run_chunk" or (not running and title.startswith(b"ray::") and not title.endswith(b"Agent")):
            found.append(pid)
    return found


def _fuse_on_ray(tmp_path: Path) -> list:
    """fuse of the copied capture under ``tmp_path``, 2 workers, on Ray."""
    return [*FUSE, "--capture", tmp_path / "capture", "--out", tmp_path / "dataset", "--workers", "2", "--executor",
            "ray"]


def _start_with_own_cluster(args: list, tmp_path: Path, tag: str) -> subprocess.Popen:
    """``start`` without RAY_ADDRESS: the command starts its own local cluster, in-process."""
    saved = os.environ.pop("RAY_ADDRESS", None)
    try:
        return start(args, tmp_path, tag)
    finally:
        if saved is not None:
            os.environ["RAY_ADDRESS"] = saved


@pytest.mark.slow
@needs_ray
def test_kill_9_of_the_driver_leaves_no_ray_worker_and_the_rerun_finishes(cli, cluster, local_runs, tmp_path):
    shutil.copytree(local_runs / "capture", tmp_path / "capture")
    args, tag = _fuse_on_ray(tmp_path), new_tag()
    proc = _start_with_own_cluster(args, tmp_path, tag)
    try:
        deadline = time.monotonic() + 240
        while proc.poll() is None and not _ray_workers(tag) and time.monotonic() < deadline:
            time.sleep(0.05)
        workers = _ray_workers(tag)
        proc.send_signal(signal.SIGKILL)
        assert proc.wait(60) == -signal.SIGKILL, "the command finished before it was killed"
        assert workers, "no Ray worker ran"
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    deadline = time.monotonic() + 60
    while _ray_workers(tag, running=True) and time.monotonic() < deadline:
        time.sleep(0.2)
    assert not _ray_workers(tag, running=True), "Ray workers running our frames outlived the driver"
    left = wait_gone(tag, 180)  # the cluster's own processes go too (its agents after their parent)
    assert not left, f"Ray processes left after the driver died: {left}"
    _ok(cli, *args, "--ray-address", cluster)  # the rerun resumes (on the module's cluster: one start less)
    assert count("dataset/images/*.png", tmp_path)() == 4
    mine, ref = fused_digest(tmp_path / "dataset"), fused_digest(local_runs / "dataset")
    for name in ("labels.csv", "dataset.yaml"):  # the reference was split since
        del mine[name], ref[name]
    assert mine == ref


@pytest.mark.slow
@needs_ray
def test_sigterm_of_the_driver_stops_its_cluster(local_runs, tmp_path):
    shutil.copytree(local_runs / "capture", tmp_path / "capture")
    args, tag = _fuse_on_ray(tmp_path), new_tag()
    proc = _start_with_own_cluster(args, tmp_path, tag)
    try:
        deadline = time.monotonic() + 240
        while proc.poll() is None and not _ray_workers(tag, running=True) and time.monotonic() < deadline:
            time.sleep(0.02)
        assert _ray_workers(tag, running=True), "no Ray worker ran our frames"
        proc.send_signal(signal.SIGTERM)
        assert proc.wait(120) == 143
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    left = wait_gone(tag, 60)
    assert not left, f"Ray processes left after SIGTERM: {left}"


def test_without_ray_the_executor_is_one_line_naming_the_extra(cli, tmp_path, monkeypatch):
    monkeypatch.setitem(sys.modules, "ray", None)  # `import ray` raises ImportError, as when it is not installed
    code, out, err = cli(*SYNTH, "--out", tmp_path / "capture", "--workers", "2", "--executor", "ray")
    assert code == 1 and out == "", err
    assert err.strip().splitlines() == ["artuga: error: --executor ray needs Ray, which is not installed: "
                                        "pip install 'artuga[ray]'"]
    assert not (tmp_path / "capture").exists()


@pytest.mark.slow
def test_help_does_not_import_ray():
    _, _, modules = imported_by(["synth", "--help"])
    assert "ray" not in modules, "ray imported"


def test_pipeline_passes_the_executor_to_its_worker_stages_and_records_no_change():
    from artuga.pipeline import PipelineConfig, canonical
    from artuga.pipeline_stages import stage_table

    ray = PipelineConfig(workers=2, executor="ray", ray_address="127.0.0.1:6379")
    local = PipelineConfig(workers=2)
    for stage in stage_table():
        argv = stage.argv(ray, Path("out"))
        has_workers = "--workers" in argv
        assert (["--executor", "ray", "--ray-address", "127.0.0.1:6379"] == argv[argv.index("--executor"):][:4]) \
            if has_workers else "--executor" not in argv, stage.name
        assert canonical(argv) == canonical(stage.argv(local, Path("out"))), stage.name  # same settings
    assert {s.name for s in stage_table() if "--executor" in s.argv(ray, Path("out"))} == \
        {"synth", "synth_test", "fuse", "fuse_test", "augment"}
