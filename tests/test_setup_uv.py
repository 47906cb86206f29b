"""scripts/pip_config_for_uv.py: pip's index configuration passed on to uv by scripts/setup.sh."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

SCRIPTS = Path(__file__).resolve().parents[1] / "scripts"
sys.path.insert(0, str(SCRIPTS))
from pip_config_for_uv import uv_args  # noqa: E402


def test_indexes_links_and_constraints_become_uv_arguments():
    listed = "\n".join([
        "global.cert='/etc/ssl/certs/ca-certificates.crt'",
        "global.constraint='/etc/xdg/pip/constraints.txt'",
        "global.extra-index-url='file:///opt/pypi/simple file:///opt/pypi-more/simple'",
        "global.find-links='/opt/wheels'",
        ":env:.find-links='/opt/wheels'",  # the same entry from PIP_FIND_LINKS: once
        "global.index-url='https://a.example/simple'",
        ":env:.index-url='https://b.example/simple'",  # one default index: the last one
        "install.timeout='60'",
        "not a setting",
    ])
    assert uv_args(listed) == [
        "--index-strategy", "unsafe-best-match", "--index-url", "https://b.example/simple",
        "--constraint", "/etc/xdg/pip/constraints.txt",
        "--extra-index-url", "file:///opt/pypi/simple", "--extra-index-url", "file:///opt/pypi-more/simple",
        "--find-links", "/opt/wheels"]


def test_without_configuration_uv_keeps_its_defaults_but_pips_index_strategy():
    assert uv_args("") == ["--index-strategy", "unsafe-best-match"]


def test_the_script_prints_one_argument_per_line():
    done = subprocess.run([sys.executable, str(SCRIPTS / "pip_config_for_uv.py")], capture_output=True, text=True)
    assert done.returncode == 0, done.stderr
    assert done.stdout.splitlines()[:2] == ["--index-strategy", "unsafe-best-match"]
