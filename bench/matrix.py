#!/usr/bin/env python3
"""bench/matrix.py: one picture in every container of the speed matrix (issue #15).

The content is a corpus photograph (default ../shared/hdr/openexr-images/Tiles_GoldenGate.exr,
ILM's BSD-3 test image) mirrored and tiled to 3600 x 2060 at its native resolution, so the fine
texture of a photograph is kept (no interpolation smooths it). Every file is written by OpenEXR's
own Python bindings (PyPI `OpenEXR`) or by the Radiance encoder below, never by hdrtm: the
benchmark reads files hdrtm did not make.

Usage: bench/matrix.py OUT_DIR [SOURCE.exr] [WIDTH HEIGHT]
       bench/matrix.py --sequence N OUT_DIR [SOURCE.exr]
Writes OUT_DIR/photo_<container>.{hdr,pfm,exr}: rgbe-rle, rgbe-flat, rgbe-oldrle, pfm,
exr-half-piz, exr-half-zip, exr-float-zip, exr-half-zips, exr-half-tiled (PIZ, 64x64 tiles),
exr-half-b44, exr-half-dwaa. With --sequence: OUT_DIR/seq_0000.exr ... N frames of 1920 x 1080,
half PIZ, a window panned 8 pixels a frame over the tiled photograph.
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import OpenEXR


def load(src: Path) -> np.ndarray:
    with OpenEXR.File(str(src)) as f:
        ch = f.channels()
        if "RGB" in ch:
            return np.asarray(ch["RGB"].pixels, dtype=np.float32)
        return np.stack([np.asarray(ch[c].pixels, np.float32) for c in "RGB"], axis=-1)


def tile(img: np.ndarray, width: int, height: int) -> np.ndarray:
    """Mirrored tiling to width x height: native resolution, no seams."""
    h, w = img.shape[:2]
    block = np.concatenate([img, img[:, ::-1]], axis=1)
    block = np.concatenate([block, block[::-1]], axis=0)
    reps = (-(-height // (2 * h)), -(-width // (2 * w)), 1)
    out = np.tile(block, reps)[:height, :width]
    return np.ascontiguousarray(np.nan_to_num(np.maximum(out, 0), posinf=65504.0))


def rgbe(img: np.ndarray) -> np.ndarray:
    """Radiance's float2rgbe: mantissas scaled by 256/2^e of the largest component."""
    m = img.max(axis=-1)
    mant, exp = np.frexp(m)
    scale = np.where(m > 1e-32, mant * 256.0 / np.maximum(m, 1e-38), 0.0)
    out = np.zeros((*img.shape[:2], 4), np.uint8)
    out[..., :3] = np.clip(img * scale[..., None], 0, 255).astype(np.uint8)
    out[..., 3] = np.where(m > 1e-32, exp + 128, 0).astype(np.uint8)
    return out


def rle_plane(p: np.ndarray) -> bytes:
    """Radiance's new-style RLE of one plane: runs of >= 4 equal bytes, literals up to 128."""
    out = bytearray()
    n = len(p)
    # Run starts: where a byte differs from the one before.
    starts = np.flatnonzero(np.concatenate(([True], p[1:] != p[:-1])))
    lengths = np.diff(np.concatenate((starts, [n])))
    lit_from = 0
    for s, ln in zip(starts.tolist(), lengths.tolist()):
        if ln < 4:
            continue
        while lit_from < s:
            k = min(128, s - lit_from)
            out.append(k)
            out += p[lit_from : lit_from + k].tobytes()
            lit_from += k
        left = ln
        while left >= 4:
            k = min(127, left)
            out += bytes((128 + k, int(p[s])))
            s += k
            left -= k
        lit_from = s
    while lit_from < n:
        k = min(128, n - lit_from)
        out.append(k)
        out += p[lit_from : lit_from + k].tobytes()
        lit_from += k
    return bytes(out)


def write_rgbe(path: Path, px: np.ndarray, mode: str) -> None:
    h, w = px.shape[:2]
    with open(path, "wb") as f:
        f.write(f"#?RADIANCE\nFORMAT=32-bit_rle_rgbe\n\n-Y {h} +X {w}\n".encode())
        if mode == "flat":
            f.write(px.tobytes())
            return
        for y in range(h):
            row = px[y]
            if mode == "rle":
                f.write(bytes((2, 2, w >> 8, w & 255)))
                for c in range(4):
                    f.write(rle_plane(row[:, c]))
            else:
                # Old-style RLE: a pixel equal to the one before becomes a (1, 1, 1, count)
                # repeat (counts above 255 continue with a shifted count; runs are kept < 256).
                same = np.concatenate(([False], np.all(row[1:] == row[:-1], axis=1)))
                buf = bytearray()
                x = 0
                while x < w:
                    if same[x]:
                        k = 0
                        while x < w and same[x] and k < 255:
                            k += 1
                            x += 1
                        buf += bytes((1, 1, 1, k))
                    else:
                        buf += row[x].tobytes()
                        x += 1
                f.write(bytes(buf))


def write_exr(path: Path, img: np.ndarray, comp, half: bool, tiled: bool = False) -> None:
    header = {"compression": comp, "type": OpenEXR.scanlineimage}
    if tiled:
        header["type"] = OpenEXR.tiledimage
        tiles = OpenEXR.TileDescription()
        tiles.xSize, tiles.ySize = 64, 64
        header["tiles"] = tiles
    data = img.astype(np.float16 if half else np.float32)
    with OpenEXR.File(header, {"RGB": data}) as f:
        f.write(str(path))


def sequence(frames: int, out: Path, src: Path) -> int:
    out.mkdir(parents=True, exist_ok=True)
    w, h = 1920, 1080
    img = tile(load(src), w + 8 * frames, h)
    for i in range(frames):
        frame = np.ascontiguousarray(img[:, 8 * i : 8 * i + w])
        write_exr(out / f"seq_{i:04d}.exr", frame, OpenEXR.PIZ_COMPRESSION, True)
    print(f"{frames} frames of {w}x{h} in {out}")
    return 0


def main() -> int:
    if len(sys.argv) < 2:
        print(__doc__, file=sys.stderr)
        return 2
    root = Path(__file__).resolve().parent.parent
    default_src = root / "../shared/hdr/openexr-images/Tiles_GoldenGate.exr"
    if sys.argv[1] == "--sequence":
        src = Path(sys.argv[4]) if len(sys.argv) > 4 else default_src
        return sequence(int(sys.argv[2]), Path(sys.argv[3]), src)
    out = Path(sys.argv[1])
    src = Path(sys.argv[2]) if len(sys.argv) > 2 else default_src
    width, height = (int(sys.argv[3]), int(sys.argv[4])) if len(sys.argv) > 4 else (3600, 2060)
    out.mkdir(parents=True, exist_ok=True)
    img = tile(load(src), width, height)
    px = rgbe(img)
    for mode in ("rle", "flat", "oldrle"):
        write_rgbe(out / f"photo_rgbe-{mode}.hdr", px, mode)
    with open(out / "photo_pfm.pfm", "wb") as f:
        f.write(f"PF\n{width} {height}\n-1.0\n".encode())
        f.write(np.ascontiguousarray(img[::-1], "<f4").tobytes())
    c = OpenEXR
    write_exr(out / "photo_exr-half-piz.exr", img, c.PIZ_COMPRESSION, True)
    write_exr(out / "photo_exr-half-zip.exr", img, c.ZIP_COMPRESSION, True)
    write_exr(out / "photo_exr-float-zip.exr", img, c.ZIP_COMPRESSION, False)
    write_exr(out / "photo_exr-half-zips.exr", img, c.ZIPS_COMPRESSION, True)
    write_exr(out / "photo_exr-half-tiled.exr", img, c.PIZ_COMPRESSION, True, tiled=True)
    write_exr(out / "photo_exr-half-b44.exr", img, c.B44_COMPRESSION, True)
    write_exr(out / "photo_exr-half-dwaa.exr", img, c.DWAA_COMPRESSION, True)
    for p in sorted(out.glob("photo_*")):
        print(f"{p.name}\t{p.stat().st_size}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
