#!/usr/bin/env bash
# Set up a fresh machine for eyecosim: Debian packages (as root), a virtual environment in .venv with the
# package and its test and interoperability extras. Safe to run again.
set -euo pipefail
cd "$(dirname "$0")/.."
if [ "$(id -u)" = 0 ] && command -v apt-get >/dev/null; then
  # libtbb12: the ecos simulator (ecospy) links it; it is our Python-free FMI host in the tests.
  # build-essential: eyecosim build compiles the native FMUs (without a C compiler: the python flavour only).
  # gcc-mingw-w64-x86-64, gcc-aarch64-linux-gnu + libc6-dev-arm64-cross: the native FMUs' win64 and
  # aarch64-linux binaries (eyecosim build names a platform it skips); wine and qemu-user: the tests run
  # those binaries (tests/test_platforms.py).
  # locales: tests/test_reference_semantics.py generates de_DE.UTF-8 (a comma-decimal locale) with localedef.
  packages=(libtbb12 build-essential gcc-mingw-w64-x86-64 gcc-aarch64-linux-gnu libc6-dev-arm64-cross wine
            qemu-user locales)
  missing=()
  for package in "${packages[@]}"; do
    dpkg -s "$package" >/dev/null 2>&1 || missing+=("$package")
  done
  if [ ${#missing[@]} -gt 0 ]; then
    apt-get update -qq
    DEBIAN_FRONTEND=noninteractive apt-get install -y -qq "${missing[@]}" >/dev/null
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
