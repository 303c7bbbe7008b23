#!/usr/bin/env bash
# End-to-end test of `hdrtm view` in a real headless browser: Debian's Chromium driven by
# playwright-core (crates/cli/tests/browser). Installs what is missing (chromium from Debian,
# playwright-core from npm; never a browser download), builds the CLI, runs the test.
# Artefacts (screenshot) go to target/browser-artifacts/. Exits non-zero on failure.
#
#   scripts/browser-test.sh [INPUT]     default: data/sample.exr (bundled: no corpus needed)
set -euo pipefail
root=$(cd "$(dirname "$0")/.." && pwd)
cd "$root"

sudo=""
[ "$(id -u)" -eq 0 ] || sudo="sudo"
if [ ! -x "${CHROMIUM:-/usr/bin/chromium}" ]; then
  echo "browser-test: installing chromium from Debian"
  $sudo apt-get update -q
  DEBIAN_FRONTEND=noninteractive $sudo apt-get install -y -q chromium
fi

tests=crates/cli/tests/browser
if [ ! -f "$tests/node_modules/playwright-core/package.json" ]; then
  echo "browser-test: installing playwright-core"
  (cd "$tests" && { npm ci --no-audit --no-fund || npm install --no-audit --no-fund; })
fi

target=${CARGO_TARGET_DIR:-$root/target}
cargo build -p hdrtm-cli --bin hdrtm
input=${1:-$root/data/sample.exr}
HDRTM_BIN="$target/debug/hdrtm" HDRTM_ARTIFACTS="$root/target/browser-artifacts" \
  timeout 600 node "$tests/view.test.mjs" "$input"
