#!/usr/bin/env bash
# PyTorch side of the nmf-model benchmarks: makes a venv with torch (CPU use only; a few
# GB from PyPI) unless VENV points at one, then runs bench.py. Not part of CI.
set -euo pipefail
here="$(cd "$(dirname "$0")" && pwd)"
venv="${VENV:-$here/.venv}"
if [ ! -x "$venv/bin/python" ]; then
  python3 -m venv "$venv"
  "$venv/bin/pip" install -q torch
fi
exec "$venv/bin/python" "$here/bench.py"
