"""Tagged outputs and gain-map JPEGs, checked with independent readers: Pillow's ImageCms
(LittleCMS) for the embedded profiles, imagecodecs' libultrahdr for the gain maps."""

from __future__ import annotations

import io
from pathlib import Path

import numpy as np
import pytest
from PIL import Image, ImageCms

import hdrtm

ultrahdr = pytest.importorskip("imagecodecs")


def _ramp_scene(tmp_path: Path) -> Path:
    """A (24, 96) scene: luminance rising geometrically over six decades along x, with a
    colour per band of rows (warm and cool greys, white, a saturated orange), so that the
    top columns clip in the SDR rendition."""
    x = np.arange(96, dtype=np.float32)
    lum = np.exp(np.log(1e-2) + x / 95.0 * np.log(1e6)).astype(np.float32)
    tint = np.array(
        [[1.0, 0.9, 0.8], [0.8, 0.9, 1.0], [1.0, 1.0, 1.0], [1.0, 0.3, 0.05]], np.float32
    )
    rows = np.repeat(tint, 6, axis=0)
    img = np.ascontiguousarray(lum[None, :, None] * rows[:, None, :])
    path = tmp_path / "ramp.pfm"
    hdrtm.write(path, img)
    return path


def _profile_name(im: Image.Image) -> str | None:
    icc = im.info.get("icc_profile")
    if not icc:
        return None
    return ImageCms.getProfileDescription(ImageCms.ImageCmsProfile(io.BytesIO(icc))).strip()


@pytest.mark.parametrize(
    ("space", "name"),
    [("srgb", "sRGB IEC61966-2.1"), ("display-p3", "Display P3"), ("rec2020", "Rec.2020")],
)
def test_every_output_names_its_space(tmp_path: Path, space: str, name: str) -> None:
    src = _ramp_scene(tmp_path)
    jpg, png = tmp_path / f"{space}.jpg", tmp_path / f"{space}.png"
    hdrtm.tonemap_file(src, jpg, output_space=space)
    hdrtm.tonemap_file(src, png, output_space=space)
    with Image.open(jpg) as im:
        assert _profile_name(im) == name
    with Image.open(png) as im:
        if space == "srgb":
            # The sRGB chunk with its gAMA/cHRM fallbacks (PNG 11.3.2.5), no profile.
            assert "srgb" in im.info
            assert _profile_name(im) is None
            assert im.info["gamma"] == pytest.approx(0.45455)
            assert im.info["chromaticity"] == pytest.approx(
                (0.3127, 0.329, 0.64, 0.33, 0.3, 0.6, 0.15, 0.06)
            )
        else:
            assert _profile_name(im) == name
    if space != "srgb":
        # cICP (primaries 12: P3-D65, 9: BT.2020) right before the image data.
        data = png.read_bytes()
        at = data.index(b"cICP")
        assert data[at + 4 : at + 8] == bytes(
            [12 if space == "display-p3" else 9, 13 if space == "display-p3" else 1, 0, 1]
        )
        assert at < data.index(b"IDAT")


@pytest.mark.parametrize("space", ["display-p3", "rec2020"])
def test_wide_gamut_outputs_convert_back_to_the_srgb_output(tmp_path: Path, space: str) -> None:
    """LittleCMS converts the wide-gamut PNG back to sRGB: within 2 levels of hdrtm's own
    sRGB output everywhere (every mapped colour is in the sRGB gamut: the mapping clips to
    Rec. 709 before the conversion)."""
    src = _ramp_scene(tmp_path)
    wide, srgb = tmp_path / "wide.png", tmp_path / "srgb.png"
    hdrtm.tonemap_file(src, wide, output_space=space)
    hdrtm.tonemap_file(src, srgb)
    with Image.open(wide) as im:
        icc = im.info["icc_profile"]
        back = ImageCms.profileToProfile(
            im.convert("RGB"),
            ImageCms.ImageCmsProfile(io.BytesIO(icc)),
            ImageCms.createProfile("sRGB"),
            renderingIntent=ImageCms.Intent.RELATIVE_COLORIMETRIC,
        )
    assert back is not None
    got = np.asarray(back, dtype=np.int16)
    want = np.asarray(Image.open(srgb).convert("RGB"), dtype=np.int16)
    assert got.shape == want.shape
    # Rec. 2020's 8-bit BT.709 curve has a linear toe: one code near black is 2.8 sRGB
    # levels, so its round trip is allowed 3 levels there.
    tol = 2 if space == "display-p3" else np.where(want.max(axis=-1) < 8, 3, 2)[..., None]
    assert np.all(np.abs(got - want) <= tol)
    # And the pixels did change: a wide-gamut file is not an sRGB file relabelled.
    assert np.abs(np.asarray(Image.open(wide).convert("RGB"), np.int16) - want).max() > 5


def _scan(jpeg: bytes) -> bytes:
    """The bytes from the first SOS marker to the first EOI: the entropy-coded image."""
    start = jpeg.index(b"\xff\xda")
    return jpeg[start : jpeg.index(b"\xff\xd9", start) + 2]


# A white (cd/m²) at luminance 10 of the ramp ( x  179), so that its top third clips in SDR.
WHITE = 1790.0


def test_gain_map_jpeg_is_read_by_libultrahdr(tmp_path: Path) -> None:
    src = _ramp_scene(tmp_path)
    plain, gm = tmp_path / "plain.jpg", tmp_path / "gm.jpg"
    hdrtm.tonemap_file(src, plain, white=WHITE)
    hdrtm.tonemap_file(src, gm, gain_map=True, hdr_headroom=2.0, white=WHITE)
    data = gm.read_bytes()
    assert data == hdrtm.gain_map_jpeg(src, hdr_headroom=2.0, white=WHITE)
    assert ultrahdr.ultrahdr_check(data)

    # The primary is the plain JPEG: the same entropy-coded scan, the same pixels.
    assert _scan(data) == _scan(plain.read_bytes())
    sdr = np.asarray(Image.open(io.BytesIO(data)).convert("RGB"))
    assert np.array_equal(sdr, np.asarray(Image.open(plain)))

    hdr = ultrahdr.ultrahdr_decode(data).astype(np.float64)[..., :3]
    assert hdr.shape == sdr.shape
    weights = np.array([0.2126, 0.7152, 0.0722])
    y_hdr = hdr @ weights
    sdr_lin = np.where(
        sdr / 255 <= 0.04045, sdr / 255 / 12.92, ((sdr / 255 + 0.055) / 1.055) ** 2.4
    )
    y_sdr = sdr_lin @ weights

    # Below the knee (half SDR white) the HDR rendition is the SDR one (8-bit gain map and
    # JPEG: 6 %). Pixels within 25 levels of a clip are left out: JPEG's error moves a
    # clipped 255 there to 249, and the gain meant for it then lands on an unclipped code.
    dark = (sdr.max(axis=-1) < 230) & (y_sdr < 0.4)
    assert dark.sum() > 500
    assert np.allclose(y_hdr[dark], y_sdr[dark], rtol=0.06, atol=2e-3)

    # What the SDR rendition clips keeps its order and its detail: per row, along the
    # ramp, the HDR luminance of clipped pixels rises (to 2 % JPEG noise) to well above SDR
    # white and stays below the 2-stop peak (4x).
    clipped = np.all(sdr == 255, axis=-1)
    assert clipped.sum() >= 24 * 20
    detailed = 0
    for row in range(24):
        cols = np.flatnonzero(clipped[row])
        values = y_hdr[row, cols]
        assert np.all(np.diff(values) > -0.02 * values[1:]), values
        # Detail: the clipped columns span from about SDR white to near the 4x peak, and
        # below 90 % of the peak each is brighter than the last. Above it the curve packs
        # the many scene stops left into the last fraction of a stop, where the 8-bit gain
        # codes and the decoder's half floats run out of distinct values (ties, no reversal).
        # The orange rows' red is clipped at the peak (per channel, as SDR clips at white):
        # their luminance tops out lower.
        assert values.min() > 0.9
        assert values.max() > (3.0 if row < 18 else 2.5)
        low = values[values < 0.9 * values.max()]
        assert np.all(np.diff(low) > 0), low
        detailed += low.size >= 3
        assert values.max() <= 4.0 * 1.05
    # The grey rows (18 of 24) clip from about SDR white; the orange ones only once their
    # luminance is already near the peak.
    assert detailed >= 18
    # The design puts the brightest pixel at 0.98 x 2^headroom (3.92 here); the 8-bit map,
    # JPEG and Rec. 709 weights in place of the operator's leave it within 10 %.
    assert y_hdr.max() >= 0.9 * 0.98 * 4.0


def test_gain_map_default_headroom_and_refusals(tmp_path: Path) -> None:
    src = _ramp_scene(tmp_path)
    # The default headroom is log2 of the curve's T at the 99.9th percentile, bounded to
    # 1-3 stops: the six-decade ramp reaches far above SDR white (3 stops); a ramp over one
    # decade stays near it (1 stop); one over two decades lands between (1.59 stops).
    assert b'hdrgm:HDRCapacityMax="3.000000"' in hdrtm.gain_map_jpeg(src)
    for decades, stops in [(1.0, b"1.000000"), (2.0, b"1.586570")]:
        lum = (10 ** (decades * np.linspace(0, 1, 96, dtype=np.float32))).astype(np.float32)
        flat = tmp_path / "flat.pfm"
        hdrtm.write(flat, np.ascontiguousarray(np.broadcast_to(lum[None, :, None], (8, 96, 3))))
        assert b'hdrgm:HDRCapacityMax="' + stops + b'"' in hdrtm.gain_map_jpeg(flat)
    with pytest.raises(ValueError, match="JPEG"):
        hdrtm.tonemap_file(src, tmp_path / "x.png", gain_map=True)
    with pytest.raises(ValueError, match="hdr_headroom needs gain_map=True or output_space"):
        hdrtm.tonemap_file(src, tmp_path / "x.jpg", hdr_headroom=2.0)
    with pytest.raises(ValueError, match="output_space"):
        hdrtm.tonemap_file(src, tmp_path / "x.jpg", output_space="adobe-rgb")
    assert not (tmp_path / "x.png").exists()
    assert not (tmp_path / "x.jpg").exists()


def test_gain_map_restores_the_highlights_of_a_corpus_scene(corpus: Path) -> None:
    """Ward's Desk: its SDR rendition compresses the lamp and the glass into the last few
    levels below white (W = inf); the gain map's HDR rendition spreads them over the default
    3 stops (8 x SDR white) in the scene's order."""
    from scipy.stats import spearmanr

    src = corpus / "radiance/Desk_oBA2.hdr"
    data = hdrtm.gain_map_jpeg(src)
    assert b'hdrgm:HDRCapacityMax="3.000000"' in data
    hdr = ultrahdr.ultrahdr_decode(data).astype(np.float64)[..., :3]
    sdr = np.asarray(Image.open(io.BytesIO(data)).convert("RGB")) / 255
    sdr_lin = np.where(sdr <= 0.04045, sdr / 12.92, ((sdr + 0.055) / 1.055) ** 2.4)
    weights = np.array([0.2126, 0.7152, 0.0722])
    y_hdr, y_sdr = hdr @ weights, sdr_lin @ weights
    # Peak: the design's 0.98 x 8 = 7.84 (measured 7.57 through the 8-bit map and JPEG).
    assert y_hdr.max() >= 0.9 * 0.98 * 8
    # Below the knee the renditions agree (JPEG noise: 99 % of pixels within 10 %).
    below = y_sdr < 0.4
    rel = np.abs(y_hdr[below] - y_sdr[below]) / np.maximum(y_sdr[below], 2e-3)
    assert np.percentile(rel, 99) < 0.10
    # What SDR packs into its top levels keeps the scene's order in the HDR rendition
    # (Spearman 0.998 measured; the SDR rendition itself only 0.42 there).
    scene = np.asarray(hdrtm.read(src)[0], np.float64)[..., :3] @ np.array([0.252, 0.664, 0.084])
    top = y_sdr > 0.85
    assert top.sum() > 10_000
    assert spearmanr(scene[top], y_hdr[top])[0] > 0.99
    assert spearmanr(scene[top], y_sdr[top])[0] < 0.8


def _pq(y: np.ndarray) -> np.ndarray:
    """SMPTE ST 2084's inverse EOTF of luminance over 10 000 cd/m², by hand."""
    m1, m2 = 2610 / 16384, 2523 / 4096 * 128
    c1, c2, c3 = 3424 / 4096, 2413 / 4096 * 32, 2392 / 4096 * 32
    p = np.clip(y, 0, 1) ** m1
    return ((c1 + c2 * p) / (1 + c3 * p)) ** m2


def _png16(path: Path) -> np.ndarray:
    import png

    w, h, rows, info = png.Reader(bytes=path.read_bytes()).read()
    assert info["bitdepth"] == 16
    return np.vstack([np.asarray(r, np.uint16) for r in rows]).reshape(h, w, 3) / 65535


def test_hdr_pngs_follow_st2084_and_hlg_at_203_cd_m2(tmp_path: Path) -> None:
    """The PQ and HLG PNGs hold the HDR rendition in absolute luminance, SDR white at
    203 cd/m² (BT.2408). Below the knee the HDR rendition is the SDR one, so there the
    16-bit Rec. 2020 SDR output, decoded, times 203 cd/m² and encoded by a hand-coded PQ
    (and colour-science's ST 2084 and BT.2100 HLG), is what the files must hold."""
    colour = pytest.importorskip("colour")
    src = _ramp_scene(tmp_path)
    pq, hlg, sdr = tmp_path / "pq.png", tmp_path / "hlg.png", tmp_path / "sdr.png"
    hdrtm.tonemap_file(src, pq, output_space="rec2100-pq")
    hdrtm.tonemap_file(src, hlg, output_space="rec2100-hlg")
    hdrtm.tonemap_file(src, sdr, output_space="rec2020", bit_depth=16)
    for path, transfer in [(pq, 16), (hlg, 18)]:
        data = path.read_bytes()
        at = data.index(b"cICP")
        assert data[at + 4 : at + 8] == bytes([9, transfer, 0, 1])
        with Image.open(path) as im:
            assert _profile_name(im) == ("Rec.2020 PQ" if transfer == 16 else "Rec.2020 HLG")
    e_pq, e_hlg, e_sdr = _png16(pq), _png16(hlg), _png16(sdr)
    # BT.2020's SDR curve (table 4), inverted.
    a, b = 1.09929682680944, 0.018053968510807
    lin = np.where(e_sdr < 4.5 * b, e_sdr / 4.5, ((e_sdr + (a - 1)) / a) ** (1 / 0.45))
    y = lin @ np.array([0.2627, 0.6780, 0.0593])
    below = (lin.max(axis=-1) < 0.95) & (y < 0.4) & (y > 1e-3)
    assert below.sum() > 500
    want = _pq(203 * lin / 10_000)
    assert np.allclose(want, colour.models.eotf_inverse_ST2084(203 * lin), atol=1e-9)
    # 16-bit quantisation of both files: within 5e-4 of full scale (33 codes at the dark
    # end, where PQ is steepest; 1-2 codes above 1 cd/m²).
    assert np.abs(e_pq - want)[below].max() < 5e-4
    with np.errstate(invalid="ignore"):  # colour evaluates both branches of its np.where
        want_hlg = colour.models.eotf_inverse_BT2100_HLG(203 * lin)
    assert np.abs(e_hlg - want_hlg)[below].max() < 5e-4
    # Above it, the highlights: PQ decoded by colour-science peaks at 0.98 x 8 x 203 =
    # 1591 cd/m² (the default 3 stops); HLG's headroom is capped at its 1000 cd/m²
    # display's peak (signal 1.0). Each row rises along the ramp.
    nits = colour.models.eotf_ST2084(e_pq) @ np.array([0.2627, 0.6780, 0.0593])
    assert nits.max() == pytest.approx(0.98 * 8 * 203, rel=0.01)
    assert np.all(np.diff(nits, axis=1) >= -1e-3 * nits[:, 1:])
    assert e_hlg.max() == pytest.approx(1.0, abs=1e-4)
    with pytest.raises(ValueError, match="16-bit PNG"):
        hdrtm.tonemap_file(src, tmp_path / "x.jpg", output_space="rec2100-pq")
    assert not (tmp_path / "x.jpg").exists()


# Display P3's primaries and D65 white, as an RGBE PRIMARIES= line gives them.
P3_PRIMARIES = "0.680 0.320 0.265 0.690 0.150 0.060 0.3127 0.3290"


def _write_rgbe(path: Path, rgb: np.ndarray, primaries: str) -> None:
    """A flat (uncompressed) Radiance picture of `rgb` (H, W, 3) with a PRIMARIES= line,
    encoded as Radiance's setcolr does (mantissas of the frexp of the largest component)."""
    h, w, _ = rgb.shape
    top = rgb.max(axis=-1)
    frac, exp = np.frexp(top)
    scale = np.where(top > 1e-32, frac * 256.0 / np.maximum(top, 1e-32), 0.0)
    px = np.zeros((h, w, 4), np.uint8)
    px[..., :3] = np.clip(rgb * scale[..., None], 0, 255).astype(np.uint8)
    px[..., 3] = np.where(top > 1e-32, exp + 128, 0).astype(np.uint8)
    head = f"#?RADIANCE\nFORMAT=32-bit_rle_rgbe\nPRIMARIES= {primaries}\n\n-Y {h} +X {w}\n"
    path.write_bytes(head.encode() + px.tobytes())


def _lab_d65(png: Path) -> np.ndarray:
    """CIELAB (D65 white) of a PNG's pixels, by LittleCMS from the PNG's own profile."""
    with Image.open(png) as im:
        icc = im.info["icc_profile"]
        lab = ImageCms.profileToProfile(
            im.convert("RGB"),
            ImageCms.ImageCmsProfile(io.BytesIO(icc)),
            ImageCms.createProfile("LAB", colorTemp=6500),
            renderingIntent=ImageCms.Intent.ABSOLUTE_COLORIMETRIC,
            outputMode="LAB",
        )
    assert lab is not None
    # Pillow's LAB: L over 0..255, a and b as signed bytes.
    v = np.asarray(lab)
    ab = v[..., 1:].astype(np.uint8).view(np.int8).astype(np.float64)
    return np.concatenate([v[..., :1] * 100.0 / 255.0, ab], -1)


def test_a_p3_render_keeps_its_chroma_through_the_wide_working_space(tmp_path: Path) -> None:
    """A Display P3 picture (RGBE PRIMARIES=): P3's pure green and a grey ramp, mapped with a
    fixed adaptation and white (so that both runs share one curve, and the green lands in the
    mid-tones). In the wide working space (the default) the Display P3 output's green stays
    pure and LittleCMS reads it as more saturated than when the input is clipped to Rec. 709
    first (sRGB green at best), at the same lightness; the greys are the same either way."""
    w = 32
    rgb = np.zeros((4, w, 3), np.float32)
    rgb[:2, :] = np.exp(np.linspace(np.log(0.01), np.log(1.0), w))[None, :, None]
    rgb[2:, :, 1] = 0.3
    src = tmp_path / "p3.hdr"
    _write_rgbe(src, rgb, P3_PRIMARIES)
    wide, clip = tmp_path / "wide.png", tmp_path / "clip.png"
    fixed = {"adaptation": 50.0, "white": 1000.0}
    hdrtm.tonemap_file(src, wide, output_space="display-p3", **fixed)
    hdrtm.tonemap_file(src, clip, output_space="display-p3", working_space="rec709", **fixed)
    green = np.asarray(Image.open(wide).convert("RGB"), np.int16)[2:]
    assert green[..., 1].min() > 100
    assert green[..., [0, 2]].max() <= 3
    a, b = _lab_d65(wide), _lab_d65(clip)
    green_a = np.hypot(a[2:, :, 1], a[2:, :, 2]).mean()
    green_b = np.hypot(b[2:, :, 1], b[2:, :, 2]).mean()
    assert green_a > green_b + 10.0, (green_a, green_b)
    assert np.abs(a[2:, :, 0] - b[2:, :, 0]).max() <= 3.0
    assert np.abs(a[:2] - b[:2]).max() <= 1.5
    with pytest.raises(ValueError, match="working_space"):
        hdrtm.tonemap_file(src, tmp_path / "x.png", working_space="acescg")
    assert not (tmp_path / "x.png").exists()


def test_gamut_mapping_compress_keeps_saturated_steps_apart(tmp_path: Path) -> None:
    """A ramp from grey to P3's pure green (RGBE PRIMARIES=) into sRGB: every gamut mapping
    keeps the grey end as it is, and 'compress' gives more distinct colours than
    'toward-grey' (the default) and 'clip' to the steps that leave sRGB, which those two pile
    onto sRGB's boundary."""
    w = 96
    t = np.linspace(0.0, 1.0, w, dtype=np.float32)
    rgb = np.zeros((2, w, 3), np.float32)
    rgb[..., 0] = 0.3 * (1.0 - t)
    rgb[..., 1] = 0.3
    rgb[..., 2] = 0.3 * (1.0 - t)
    src = tmp_path / "ramp.hdr"
    _write_rgbe(src, rgb, P3_PRIMARIES)
    fixed = {"adaptation": 50.0, "white": 1000.0}
    out = {}
    for m in ["toward-grey", "compress", "clip"]:
        hdrtm.tonemap_file(src, tmp_path / f"{m}.png", gamut_mapping=m, **fixed)
        out[m] = np.asarray(Image.open(tmp_path / f"{m}.png").convert("RGB"), np.int16)
    hdrtm.tonemap_file(src, tmp_path / "default.png", **fixed)
    default = np.asarray(Image.open(tmp_path / "default.png").convert("RGB"), np.int16)
    assert np.array_equal(default, out["toward-grey"])
    # The grey end (under the compression's threshold): the same under all three.
    for m in ["compress", "clip"]:
        assert np.array_equal(out[m][:, :8], out["toward-grey"][:, :8]), m
    distinct = {m: len({tuple(p) for p in v[0, w // 2 :]}) for m, v in out.items()}
    assert distinct["compress"] > distinct["toward-grey"], distinct
    assert distinct["compress"] > distinct["clip"], distinct
    with pytest.raises(ValueError, match="gamut_mapping"):
        hdrtm.tonemap_file(src, tmp_path / "x.png", gamut_mapping="perceptual")
    assert not (tmp_path / "x.png").exists()
