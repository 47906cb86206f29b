#!/usr/bin/env bash
# Set up artuga on a fresh Debian machine with Python 3.11:
#   scripts/setup.sh         runtime install into .venv: every command works (ONNX export included)
#   scripts/setup.sh --dev   plus test tools and reference libraries (pytest, pycocotools, ...)
# ARTUGA_VENV=DIR puts the environment elsewhere (.ci/run checks a runtime-only install that way).
# Installs the Debian package libusb-1.0-0 that open3d needs at import time (as root,
# or through sudo when available; otherwise it says what to run).
set -euo pipefail
cd "$(dirname "$0")/.."
extra=""
case "${1:-}" in
  "") ;;
  --dev) extra="[dev]" ;;
  *) echo "usage: scripts/setup.sh [--dev]" >&2; exit 2 ;;
esac
VENV="${ARTUGA_VENV:-.venv}"
PY="${PYTHON:-python3.11}"
command -v "$PY" >/dev/null 2>&1 || PY=python3

if ! /sbin/ldconfig -p 2>/dev/null | grep -q 'libusb-1.0.so.0'; then
  if [ "$(id -u)" = "0" ]; then
    (apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq libusb-1.0-0 libgomp1) >/dev/null
  elif command -v sudo >/dev/null 2>&1; then
    sudo apt-get update -qq && sudo DEBIAN_FRONTEND=noninteractive apt-get install -y -qq libusb-1.0-0 libgomp1
  else
    echo "setup: open3d needs libusb-1.0-0: run 'apt-get install libusb-1.0-0' as root" >&2
    exit 1
  fi
fi

[ -x "$VENV/bin/python" ] || "$PY" -m venv "$VENV"

# Bytecode. With PYTHONDONTWRITEBYTECODE set, Python never caches what it compiles, so every start
# would compile torch's sources again: then everything installed is compiled now (about a minute of
# CPU on 2 cores, most of it for modules artuga never imports). Otherwise Python caches each module
# the first time it is imported, and the import check at the end does that for the modules every
# command imports (about a third of the time).
if [ -n "${PYTHONDONTWRITEBYTECODE:-}" ]; then uv_compile=--compile-bytecode pip_compile=--compile
else uv_compile="" pip_compile=--no-compile; fi

# uv installs what pip would (same requirements, same indexes, pip's configuration passed on), in a
# fraction of pip's time; pip is the fallback when uv cannot be had or fails. ARTUGA_PIP=1 forces pip.
uv_install() {
  [ -z "${ARTUGA_PIP:-}" ] || return 1
  [ -x "$VENV/bin/uv" ] || "$VENV/bin/python" -m pip install -q uv >/dev/null 2>&1 || return 1
  local listed
  listed="$("$VENV/bin/python" scripts/pip_config_for_uv.py)" || return 1  # (this script cd'd to the root)
  local -a args
  mapfile -t args <<< "$listed"
  local cert
  cert="$("$VENV/bin/python" -m pip config get global.cert 2>/dev/null || true)"
  SSL_CERT_FILE="${cert:-${SSL_CERT_FILE:-}}" "$VENV/bin/uv" pip install -q ${uv_compile} \
    --python "$VENV/bin/python" "${args[@]}" "$@"
}
pip_install() {
  "$VENV/bin/python" -m pip install -q --upgrade pip 2>&1 | grep -v 'is ignored' || true
  # CPU build of torch first: a bare 'torch' requirement would pull a multi-GB CUDA build.
  "$VENV/bin/python" -m pip install -q $pip_compile torch==2.13.0 2>&1 | grep -v 'is ignored' || true
  "$VENV/bin/python" -m pip install -q $pip_compile -e ".${extra}" --config-settings editable_mode=strict 2>&1 \
    | grep -v -e 'is ignored' -e '^ *$' -e '\*\*\*\*' -e '!!' -e 'editable' -e 'Please be careful' -e 'to import/use' \
      -e 'with strategy' -e 'Distutils' -e 'SetuptoolsDeprecationWarning' || true
}
if ! uv_install torch==2.13.0 -e ".${extra}" --config-setting editable_mode=strict; then
  [ -n "${ARTUGA_PIP:-}" ] || echo "setup: uv could not install; installing with pip (slower)" >&2
  pip_install
fi
# fail here, not in the first command, when something the commands import is missing (and cache
# the bytecode of what they import)
"$VENV/bin/python" -c "import artuga, torch, open3d, cv2, onnx, onnxruntime, pandas, matplotlib.figure; import artuga.app
print('artuga', artuga.__version__, 'ready in $VENV', file=__import__('sys').stderr)"
