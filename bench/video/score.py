"""Scores SDR renditions of an HDR10 clip (bench/video/run.sh): frames/s from the given wall
times, mean TMQI (`hdrtm score`) over every EVERY-th frame against the frame decoded to cd/m²,
and the flicker measure: the mean absolute change from one frame to the next of the mean
output level (8-bit luma). Prints a markdown table.

    python score.py HDRTM CLIP FRAMES EVERY NAME=VIDEO=SECONDS...
"""

from __future__ import annotations

import json
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np


def ffmpeg(*args: str) -> bytes:
    return subprocess.run(
        ["ffmpeg", "-nostdin", "-v", "error", *args], check=True, capture_output=True
    ).stdout


def size(video: str) -> tuple[int, int]:
    out = subprocess.run(
        ["ffprobe", "-v", "error", "-select_streams", "v:0", "-show_entries",
         "stream=width,height", "-of", "json", video],
        check=True, capture_output=True,
    ).stdout  # fmt: skip
    s = json.loads(out)["streams"][0]
    return s["width"], s["height"]


def hdr_frame(clip: str, k: int, path: Path) -> None:
    """Frame k of the clip in cd/m² (zscale npl=1), as a PFM (rows bottom first)."""
    w, h = size(clip)
    raw = ffmpeg("-i", clip, "-vf", f"select=eq(n\\,{k}),zscale=t=linear:npl=1:p=bt709,"
                 "format=gbrpf32le", "-frames:v", "1", "-f", "rawvideo", "pipe:1")  # fmt: skip
    g, b, r = np.frombuffer(raw, "<f4").reshape(3, h, w)
    rgb = np.stack([r, g, b], axis=-1)[::-1]
    path.write_bytes(f"PF\n{w} {h}\n-1.0\n".encode() + np.ascontiguousarray(rgb, "<f4").tobytes())


def sdr_frame(video: str, k: int, path: Path) -> None:
    ffmpeg("-y", "-i", video, "-vf", f"select=eq(n\\,{k}),scale=in_color_matrix=bt709:"
           "in_range=tv,format=rgb24", "-frames:v", "1", str(path))  # fmt: skip


def flicker(video: str) -> float:
    raw = ffmpeg("-i", video, "-vf", "scale=240:136,format=gray", "-f", "rawvideo", "pipe:1")
    means = np.frombuffer(raw, np.uint8).reshape(-1, 240 * 136).astype(np.float64).mean(1)
    return float(np.abs(np.diff(means)).mean())


def main() -> None:
    hdrtm, clip, frames, every = sys.argv[1], sys.argv[2], int(sys.argv[3]), int(sys.argv[4])
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        t = Path(tmp)
        samples = list(range(0, frames, every))
        for k in samples:
            hdr_frame(clip, k, t / f"hdr{k}.pfm")
        for arg in sys.argv[5:]:
            name, video, seconds = arg.split("=")
            qs = []
            for k in samples:
                sdr_frame(video, k, t / "sdr.png")
                out = subprocess.run(
                    [hdrtm, "score", str(t / f"hdr{k}.pfm"), str(t / "sdr.png"), "--json"],
                    check=True, capture_output=True,
                ).stdout  # fmt: skip
                qs.append(json.loads(out)["q"])
            rows.append((name, frames / float(seconds), float(np.mean(qs)), flicker(video)))
    print(f"{frames} frames 1920x1080, TMQI on {len(samples)} frames (every {every}th)\n")
    print("| tone mapper | frames/s | mean TMQI Q | flicker (levels/frame) |")
    print("|---|---:|---:|---:|")
    for name, fps, q, fl in rows:
        print(f"| {name} | {fps:.1f} | {q:.4f} | {fl:.3f} |")


if __name__ == "__main__":
    main()
