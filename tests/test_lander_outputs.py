"""What `artuga land train` writes: the same bytes for the same seed (no timing in the files), old
policy files still load, and the policy, its episodes CSV and its figure become visible as one set
(artuga.core.fileset): an error, Ctrl-C or a kill at any moment leaves the old three or the new three."""

from __future__ import annotations

import hashlib
import signal
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest
import torch
from artuga.core.errors import OutputError
from artuga.core.fileset import atomic_files, commit_dir, finish_commit
from artuga.model.lander.policy import load_policy
from artuga.model.lander.workflow import train_to_files
from artuga.model.lander_options import DQNOptions, EnvOptions
from procs import count, interrupt, partials

NAMES = ("p.pt", "p_episodes.csv", "p_return.png")
OLD = DQNOptions(episodes=5, seed=0)
NEW = DQNOptions(episodes=5, seed=1)


def digests(folder: Path) -> dict[str, str]:
    """sha256 of each file of the set that exists in ``folder``."""
    return {n: hashlib.sha256((folder / n).read_bytes()).hexdigest() for n in NAMES if (folder / n).is_file()}


@pytest.fixture(scope="module")
def sets(tmp_path_factory) -> dict[str, dict[str, str]]:
    """Digests of the old set (seed 0) and the new set (seed 1), 5 episodes each."""
    out = {}
    for name, opts in (("old", OLD), ("new", NEW)):
        folder = tmp_path_factory.mktemp(name)
        train_to_files(folder / "p.pt", EnvOptions(), opts)
        out[name] = digests(folder)
    assert out["old"] != out["new"] and len(out["old"]) == 3
    return out


def old_set(folder: Path) -> Path:
    train_to_files(folder / "p.pt", EnvOptions(), OLD)
    return folder / "p.pt"


def test_same_seed_same_bytes_whatever_the_name(tmp_path):
    for stem in ("a", "b"):
        summary = train_to_files(tmp_path / f"{stem}.pt", EnvOptions(), NEW)
        assert summary["seconds"] >= 0  # the timing is in the summary (--json), not in the files
    for suffix in (".pt", "_episodes.csv", "_return.png"):
        assert (tmp_path / f"a{suffix}").read_bytes() == (tmp_path / f"b{suffix}").read_bytes(), suffix
    blob = torch.load(tmp_path / "a.pt", weights_only=True)
    assert set(blob["training"]) == {"episodes", "total_steps", "stopped_early"}  # no seconds
    assert not partials(tmp_path)


def test_a_policy_file_that_holds_its_training_time_still_loads(tmp_path):
    new = load_policy(old_set(tmp_path))
    blob = torch.load(tmp_path / "p.pt", weights_only=True)
    blob["training"]["seconds"] = 1.234  # what earlier versions stored, written the way they wrote it
    torch.save(blob, tmp_path / "earlier.pt")
    loaded = load_policy(tmp_path / "earlier.pt")
    assert loaded.meta["training"]["seconds"] == 1.234
    state = torch.tensor([2.0, -1.0, 4.0]).numpy()
    assert (loaded.q_values(state) == new.q_values(state)).all()


def test_an_error_while_writing_leaves_the_old_set(sets, tmp_path):
    old_set(tmp_path)
    with pytest.raises(RuntimeError, match="disk on fire"):
        with atomic_files([tmp_path / n for n in NAMES[1:]] + [tmp_path / NAMES[0]]) as paths:
            for p in paths[:2]:
                p.write_text("half of a new set\n")
            raise RuntimeError("disk on fire")
    assert digests(tmp_path) == sets["old"] and not partials(tmp_path)
    with pytest.raises(OutputError, match=r"was not written \(p\.pt\)"):
        with atomic_files([tmp_path / n for n in NAMES[1:]] + [tmp_path / NAMES[0]]) as paths:
            for p in paths[:2]:
                p.write_text("a set without its policy\n")
    assert digests(tmp_path) == sets["old"] and not partials(tmp_path)


def test_a_target_that_is_a_folder_is_refused_before_training(cli, sets, tmp_path):
    old_set(tmp_path)
    (tmp_path / "p_return.png").unlink()
    (tmp_path / "p_return.png").mkdir()
    code, out, err = cli("land", "train", "--out", str(tmp_path / "p.pt"), "--episodes", "5", "--seed", "1")
    assert code == 1 and out == "" and err.strip() == f"artuga: error: {tmp_path / 'p_return.png'}: is a folder; " \
        "give a file name"
    assert digests(tmp_path) == {k: v for k, v in sets["old"].items() if k != "p_return.png"}
    assert not partials(tmp_path)


def test_a_commit_left_by_a_kill_is_completed_by_the_next_reader(sets, tmp_path):
    """The state a SIGKILL between two moves leaves (the CSV moved, the figure and the policy not yet)."""
    new = tmp_path / "new"
    train_to_files(new / "p.pt", EnvOptions(), NEW)
    old_set(tmp_path)
    commit = commit_dir(tmp_path / "p.pt")
    commit.mkdir()
    for name in ("p_return.png", "p.pt"):
        (new / name).rename(commit / name)
    (new / "p_episodes.csv").rename(tmp_path / "p_episodes.csv")
    (commit / ".manifest").write_text("p_episodes.csv\np_return.png\np.pt\n")
    load_policy(tmp_path / "p.pt")
    assert digests(tmp_path) == sets["new"] and not commit.exists()
    assert finish_commit(tmp_path / "p.pt") is False


# -- real processes ----------------------------------------------------------------------------------
LONG = ["land", "train", "--out", "p.pt", "--grid-resolution", "0.25", "--episodes", "5000"]  # killed early


def _staging(cwd: Path):
    return count(".p.pt.*.partial", cwd)


# Trains the new set over the old one and SIGKILLs itself just before its K-th rename into the
# output folder (the commit, then one move per file), or finishes when there are fewer (K = 0: never).
KILL_AT_RENAME = textwrap.dedent("""
    import os, signal, sys
    from pathlib import Path
    from artuga.model.lander.workflow import train_to_files
    from artuga.model.lander_options import DQNOptions, EnvOptions

    out, k, calls, real = Path(sys.argv[1]), int(sys.argv[2]), [0], os.replace

    def replace(src, dst):
        if Path(dst).parent == out.parent:
            calls[0] += 1
            if calls[0] == k:
                os.kill(os.getpid(), signal.SIGKILL)
        return real(src, dst)

    os.replace = replace
    train_to_files(out, EnvOptions(), DQNOptions(episodes=5, seed=1))
""")
#: KILL_AT_RENAME for one folder after another in forked children of one interpreter, which imports
#: torch once and runs no torch work itself (so each fork is safe): stdin gives "FOLDER K" lines, stdout
#: answers each with the child's exit code (negative: the signal that ended it).
KILL_AT_RENAME_EACH = textwrap.dedent("""
    import os, sys
    import torch  # noqa: F401 - imported once, before the forks
    from artuga.model.lander import workflow  # noqa: F401

    script = sys.argv[1]
    for line in sys.stdin:
        out, k = line.split()
        sys.stdout.flush()
        pid = os.fork()
        if pid == 0:  # the child: stdout (the answers) is not its to write; stderr is the test's
            code = 1
            try:
                os.dup2(os.open(os.devnull, os.O_WRONLY), 1)
                sys.argv = ["-c", out, k]
                exec(compile(script, "<kill-at-rename>", "exec"), {"__name__": "__main__"})
                code = 0
            except BaseException:
                import traceback
                traceback.print_exc()
            finally:
                os._exit(code)
        print(os.waitstatus_to_exitcode(os.waitpid(pid, 0)[1]), flush=True)
""")


@pytest.mark.slow
def test_ctrl_c_prints_interrupted_exits_130_and_keeps_the_old_set(sets, tmp_path):
    old_set(tmp_path)
    # a signal a process handles is reset to the default in its children (an ignored one would stay ignored)
    previous = signal.signal(signal.SIGINT, signal.default_int_handler)
    try:
        code = interrupt(LONG, tmp_path, signal.SIGINT, lambda: _staging(tmp_path)() >= 1)
    finally:
        signal.signal(signal.SIGINT, previous)
    stderr = "".join(p.read_text() for p in tmp_path.glob(".stderr-*.txt"))
    assert code == 130 and stderr == "artuga: interrupted\n"
    assert digests(tmp_path) == sets["old"] and not partials(tmp_path)


@pytest.mark.slow
def test_kill_9_during_training_keeps_the_old_set_and_the_rerun_writes_the_new(sets, tmp_path):
    old_set(tmp_path)
    code = interrupt(LONG, tmp_path, signal.SIGKILL, lambda: _staging(tmp_path)() >= 1)
    assert code == -signal.SIGKILL
    assert digests(tmp_path) == sets["old"] and partials(tmp_path)  # the staging folder of the dead run
    done = subprocess.run([sys.executable, "-c", KILL_AT_RENAME, str(tmp_path / "p.pt"), "0"],  # no kill
                          capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr
    assert digests(tmp_path) == sets["new"] and not partials(tmp_path)


@pytest.mark.slow
def test_kill_9_at_every_step_of_the_commit_leaves_one_complete_set(sets, tmp_path):
    """Killed at the k-th rename of the commit, for k = 1, 2, ... until the writer finishes (each kill
    in a child forked by one driver, not a new interpreter each: the same code, one torch import)."""
    seen = []
    driver = subprocess.Popen([sys.executable, "-c", KILL_AT_RENAME_EACH, KILL_AT_RENAME], stdin=subprocess.PIPE,
                              stdout=subprocess.PIPE, text=True)
    try:
        for k in range(1, 10):
            folder = tmp_path / f"k{k}"
            old_set(folder)
            driver.stdin.write(f"{folder / 'p.pt'} {k}\n")
            driver.stdin.flush()
            code = int(driver.stdout.readline())
            committed = commit_dir(folder / "p.pt").exists()
            if code == 0:
                assert digests(folder) == sets["new"] and not committed and not partials(folder)
                break
            assert code == -signal.SIGKILL, code
            if not committed:  # killed before the commit point: the old set, untouched
                assert digests(folder) == sets["old"]
            load_policy(folder / "p.pt")  # a reader completes what was committed
            after = digests(folder)
            assert after == (sets["new"] if committed else sets["old"]), k
            seen.append("new" if committed else "old")
        else:
            pytest.fail("the writer never finished")
    finally:
        driver.stdin.close()
        assert driver.wait(timeout=60) == 0
    assert seen == ["old", "new", "new", "new"]  # the commit, then three moves
