"""Fresh worker pools (artuga.core.workers.FRESH): forked from one server per process, one BLAS
thread each, dead with their owner (kill -9 included)."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import pytest
from artuga.core.processes import THREAD_VARS
from artuga.core.workers import FRESH, worker_pool
from procs import TAG_ENV, new_tag, tagged, wait_gone

pytestmark = pytest.mark.skipif(not sys.platform.startswith("linux"), reason="the death signal is Linux's")


def _about_me(x: int) -> tuple[int, int, int, dict[str, str | None]]:
    return x * x, os.getpid(), os.getppid(), {k: os.environ.get(k) for k in THREAD_VARS}


def test_fresh_workers_compute_single_threaded_and_share_one_server():
    seen = []
    for _ in range(2):  # two pools, one after the other, as a test session or a benchmark opens them
        with worker_pool(2, start_method=FRESH, single_threaded=True) as pool:
            seen.append(list(pool.map(_about_me, range(6))))
    for rows in seen:
        assert [r[0] for r in rows] == [x * x for x in range(6)]
        assert all(r[3] == dict.fromkeys(THREAD_VARS, "1") for r in rows)
        assert all(r[1] != os.getpid() and r[2] != os.getpid() for r in rows)  # forked by the server, not us
    servers = {r[2] for rows in seen for r in rows}
    assert len(servers) == 1  # the second pool's workers came from the first pool's server
    assert {r[1] for r in seen[0]}.isdisjoint({r[1] for r in seen[1]})  # new workers, not reused ones


def test_fresh_workers_must_be_single_threaded():
    with pytest.raises(ValueError, match="single-threaded"), worker_pool(2, start_method=FRESH):
        pass


OWNER = textwrap.dedent("""
    import sys, time
    from artuga.core.workers import FRESH, worker_pool

    def forever(_):
        time.sleep(600)

    if __name__ == "__main__":
        with worker_pool(2, start_method=FRESH, single_threaded=True) as pool:
            list(pool.map(forever, range(2)))
""")


def test_kill_9_of_the_owner_takes_the_server_and_workers_down(tmp_path: Path):
    script = tmp_path / "owner.py"
    script.write_text(OWNER)
    tag = new_tag()
    proc = subprocess.Popen([sys.executable, str(script)], env={**os.environ, TAG_ENV: tag},
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        deadline = time.monotonic() + 60
        while len(tagged(tag)) < 5 and time.monotonic() < deadline:  # owner, resource tracker, server, 2 workers
            time.sleep(0.05)
        assert len(tagged(tag)) >= 5, "the pool never started its two workers"
        proc.send_signal(signal.SIGKILL)
        proc.wait(30)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert wait_gone(tag, 10) == []
