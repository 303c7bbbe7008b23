"""Python and the CLI give identical outputs on the same file and parameters."""

from __future__ import annotations

import subprocess
from pathlib import Path

import numpy as np
import pytest

import hdrtm

png = pytest.importorskip("png")


def decode_png(path: Path) -> np.ndarray:
    with open(path, "rb") as f:
        w, h, rows, info = png.Reader(file=f).read()
        dtype = np.uint16 if info["bitdepth"] == 16 else np.uint8
        return np.array(list(rows), dtype=dtype).reshape(h, w, info["planes"])


CASES = [
    ("radiance/memorial.hdr", [], {}),
    (
        "radiance/memorial.hdr",
        ["--cmax", "50", "--lda", "30", "--bit-depth", "16"],
        {"max_contrast": 50, "display_adaptation": 30, "bit_depth": 16},
    ),
    (
        "misc_exr/memorial.exr",
        ["--saturation", "0.8", "--white-percentile", "98"],
        {"saturation": 0.8, "white_percentile": 98},
    ),
    ("exr_compression/comp_piz.exr", ["--keep-alpha"], {"keep_alpha": True}),
    (
        "openexr-images/TestImages_BrightRingsNanInf.exr",
        ["--luminance-scale", "10"],
        {"luminance_scale": 10.0},
    ),
]


@pytest.mark.parametrize(
    ("name", "flags", "kwargs"), CASES, ids=[c[0] + str(i) for i, c in enumerate(CASES)]
)
def test_tonemap_file_matches_the_cli_byte_for_byte(
    corpus: Path, hdrtm_bin: Path, tmp_path: Path, name: str, flags: list[str], kwargs: dict
) -> None:
    src = corpus / name
    cli_out = tmp_path / "cli.png"
    py_out = tmp_path / "py.png"
    subprocess.run([str(hdrtm_bin), str(src), "-o", str(cli_out), "--quiet", *flags], check=True)
    est = hdrtm.tonemap_file(src, py_out, **kwargs)
    assert py_out.read_bytes() == cli_out.read_bytes()
    assert isinstance(est, hdrtm.Estimate)

    # The in-memory path gives the same pixels: read, tonemap, compare decoded.
    rgb, meta = hdrtm.read(src)
    scale = kwargs.get("luminance_scale", meta["luminance_scale"])
    keep_alpha = kwargs.get("keep_alpha", False)
    params = {
        k: v for k, v in kwargs.items() if k not in ("bit_depth", "keep_alpha", "luminance_scale")
    }
    if not keep_alpha:
        rgb = rgb[..., :3]
    output = "uint16" if kwargs.get("bit_depth") == 16 else "uint8"
    mem = hdrtm.tonemap(rgb, output=output, luminance_scale=scale, **params)  # type: ignore[call-overload]
    np.testing.assert_array_equal(mem, decode_png(cli_out))
    assert hdrtm.estimate(rgb, luminance_scale=scale, **params) == est


def test_streaming_gives_the_same_file(corpus: Path, tmp_path: Path) -> None:
    src = corpus / "radiance/memorial.hdr"
    a, b = tmp_path / "a.png", tmp_path / "b.png"
    ea = hdrtm.tonemap_file(src, a, streaming=False)
    eb = hdrtm.tonemap_file(src, b, streaming=True)
    assert ea == eb
    assert a.read_bytes() == b.read_bytes()


@pytest.mark.parametrize(
    ("flags", "kwargs"),
    [
        (["--supersample", "2"], {"supersample": 2}),
        (["--operator", "reinhard2002-local"], {"operator": "reinhard2002-local"}),
        (
            ["--operator", "drago2003", "--streaming", "always"],
            {"operator": "drago2003", "streaming": True},
        ),
    ],
)
def test_tonemap_file_operators_and_supersampling_match_the_cli_on_a_corpus_file(
    corpus: Path, hdrtm_bin: Path, tmp_path: Path, flags: list[str], kwargs: dict
) -> None:
    src = corpus / "radiance/memorial.hdr"
    cli_out, py_out = tmp_path / "cli.png", tmp_path / "py.png"
    subprocess.run([str(hdrtm_bin), str(src), "-o", str(cli_out), "--quiet", *flags], check=True)
    hdrtm.tonemap_file(src, py_out, **kwargs)
    assert py_out.read_bytes() == cli_out.read_bytes()
