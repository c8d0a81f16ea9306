#!/usr/bin/env bash
# Set up (scripts/setup.sh) and reproduce the paper end to end: FMUs, designs, the paper's sweep, report.
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh
exec .venv/bin/eyecosim reproduce --out "${1:-results}"
