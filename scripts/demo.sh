#!/usr/bin/env bash
# README command 1: set up .venv, then run the end-to-end tour on synthetic recordings.
# Usage: scripts/demo.sh [WORKDIR]   (default ./demo)
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh
exec .venv/bin/paad-data demo "${1:-demo}"
