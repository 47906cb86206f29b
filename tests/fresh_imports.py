"""What a command line imports: ``artuga`` command lines run in a new interpreter, and the modules
it then holds. The tests that keep heavy or optional libraries (torch, Ray, the Foxglove SDK, bag
readers) out of ``--help`` share it."""

from __future__ import annotations

import json
import subprocess
import sys


def imported_by(*command_lines: list[str]) -> tuple[list[int], str, set[str]]:
    """Run each ``artuga`` command line in turn, in-process in one new interpreter:
    (their exit codes, the interpreter's stdout, the names in its ``sys.modules`` afterwards)."""
    code = ("import json, sys; from artuga.app import run; codes = [run(a) for a in json.loads(sys.argv[1])]; "
            "sys.stderr.write('\\n' + json.dumps([codes, sorted(sys.modules)]))")
    done = subprocess.run([sys.executable, "-c", code, json.dumps(command_lines)], capture_output=True, text=True,
                          timeout=120)
    assert done.returncode == 0, done.stderr[-500:]
    codes, modules = json.loads(done.stderr.rstrip().splitlines()[-1])
    return codes, done.stdout, set(modules)
