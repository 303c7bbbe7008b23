#!/usr/bin/env bash
# The whole test suite: formatting, lints, every Rust test, the Python package's tests.
# Tests that need the shared corpus at ../shared/hdr (or $HDRTM_CORPUS) skip without it, and
# the last line says how many did and why; with CI set, they fail instead.
set -euo pipefail
cd "$(dirname "$0")/.."
export CARGO_TERM_COLOR="${CARGO_TERM_COLOR:-never}"

step() { printf '\n== %s\n' "$*"; }

# Every test that skips appends "test<TAB>reason" here (the Rust tests' common::skipped, the
# Python tests' conftest); the last line of the output counts them per reason.
mkdir -p target
export HDRTM_SKIP_LOG="$PWD/target/skipped-tests.tsv"
: >"$HDRTM_SKIP_LOG"
skip_summary() {
  if [ -s "$HDRTM_SKIP_LOG" ]; then
    sort -u "$HDRTM_SKIP_LOG" | awk -F '\t' '{ n[$2]++ } END { for (r in n) printf "%d tests skipped: %s\n", n[r], r }' | sort -rn
  else
    echo "0 tests skipped"
  fi
}
trap skip_summary EXIT

# Reference implementations the cross-check tests compare against (Debian pfstools/pfstmo),
# and the test suite's Python environment (numpy, colour-hdri, ... for the Rust tests too).
if ! command -v pfstmo_drago03 >/dev/null 2>&1 || ! command -v pfsin >/dev/null 2>&1; then
  step "installing pfstools and pfstmo"
  if [ "$(id -u)" = 0 ]; then
    apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq --no-install-recommends pfstools pfstmo >/dev/null
  else
    echo "not root: install pfstools and pfstmo (Debian) for the operator cross-checks" >&2
  fi
fi
# ffmpeg (and ffprobe) for the video tests (crates/cli/tests/video.rs).
if ! command -v ffmpeg >/dev/null 2>&1 || ! command -v ffprobe >/dev/null 2>&1; then
  step "installing ffmpeg"
  if [ "$(id -u)" = 0 ]; then
    apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq --no-install-recommends ffmpeg >/dev/null
  else
    echo "not root: install ffmpeg (Debian) for the video tests" >&2
  fi
fi
# man (or groff) renders the manual pages in crates/cli/tests/install.rs.
if ! command -v man >/dev/null 2>&1 && ! command -v groff >/dev/null 2>&1; then
  step "installing man-db"
  if [ "$(id -u)" = 0 ]; then
    apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq --no-install-recommends man-db >/dev/null
  else
    echo "not root: install man-db (Debian) for the manual page tests" >&2
  fi
fi
if [ ! -x .venv/bin/python ]; then
  step "creating .venv"
  "${PYTHON:-python3}" -m venv .venv
fi
step "installing the Python test dependencies"
.venv/bin/python -m pip install --quiet --disable-pip-version-check -r crates/python/requirements-dev.txt
export HDRTM_PYTHON="$PWD/.venv/bin/python"

step "cargo fmt --check"
cargo fmt --all -- --check

step "rust-version: no dependency needs a newer Rust (clippy checks std APIs against it)"
.venv/bin/python scripts/msrv-check.py

step "cargo clippy -D warnings"
cargo clippy --workspace --all-targets --locked -- -D warnings

step "cargo test (core, io, pipeline, cli; doc examples included)"
cargo test --locked -p hdrtm-core -p hdrtm-io -p hdrtm-pipeline -p hdrtm-cli

step "cargo doc --no-deps, warnings denied (broken intra-doc links)"
RUSTDOCFLAGS="-D warnings" cargo doc --no-deps --locked --quiet \
  -p hdrtm-core -p hdrtm-io -p hdrtm-pipeline -p hdrtm-cli

# cargo publish --dry-run also builds each packaged crate from scratch (minutes here); the
# packaging alone checks the metadata, the files and the versions of the internal dependencies,
# and the CI workflow (.github/workflows/ci.yml) runs the full dry run.
step "cargo package: the four crates are publishable"
cargo package --locked --no-verify --allow-dirty --quiet \
  -p hdrtm-core -p hdrtm-io -p hdrtm-pipeline -p hdrtm-cli

# The release tools. actionlint is installed when missing (the Go module proxy; 68 s here).
# cargo-deny and cargo-about only build from source (crates.io has no lighter feature set, and
# PyPI's cargo-deny 0.14 cannot read today's cargo metadata): 22 and 32 minutes here on two
# loaded cores, which would triple a fresh machine's CI. So they are installed only with
# HDRTM_INSTALL_TOOLS=1, and without them their checks are skipped and counted on the last line.
# The GitHub CI workflow runs both with prebuilt actions.
if ! command -v actionlint >/dev/null 2>&1; then
  gobin="$(go env GOPATH 2>/dev/null)/bin"
  if [ ! -x "$gobin/actionlint" ]; then
    step "installing actionlint"
    go install github.com/rhysd/actionlint/cmd/actionlint@v1.7.12
  fi
  export PATH="$PATH:$gobin"
fi
release_tool() { # command, version, cargo install flags...
  local tool="$1" version="$2"
  shift 2
  command -v "$tool" >/dev/null 2>&1 && return 0
  if [ "${HDRTM_INSTALL_TOOLS:-}" = 1 ]; then
    step "installing $tool $version"
    cargo install --locked --quiet "$tool" --version "$version" "$@"
    return 0
  fi
  printf 'scripts/test.sh::%s\t%s not installed (HDRTM_INSTALL_TOOLS=1 installs it)\n' \
    "$tool" "$tool" >>"$HDRTM_SKIP_LOG"
  echo "note: skipping: $tool is not installed (HDRTM_INSTALL_TOOLS=1 installs it)"
  return 1
}

step "GitHub workflows: actionlint"
actionlint

step "licence policy: cargo deny check licenses bans (deny.toml)"
if command -v cargo-deny >/dev/null 2>&1 || [ "${HDRTM_INSTALL_TOOLS:-}" = 1 ]; then
  release_tool cargo-deny 0.22.2
  cargo deny --offline --locked check licenses bans
else
  # Without cargo-deny, the same allow list over cargo metadata (scripts/licence-policy.py).
  python3 scripts/licence-policy.py
fi

step "THIRD-PARTY-NOTICES.md is current (scripts/notices.sh)"
if release_tool cargo-about 0.9.3 --features cli; then
  bash scripts/notices.sh --check
fi

if [ -f scripts/python-test.sh ]; then
  step "Python package"
  bash scripts/python-test.sh
  step "the wheel without a toolchain"
  bash scripts/wheel-test.sh
fi

step "hdrtm view in a headless browser"
bash scripts/browser-test.sh

step "all tests passed"
