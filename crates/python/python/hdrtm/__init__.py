"""HDR tone mapping with the operator of Barladian, Voloboi, Galaktionov and Kopylov,
"An Effective Tone Mapping Operator for High Dynamic Range Images", Programming and
Computer Software 31(1), 2005 (``barladian2005``).

The revised Tumblin-Rushmeier curve (eq. 1, 3, 4) with Reinhard's compression of high
luminances (eq. 6), whose scene adaptation (eq. 2) and white point are estimated from a
sparse grid of about 1 % of the pixels (section 3). numpy arrays in and out:

>>> import numpy as np, hdrtm
>>> hdrtm.tonemap(np.ones((2, 3, 3), np.float32)).shape
(2, 3, 3)

See ``tonemap``, ``estimate``, ``Params``, ``read``, ``write``, ``tonemap_file``,
``gain_map_jpeg`` (Ultra HDR bytes), ``filter_estimates`` and ``tonemap_video`` (HDR video to
SDR video through ffmpeg); ``hdrtm.dask`` runs a whole sequence on a Dask cluster.
"""

from ._hdrtm import (
    DEFAULT_LUMINANCE_SCALE,
    Estimate,
    FormatError,
    LimitError,
    Params,
    __version__,
    estimate,
    estimate_file,
    filter_estimates,
    gain_map_jpeg,
    operators,
    read,
    tonemap,
    tonemap_file,
    tonemap_video,
    write,
)

__all__ = [
    "DEFAULT_LUMINANCE_SCALE",
    "Estimate",
    "FormatError",
    "LimitError",
    "Params",
    "__version__",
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
