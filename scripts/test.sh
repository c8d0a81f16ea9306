#!/usr/bin/env bash
# Set up (scripts/setup.sh), build the FMUs the tests run (fmus/, designing the paper preset first if
# designs/paper/ is missing), and run the whole test suite.
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh
.venv/bin/eyecosim build
# Lint (issue 19 item 6, configured in pyproject.toml): mypy on orchestrator/cosim and fmibuild, ruff
# (pyflakes, import order, bugbear) over the whole tree.
.venv/bin/python -m mypy
.venv/bin/ruff check .
# Two worker processes (the machine has 2 cores), one test file per worker at a time (module fixtures
# such as a design run are then built once).
exec .venv/bin/python -m pytest -n auto --dist loadfile "$@"
