#!/usr/bin/env python3
"""Fails when a dependency declares a rust-version above the workspace's own.

Walks `cargo metadata` from every workspace member along normal and build dependencies (what a
user's build compiles, for any target platform; dev-dependencies are left out) and compares
each package's `rust-version` with the root Cargo.toml's `[workspace.package] rust-version`.
Prints the largest found and exits 1 when it exceeds ours.
"""

from __future__ import annotations

import json
import subprocess
import sys


def version(v: str) -> tuple[int, ...]:
    return tuple(int(x) for x in v.split("."))


def main() -> int:
    meta = json.loads(
        subprocess.run(
            ["cargo", "metadata", "--format-version", "1", "--locked"],
            check=True,
            capture_output=True,
            text=True,
        ).stdout
    )
    packages = {p["id"]: p for p in meta["packages"]}
    nodes = {n["id"]: n for n in meta["resolve"]["nodes"]}
    members = set(meta["workspace_members"])
    ours = {packages[m].get("rust_version") for m in members}
    if len(ours) != 1 or None in ours:
        print(f"msrv-check: workspace members declare rust-version {ours}; want one value")
        return 1
    (declared,) = ours

    seen: set[str] = set()
    stack = list(members)
    while stack:
        pid = stack.pop()
        if pid in seen:
            continue
        seen.add(pid)
        for dep in nodes[pid]["deps"]:
            if any(k["kind"] in (None, "build") for k in dep["dep_kinds"]):
                stack.append(dep["pkg"])

    needs = sorted(
        (
            (version(p["rust_version"]), p["name"], p["version"], p["rust_version"])
            for pid in seen - members
            if (p := packages[pid]).get("rust_version")
        ),
        reverse=True,
    )
    over = [n for n in needs if n[0] > version(declared)]
    top = needs[0] if needs else None
    if top:
        print(
            f"msrv-check: rust-version {declared}; the largest of {len(seen - members)} "
            f"dependencies: {top[1]} {top[2]} needs {top[3]}"
        )
    for _, name, ver, rv in over:
        print(f"msrv-check: {name} {ver} needs Rust {rv}, above our rust-version {declared}")
    return 1 if over else 0


if __name__ == "__main__":
    sys.exit(main())
