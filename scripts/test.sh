#!/usr/bin/env bash
# README command 2: set up .venv with the dev tools, then run ruff, mypy and the test suite.
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh dev
. .venv/bin/activate
echo "== ruff"
ruff check paad_data cli tests benchmarks scripts examples
echo "== mypy (strict, paad_data and cli)"
mypy
mypy cli
echo "== pytest"
set +e
python -m pytest -q -p no:cacheprovider "$@"
rc=$?
set -e
# pytest exits 5 when it collected nothing: that is a failure of the suite, not a pass.
if [ "$rc" -eq 5 ]; then echo "test.sh: no tests were collected" >&2; exit 1; fi
exit "$rc"
