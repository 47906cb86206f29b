#!/usr/bin/env bash
# The whole check, as CI runs it (after `scripts/setup.sh --dev`): lint, the docs site, the unit tier,
# then the slow end-to-end tier. Each pytest run lists its 15 slowest tests.
#   scripts/test.sh           everything
#   .venv/bin/python -m pytest  the unit tier alone (day-to-day work; `-m slow` for the slow tier)
set -euo pipefail
cd "$(dirname "$0")/.."
# Bytecode caches on: the suite and the pipeline start hundreds of interpreters, and with
# PYTHONDONTWRITEBYTECODE set each one would compile artuga's and the tests' sources again
# (__pycache__ is ignored by git).
unset PYTHONDONTWRITEBYTECODE
if [ -z "${ARTUGA_TEST_DATA:-}" ] && [ -d ../shared/data ]; then
  export ARTUGA_TEST_DATA="$(cd ../shared/data && pwd)"
fi
site="$(mktemp -d)"
trap 'rm -rf "$site"' EXIT
phase() { echo "ci: time $1 $((SECONDS - $2)) s" >&2; }  # benchmarks/bench_suite.py reads these

start=$SECONDS; echo "test: ruff check" >&2
.venv/bin/ruff check .
phase ruff "$start"
start=$SECONDS; echo "test: mkdocs build --strict" >&2
.venv/bin/mkdocs build --strict --site-dir "$site"
phase docs "$start"
start=$SECONDS; echo "test: unit tier (pytest)" >&2
.venv/bin/python -m pytest -q --durations=15
phase unit "$start"
# One worker more than the cores: the end-to-end tests also wait (for a killed process to be gone, a
# cluster to start, a signal to land), and the extra worker fills those waits (623 s against 669 s
# with one per core on 2 cores, measured).
slow_workers=$(( $(.venv/bin/python -c "import os; print(len(os.sched_getaffinity(0)))") + 1 ))
start=$SECONDS; echo "test: slow tier (pytest -m slow -n $slow_workers)" >&2
.venv/bin/python -m pytest -q -m slow -n "$slow_workers" --durations=15
phase slow "$start"
