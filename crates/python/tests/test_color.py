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

    # Where the SDR rendition clips no channel the HDR rendition is the SDR one (8-bit gain
    # map and JPEG: 6 %). Pixels within 25 levels of a clip are left out: JPEG's error moves
    # a clipped 255 there to 249, and the gain meant for it then lands on an unclipped code.
    dark = sdr.max(axis=-1) < 230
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
        # below 90 % of the peak each is brighter than the last. Above it the roll-off packs
        # the many scene stops left into the last fraction of a stop, where the 8-bit gain
        # codes and the decoder's half floats run out of distinct values (ties, no reversal).
        assert values.min() > 0.9
        assert values.max() > 3.0
        low = values[values < 0.9 * 4.0]
        assert np.all(np.diff(low) > 0), low
        detailed += low.size >= 3
        assert values.max() <= 4.0 * 1.05
    # The grey rows (18 of 24) clip from about SDR white; the orange ones only once their
    # luminance is already near the peak.
    assert detailed >= 18
    assert y_hdr.max() > 3.0


def test_gain_map_default_headroom_and_refusals(tmp_path: Path) -> None:
    src = _ramp_scene(tmp_path)
    # The estimated white sits near the ramp's top: its 99.9th percentile is under 2 x SDR
    # white, and the default headroom is the lower bound, 1 stop. With the white 4 decades
    # down, the top third is far above 8 x SDR white: the upper bound, 3 stops.
    assert b'hdrgm:HDRCapacityMax="1.000000"' in hdrtm.gain_map_jpeg(src)
    assert b'hdrgm:HDRCapacityMax="3.000000"' in hdrtm.gain_map_jpeg(src, white=WHITE)
    with pytest.raises(ValueError, match="JPEG"):
        hdrtm.tonemap_file(src, tmp_path / "x.png", gain_map=True)
    with pytest.raises(ValueError, match="hdr_headroom"):
        hdrtm.tonemap_file(src, tmp_path / "x.jpg", hdr_headroom=2.0)
    with pytest.raises(ValueError, match="output_space"):
        hdrtm.tonemap_file(src, tmp_path / "x.jpg", output_space="adobe-rgb")
    assert not (tmp_path / "x.png").exists()
    assert not (tmp_path / "x.jpg").exists()
