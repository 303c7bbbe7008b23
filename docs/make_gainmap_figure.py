"""Makes docs/gain-map.png, the README's picture of a gain-map JPEG: hdrtm's SDR rendition
(the file's primary image), the gain map, and the HDR rendition that libultrahdr (through
imagecodecs) reconstructs from the file, shown at 1/H of its exposure so that an SDR screen can
show what an HDR display adds.

    python docs/make_gainmap_figure.py ../shared/hdr/radiance/memorial.hdr docs/gain-map.png

Needs the hdrtm package, numpy, Pillow and imagecodecs (the test environment has them).
"""

from __future__ import annotations

import io
import sys

import imagecodecs
import numpy as np
from PIL import Image, ImageDraw

import hdrtm

HEIGHT = 300


def srgb(linear: np.ndarray) -> np.ndarray:
    """Linear [0, 1] to 8-bit sRGB."""
    v = np.clip(linear, 0.0, 1.0)
    enc = np.where(v <= 0.0031308, 12.92 * v, 1.055 * v ** (1 / 2.4) - 0.055)
    return (enc * 255 + 0.5).astype(np.uint8)


def panel(img: Image.Image, label: str) -> Image.Image:
    """`img` scaled to HEIGHT with `label` under it."""
    w = round(img.width * HEIGHT / img.height)
    out = Image.new("RGB", (w, HEIGHT + 22), (255, 255, 255))
    out.paste(img.convert("RGB").resize((w, HEIGHT), Image.Resampling.LANCZOS), (0, 0))
    ImageDraw.Draw(out).text((4, HEIGHT + 5), label, fill=(0, 0, 0))
    return out


def main(src: str, dst: str) -> None:
    data = hdrtm.gain_map_jpeg(src)
    sdr = Image.open(io.BytesIO(data))
    sdr.load()
    # The gain map: the second image of the Multi-Picture Format file.
    second = data.index(b"\xff\xd8", data.index(b"\xff\xd9") + 2)
    gain = Image.open(io.BytesIO(data[second:]))
    gain.load()
    hdr = imagecodecs.ultrahdr_decode(data).astype(np.float64)[..., :3]
    peak = float(np.percentile(hdr @ [0.2126, 0.7152, 0.0722], 99.99))
    head = max(peak, 1.0)
    panels = [
        panel(sdr, "SDR rendition (primary JPEG)"),
        panel(gain, "gain map"),
        panel(
            Image.fromarray(srgb(hdr / head)),
            f"HDR rendition, 1/{head:.1f} exposure",
        ),
    ]
    sheet = Image.new("RGB", (sum(p.width for p in panels) + 8 * 2, panels[0].height), "white")
    x = 0
    for p in panels:
        sheet.paste(p, (x, 0))
        x += p.width + 8
    sheet.save(dst, optimize=True)
    print(f"{dst}: {sheet.width}x{sheet.height}, HDR peak {peak:.2f}x SDR white")


if __name__ == "__main__":
    if len(sys.argv) != 3:
        sys.exit(__doc__)
    main(sys.argv[1], sys.argv[2])
