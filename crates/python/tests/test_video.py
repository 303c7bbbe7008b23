"""Video through ffmpeg from Python: ``tonemap_video`` and ``dask.tonemap_sequence`` with a
video path run the CLI's code (``hdrtm_pipeline::video``). The clips are made here with
ffmpeg (96x64, 8 frames); the tests skip without ffmpeg and fail with CI set."""

from __future__ import annotations

import csv
import json
import subprocess
from pathlib import Path

import numpy as np
import pytest

import hdrtm
import hdrtm.dask

W, H, N = 96, 64, 8


def _pq_clip(path: Path, ffmpeg: str) -> None:
    """An HDR10 clip (PQ, BT.2020, 10-bit HEVC) of a brightening gradient, 50 to 800 cd/m²."""
    x = np.linspace(0.05, 1.0, W, dtype=np.float32)[None, :].repeat(H, 0)
    planes = []
    for i in range(N):
        lum = x * (400.0 + 50.0 * i) / 10000.0  # zscale's linear 1.0 is 10000 cd/m² here
        planes.append(np.stack([lum, lum * 0.9, lum * 1.05]))  # gbrpf32le: G, B, R planes
    raw = path.with_suffix(".raw")
    raw.write_bytes(np.ascontiguousarray(np.stack(planes), "<f4").tobytes())
    subprocess.run(
        [ffmpeg, "-nostdin", "-v", "error", "-y", "-f", "rawvideo", "-pix_fmt", "gbrpf32le",
         "-s", f"{W}x{H}", "-framerate", "24", "-i", str(raw), "-vf",
         "zscale=tin=linear:pin=709:npl=10000:t=smpte2084:p=2020:m=2020_ncl:r=limited,"
         "format=yuv420p10le", "-c:v", "libx265", "-x265-params", "log-level=error",
         "-crf", "4", "-color_trc", "smpte2084", "-color_primaries", "bt2020",
         "-colorspace", "bt2020nc", "-color_range", "tv", str(path)],
        check=True,
    )  # fmt: skip
    raw.unlink()


def _probe(path: Path) -> dict:
    out = subprocess.run(
        ["ffprobe", "-v", "error", "-count_frames", "-select_streams", "v:0", "-show_entries",
         "stream=codec_name,width,height,nb_read_frames,color_transfer", "-of", "json",
         str(path)],
        check=True, capture_output=True,
    ).stdout  # fmt: skip
    return json.loads(out)["streams"][0]


def test_tonemap_video_matches_the_cli(tmp_path: Path, ffmpeg: str, hdrtm_bin: Path) -> None:
    clip = tmp_path / "pq.mkv"
    _pq_clip(clip, ffmpeg)
    out = tmp_path / "py.mp4"
    ests = hdrtm.tonemap_video(clip, out)
    s = _probe(out)
    assert (s["codec_name"], s["width"], s["height"]) == ("h264", W, H)
    assert s["nb_read_frames"] == str(N)
    assert s["color_transfer"] == "bt709"
    assert len(ests) == N
    # The luminance scale is 1 (cd/m²), and the scene brightens: so does the filtered Lwa.
    assert all(e.luminance_scale == 1.0 for e in ests)
    lwa = [e.adaptation for e in ests]
    assert all(b > a for a, b in zip(lwa, lwa[1:]))

    # The CLI's run of the same clip: the same filtered estimates, the same bytes.
    cli_out, table = tmp_path / "cli.mp4", tmp_path / "est.csv"
    subprocess.run(
        [str(hdrtm_bin), "sequence", str(clip), "-o", str(cli_out), "--params-out", str(table),
         "-q"],
        check=True,
    )  # fmt: skip
    with table.open() as f:
        cli = [float(r["adaptation_filtered"]) for r in csv.DictReader(f)]
    assert cli == pytest.approx(lwa, rel=1e-12)
    assert cli_out.read_bytes() == out.read_bytes()

    # A causal filter in one pass, as the CLI's: the same estimates and bytes.
    causal, cli_causal = tmp_path / "causal.mp4", tmp_path / "cli-causal.mp4"
    ests_c = hdrtm.tonemap_video(clip, causal, filter="causal")
    subprocess.run(
        [str(hdrtm_bin), "sequence", str(clip), "-o", str(cli_causal), "--filter", "causal",
         "--params-out", str(table), "-q"],
        check=True,
    )  # fmt: skip
    with table.open() as f:
        cli_c = [float(r["adaptation_filtered"]) for r in csv.DictReader(f)]
    assert cli_c == pytest.approx([e.adaptation for e in ests_c], rel=1e-12)
    assert cli_c != pytest.approx(lwa, rel=1e-6)
    assert cli_causal.read_bytes() == causal.read_bytes()

    # hdrtm.dask.tonemap_sequence with a video path runs the same.
    out2 = tmp_path / "dask.mkv"
    ests2 = hdrtm.dask.tonemap_sequence(str(clip), str(out2))
    assert [e.adaptation for e in ests2] == pytest.approx(lwa, rel=1e-12)
    assert _probe(out2)["nb_read_frames"] == str(N)


def test_tonemap_video_errors_name_the_file(tmp_path: Path, ffmpeg: str) -> None:
    clip = tmp_path / "pq.mkv"
    _pq_clip(clip, ffmpeg)
    sdr = tmp_path / "sdr.mp4"
    hdrtm.tonemap_video(clip, sdr, codec="h264", crf=23, temporal=False)
    with pytest.raises(ValueError, match=r"sdr\.mp4.*SDR"):
        hdrtm.tonemap_video(sdr, tmp_path / "again.mp4")
    garbage = tmp_path / "garbage.mkv"
    garbage.write_bytes(bytes(range(256)) * 20)
    with pytest.raises(ValueError, match=r"garbage\.mkv"):
        hdrtm.tonemap_video(garbage, tmp_path / "x.mp4")
    with pytest.raises(ValueError, match="codec"):
        hdrtm.tonemap_video(clip, tmp_path / "x.mp4", codec="mpeg2")
    with pytest.raises(ValueError, match="WebM"):
        hdrtm.tonemap_video(clip, tmp_path / "x.webm", codec="h264")
    with pytest.raises(ValueError, match="video output"):
        hdrtm.dask.tonemap_sequence(str(clip), str(tmp_path / "%04d.png"))
    assert not (tmp_path / "again.mp4").exists()
    assert not (tmp_path / "x.mp4").exists()
    assert not list(tmp_path.glob("*.hdrtm-tmp"))
