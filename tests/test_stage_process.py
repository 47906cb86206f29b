"""The pipeline's stage runner: a forked child that behaves as a fresh ``python -m artuga`` did."""

from __future__ import annotations

import json
import os

import pytest
from artuga import stage_process
from artuga.core import processes
from artuga.core.console import err_console, renew_console


@pytest.fixture
def lock_fd(tmp_path):
    fd = os.open(tmp_path / "lock", os.O_CREAT | os.O_RDWR)
    yield fd
    os.close(fd)


@pytest.fixture
def forks(monkeypatch):
    """As in the console script's process; the stages these tests fork use no torch."""
    monkeypatch.setitem(processes._OWN_PROCESS, "command_line", True)


@pytest.fixture(params=["fork", "interpreter", "in-process caller"])
def runner(request, monkeypatch):
    """Every way a stage runs: forked from the console script's process, in a fresh interpreter where
    fork does not exist, and in a fresh interpreter under an in-process caller (this test runner)."""
    monkeypatch.setitem(processes._OWN_PROCESS, "command_line", request.param != "in-process caller")
    if request.param == "interpreter":
        monkeypatch.delattr(os, "fork")
    return stage_process.run_stage


def test_exit_code_and_output_are_relayed_to_stderr(runner, lock_fd, capsys, tmp_path):
    capture = tmp_path / "capture"
    code = runner(["synth", "--out", str(capture), "--frames", "1", "--seed", "3", "--json", "--workers", "1"],
                  lock_fd)
    out, err = capsys.readouterr()
    assert code == 0
    assert out == ""  # the stage's stdout (its --json line) is relayed to our stderr with the rest
    line = next(ln for ln in err.splitlines() if ln.startswith("{"))
    assert json.loads(line)["frames"] == 1
    assert (capture / "calibration.yaml").is_file()


def test_bad_usage_is_exit_2_with_its_one_line(runner, lock_fd, capsys):
    code = runner(["synth", "--frames", "many"], lock_fd)
    _, err = capsys.readouterr()
    assert code == 2
    assert "--frames" in err and "Traceback" not in err


def test_forked_stage_has_the_lock_and_its_parent_pid(forks, lock_fd, capsys, monkeypatch):
    """The child inherits the lock's descriptor (the flock is shared with it), is told our pid for
    ARTUGA_DIE_WITH_PARENT, and its exit code comes back (a signal as its negative number)."""
    import signal

    from artuga import app
    from artuga.core.processes import PARENT_ENV

    def probe(argv: list[str]) -> int:  # runs in the forked child
        os.fstat(lock_fd)
        print(f"parent {os.environ[PARENT_ENV]} argv {argv}")
        if argv == ["die"]:
            os.kill(os.getpid(), signal.SIGKILL)
        return 7

    monkeypatch.setattr(app, "run", probe)
    assert stage_process.run_stage(["x"], lock_fd) == 7
    assert f"parent {os.getpid()} argv ['x']" in capsys.readouterr().err
    assert PARENT_ENV not in os.environ  # set in the child only
    assert stage_process.run_stage(["die"], lock_fd) == -signal.SIGKILL


def test_an_in_process_caller_gets_a_fresh_interpreter(lock_fd, capsys, monkeypatch):
    """run_stage called in a process that is not artuga's own command line (it may have run OpenMP
    work, after which a forked child can hang in libgomp) starts ``python -m artuga``: the patched
    ``run`` below is not what runs."""
    from artuga import app

    monkeypatch.setitem(processes._OWN_PROCESS, "command_line", False)
    monkeypatch.setattr(app, "run", lambda argv: 7)
    assert stage_process.run_stage(["no-such-command"], lock_fd) == 2
    assert "no-such-command" in capsys.readouterr().err


def test_the_console_entry_point_allows_forking(monkeypatch):
    import sys

    from artuga import app

    monkeypatch.setitem(processes._OWN_PROCESS, "command_line", False)
    monkeypatch.setattr(sys, "argv", ["artuga", "--version"])
    with pytest.raises(SystemExit):
        app.main()
    assert processes.is_command_line_process()
    stage_process.preload("train")
    assert {"numpy", "torch"} <= set(sys.modules)


def test_torch_is_preloaded_only_for_the_stages_that_need_it():
    """A pipeline whose model stages are kept or not selected never imports torch (a new interpreter:
    this one has it already)."""
    import subprocess
    import sys

    code = ("import sys; from artuga.core import processes; from artuga import stage_process; "
            "processes.mark_command_line_process(); seen = []\n"
            "for command in ('synth', 'fuse', 'split', 'augment', 'train'):\n"
            "    stage_process.preload(command); seen.append('torch' in sys.modules)\n"
            "print(seen, 'numpy' in sys.modules)")
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr[-500:]
    assert done.stdout.split() == ["[False,", "False,", "False,", "False,", "True]", "True"]


def test_renew_console_follows_the_current_stderr(monkeypatch):
    import io
    import sys

    class Tty(io.StringIO):
        def isatty(self) -> bool:
            return True

    with monkeypatch.context() as patch:
        patch.setattr(sys, "stderr", Tty())
        renew_console()
        assert err_console.is_terminal
        patch.setattr(sys, "stderr", io.StringIO())
        renew_console()
        assert not err_console.is_terminal and err_console.color_system is None
    renew_console()  # set up again for the real stderr, for the tests after this one
