"""Property tests: any shape from 1x1, float16/32/64, any strides, NaN/Inf/negative values."""

from __future__ import annotations

import numpy as np
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

import hdrtm

DTYPES = st.sampled_from([np.float16, np.float32, np.float64])
OUTPUTS = {"uint8": (np.uint8, 255), "uint16": (np.uint16, 65535), "float32": (np.float32, 1.0)}


@st.composite
def images(draw: st.DrawFn) -> np.ndarray:
    """An (H, W, 3|4) array, often a non-contiguous view of a bigger one."""
    dtype = draw(DTYPES)
    h = draw(st.integers(1, 24))
    w = draw(st.integers(1, 24))
    c = draw(st.sampled_from([3, 4]))
    # The tiniest positive value exactly representable in the dtype (hypothesis refuses a
    # value that the cast changes): 2^-14 is float16's smallest normal, 2^-100 ≈ 8e-31.
    tiny = 2.0**-14 if dtype == np.float16 else 2.0**-100
    specials = st.sampled_from([np.nan, np.inf, -np.inf, -1.0, 0.0, tiny, 6e4])
    finite = st.floats(0, 6e4, width=16)
    elements = st.one_of(finite, finite, finite, specials)
    layout = draw(st.sampled_from(["c", "f", "slice", "transpose", "flip", "crop"]))
    if layout == "slice":
        big = draw(hnp.arrays(dtype, (2 * h, 2 * w + 1, c + 1), elements=elements))
        return big[::2, 1::2, :c]
    if layout == "crop":  # row-strided, pixel-contiguous
        big = draw(hnp.arrays(dtype, (h + 2, w + 3, c), elements=elements))
        return big[1 : h + 1, 2 : w + 2]
    arr = draw(
        hnp.arrays(dtype, (w, h, c) if layout == "transpose" else (h, w, c), elements=elements)
    )
    if layout == "f":
        return np.asfortranarray(arr)
    if layout == "transpose":
        return arr.transpose(1, 0, 2)
    if layout == "flip":
        return arr[::-1, ::-1]
    return arr


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(img=images(), output=st.sampled_from(sorted(OUTPUTS)))
def test_any_input_maps_into_range_with_the_documented_shape_and_dtype(
    img: np.ndarray, output: str
) -> None:
    out = hdrtm.tonemap(img, output=output)  # type: ignore[call-overload]
    dtype, top = OUTPUTS[output]
    assert out.dtype == dtype
    assert out.shape == img.shape
    assert out.flags.c_contiguous
    if dtype is np.float32:
        assert np.isfinite(out).all()
    assert out.min() >= 0
    assert out.max() <= top
    # The same pixels in a fresh C-contiguous float32 array give the same result.
    np.testing.assert_array_equal(out, hdrtm.tonemap(np.array(img, np.float32), output=output))  # type: ignore[call-overload]


@settings(max_examples=60, deadline=None)
@given(img=images())
def test_estimate_is_defined_for_any_input(img: np.ndarray) -> None:
    e = hdrtm.estimate(img)
    assert (e.width, e.height) == (img.shape[1], img.shape[0])
    assert e.samples >= 1
    assert e.adaptation > 0
    assert np.isfinite(e.adaptation)
    assert e.reinhard_white > 0
    assert e.nonfinite_samples + e.negative_samples <= 2 * e.samples


@settings(max_examples=40, deadline=None)
@given(
    img=images(),
    saturation=st.floats(0, 16),
    display_adaptation=st.floats(0.5, 200),
    max_contrast=st.floats(1, 1000),
)
def test_parameters_within_range_never_fail(
    img: np.ndarray, saturation: float, display_adaptation: float, max_contrast: float
) -> None:
    out = hdrtm.tonemap(
        img,
        output="float32",
        saturation=saturation,
        display_adaptation=display_adaptation,
        max_contrast=max_contrast,
    )
    assert np.isfinite(out).all()
    assert out.min() >= 0
    assert out.max() <= 1
