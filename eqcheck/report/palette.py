"""Palette PNGs of the report's images (drift plots, pose pictures), with Pillow.

`palette_image(rgb)`: one of Pillow's quantisers, then each palette entry set to the mean colour of the pixels it
stands for (the least squared error for those buckets), so that flat colours come out exact or within a few
levels and no pixel moves far. ``method="octree"`` (the drift plots: flat colours and their anti-aliased edges):
Pillow's fast octree, ~1.5 ms for 480 x 360 px, a sixth of its median cut; on the shipped plots the largest
error is 15/255 (median cut with 64 colours, as before: 64/255), the mean 0.6/255 (0.2), the files no larger; its
raw palette gives the white background as 254. ``method="mediancut"`` (the pose pictures: MuJoCo's smooth
shading, where the octree's coarse buckets show bands on a grey link): median cut, as before, with the mean
colours (mean error 0.12 -> 0.09/255 on the shipped pictures).
`png_bytes(rgb)`: that image as PNG bytes at zlib level `PNG_LEVEL`.
"""

from __future__ import annotations

import io

__all__ = ["METHODS", "PNG_LEVEL", "palette_image", "png_bytes"]

PNG_LEVEL = 6  # zlib level: ``optimize`` (level 9 and more) took 8x as long for ~10 % fewer bytes (measured)


METHODS = ("octree", "mediancut")


def palette_image(rgb, *, colors: int = 256, method: str = "octree"):
    """A Pillow "P" image of ``rgb`` ((height x width x 3) uint8) with at most ``colors`` colours (<= 256): the
    buckets of Pillow's ``method`` quantiser (`METHODS`), each coloured by the mean of its pixels (no dithering)."""
    import numpy as np
    from PIL import Image

    if method not in METHODS:
        raise ValueError(f"method: one of {METHODS}, got {method!r}")
    how = Image.Quantize.FASTOCTREE if method == "octree" else Image.Quantize.MEDIANCUT
    rgb = np.ascontiguousarray(rgb, dtype=np.uint8)
    img = Image.fromarray(rgb, "RGB").quantize(colors=colors, method=how, dither=Image.Dither.NONE)
    index = np.asarray(img).reshape(-1)
    count = np.bincount(index, minlength=256)
    flat = rgb.reshape(-1, 3)
    mean = np.stack([np.bincount(index, weights=flat[:, k], minlength=256) for k in range(3)], axis=1)
    used = count > 0
    mean[used] /= count[used, None]
    img.putpalette(np.rint(mean).astype(np.uint8).reshape(-1).tobytes())
    return img


def png_bytes(rgb, *, colors: int = 256, method: str = "octree", level: int = PNG_LEVEL) -> bytes:
    """``rgb`` ((height x width x 3) uint8) as a palette PNG of at most ``colors`` colours (`palette_image`)."""
    out = io.BytesIO()
    palette_image(rgb, colors=colors, method=method).save(out, format="PNG", compress_level=level)
    return out.getvalue()
