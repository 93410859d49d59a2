#!/usr/bin/env bash
# Create .venv (if missing) and install paad-data into it, with the dev tools when asked.
# Usage: scripts/setup.sh [dev]
# torch: the CPU wheel `torch==2.13.0` is installed only when no torch imports; a newer torch
# already present satisfies the project (pyproject asks for torch>=2.1).
set -euo pipefail
cd "$(dirname "$0")/.."
PY=${PYTHON:-$(command -v python3.11 || command -v python3)}
if [ ! -x .venv/bin/python ]; then
    "$PY" -m venv .venv
fi
VPY=.venv/bin/python
"$VPY" -m pip install -q --disable-pip-version-check --upgrade pip >/dev/null 2>&1 || true
if ! "$VPY" -c "import torch" >/dev/null 2>&1; then
    echo "setup: installing torch==2.13.0 (CPU)" >&2
    "$VPY" -m pip install -q --disable-pip-version-check torch==2.13.0 >.venv/setup-torch.log 2>&1 || true
    # (stderr hidden: torch warns that numpy, installed next, is missing)
    "$VPY" -c "import torch" 2>/dev/null || { tail -20 .venv/setup-torch.log >&2; echo "setup: torch failed to install" >&2; exit 1; }
fi
extra=""
if [ "${1:-}" = "dev" ]; then extra="[dev]"; fi
# pip's own output (setuptools' notes on editable installs among it) goes to a log that is
# shown only when the install fails: set-up prints nothing but its own lines.
log=.venv/setup.log
if ! "$VPY" -m pip install -q --disable-pip-version-check -e ".${extra}" >"$log" 2>&1; then
    grep -v "is ignored" "$log" | tail -40 >&2
    echo "setup: paad-data failed to install (full log: $log)" >&2
    exit 1
fi
"$VPY" -c "import paad_data" || { echo "setup: paad-data failed to install" >&2; exit 1; }
