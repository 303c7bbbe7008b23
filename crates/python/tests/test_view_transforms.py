"""The view transforms and the local mode, against their published formulas in numpy.

AgX: three.js's `AgXToneMapping` (r161+, Wrensch's minimal AgX with Filament's matrices),
Khronos PBR Neutral: the specification's reference GLSL `PBRNeutralToneMapping`. Both are
written here from the GLSL (its `mat3(col0, col1, col2)` column-major, hence the transposes),
independently of the Rust code, and run after the documented exposure `0.18 · k / Lwa` with
the paper's `Lwa` from `hdrtm.estimate`.
"""

from __future__ import annotations

import subprocess
from pathlib import Path

import numpy as np
import png

import hdrtm

# GLSL mat3(...) arguments, column by column.
SRGB_TO_2020 = np.array(
    [[0.6274, 0.0691, 0.0164], [0.3293, 0.9195, 0.0880], [0.0433, 0.0113, 0.8956]]
).T
REC2020_TO_SRGB = np.array(
    [[1.6605, -0.1246, -0.0182], [-0.5876, 1.1329, -0.1006], [-0.0728, -0.0083, 1.1187]]
).T
INSET = np.array(
    [
        [0.856627153315983, 0.137318972929847, 0.11189821299995],
        [0.0951212405381588, 0.761241990602591, 0.0767994186031903],
        [0.0482516061458583, 0.101439036467562, 0.811302368396859],
    ]
).T
OUTSET = np.array(
    [
        [1.1271005818144368, -0.1413297634984383, -0.14132976349843826],
        [-0.11060664309660323, 1.157823702216272, -0.11060664309660294],
        [-0.016493938717834573, -0.016493938717834257, 1.2519364065950405],
    ]
).T


def agx(rgb: np.ndarray) -> np.ndarray:
    c = rgb @ SRGB_TO_2020.T @ INSET.T
    lo, hi = -12.47393, 4.026069
    x = np.clip((np.log2(np.maximum(c, 1e-10)) - lo) / (hi - lo), 0.0, 1.0)
    x2 = x * x
    x4 = x2 * x2
    x = 15.5 * x4 * x2 - 40.14 * x4 * x + 31.96 * x4 - 6.868 * x2 * x + 0.4298 * x2 + 0.1191 * x
    x = x - 0.00232
    c = np.maximum(x @ OUTSET.T, 0.0) ** 2.2
    return np.clip(c @ REC2020_TO_SRGB.T, 0.0, 1.0)


def pbr_neutral(rgb: np.ndarray) -> np.ndarray:
    start, desat = 0.8 - 0.04, 0.15
    x = rgb.min(axis=-1, keepdims=True)
    c = rgb - np.where(x < 0.08, x - 6.25 * x * x, 0.04)
    peak = c.max(axis=-1, keepdims=True)
    d = 1.0 - start
    new_peak = 1.0 - d * d / (peak + d - start)
    g = 1.0 - 1.0 / (desat * (peak - new_peak) + 1.0)
    compressed = c * (new_peak / peak) * (1.0 - g) + new_peak * g
    return np.clip(np.where(peak < start, c, compressed), 0.0, 1.0)


def exposed(scene: np.ndarray) -> np.ndarray:
    e = hdrtm.estimate(scene)
    return scene.astype(np.float64) * (0.18 * e.luminance_scale / e.adaptation)


def test_view_transforms_match_the_published_formulas(scene: np.ndarray) -> None:
    for op, f in (("agx", agx), ("khronos-pbr-neutral", pbr_neutral)):
        assert op in hdrtm.operators
        out = hdrtm.tonemap(scene, operator=op, output="float32")
        ref = f(exposed(scene))
        np.testing.assert_allclose(out, ref, atol=2e-6, err_msg=op)
        # The scene spans five decades: the result spans most of the display range.
        assert out.max() > 0.5, op
        assert out.min() < 0.05, op


def test_view_transform_hand_values() -> None:
    # A uniform grey: Lwa = k·v, so every pixel is exposed to 0.18. PBR Neutral of 0.18:
    # min = 0.18 >= 0.08, offset 0.04, peak 0.14 < 0.76, so 0.14 (linear).
    grey = np.full((20, 20, 3), 0.5, dtype=np.float32)
    out = hdrtm.tonemap(grey, operator="khronos-pbr-neutral", output="float32")
    np.testing.assert_allclose(out, 0.14, atol=1e-6)
    # AgX of grey 0.18 is grey (the outset undoes the inset's mixing on neutral input,
    # Rec. 2020 round trip to 1e-4): log2 encoding of the inset grey, the sigmoid, 2.2.
    out = hdrtm.tonemap(grey, operator="agx", output="float32")
    ref = np.broadcast_to(agx(np.full((1, 3), 0.18)), out.shape)
    np.testing.assert_allclose(out, ref, atol=2e-6)
    # 0.18 ends at about 0.2145 linear (sRGB 0.50): AgX's middle grey.
    assert abs(float(out.mean()) - 0.2145) < 1e-3
    assert np.ptp(out) < 1e-3
    # Black stays black.
    black = np.zeros((4, 4, 3), dtype=np.float32)
    for op in ("agx", "khronos-pbr-neutral", "barladian2005-local"):
        assert hdrtm.tonemap(black, operator=op).max() == 0, op


def test_new_operators_match_the_cli_byte_for_byte(
    scene: np.ndarray, tmp_path: Path, hdrtm_bin: Path
) -> None:
    src = tmp_path / "s.pfm"
    hdrtm.write(src, scene)
    for op in ("agx", "khronos-pbr-neutral", "barladian2005-local"):
        dst = tmp_path / f"{op}.png"
        subprocess.run([str(hdrtm_bin), str(src), "-o", str(dst), "--operator", op], check=True)
        w, h, rows, _ = png.Reader(bytes=dst.read_bytes()).asRGB8()
        cli = np.array([list(r) for r in rows], dtype=np.uint8).reshape(h, w, 3)
        assert np.array_equal(hdrtm.tonemap(scene, operator=op), cli), op
