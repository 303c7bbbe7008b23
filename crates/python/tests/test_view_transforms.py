"""The view transforms and the local mode, against independent implementations.

AgX: three.js's `AgXToneMapping` (r161+, Wrensch's minimal AgX with Filament's matrices),
Khronos PBR Neutral: the specification's reference GLSL `PBRNeutralToneMapping`. Both are
written here from the GLSL (its `mat3(col0, col1, col2)` column-major, hence the transposes),
independently of the Rust code, and run after the documented exposure `0.18 · k / Lwa` with
the paper's `Lwa` from `hdrtm.estimate`. ACES 2.0: OpenColorIO's built-in output transform
(PyPI `opencolorio`), with OpenColorIO's own Rec. 709 → ACES2065-1 conversion.
"""

from __future__ import annotations

import subprocess
from pathlib import Path

import numpy as np
import png
import PyOpenColorIO as ocio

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


def npm(primaries: list[tuple[float, float]], white: tuple[float, float]) -> np.ndarray:
    """Linear RGB → XYZ for the chromaticities (the white has Y = 1)."""

    def xyz(c: tuple[float, float]) -> np.ndarray:
        return np.array([c[0] / c[1], 1.0, (1.0 - c[0] - c[1]) / c[1]])

    p = np.stack([xyz(c) for c in primaries], axis=1)
    return p * np.linalg.solve(p, xyz(white))


REC709_TO_XYZ = npm([(0.64, 0.33), (0.3, 0.6), (0.15, 0.06)], (0.3127, 0.329))


def ocio_apply(transform: ocio.Transform, rgb: np.ndarray) -> np.ndarray:
    cpu = ocio.Config.CreateRaw().getProcessor(transform).getDefaultCPUProcessor()
    buf = np.ascontiguousarray(rgb.reshape(-1, 3), dtype=np.float32)
    cpu.applyRGB(buf)
    return buf.reshape(rgb.shape).astype(np.float64)


def aces2_ocio(rec709: np.ndarray) -> np.ndarray:
    """OpenColorIO's ACES 2.0 SDR 100 nit Rec. 709 output transform of linear Rec. 709."""
    to_xyz = ocio.BuiltinTransform("UTILITY - ACES-AP0_to_CIE-XYZ-D65_BFD")
    to_xyz.setDirection(ocio.TRANSFORM_DIR_INVERSE)
    ap0 = ocio_apply(to_xyz, rec709 @ REC709_TO_XYZ.T)
    out = ocio.BuiltinTransform("ACES-OUTPUT - ACES2065-1_to_CIE-XYZ-D65 - SDR-100nit-REC709_2.0")
    return ocio_apply(out, ap0) @ np.linalg.inv(REC709_TO_XYZ).T


def saturated_scene() -> np.ndarray:
    """(100, 100, 3): random colours, most of them saturated, over seven decades."""
    rng = np.random.default_rng(11)
    lum = 10 ** rng.uniform(-4, 3, (100, 100, 1))
    rgb = rng.uniform(0, 1, (100, 100, 3)) ** 3
    rgb = rgb / np.maximum(rgb.max(axis=-1, keepdims=True), 1e-9) * lum
    return rgb.astype(np.float32)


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


def test_aces2_matches_opencolorio(scene: np.ndarray) -> None:
    # The exposure is hdrtm's (documented above); everything after it is OpenColorIO's.
    # Measured: at most 5e-5 in linear display values (OpenColorIO computes in float32).
    # The 2024 text of aces-core (its focus gain's exponent 1/0.55 where OpenColorIO has 2,
    # the reach boundary found again from the boundary's J, cusps from 360 HSV samples)
    # differs from OpenColorIO by up to 9e-3 on bright saturated colours; the Rust code with
    # that exponent alone by 1.3e-2, with a cusp table on whole degrees (without the
    # corners' hues) by 7.6e-3, on 40 000 such colours.
    assert "aces2" in hdrtm.operators
    for s in (scene, saturated_scene()):
        out = hdrtm.tonemap(s, operator="aces2", output="float32")
        ref = np.clip(aces2_ocio(exposed(s)), 0.0, 1.0)
        np.testing.assert_allclose(out, ref, atol=2e-4, rtol=0)
    # Grey 0.18 ends at the tone scale's 10 cd/m² (0.099999 of the 100 cd/m² peak).
    grey = np.full((8, 8, 3), 2.0, dtype=np.float32)
    out = hdrtm.tonemap(grey, operator="aces2", output="float32")
    np.testing.assert_allclose(out, 0.0999993, atol=1e-6)
    np.testing.assert_allclose(aces2_ocio(np.full((1, 3), 0.18)), 0.0999993, atol=2e-6)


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
    for op in ("agx", "khronos-pbr-neutral", "aces2", "barladian2005-local"):
        assert hdrtm.tonemap(black, operator=op).max() == 0, op


def test_new_operators_match_the_cli_byte_for_byte(
    scene: np.ndarray, tmp_path: Path, hdrtm_bin: Path
) -> None:
    src = tmp_path / "s.pfm"
    hdrtm.write(src, scene)
    for op in ("agx", "khronos-pbr-neutral", "aces2", "barladian2005-local"):
        dst = tmp_path / f"{op}.png"
        subprocess.run([str(hdrtm_bin), str(src), "-o", str(dst), "--operator", op], check=True)
        w, h, rows, _ = png.Reader(bytes=dst.read_bytes()).asRGB8()
        cli = np.array([list(r) for r in rows], dtype=np.uint8).reshape(h, w, 3)
        assert np.array_equal(hdrtm.tonemap(scene, operator=op), cli), op
