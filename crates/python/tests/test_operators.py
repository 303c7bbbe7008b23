"""Reference operators from Python: every one runs, stays in range, and matches the CLI."""

from __future__ import annotations

import subprocess
from pathlib import Path

import numpy as np
import png
import pytest

import hdrtm


def test_every_operator_is_listed_and_in_range(scene: np.ndarray) -> None:
    assert hdrtm.operators[0] == "barladian2005"
    assert len(hdrtm.operators) == 12
    for op in hdrtm.operators:
        out = hdrtm.tonemap(scene, operator=op, output="float32")
        assert out.shape == scene.shape, op
        assert np.isfinite(out).all(), op
        assert out.min() >= 0.0, op
        assert out.max() <= 1.0, op
    assert np.array_equal(hdrtm.tonemap(scene, operator="barladian2005"), hdrtm.tonemap(scene))
    with pytest.raises(ValueError, match="operator"):
        hdrtm.tonemap(scene, operator="nope")


def test_reference_operator_matches_the_cli(
    scene: np.ndarray, tmp_path: Path, hdrtm_bin: Path
) -> None:
    src = tmp_path / "s.pfm"
    hdrtm.write(src, scene)
    for op in ("reinhard2002", "drago2003"):
        dst = tmp_path / f"{op}.png"
        subprocess.run([str(hdrtm_bin), str(src), "-o", str(dst), "--operator", op], check=True)
        w, h, rows, _ = png.Reader(bytes=dst.read_bytes()).asRGB8()
        cli = np.array([list(r) for r in rows], dtype=np.uint8).reshape(h, w, 3)
        assert np.array_equal(hdrtm.tonemap(scene, operator=op), cli), op


def test_operator_params_change_the_result_and_match_the_cli(
    scene: np.ndarray, tmp_path: Path, hdrtm_bin: Path
) -> None:
    dark = hdrtm.tonemap(scene, operator="reinhard2002", operator_params={"key": 0.09})
    bright = hdrtm.tonemap(scene, operator="reinhard2002", operator_params={"key": 0.36})
    # eq. 2: the key scales the luminance, so a higher key is a brighter image.
    assert bright.astype(float).mean() > dark.astype(float).mean() + 10
    # None is `auto`, the default.
    auto = hdrtm.tonemap(scene, operator="reinhard2002", operator_params={"key": None})
    assert np.array_equal(auto, hdrtm.tonemap(scene, operator="reinhard2002"))
    # A pair, as a tuple or a list.
    default = hdrtm.tonemap(scene, operator="fattal2002", output="float32")
    wide = hdrtm.tonemap(
        scene, operator="fattal2002", output="float32", operator_params={"black_white": (5, 95)}
    )
    assert not np.array_equal(default, wide)
    assert np.array_equal(
        wide,
        hdrtm.tonemap(
            scene, operator="fattal2002", output="float32", operator_params={"black_white": [5, 95]}
        ),
    )
    src = tmp_path / "s.pfm"
    hdrtm.write(src, scene)
    for op, name, value in (
        ("reinhard2002", "key", 0.36),
        ("durand2002", "contrast", 20.0),
        ("ward1997", "bins", 30),
    ):
        dst = tmp_path / f"{op}.png"
        args = ["--operator", op, "--op-param", f"{name}={value}"]
        subprocess.run([str(hdrtm_bin), str(src), "-o", str(dst), *args], check=True)
        w, h, rows, _ = png.Reader(bytes=dst.read_bytes()).asRGB8()
        cli = np.array([list(r) for r in rows], dtype=np.uint8).reshape(h, w, 3)
        ours = hdrtm.tonemap(scene, operator=op, operator_params={name: value})
        assert np.array_equal(ours, cli), op
        assert not np.array_equal(ours, hdrtm.tonemap(scene, operator=op)), op


def test_bad_operator_params_are_errors_naming_the_valid_ones(scene: np.ndarray) -> None:
    with pytest.raises(ValueError, match="valid: contrast, sigma_spatial, sigma_range"):
        hdrtm.tonemap(scene, operator="durand2002", operator_params={"key": 0.3})
    with pytest.raises(ValueError, match=r"key = -1: expected auto or a number in \(0, 1\]"):
        hdrtm.tonemap(scene, operator="reinhard2002", operator_params={"key": -1})
    with pytest.raises(ValueError, match="bins"):
        hdrtm.tonemap(scene, operator="ward1997", operator_params={"bins": 2.5})
    with pytest.raises(ValueError, match="must be below display_max"):
        hdrtm.tonemap(scene, operator="ward1997", operator_params={"display_min": 500})
    with pytest.raises(ValueError, match="no operator parameters"):
        hdrtm.tonemap(scene, operator_params={"key": 0.3})
    with pytest.raises(TypeError, match="contrast"):
        hdrtm.tonemap(scene, operator="durand2002", operator_params={"contrast": "high"})
    with pytest.raises(TypeError):
        hdrtm.tonemap(scene, operator="durand2002", operator_params={"contrast": True})


def test_tonemap_file_writes_the_cli_bytes_for_every_operator(
    scene: np.ndarray, tmp_path: Path, hdrtm_bin: Path
) -> None:
    src = tmp_path / "s.pfm"
    hdrtm.write(src, scene)
    for op in hdrtm.operators:
        for streaming in ("auto", "always"):
            cli, py = tmp_path / f"{op}-{streaming}-cli.png", tmp_path / f"{op}-{streaming}-py.png"
            subprocess.run(
                [
                    str(hdrtm_bin),
                    str(src),
                    "-o",
                    str(cli),
                    "--operator",
                    op,
                    "--streaming",
                    streaming,
                ],
                check=True,
            )
            hdrtm.tonemap_file(src, py, operator=op, streaming=streaming == "always" or None)
            assert py.read_bytes() == cli.read_bytes(), (op, streaming)
    # The other operators differ from the default one, so the operator was applied.
    default = (tmp_path / "barladian2005-auto-py.png").read_bytes()
    for op in hdrtm.operators[1:]:
        assert (tmp_path / f"{op}-auto-py.png").read_bytes() != default, op


def test_tonemap_file_operator_params_match_the_cli(
    scene: np.ndarray, tmp_path: Path, hdrtm_bin: Path
) -> None:
    src = tmp_path / "s.pfm"
    hdrtm.write(src, scene)
    cli, py = tmp_path / "cli.png", tmp_path / "py.png"
    subprocess.run(
        [
            str(hdrtm_bin),
            str(src),
            "-o",
            str(cli),
            "--operator",
            "reinhard2002",
            "--op-param",
            "key=0.3",
        ],
        check=True,
    )
    hdrtm.tonemap_file(src, py, operator="reinhard2002", operator_params={"key": 0.3})
    assert py.read_bytes() == cli.read_bytes()
    plain = tmp_path / "plain.png"
    hdrtm.tonemap_file(src, plain, operator="reinhard2002")
    assert plain.read_bytes() != py.read_bytes()
    with pytest.raises(ValueError, match="operator"):
        hdrtm.tonemap_file(src, py, operator="nope")


def test_tonemap_file_supersample_matches_the_cli(
    scene: np.ndarray, tmp_path: Path, hdrtm_bin: Path
) -> None:
    src = tmp_path / "s.pfm"
    hdrtm.write(src, np.ascontiguousarray(scene[:36, :52]))
    for n in (2, 4):
        cli, py = tmp_path / f"cli{n}.png", tmp_path / f"py{n}.png"
        subprocess.run(
            [str(hdrtm_bin), str(src), "-o", str(cli), "--supersample", str(n), "--quiet"],
            check=True,
        )
        hdrtm.tonemap_file(src, py, supersample=n)
        assert py.read_bytes() == cli.read_bytes(), n
        w, h, _, _ = png.Reader(bytes=py.read_bytes()).read()
        assert (w, h) == (52 // n, 36 // n)


def test_tonemap_file_supersamples_another_operator_as_the_cli(
    scene: np.ndarray, tmp_path: Path, hdrtm_bin: Path
) -> None:
    src = tmp_path / "s.pfm"
    hdrtm.write(src, np.ascontiguousarray(scene[:36, :52]))
    cli, py = tmp_path / "cli.png", tmp_path / "py.png"
    flags = ["--operator", "reinhard2002-local", "--supersample", "2", "--quiet"]
    subprocess.run([str(hdrtm_bin), str(src), "-o", str(cli), *flags], check=True)
    hdrtm.tonemap_file(src, py, operator="reinhard2002-local", supersample=2)
    assert py.read_bytes() == cli.read_bytes()
    w, h, _, _ = png.Reader(bytes=py.read_bytes()).read()
    assert (w, h) == (26, 18)


@pytest.mark.parametrize("op", ["reinhard2002-local", "drago2003", "durand2002", "fattal2002"])
def test_tonemap_supersamples_another_operator_in_memory_as_the_cli(
    scene: np.ndarray, tmp_path: Path, hdrtm_bin: Path, op: str
) -> None:
    # In memory (numpy in, numpy out) and file to file give the same pixels; the CLI's
    # PNG is decoded by pypng, not by hdrtm.
    img = np.ascontiguousarray(scene[:36, :52])
    src, cli = tmp_path / "s.pfm", tmp_path / "cli.png"
    hdrtm.write(src, img)
    flags = ["--operator", op, "--supersample", "2", "--quiet"]
    subprocess.run([str(hdrtm_bin), str(src), "-o", str(cli), *flags], check=True)
    w, h, rows, _ = png.Reader(bytes=cli.read_bytes()).asRGB8()
    want = np.array([list(r) for r in rows], dtype=np.uint8).reshape(h, w, 3)
    got = hdrtm.tonemap(img, operator=op, supersample=2)
    assert got.shape == (18, 26, 3)
    assert np.array_equal(got, want), op
    # A float result is the block mean of the unsupersampled float mapping of each subpixel
    # for a global operator on a scene repeated 2x2 (the statistics do not change).
    if op == "drago2003":
        big = np.ascontiguousarray(np.repeat(np.repeat(img, 2, axis=0), 2, axis=1))
        flat = hdrtm.tonemap(img, operator=op, output="float32")
        ss = hdrtm.tonemap(big, operator=op, supersample=2, output="float32")
        np.testing.assert_allclose(ss, flat, rtol=0, atol=2e-7)


def test_tonemap_supersample_keeps_alpha_averaged(scene: np.ndarray) -> None:
    img = np.ascontiguousarray(scene[:36, :52])
    alpha = np.zeros((36, 52, 1), np.float32)
    alpha[::2] = 1.0  # every other row opaque: each 2x2 block has alpha 0.5
    rgba = np.ascontiguousarray(np.concatenate([img, alpha], axis=2))
    for op in ("barladian2005", "reinhard2002"):
        out = hdrtm.tonemap(rgba, operator=op, supersample=2, output="float32")
        assert out.shape == (18, 26, 4), op
        np.testing.assert_array_equal(out[..., 3], 0.5)
        rgb = hdrtm.tonemap(rgba, operator=op, supersample=2, output="uint8")
        assert (rgb[..., 3] == 128).all(), op


def test_tonemap_file_refuses_what_the_cli_refuses(
    scene: np.ndarray, tmp_path: Path, hdrtm_bin: Path
) -> None:
    src = tmp_path / "s.pfm"
    hdrtm.write(src, scene)  # 53 by 37: not a multiple of 2
    dst = tmp_path / "out.png"
    cases = [
        (
            ["--operator", "reinhard2002-local", "--supersample", "2"],
            {"operator": "reinhard2002-local", "supersample": 2},
        ),
        (["--supersample", "2"], {"supersample": 2}),
    ]
    for flags, kwargs in cases:
        cli = subprocess.run(
            [str(hdrtm_bin), str(src), "-o", str(dst), *flags], capture_output=True, text=True
        )
        assert cli.returncode == 1, flags
        with pytest.raises(ValueError, match="supersample") as e:
            hdrtm.tonemap_file(src, dst, **kwargs)  # type: ignore[arg-type]
        # The CLI prints "hdrtm: error: MESSAGE"; Python raises MESSAGE itself.
        assert f"hdrtm: error: {e.value}\n" in cli.stderr, (flags, str(e.value), cli.stderr)
        assert not dst.exists()
    with pytest.raises(ValueError, match="supersample"):
        hdrtm.tonemap_file(src, dst, supersample=0)
