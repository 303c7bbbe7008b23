# Type stubs of the Rust extension hdrtm._hdrtm (crates/python/src), re-exported by hdrtm.
# The docstrings live in the Rust code and are shown at run time.

from collections.abc import Mapping, Sequence
from os import PathLike
from typing import Any, Literal, TypedDict, final, overload

import numpy as np
import numpy.typing as npt
from typing_extensions import TypeAlias, Unpack

__all__ = [
    "DEFAULT_LUMINANCE_SCALE",
    "Estimate",
    "FormatError",
    "LimitError",
    "Params",
    "__version__",
    "_run_cli",
    "estimate",
    "estimate_file",
    "filter_estimates",
    "gain_map_jpeg",
    "operators",
    "read",
    "tonemap",
    "tonemap_file",
    "tonemap_video",
    "write",
]

__version__: str
operators: tuple[str, ...]
DEFAULT_LUMINANCE_SCALE: float

_Path: TypeAlias = str | PathLike[str]
_Float: TypeAlias = np.float16 | np.float32 | np.float64

class _Overrides(TypedDict, total=False):
    display_adaptation: float
    max_contrast: float
    display_max: float
    white_display: float
    sample_fraction: float
    white_percentile: float
    dark_adaptation_divisor: float
    dark_white_divisor: float
    log_offset: float
    luminance_weights: tuple[float, float, float]
    saturation: float
    adaptation: float | None
    white: float | None

class _AllFields(_Overrides, total=False):
    luminance_scale: float | None

class FormatError(ValueError): ...
class LimitError(ValueError): ...

@final
class Params:
    def __new__(cls, **kwargs: Unpack[_AllFields]) -> Params: ...
    @property
    def display_adaptation(self) -> float: ...
    @property
    def max_contrast(self) -> float: ...
    @property
    def display_max(self) -> float: ...
    @property
    def white_display(self) -> float: ...
    @property
    def sample_fraction(self) -> float: ...
    @property
    def white_percentile(self) -> float: ...
    @property
    def dark_adaptation_divisor(self) -> float: ...
    @property
    def dark_white_divisor(self) -> float: ...
    @property
    def log_offset(self) -> float: ...
    @property
    def luminance_weights(self) -> tuple[float, float, float]: ...
    @property
    def luminance_scale(self) -> float | None: ...
    @property
    def saturation(self) -> float: ...
    @property
    def adaptation(self) -> float | None: ...
    @property
    def white(self) -> float | None: ...
    def to_dict(self) -> dict[str, Any]: ...
    def replace(self, **changes: Unpack[_AllFields]) -> Params: ...
    def __eq__(self, other: object, /) -> bool: ...
    def __ne__(self, other: object, /) -> bool: ...
    def __getnewargs_ex__(self) -> tuple[tuple[()], dict[str, Any]]: ...

@final
class Estimate:
    @property
    def width(self) -> int: ...
    @property
    def height(self) -> int: ...
    @property
    def luminance_scale(self) -> float: ...
    @property
    def adaptation_initial(self) -> float: ...
    @property
    def adaptation(self) -> float: ...
    @property
    def white_initial(self) -> float: ...
    @property
    def dark_threshold(self) -> float: ...
    @property
    def white_display_initial(self) -> float: ...
    @property
    def reinhard_white(self) -> float: ...
    @property
    def white_physical(self) -> float: ...
    @property
    def gamma_w(self) -> float: ...
    @property
    def gamma_d(self) -> float: ...
    @property
    def multiplier(self) -> float: ...
    @property
    def grid_step(self) -> int: ...
    @property
    def samples(self) -> int: ...
    @property
    def samples_used(self) -> int: ...
    @property
    def samples_excluded(self) -> int: ...
    @property
    def nonfinite_samples(self) -> int: ...
    @property
    def negative_samples(self) -> int: ...
    @property
    def adaptation_fixed(self) -> bool: ...
    @property
    def white_fixed(self) -> bool: ...
    @property
    def histogram(self) -> bool: ...
    @property
    def params(self) -> Params: ...
    def fixed_params(self) -> Params: ...
    def to_dict(self) -> dict[str, Any]: ...
    def to_json(self) -> str: ...
    @staticmethod
    def from_json(text: str) -> Estimate: ...
    def __reduce__(self) -> tuple[Any, tuple[str]]: ...
    def __eq__(self, other: object, /) -> bool: ...
    def __ne__(self, other: object, /) -> bool: ...

_ParamsArg: TypeAlias = Params | Estimate | Mapping[str, Any] | None

@overload
def tonemap(
    rgb: npt.ArrayLike,
    *,
    params: _ParamsArg = None,
    output: Literal["uint8"] = "uint8",
    luminance_scale: float | None = None,
    supersample: int = 1,
    operator: str = "barladian2005",
    operator_params: dict[str, float | tuple[float, float] | None] | None = None,
    **overrides: Unpack[_Overrides],
) -> npt.NDArray[np.uint8]: ...
@overload
def tonemap(
    rgb: npt.ArrayLike,
    *,
    params: _ParamsArg = None,
    output: Literal["uint16"],
    luminance_scale: float | None = None,
    supersample: int = 1,
    operator: str = "barladian2005",
    operator_params: dict[str, float | tuple[float, float] | None] | None = None,
    **overrides: Unpack[_Overrides],
) -> npt.NDArray[np.uint16]: ...
@overload
def tonemap(
    rgb: npt.ArrayLike,
    *,
    params: _ParamsArg = None,
    output: Literal["float32"],
    luminance_scale: float | None = None,
    supersample: int = 1,
    operator: str = "barladian2005",
    operator_params: dict[str, float | tuple[float, float] | None] | None = None,
    **overrides: Unpack[_Overrides],
) -> npt.NDArray[np.float32]: ...
def estimate(
    rgb: npt.ArrayLike,
    *,
    params: _ParamsArg = None,
    luminance_scale: float | None = None,
    **overrides: Unpack[_Overrides],
) -> Estimate: ...
def read(
    path: _Path, *, exr_part: str | None = None
) -> tuple[npt.NDArray[np.float32], dict[str, Any]]: ...
def write(
    path: _Path,
    array: npt.NDArray[np.uint8] | npt.NDArray[np.uint16] | npt.NDArray[_Float],
    *,
    quality: int = 92,
    png_compression: Literal["none", "fast", "balanced", "high"] = "fast",
) -> None: ...
def tonemap_file(
    src: _Path,
    dst: _Path,
    *,
    params: _ParamsArg = None,
    keep_alpha: bool = False,
    bit_depth: Literal[8, 16] = 8,
    quality: int = 92,
    png_compression: Literal["none", "fast", "balanced", "high"] = "fast",
    exr_part: str | None = None,
    streaming: bool | None = None,
    luminance_scale: float | None = None,
    estimate: Estimate | None = None,
    supersample: int = 1,
    operator: str = "barladian2005",
    operator_params: dict[str, float | tuple[float, float] | None] | None = None,
    output_space: Literal["srgb", "display-p3", "rec2020", "rec2100-pq", "rec2100-hlg"] = "srgb",
    gain_map: bool = False,
    hdr_headroom: float | None = None,
    chromatic_adaptation: Literal["bradford", "cat02", "none"] = "bradford",
    working_space: Literal["auto", "rec709"] = "auto",
    gamut_mapping: Literal["toward-grey", "compress", "clip"] = "toward-grey",
    **overrides: Unpack[_Overrides],
) -> Estimate: ...
def tonemap_video(
    src: _Path,
    dst: _Path,
    *,
    params: _ParamsArg = None,
    time_constant: float = 0.5,
    filter: Literal["zero-lag", "causal"] = "zero-lag",
    temporal: bool = True,
    codec: Literal["h264", "hevc", "prores", "av1"] | None = None,
    crf: int | None = None,
    hlg_peak: float = 1000.0,
    audio: bool = True,
    operator: str = "barladian2005",
    operator_params: dict[str, float | tuple[float, float] | None] | None = None,
    luminance_scale: float | None = None,
    **overrides: Unpack[_Overrides],
) -> list[Estimate]: ...
def gain_map_jpeg(
    src: _Path,
    *,
    params: _ParamsArg = None,
    quality: int = 92,
    hdr_headroom: float | None = None,
    exr_part: str | None = None,
    luminance_scale: float | None = None,
    estimate: Estimate | None = None,
    chromatic_adaptation: Literal["bradford", "cat02", "none"] = "bradford",
    **overrides: Unpack[_Overrides],
) -> bytes: ...
def estimate_file(
    path: _Path,
    *,
    params: _ParamsArg = None,
    luminance_scale: float | None = None,
    exr_part: str | None = None,
    **overrides: Unpack[_Overrides],
) -> Estimate: ...
def filter_estimates(
    estimates: Sequence[Estimate],
    *,
    fps: float = 24.0,
    time_constant: float = 0.5,
    filter: Literal["zero-lag", "causal"] = "zero-lag",
) -> list[Estimate]: ...
def _run_cli(argv: Sequence[str | bytes | PathLike[str]]) -> int: ...
