#!/usr/bin/env python3
"""Where the CPU goes, stage by stage, for each container of `bench/compare --matrix`.

Runs `hdrtm FILE -o OUT.png` under `perf record` (Linux perf, sampling every thread at
4999 Hz) for every file given (default: `bench/work/photo_*` and `bench/work/synth_*.hdr`, as
`bench/compare --matrix` leaves them) and sorts the samples of hdrtm's own threads (every
thread whose name starts with "hdrtm": the main one, rayon's, the PNG writer's) into the
stages of a run by symbol and library:

- decode: the readers (RGBE scanlines, OpenEXR chunks and their codecs, PFM), libdeflate's
  inflate and its Adler-32, f16 ↔ f32;
- map: the estimate (the sampler, the log histogram) and the mapping kernel;
- encode: the PNG filter, fdeflate, CRC, Adler-32 and the writer;
- copies: memmove/memcpy/memset in libc;
- kernel: the operating system (page faults, file reads, thread wake-ups);
- other: the rest (thread pool, allocation, startup).

Prints a Markdown table: wall seconds, CPU seconds (user + system, from /usr/bin/time's
view of the same run outside perf), and each stage's share of the sampled CPU. Not a test:
numbers only, and perf must be allowed to sample (`perf_event_paranoid` ≤ 2, or root).

    bench/stages.py [FILE ...]        (HDRTM: the binary, default target/release/hdrtm)
"""

from __future__ import annotations

import os
import re
import subprocess
import sys
import tempfile
from collections import Counter
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent

# First match wins: (stage, pattern on "dso symbol").
STAGES = [
    ("kernel", re.compile(r"\[kernel|\[k\]")),
    ("copies", re.compile(r"libc[.-].*(memmove|memcpy|memset)|__mem(move|cpy|set)")),
    (
        "encode",
        re.compile(r"png::|fdeflate|crc32fast|simd_adler32|ChunkWriter|PngWriter|write_all|ldr::"),
    ),
    (
        "decode",
        re.compile(
            r"rgbe::|exr::|pfm::|piz|libdeflate|inflate|half::|f16|RowReader|zune|"
            r"hdrtm_io::(rgbe|exr|pfm)|decompress|decode_table|unpredict|adler32_|crc32_x86"
        ),
    ),
    ("map", re.compile(r"hdrtm_core::|Mapper|Sampler|estimate|map_chunks|avx2_fma|srgb")),
]


def stage_of(dso: str, sym: str) -> str:
    text = f"{dso} {sym}"
    for name, pat in STAGES:
        if pat.search(text):
            return name
    return "other"


def profile(hdrtm: str, path: Path, out: Path) -> tuple[Counter[str], int]:
    with tempfile.TemporaryDirectory() as tmp:
        data = Path(tmp) / "perf.data"
        subprocess.run(
            [
                "perf",
                "record",
                "-q",
                "-F",
                "4999",
                "-o",
                str(data),
                "--",
                hdrtm,
                str(path),
                "-o",
                str(out),
                "-q",
            ],
            check=True,
            stdout=subprocess.DEVNULL,
            stderr=subprocess.DEVNULL,
        )
        rep = subprocess.run(
            [
                "perf",
                "report",
                "-i",
                str(data),
                "--stdio",
                "--no-children",
                "-n",
                "--sort",
                "comm,dso,sym",
                "-F",
                "sample,comm,dso,sym",
            ],
            check=True,
            capture_output=True,
            text=True,
        ).stdout
    shares: Counter[str] = Counter()
    total = 0
    for line in rep.splitlines():
        if not line.strip() or line.lstrip().startswith("#"):
            continue
        parts = line.split(None, 3)
        if len(parts) < 4 or not parts[0].isdigit():
            continue
        # hdrtm's threads: the main one and rayon's (the binary's name), the PNG writer's
        # ("hdrtm-png") and the signal watcher's; not perf's own.
        if not parts[1].startswith("hdrtm"):
            continue
        n = int(parts[0])
        shares[stage_of(parts[2], parts[3])] += n
        total += n
    return shares, total


def timed(hdrtm: str, path: Path, out: Path) -> tuple[float, float]:
    r = subprocess.run(
        ["/usr/bin/time", "-f", "%e %U %S", hdrtm, str(path), "-o", str(out), "-q"],
        check=True,
        capture_output=True,
        text=True,
    )
    wall, user, system = (float(v) for v in r.stderr.strip().splitlines()[-1].split())
    return wall, user + system


def main() -> int:
    hdrtm = os.environ.get("HDRTM", str(ROOT / "target/release/hdrtm"))
    files = [Path(a) for a in sys.argv[1:]]
    if not files:
        work = ROOT / "bench/work"
        files = sorted(work.glob("photo_*")) + sorted(work.glob("synth_*.hdr"))
    if not files:
        print("bench/stages.py: no inputs (run bench/compare --matrix first)", file=sys.stderr)
        return 1
    names = ["decode", "map", "encode", "copies", "kernel", "other"]
    print("| input | wall s | CPU s | " + " | ".join(names) + " |")
    print("|---|---:|---:|" + "---:|" * len(names))
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "out.png"
        for f in files:
            # The better of two timed runs (a cold file cache is not the point), then perf.
            wall, cpu = min(timed(hdrtm, f, out) for _ in range(2))
            shares, total = profile(hdrtm, f, out)
            cells = [f"{100 * shares[n] / max(total, 1):.0f} %" for n in names]
            print(f"| `{f.name}` | {wall:.2f} | {cpu:.2f} | " + " | ".join(cells) + " |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
