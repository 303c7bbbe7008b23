#!/usr/bin/env bash
# Writes THIRD-PARTY-NOTICES.md: the licences of every crate the `hdrtm` binary and the Python
# wheel link (cargo about, configured by about.toml, rendered by about.hbs), then the bundled
# DejaVu Sans font's licence (crates/cli/assets). With --check, writes nothing and fails when
# the committed file is not what it would write (scripts/test.sh runs that).
set -euo pipefail
cd "$(dirname "${BASH_SOURCE[0]}")/.."

out=THIRD-PARTY-NOTICES.md
tmp="$(mktemp "${TMPDIR:-/tmp}/notices.XXXXXX")"
trap 'rm -f "$tmp" "$tmp.crates"' EXIT

cargo about generate --offline --locked --workspace --fail about.hbs -o "$tmp.crates" 2>"$tmp" ||
    { cat "$tmp" >&2; exit 1; }
{
    cat "$tmp.crates"
    printf '## Fonts\n\n'
    printf '### DejaVu Sans\n\n'
    printf 'Bundled in hdrtm-cli (crates/cli/assets/DejaVuSans.ttf) for the labels of `hdrtm compare` and `hdrtm sequence --plot`.\n\n'
    printf '```text\n'
    cat crates/cli/assets/DejaVuSans-LICENSE.txt
    printf '```\n'
} >"$tmp"

if [[ ${1:-} == --check ]]; then
    if ! cmp -s "$tmp" "$out"; then
        diff -u "$out" "$tmp" | head -n 40 >&2 || true
        echo "$out is not current: run bash scripts/notices.sh and commit it" >&2
        exit 1
    fi
    echo "$out is current"
else
    cp "$tmp" "$out"
    echo "wrote $out"
fi
