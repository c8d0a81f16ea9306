#!/usr/bin/env bash
# Set up a fresh machine for eyecosim: Debian packages (as root), a virtual environment in .venv with the
# package and its test and interoperability extras. Safe to run again.
set -euo pipefail
cd "$(dirname "$0")/.."
if [ "$(id -u)" = 0 ] && command -v apt-get >/dev/null; then
  # libtbb12: the ecos simulator (ecospy) links it; it is our Python-free FMI host in the tests.
  if ! dpkg -s libtbb12 >/dev/null 2>&1; then
    apt-get update -qq
    DEBIAN_FRONTEND=noninteractive apt-get install -y -qq libtbb12 >/dev/null
  fi
  # locales: tests/test_reference_semantics.py generates de_DE.UTF-8 (a comma-decimal locale) with localedef
  if [ ! -f /usr/share/i18n/locales/de_DE ]; then
    apt-get update -qq
    DEBIAN_FRONTEND=noninteractive apt-get install -y -qq locales >/dev/null
  fi
  # a C compiler: eyecosim build compiles the native FMUs (without one it builds the python flavour only)
  if ! command -v cc >/dev/null; then
    apt-get update -qq
    DEBIAN_FRONTEND=noninteractive apt-get install -y -qq build-essential >/dev/null
  fi
fi
PY=${PYTHON:-python3}
if [ ! -x .venv/bin/python ]; then
  "$PY" -m venv .venv
fi
# constraints.txt pins the exact version of every package installed here (the ones the tests were run
# with); refresh it with scripts/refresh-constraints.sh after changing a dependency in pyproject.toml.
.venv/bin/python -m pip install -q -c constraints.txt --upgrade pip >/dev/null
.venv/bin/python -m pip install -q -c constraints.txt -e ".[test,interop]"
