"""The Python API: parameters, estimates, outputs, alpha, layouts and module metadata."""

from __future__ import annotations

import pickle

import numpy as np
import pytest

import hdrtm

PARAM_DEFAULTS = {
    "display_adaptation": 20.0,
    "max_contrast": 100.0,
    "display_max": 100.0,
    "white_display": 0.98,
    "sample_fraction": 0.01,
    "white_percentile": 99.0,
    "dark_adaptation_divisor": 20.0,
    "dark_white_divisor": 100.0,
    "log_offset": 2.3e-5,
    "luminance_weights": (0.252, 0.664, 0.084),
    "luminance_scale": None,
    "saturation": 1.0,
    "adaptation": None,
    "white": None,
}

ESTIMATE_FIELDS = [
    "width",
    "height",
    "luminance_scale",
    "adaptation_initial",
    "adaptation",
    "white_initial",
    "dark_threshold",
    "white_display_initial",
    "reinhard_white",
    "white_physical",
    "gamma_w",
    "gamma_d",
    "multiplier",
    "grid_step",
    "samples",
    "samples_used",
    "samples_excluded",
    "nonfinite_samples",
    "negative_samples",
    "adaptation_fixed",
    "white_fixed",
    "histogram",
]


def test_module_metadata() -> None:
    assert hdrtm.__version__ == "0.1.0"
    assert hdrtm.operators[0] == "barladian2005"
    assert "reinhard2002-local" in hdrtm.operators
    assert hdrtm.DEFAULT_LUMINANCE_SCALE == 179.0
    assert issubclass(hdrtm.FormatError, ValueError)
    assert issubclass(hdrtm.LimitError, ValueError)


def test_params_defaults_are_the_rust_defaults() -> None:
    p = hdrtm.Params()
    assert p.to_dict() == PARAM_DEFAULTS
    for name, value in PARAM_DEFAULTS.items():
        assert getattr(p, name) == value
    assert "white_display=0.98" in repr(p)


def test_params_replace_eq_and_pickle() -> None:
    p = hdrtm.Params(max_contrast=50, luminance_weights=[0.3, 0.6, 0.1])
    assert p.max_contrast == 50.0
    assert p.luminance_weights == (0.3, 0.6, 0.1)
    q = p.replace(saturation=0.5, adaptation=12.0)
    assert (q.saturation, q.adaptation, q.max_contrast) == (0.5, 12.0, 50.0)
    assert p.saturation == 1.0  # frozen: replace makes a copy
    assert q != p
    assert q.replace(saturation=1.0, adaptation=None) == p
    assert pickle.loads(pickle.dumps(q)) == q
    with pytest.raises(AttributeError):
        p.max_contrast = 3.0  # type: ignore[misc]


@pytest.mark.parametrize(
    ("name", "value"),
    [
        ("white_display", 1.5),
        ("sample_fraction", 0.0),
        ("max_contrast", 0.5),
        ("display_adaptation", float("nan")),
        ("luminance_scale", -1.0),
        ("saturation", 17.0),
        ("white_percentile", 101.0),
    ],
)
def test_params_out_of_range_raise_value_error_naming_the_field(name: str, value: float) -> None:
    with pytest.raises(ValueError, match=name):
        hdrtm.Params(**{name: value})
    with pytest.raises(ValueError, match=name):
        hdrtm.Params().replace(**{name: value})


def test_params_wrong_types_and_unknown_names_raise_type_error() -> None:
    with pytest.raises(TypeError, match="no_such_field"):
        hdrtm.Params(no_such_field=1)  # type: ignore[call-arg]
    with pytest.raises(TypeError, match="max_contrast"):
        hdrtm.Params(max_contrast="high")  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="luminance_weights"):
        hdrtm.Params(luminance_weights=(1.0, 2.0))  # type: ignore[arg-type]


def test_estimate_has_every_field_and_compares_by_value(scene: np.ndarray) -> None:
    e = hdrtm.estimate(scene)
    d = e.to_dict()
    assert list(d) == ESTIMATE_FIELDS
    for name in ESTIMATE_FIELDS:
        assert getattr(e, name) == d[name]
    assert (e.width, e.height) == (53, 37)
    assert e.luminance_scale == 179.0
    assert e.samples > 0
    assert e.params == hdrtm.Params()
    assert e == hdrtm.estimate(scene)
    assert e != hdrtm.estimate(scene, display_adaptation=30)
    assert repr(e).startswith("Estimate(width=53, height=37, luminance_scale=179.0,")
    with pytest.raises(AttributeError):
        e.adaptation = 1.0  # type: ignore[misc]


def test_estimate_reapplied_as_params_reproduces_the_mapping(scene: np.ndarray) -> None:
    e = hdrtm.estimate(scene, display_adaptation=25, luminance_scale=50)
    direct = hdrtm.tonemap(scene, display_adaptation=25, luminance_scale=50)
    again = hdrtm.tonemap(scene, params=e)
    np.testing.assert_array_equal(direct, again)
    fixed = e.fixed_params()
    assert (fixed.adaptation, fixed.white, fixed.luminance_scale) == (
        e.adaptation,
        e.white_initial,
        50.0,
    )
    assert fixed.display_adaptation == 25.0
    # Fixed parameters need no sampling: the estimate of another image is the same.
    other = scene[::2, ::3] * 10
    assert hdrtm.estimate(other, params=e).adaptation == e.adaptation
    # A brighter image mapped with the first one's estimate comes out brighter.
    assert hdrtm.tonemap(other, params=e).mean() > hdrtm.tonemap(scene[::2, ::3], params=e).mean()


def test_params_argument_forms(scene: np.ndarray) -> None:
    a = hdrtm.tonemap(scene, params=hdrtm.Params(max_contrast=40))
    b = hdrtm.tonemap(scene, params={"max_contrast": 40})
    c = hdrtm.tonemap(scene, max_contrast=40)
    d = hdrtm.tonemap(scene, params=hdrtm.Params(max_contrast=10), max_contrast=40)
    for x in (b, c, d):
        np.testing.assert_array_equal(a, x)
    assert not np.array_equal(a, hdrtm.tonemap(scene))
    with pytest.raises(TypeError, match="params"):
        hdrtm.tonemap(scene, params=42)  # type: ignore[arg-type]


@pytest.mark.parametrize(
    ("output", "dtype", "top"),
    [("uint8", np.uint8, 255), ("uint16", np.uint16, 65535), ("float32", np.float32, 1.0)],
)
def test_output_types(scene: np.ndarray, output: str, dtype: type, top: float) -> None:
    out = hdrtm.tonemap(scene, output=output)  # type: ignore[call-overload]
    assert out.dtype == dtype
    assert out.shape == scene.shape
    assert out.flags.c_contiguous
    assert out.flags.writeable
    assert out.min() >= 0
    assert out.max() <= top
    assert out.max() > 0


def test_uint8_and_float32_agree_through_the_srgb_encode(scene: np.ndarray) -> None:
    lin = hdrtm.tonemap(scene, output="float32").astype(np.float64)
    srgb = np.where(lin <= 0.0031308, 12.92 * lin, 1.055 * lin ** (1 / 2.4) - 0.055)
    u8 = hdrtm.tonemap(scene)
    assert np.abs(np.round(srgb * 255) - u8).max() <= 1


def test_alpha_passes_through(scene: np.ndarray) -> None:
    alpha = np.linspace(0, 1, scene.shape[0] * scene.shape[1], dtype=np.float32)
    rgba = np.concatenate([scene, alpha.reshape((*scene.shape[:2], 1))], axis=2)
    out = hdrtm.tonemap(rgba, output="float32")
    assert out.shape == rgba.shape
    np.testing.assert_array_equal(out[..., 3], rgba[..., 3])
    np.testing.assert_array_equal(out[..., :3], hdrtm.tonemap(scene, output="float32"))
    u8 = hdrtm.tonemap(rgba)
    np.testing.assert_array_equal(u8[..., 3], np.floor(rgba[..., 3] * 255 + 0.5).astype(np.uint8))


def test_input_is_not_modified_and_may_be_read_only(scene: np.ndarray) -> None:
    before = scene.copy()
    ro = scene.copy()
    ro.flags.writeable = False
    np.testing.assert_array_equal(hdrtm.tonemap(ro), hdrtm.tonemap(scene))
    np.testing.assert_array_equal(scene, before)


def test_layouts_and_dtypes_give_the_same_result(scene: np.ndarray) -> None:
    ref = hdrtm.tonemap(scene)
    big = np.full((60, 80, 5), 7.0, np.float32)
    big[10:47, 20:73, 1:4] = scene
    crop = big[10:47, 20:73, 1:4]  # rows contiguous? no: pixel stride 5
    crop3 = np.ascontiguousarray(big[..., 1:4])[10:47, 20:73]  # row-strided float32 view
    assert not crop3.flags.c_contiguous
    variants = [
        np.asfortranarray(scene),
        crop,
        crop3,
        scene.astype(np.float64),
        scene.astype(">f4"),
        np.ascontiguousarray(scene.transpose(1, 0, 2)).transpose(1, 0, 2),
        scene.tolist(),
    ]
    for v in variants:
        np.testing.assert_array_equal(hdrtm.tonemap(v), ref)
    half = scene.astype(np.float16)
    np.testing.assert_array_equal(hdrtm.tonemap(half), hdrtm.tonemap(half.astype(np.float32)))
    flipped = scene[::-1]
    np.testing.assert_array_equal(hdrtm.tonemap(flipped), hdrtm.tonemap(flipped.copy()))
    assert hdrtm.estimate(crop3) == hdrtm.estimate(scene)


def test_read_write_round_trip(tmp_path, scene: np.ndarray) -> None:  # type: ignore[no-untyped-def]
    for ext in ("exr", "pfm"):
        path = tmp_path / f"scene.{ext}"
        hdrtm.write(path, scene)
        back, meta = hdrtm.read(path)
        assert back.dtype == np.float32
        assert meta["format"] == ext
        assert (meta["width"], meta["height"], meta["channels"]) == (53, 37, 3)
        np.testing.assert_array_equal(back, scene)
    hdrtm.write(tmp_path / "scene.hdr", scene.astype(np.float64))
    back, meta = hdrtm.read(str(tmp_path / "scene.hdr"))
    assert meta["format"] == "rgbe"
    assert meta["luminance_scale"] is None
    np.testing.assert_allclose(back, scene, rtol=2e-2)


def test_write_ldr(tmp_path, scene: np.ndarray) -> None:  # type: ignore[no-untyped-def]
    png = pytest.importorskip("png")
    u16 = hdrtm.tonemap(scene, output="uint16")
    hdrtm.write(tmp_path / "a.png", u16)
    with open(tmp_path / "a.png", "rb") as f:
        w, h, rows, info = png.Reader(file=f).read()
        pixels = np.array(list(rows)).reshape(u16.shape)
    assert (w, h, info["bitdepth"], info["planes"]) == (53, 37, 16, 3)
    np.testing.assert_array_equal(pixels, u16)
    hdrtm.write(tmp_path / "a.jpg", hdrtm.tonemap(scene), quality=80)
    assert (tmp_path / "a.jpg").read_bytes()[:2] == b"\xff\xd8"
    with pytest.raises(ValueError, match=r"floating-point samples go to \.exr"):
        hdrtm.write(tmp_path / "b.png", scene)
    with pytest.raises(ValueError, match="uint8"):
        hdrtm.write(tmp_path / "b.exr", hdrtm.tonemap(scene))
    with pytest.raises(ValueError, match="extension"):
        hdrtm.write(tmp_path / "b.tiff", scene)
    assert not (tmp_path / "b.png").exists()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a.jpg", "a.png"]


def test_exposure_header_sets_the_luminance_scale(tmp_path, scene: np.ndarray) -> None:  # type: ignore[no-untyped-def]
    plain = tmp_path / "plain.hdr"
    hdrtm.write(plain, scene)
    first, rest = plain.read_bytes().split(b"\n", 1)
    exposed = tmp_path / "exposed.hdr"
    exposed.write_bytes(first + b"\nEXPOSURE=2\n" + rest)
    _, meta = hdrtm.read(exposed)
    assert meta["luminance_scale"] == 179.0 / 2
    est = hdrtm.tonemap_file(exposed, tmp_path / "o.png")
    assert est.luminance_scale == 179.0 / 2
    assert hdrtm.tonemap_file(exposed, tmp_path / "o.png", luminance_scale=5).luminance_scale == 5
