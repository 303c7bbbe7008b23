#!/usr/bin/env bash
# The wheel as a user without a Rust toolchain gets it: builds the abi3 wheel and the sdist
# (maturin, reusing the release build of scripts/python-test.sh), installs the wheel alone into
# a fresh venv, and with cargo, rustc and every C compiler off PATH runs the README's Python
# example and the wheel's `hdrtm` command on the bundled sample, whose bytes must equal the
# Rust binary's. Environment:
#   CARGO_TARGET_DIR  cargo's target dir (default: target)
#   HDRTM_BIN         the Rust binary to compare with (default: built here, debug)
#   HDRTM_WHEEL       a wheel already built to test instead of building one
set -euo pipefail

root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$root"
export CARGO_TARGET_DIR="${CARGO_TARGET_DIR:-$root/target}"
case "$CARGO_TARGET_DIR" in /*) ;; *) CARGO_TARGET_DIR="$root/$CARGO_TARGET_DIR" ;; esac
work="$CARGO_TARGET_DIR/wheel-test"
fail() { echo "wheel-test: FAILED: $*" >&2; exit 1; }
step() { printf '\n== %s\n' "$*"; }

[[ -x .venv/bin/maturin ]] || fail "no .venv/bin/maturin: run scripts/python-test.sh first"
rm -rf "$work" && mkdir -p "$work/dist"

step "maturin build --release (abi3 wheel) and maturin sdist"
if [[ -n ${HDRTM_WHEEL:-} ]]; then
    cp "$HDRTM_WHEEL" "$work/dist/"
else
    (cd crates/python && "$root/.venv/bin/maturin" build --release --quiet --out "$work/dist") \
        >"$work/build.log" 2>&1 || { cat "$work/build.log" >&2; fail "maturin build"; }
fi
(cd crates/python && "$root/.venv/bin/maturin" sdist --out "$work/dist") >>"$work/build.log" 2>&1 ||
    { cat "$work/build.log" >&2; fail "maturin sdist"; }
wheels=("$work"/dist/hdrtm-*.whl)
[[ ${#wheels[@]} == 1 && -f ${wheels[0]} ]] || fail "expected one wheel, got ${wheels[*]}"
wheel="${wheels[0]}"
echo "wheel: ${wheel##*/}"
case "${wheel##*/}" in
    hdrtm-*-cp39-abi3-manylinux_*_x86_64*.whl | hdrtm-*-cp39-abi3-manylinux_*_aarch64*.whl) ;;
    hdrtm-*-cp39-abi3-macosx_* | hdrtm-*-cp39-abi3-win_*) ;;
    *) fail "not an abi3 (cp39) wheel with a manylinux tag: ${wheel##*/}" ;;
esac
sdists=("$work"/dist/hdrtm-*.tar.gz)
[[ -f ${sdists[0]} ]] || fail "no sdist"
# The sdist builds on its own: every crate of the extension, the CLI's font and build script.
listing="$(tar tzf "${sdists[0]}")"
for f in pyproject.toml Cargo.lock crates/python/Cargo.toml crates/cli/build.rs \
    crates/cli/src/lib.rs crates/core/Cargo.toml crates/io/Cargo.toml crates/pipeline/Cargo.toml \
    crates/cli/assets/DejaVuSans.ttf python/hdrtm/_cli.py; do
    grep -q "^hdrtm-[^/]*/$f\$" <<<"$listing" || fail "sdist lacks $f"
done

step "a fresh venv with only the wheel (and numpy), no Rust or C toolchain on PATH"
python3 -m venv "$work/venv"
"$work/venv/bin/python" -m pip install --quiet --disable-pip-version-check "$wheel"
# PATH without cargo, rustc, rustup or a C compiler: every other command of PATH, linked into
# one folder.
nobuild="$work/path"
mkdir -p "$nobuild"
IFS=: read -ra dirs <<<"$PATH"
for d in "${dirs[@]}"; do
    [[ -d $d ]] || continue
    for exe in "$d"/*; do
        name="${exe##*/}"
        case "$name" in
            cargo* | rustc | rustdoc | rustup | cc | c++ | c89 | c99 | gcc* | g++* | clang* | \
                *-gcc* | *-g++* | ld | ld.* | *-ld | *-ld.*) continue ;;
        esac
        [[ -x $exe && ! -d $exe && ! -e $nobuild/$name ]] && ln -s "$exe" "$nobuild/$name"
    done
done
clean_env=(env -i HOME="$work" PATH="$work/venv/bin:$nobuild" LC_ALL=C.UTF-8)
for tool in cargo rustc cc gcc; do
    if "${clean_env[@]}" bash -c "command -v $tool" >/dev/null; then fail "$tool still on PATH"; fi
done
run() { (cd "$work/run" && "${clean_env[@]}" "$@"); }
mkdir -p "$work/run"

step "the README's Python example in the fresh venv"
python3 - "$root/README.md" "$root" >"$work/run/readme_example.py" <<'PY'
import re, sys
text = open(sys.argv[1], encoding="utf-8").read()
block = re.findall(r"```python\n(.*?)```", text, flags=re.S)[0]
print(block.replace('"data/', '"' + sys.argv[2] + '/data/'))
PY
run python readme_example.py >/dev/null || fail "the README's Python example"
[[ -s $work/run/sample-python.png && -s $work/run/sample-c50.png ]] ||
    fail "the README example wrote no PNGs"
run python -c "import hdrtm, sys; assert hdrtm.__file__.startswith(sys.prefix), hdrtm.__file__" ||
    fail "import hdrtm did not load the venv's copy"

step "the wheel's hdrtm command against the Rust binary"
if [[ -z "${HDRTM_BIN:-}" ]]; then
    cargo build --quiet --locked -p hdrtm-cli
    HDRTM_BIN="$CARGO_TARGET_DIR/debug/hdrtm"
fi
case "$HDRTM_BIN" in /*) ;; *) HDRTM_BIN="$root/$HDRTM_BIN" ;; esac
[[ -x $work/venv/bin/hdrtm ]] || fail "the wheel installs no hdrtm command"
sample="$root/data/sample.exr"
compare() { # name, then the arguments after the input; -o NAME is added
    local name="$1"
    shift
    run hdrtm "$sample" -o "wheel-$name" "$@" || fail "wheel: hdrtm $* exited $?"
    (cd "$work/run" && "$HDRTM_BIN" "$sample" -o "rust-$name" "$@") || fail "rust: hdrtm $*"
    cmp "$work/run/wheel-$name" "$work/run/rust-$name" || fail "$name: the bytes differ"
    echo "same bytes: $name ($(wc -c <"$work/run/wheel-$name") bytes)"
}
compare default.png
compare c50.png --cmax 50 --saturation 0.8
compare linear.exr
compare reinhard.jpg --operator reinhard2002 --quality 90
run hdrtm "$sample" --json >"$work/run/wheel.json" || fail "wheel: --json"
"$HDRTM_BIN" "$sample" --json >"$work/run/rust.json"
# The same report but for the time taken.
python3 - "$work/run/wheel.json" "$work/run/rust.json" <<'PY' || fail "--json differs"
import json, sys
a, b = (json.load(open(p)) for p in sys.argv[1:])
for r in (a, b):
    r.pop("seconds")
assert a == b, (a, b)
PY
# Same usage errors and exit statuses.
set +e
run hdrtm "$sample" 2>"$work/run/wheel.err"
w=$?
"$HDRTM_BIN" "$sample" 2>"$work/run/rust.err"
r=$?
set -e
[[ $w == 2 && $r == 2 ]] || fail "no -o: exit $w (wheel), $r (rust), expected 2"
cmp "$work/run/wheel.err" "$work/run/rust.err" || fail "usage error messages differ"
run hdrtm --version | grep -q "^hdrtm $(sed -n 's/^version = "\(.*\)"/\1/p' Cargo.toml | head -1)" ||
    fail "hdrtm --version"
run bash -c 'source <(hdrtm completions bash) && complete -p hdrtm' | grep -q -- '-F _hdrtm hdrtm' ||
    fail "bash does not load the wheel's completion"
echo "wheel test passed: ${wheel##*/} ($(du -k "$wheel" | cut -f1) KiB)"
