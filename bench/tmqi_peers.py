"""Mean TMQI of hdrtm's operators beside the peers' own programs, on the same pictures.

Every .hdr, .exr and .pfm file under CORPUS (default ../shared/hdr) is read by hdrtm
(`hdrtm.read`, linear Rec. 709), reduced to fit MAX_SIZE (area average, default 640 as `hdrtm
compare`) and written as PFM, so that every program maps the same pixels (hdrtm with the
default k = 179 cd/m² per unit: a PFM carries no scale). hdrtm's operators are
scored by `hdrtm compare --score-table`; each peer pipeline (pfstmo's Reinhard 2002 global and
local, Drago 2003; luminance-hdr-cli's Reinhard 2002) writes a picture that `hdrtm score`
scores against the same PFM. Prints a Markdown table: the mean TMQI per program over the files
every program scored, and how many files that is.

    .venv/bin/python bench/tmqi_peers.py [CORPUS] [--max-size PX] [--work DIR]

Needs Debian's pfstools, pfstmo and luminance-hdr (`apt-get install pfstools pfstmo
luminance-hdr`), Pillow (PPM to PNG) and the hdrtm package and binary (`HDRTM_BIN`, default
target/release/hdrtm).
"""

from __future__ import annotations

import argparse
import contextlib
import json
import os
import re
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
from PIL import Image

import hdrtm

ROOT = Path(__file__).resolve().parent.parent
BIN = os.environ.get("HDRTM_BIN", str(ROOT / "target/release/hdrtm"))

# name -> shell pipeline from {inp} (PFM) to {ppm}
PFSTMO = {
    "pfstmo_reinhard02": "pfstmo_reinhard02",
    "pfstmo_reinhard02 --scales (local)": "pfstmo_reinhard02 --scales",
    "pfstmo_drago03": "pfstmo_drago03",
}


def area_matrix(n: int, m: int) -> np.ndarray:
    """The m-by-n matrix of an area average from n samples to m (rows sum to 1)."""
    w = np.zeros((m, n))
    scale = n / m
    for i in range(m):
        a, b = i * scale, (i + 1) * scale
        for j in range(int(np.floor(a)), min(n, int(np.ceil(b)))):
            w[i, j] = min(b, j + 1) - max(a, j)
    return w / w.sum(axis=1, keepdims=True)


def reduce(img: np.ndarray, max_size: int) -> np.ndarray:
    """RGB reduced to fit `max_size`, with NaN, infinite and negative components as 0 (as hdrtm
    treats them; pfstmo's operators turn a picture with one negative value black)."""
    h, w = img.shape[:2]
    s = min(1.0, max_size / w, max_size / h) if max_size > 0 else 1.0
    oh, ow = max(1, round(h * s)), max(1, round(w * s))
    rgb = np.nan_to_num(img[..., :3].astype(np.float64), nan=0.0, posinf=0.0, neginf=0.0)
    rgb = np.maximum(rgb, 0.0)
    if (oh, ow) == (h, w):
        return rgb.astype(np.float32)
    rows, cols = area_matrix(h, oh), area_matrix(w, ow)
    tmp = (rows @ rgb.reshape(h, w * 3)).reshape(oh, w, 3)
    out = np.einsum("lk,ikc->ilc", cols, tmp, optimize=True)
    return out.astype(np.float32)


def tmqi(pfm: Path, ldr: Path) -> float | None:
    r = subprocess.run([BIN, "score", str(pfm), str(ldr), "--json"], capture_output=True)
    if r.returncode != 0:
        return None
    return float(json.loads(r.stdout)["q"])


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("corpus", nargs="?", default=str(ROOT.parent / "shared" / "hdr"))
    ap.add_argument("--max-size", type=int, default=640)
    ap.add_argument("--work", default=str(ROOT / "bench" / "work" / "tmqi_peers"))
    a = ap.parse_args()
    for tool in [
        "pfsin",
        "pfsoutppm",
        "pfsgamma",
        "luminance-hdr-cli",
        *(p.split()[0] for p in PFSTMO.values()),
    ]:
        if shutil.which(tool) is None:
            print(
                f"tmqi_peers: {tool} not found (apt-get install pfstools pfstmo luminance-hdr)",
                file=sys.stderr,
            )
            return 1
    work = Path(a.work)
    pfms = work / "pfm"
    shutil.rmtree(work, ignore_errors=True)
    pfms.mkdir(parents=True)
    (work / "exr").mkdir()
    files = sorted(
        p for p in Path(a.corpus).rglob("*") if p.suffix.lower() in {".hdr", ".exr", ".pfm"}
    )
    names = {}
    for p in files:
        try:
            img, _meta = hdrtm.read(p)
        except Exception as e:  # a file hdrtm refuses is left out, and said so
            print(f"skip {p}: {e}", file=sys.stderr)
            continue
        name = re.sub(r"[^A-Za-z0-9_.-]", "_", str(p.relative_to(a.corpus)).replace("/", "__"))
        out = pfms / (Path(name).stem + ".pfm")
        small = reduce(np.asarray(img), a.max_size)
        hdrtm.write(out, small)
        # luminance-hdr-cli does not read PFM: the same floats as OpenEXR (lossless).
        hdrtm.write(work / "exr" / (out.stem + ".exr"), small)
        names[out.name] = p
    scores: dict[str, dict[str, float]] = {}
    table = work / "hdrtm.md"
    subprocess.run(
        [BIN, "compare", "--score-table", str(pfms), "--max-size", "0", "-o", str(table)],
        check=True,
        capture_output=True,
    )
    lines = [row for row in table.read_text().splitlines() if row.startswith("|")]
    header = [c.strip() for c in lines[0].strip("|").split("|")]
    for row in lines[2:]:
        cells = [c.strip() for c in row.strip("|").split("|")]
        f = cells[0].strip("`")
        if f not in names:
            continue
        for op, v in zip(header[1:], cells[1:]):
            with contextlib.suppress(ValueError):
                scores.setdefault(op.strip("`"), {})[f] = float(v.strip("*"))
    for pfm in sorted(pfms.glob("*.pfm")):
        ppm, png = work / "out.ppm", work / "out.png"
        for name, tmo in PFSTMO.items():
            cmd = f"pfsin '{pfm}' | {tmo} | pfsgamma -g 2.2 | pfsoutppm '{ppm}'"
            if subprocess.run(cmd, shell=True, capture_output=True).returncode == 0:
                Image.open(ppm).convert("RGB").save(png)
                q = tmqi(pfm, png)
                if q is not None:
                    scores.setdefault(name, {})[pfm.name] = q
        lhdr = work / "lhdr.png"
        lhdr.unlink(missing_ok=True)
        r = subprocess.run(
            [
                "luminance-hdr-cli",
                "-l",
                str(work / "exr" / (pfm.stem + ".exr")),
                "--tmo",
                "reinhard02",
                "-o",
                str(lhdr),
            ],
            capture_output=True,
        )
        if r.returncode == 0 and lhdr.exists():
            q = tmqi(pfm, lhdr)
            if q is not None:
                scores.setdefault("luminance-hdr-cli --tmo reinhard02", {})[pfm.name] = q
    (work / "scores.json").write_text(json.dumps(scores, indent=1, sort_keys=True))
    common = set.intersection(*(set(v) for v in scores.values()))
    print(f"Mean TMQI over the {len(common)} files every program scored (of {len(names)} read):\n")
    print("| program | mean TMQI | worst |")
    print("|---|---:|---:|")
    for op, v in sorted(scores.items(), key=lambda kv: -np.mean([kv[1][f] for f in common])):
        vals = [v[f] for f in common]
        print(f"| `{op}` | {np.mean(vals):.4f} | {min(vals):.4f} |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
