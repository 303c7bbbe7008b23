#!/usr/bin/env bash
# Runs one fuzz target for a set time:  fuzz/run.sh TARGET SECONDS [libFuzzer args...]
# Targets: rgbe pfm exr ldr params_json cli_patterns pipeline.
# Needs cargo-fuzz (`cargo install cargo-fuzz`) and a nightly toolchain (`+nightly`); with only
# a stable one, RUSTC_BOOTSTRAP=1 stands in for nightly (set HDRTM_FUZZ_TOOLCHAIN=stable).
# The seed corpus is the regression folder of the target (and small files of the shared HDR
# corpus for the decoders); crashes land in fuzz/artifacts/TARGET/.
set -euo pipefail
here="$(cd "$(dirname "$0")" && pwd)"
target="${1:?usage: fuzz/run.sh TARGET SECONDS [libFuzzer args...]}"
seconds="${2:-60}"
shift 2 || true
toolchain="${HDRTM_FUZZ_TOOLCHAIN:-nightly}"
if [ "$toolchain" = stable ]; then export RUSTC_BOOTSTRAP=1; fi
export CARGO_TARGET_DIR="${CARGO_TARGET_DIR:-$here/target}"
corpus="$here/corpus/$target"
mkdir -p "$corpus"
regress="$here/../crates/io/tests/regressions"
shared="${HDRTM_CORPUS:-$here/../../shared/hdr}"
seed() { [ -d "$1" ] && find "$1" -maxdepth 2 -type f -size -200k -name "$2" -exec cp -n {} "$corpus/" \; || true; }
case "$target" in
  rgbe) seed "$regress/rgbe" '*'; seed "$shared/radiance" '*.hdr'; seed "$shared/radiance_lbnl" '*.hdr' ;;
  pfm) seed "$regress/pfm" '*'; printf 'PF\n2 1\n-1.0\n%024d' 0 > "$corpus/seed-min.pfm" ;;
  exr) seed "$regress/exr" '*'; seed "$shared" '*.exr' ;;
  ldr) seed "$here/../crates/cli/tests/regressions/ldr" '*'; seed "$here/../crates/cli/tests/golden" '*.png' ;;
  pipeline) for f in "$regress"/*/*; do [ -f "$f" ] && cp -n "$f" "$corpus/" ; done ;;
  params_json) printf '{"white_display": 0.9}' > "$corpus/seed-bare.json"
    printf '{"params": {"saturation": 1.2}, "estimate": {"width": 1}}' > "$corpus/seed-est.json" ;;
  cli_patterns) printf 'out/{stem}-%%04d.png\na/b0001.exr\nc.hdr' > "$corpus/seed" ;;
esac
cd "$here"
exec cargo "+$toolchain" fuzz run "$target" -O -- \
  -max_total_time="$seconds" -timeout=10 -rss_limit_mb=2048 "$@"
