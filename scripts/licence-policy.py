#!/usr/bin/env python3
"""The licence policy of deny.toml, checked without cargo-deny.

`cargo deny check licenses` is the real check (scripts/test.sh runs it when cargo-deny is
installed, and the GitHub workflow always). cargo-deny builds only from source, in 20 minutes
or more on two cores, so a fresh machine without it runs this instead: every package of
`cargo metadata` that is not the workspace's own must have an SPDX licence expression with
at least one alternative (`OR`, or the legacy `/`) whose every part (`AND`) is in deny.toml's
`[licenses] allow` list. A package with only a `license-file`, or with a licence outside the
list, fails with its name. Exit 0 when every package passes.
"""

from __future__ import annotations

import json
import re
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent


def allowed(expr: str, allow: set[str]) -> bool:
    """Whether the SPDX expression `expr` can be satisfied with licences of `allow`."""

    # Parenthesised groups are flattened: hdrtm's dependencies use at most one level, as in
    # "(MIT OR Apache-2.0) AND Unicode-3.0"; evaluate that level first.
    def evaluate(e: str) -> bool:
        while "(" in e:
            e = re.sub(
                r"\(([^()]*)\)",
                lambda m: "__TRUE__" if evaluate(m.group(1)) else "__FALSE__",
                e,
            )
        for alternative in re.split(r"\s+OR\s+|/", e):
            parts = [p.strip() for p in re.split(r"\s+AND\s+", alternative)]
            if all(p == "__TRUE__" or (p != "__FALSE__" and p in allow) for p in parts):
                return True
        return False

    return evaluate(expr.strip())


def main() -> int:
    # The `allow = [...]` list of deny.toml's [licenses] table (read with a pattern, not
    # tomllib, which Python < 3.11 lacks).
    toml = (ROOT / "deny.toml").read_text()
    table = toml.split("[licenses]", 1)[1].split("\n[", 1)[0]
    listed = re.search(r"allow\s*=\s*\[(.*?)\]", table, re.S)
    if not listed:
        print("licence policy: deny.toml has no [licenses] allow list", file=sys.stderr)
        return 1
    allow = set(re.findall(r'"([^"]+)"', listed.group(1)))
    meta = json.loads(
        subprocess.run(
            ["cargo", "metadata", "--format-version", "1", "--locked", "--offline"],
            cwd=ROOT,
            check=True,
            capture_output=True,
            text=True,
        ).stdout
    )
    own = set(meta["workspace_members"])
    bad = []
    checked = 0
    for pkg in meta["packages"]:
        if pkg["id"] in own:
            continue
        checked += 1
        lic = pkg.get("license")
        if not lic:
            bad.append(f"{pkg['name']} {pkg['version']}: no SPDX licence (license-file only)")
        elif not allowed(lic, allow):
            bad.append(f"{pkg['name']} {pkg['version']}: {lic!r} is not allowed by deny.toml")
    for b in bad:
        print(f"licence policy: {b}", file=sys.stderr)
    if bad:
        return 1
    print(f"licence policy: {checked} packages, every one under licences deny.toml allows")
    return 0


if __name__ == "__main__":
    sys.exit(main())
