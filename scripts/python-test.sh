#!/usr/bin/env bash
# Builds the Python package `hdrtm` (crates/python) into .venv and runs its checks: ruff
# (lint and format), mypy's stubtest of the extension stub, and pytest, including the
# comparison with the CLI binary (built here, or $HDRTM_BIN). Run from anywhere; exits
# non-zero on the first failure. Environment:
#   CARGO_TARGET_DIR  cargo's target dir (default: target), reused between runs
#   HDRTM_BIN         the hdrtm binary to compare with (default: built here, debug)
#   HDRTM_CORPUS      the HDR corpus (default: ../shared/hdr); with CI set, missing = failure
#   PYTHON            the interpreter that creates .venv (default: python3)
set -euo pipefail

root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$root"
pkg=crates/python
export CARGO_TARGET_DIR="${CARGO_TARGET_DIR:-$root/target}"
case "$CARGO_TARGET_DIR" in /*) ;; *) CARGO_TARGET_DIR="$root/$CARGO_TARGET_DIR" ;; esac

step() { printf '\n== %s\n' "$*"; }

if [[ ! -x .venv/bin/python ]]; then
    step "creating .venv"
    "${PYTHON:-python3}" -m venv .venv
fi
export VIRTUAL_ENV="$root/.venv"
export PATH="$VIRTUAL_ENV/bin:$PATH"

step "installing build and test dependencies"
python -m pip install --quiet --disable-pip-version-check -r "$pkg/requirements-dev.txt"

step "building the extension (maturin develop --release)"
(cd "$pkg" && maturin develop --release --quiet)

if [[ -z "${HDRTM_BIN:-}" ]]; then
    step "building the CLI for the comparison tests"
    cargo build --quiet -p hdrtm-cli
    export HDRTM_BIN="$CARGO_TARGET_DIR/debug/hdrtm"
fi

step "ruff check / ruff format --check"
ruff check --config "$pkg/pyproject.toml" "$pkg/python" "$pkg/tests" bench/python_compare.py bench/matrix.py bench/stages.py bench/tmqi_peers.py bench/video/score.py docs/make_gainmap_figure.py
ruff format --check --config "$pkg/pyproject.toml" "$pkg/python" "$pkg/tests" bench/python_compare.py bench/matrix.py bench/stages.py bench/tmqi_peers.py bench/video/score.py docs/make_gainmap_figure.py

step "stubtest"
python -m mypy.stubtest hdrtm

step "pytest"
python -m pytest "$pkg/tests" -q -p no:cacheprovider
