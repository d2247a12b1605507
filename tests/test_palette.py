"""Palette PNGs of the report's images (eqcheck.report.palette): flat colours kept, every pixel close, the mean
colour per bucket no worse than the quantiser's own palette, the PNG decodes to the same pixels."""

from __future__ import annotations

import io

import numpy as np
from PIL import Image

from eqcheck.report.palette import palette_image, png_bytes

FLAT = [(255, 255, 255), (0, 0, 0), (31, 119, 180), (214, 39, 40), (44, 160, 44), (148, 103, 189), (128, 128, 128)]


def _plot_like(seed: int = 0) -> np.ndarray:
    """A white picture with flat-colour bands and their anti-aliased edges (each colour blended into white at
    many alphas), like a drift plot: (240 x 320 x 3) uint8, >256 distinct colours."""
    rng = np.random.default_rng(seed)
    img = np.full((240, 320, 3), 255.0)
    for k, c in enumerate(FLAT[1:]):
        y = 20 + 30 * k
        img[y:y + 6, 10:310] = c
        for a, row in zip(np.linspace(0.05, 0.95, 12), range(y + 6, y + 18)):  # a soft edge under the band
            img[row, 10:310] = a * np.array(c) + (1 - a) * 255
    spots = rng.integers(0, [240, 320], size=(400, 2))
    img[spots[:, 0], spots[:, 1]] = rng.integers(0, 256, size=(400, 3))  # scattered odd pixels
    return np.rint(img).astype(np.uint8)


def _sq_error(p_image, rgb) -> float:
    return float(((np.asarray(p_image.convert("RGB")).astype(float) - rgb) ** 2).sum())


def test_flat_colours_come_out_exact_and_no_pixel_moves_far():
    rgb = _plot_like()
    assert len(np.unique(rgb.reshape(-1, 3), axis=0)) > 256  # it has to quantise
    out = np.asarray(palette_image(rgb).convert("RGB")).astype(int)
    for c in FLAT:  # the background exact, a flat colour within 3 levels (its bucket may hold near neighbours)
        where = np.all(rgb == c, axis=2)
        assert where.sum() > 100 and np.abs(out[where] - c).max() <= (0 if c == FLAT[0] else 3), c
    edges = np.abs(out - rgb.astype(int)).max(axis=2)
    assert np.percentile(edges, 99) <= 16 and edges.mean() < 1.0


def test_mean_colours_are_no_worse_than_the_quantisers_palette():
    """Each bucket's mean colour minimises its squared error (the buckets kept): never worse than Pillow's own
    octree palette; negative control: the same buckets with their colours shuffled are far worse."""
    for seed, (method, colors, how) in enumerate((("octree", 256, Image.Quantize.FASTOCTREE),
                                                   ("mediancut", 96, Image.Quantize.MEDIANCUT),
                                                   ("octree", 64, Image.Quantize.FASTOCTREE))):
        rgb = _plot_like(seed)
        ours = palette_image(rgb, colors=colors, method=method)
        raw = Image.fromarray(rgb).quantize(colors=colors, method=how, dither=Image.Dither.NONE)
        assert np.array_equal(np.asarray(ours), np.asarray(raw))  # the same buckets
        assert _sq_error(ours, rgb) <= _sq_error(raw, rgb)
        pal = np.frombuffer(bytes(ours.getpalette()), np.uint8).reshape(-1, 3)
        shuffled = ours.copy()
        shuffled.putpalette(np.random.default_rng(seed).permutation(pal).reshape(-1).tobytes())
        assert _sq_error(shuffled, rgb) > 10 * _sq_error(ours, rgb)


def test_png_bytes_decode_to_the_palette_image():
    rgb = _plot_like(1)
    data = png_bytes(rgb)
    assert data[:8] == b"\x89PNG\r\n\x1a\n"
    back = Image.open(io.BytesIO(data))
    assert back.mode == "P" and back.size == (320, 240)
    assert np.array_equal(np.asarray(back.convert("RGB")), np.asarray(palette_image(rgb).convert("RGB")))


def test_an_unknown_method_is_refused():
    import pytest

    with pytest.raises(ValueError, match="method"):
        palette_image(_plot_like(), method="kmeans")
