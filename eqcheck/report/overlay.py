"""What is drawn over a rendered pose picture (labels, gravity direction, scale bar, legend), with Pillow.

`compose_picture(job, img, ...)` draws the overlays of `eqcheck.report.render` on the picture MuJoCo rendered and
writes the palette PNG. Pillow (a dependency of matplotlib, so always there with it) draws the texts in one call
each, in C, and the renderer child needs no matplotlib: its import (~0.3 s) and its text path (glyph by glyph in
matplotlib 3.11) were ~2/3 of the child's work. The texts are placed as matplotlib places them (DejaVu Sans,
points at 100 dpi, the same alignments; `Canvas.text`), so the pictures look as they did.

Coordinates are picture pixels, x to the right, y down; sizes of texts and line widths are in points (1/72 in).
"""

from __future__ import annotations

import math
import os
from pathlib import Path

from eqcheck.report.format import printable

__all__ = ["COM_RGBA", "FORCE_RGBA", "MOMENT_RGBA", "WEIGHT_RGBA", "Canvas", "compose_picture", "font_file",
           "round_length"]

FORCE_RGBA = (0.85, 0.05, 0.05, 1.0)
WEIGHT_RGBA = (0.35, 0.35, 0.35, 1.0)
MOMENT_RGBA = (0.55, 0.1, 0.75, 1.0)
COM_RGBA = (1.0, 0.8, 0.0, 1.0)

DPI = 100  # pixels per inch of the overlays: a point is DPI / 72 px
PICTURE_COLOURS = 96  # the palette of a picture: a few kB
BOX_ALPHA = 0.75  # the white box behind a label
LINE_GAP = 410 / 2048  # between the lines of a text, in ems: DejaVu Sans' line gap (OS/2), as matplotlib
BOX_PAD = 0.15  # its margin around the text, in units of the font size (matplotlib's boxstyle "round,pad=0.15")
FONT_FILES = {False: "DejaVuSans.ttf", True: "DejaVuSans-Bold.ttf"}  # matplotlib's own default font


def font_file(bold: bool = False) -> str | None:
    """The path of DejaVu Sans (bold) as matplotlib ships it, found without importing matplotlib; None without it."""
    import importlib.util

    try:
        spec = importlib.util.find_spec("matplotlib")
    except (ImportError, ValueError):
        return None
    for root in (spec.submodule_search_locations or []) if spec is not None else []:
        path = os.path.join(root, "mpl-data", "fonts", "ttf", FONT_FILES[bool(bold)])
        if os.path.isfile(path):
            return path
    return None


_FONTS: dict = {}


def _font(size_pt: float, bold: bool):
    from PIL import ImageFont

    key = (size_pt, bool(bold))
    if key not in _FONTS:
        path = font_file(bold)
        px = size_pt * DPI / 72.0
        _FONTS[key] = ImageFont.truetype(path, px) if path else ImageFont.load_default(px)
    return _FONTS[key]


def _height(font, s: str) -> tuple[float, float]:
    """(ascent, descent) in pixels of a one-line text as matplotlib lays it out: its glyphs' extent above and below
    the baseline, at least that of "lp" (the font's letter height and descender)."""
    _, top, _, bottom = font.getbbox(s, anchor="ls") if s else (0, 0, 0, 0)  # ink, y down from the baseline
    _, ref_top, _, ref_bottom = font.getbbox("lp", anchor="ls")
    return float(max(-top, -ref_top)), float(max(bottom, ref_bottom))


def _rgb(color) -> tuple:
    """An 8-bit RGB triple of a colour given as (r, g, b[, a]) in 0..1 or as a name or '#rrggbb'."""
    if isinstance(color, str):
        from PIL import ImageColor

        return ImageColor.getrgb(color)[:3]
    return tuple(int(round(255 * float(c))) for c in color[:3])


class Canvas:
    """Draws over an RGB picture ((height x width x 3) uint8): texts with matplotlib's alignments, lines, arrows."""

    def __init__(self, rgb):
        from PIL import Image, ImageDraw

        self.image = Image.fromarray(rgb, "RGB")
        self.draw = ImageDraw.Draw(self.image, "RGBA")  # RGBA fills are blended into the picture

    def text(self, x: float, y: float, s: str, *, size: float, color="black", bold: bool = False, ha: str = "left",
             va: str = "baseline", box: bool = False) -> tuple:
        """Draw ``s`` with its ``ha`` (left | center | right) and ``va`` (top | center | bottom | baseline) at
        (x, y), as matplotlib aligns a text: by its advance width and the font's ascent and descent; the lines of a
        text with newlines `LINE_GAP` apart, each aligned by ``ha`` (baseline: the last line's).
        ``box``: on a rounded white box (`BOX_ALPHA`, `BOX_PAD`). ``size`` in points. Returns the text's box
        (x0, y0, x1, y1)."""
        font = _font(size, bold)
        lines = printable(s).split("\n")
        gap = LINE_GAP * font.size if len(lines) > 1 else 0.0  # matplotlib: the font's line gap, multi-line only
        metrics = [_height(font, t) for t in lines]  # (ascent, descent) per line
        height = sum(a + d + gap for a, d in metrics)
        widths = [font.getlength(t) for t in lines]
        width = max(widths)
        shift = {"left": 0.0, "center": 0.5, "right": 1.0}[ha]
        x0 = x - shift * width
        last = metrics[-1][1] + gap / 2  # below the last line's baseline
        top = y - {"top": 0.0, "center": height / 2, "bottom": height, "baseline": height - last}[va]
        if box:
            pad = BOX_PAD * size * DPI / 72.0
            self.draw.rounded_rectangle((x0 - pad, top - pad, x0 + width + pad, top + height + pad),
                                        radius=pad, fill=(255, 255, 255, int(round(255 * BOX_ALPHA))))
        y_line = top
        for t, w, (a, d) in zip(lines, widths, metrics):
            self.draw.text((x0 + shift * (width - w), y_line + gap / 2 + a), t, font=font, fill=_rgb(color),
                           anchor="ls")
            y_line += a + d + gap
        return x0, top, x0 + width, top + height

    def line(self, a, b, *, color="black", width: float = 1.0) -> None:
        """A straight line from ``a`` to ``b`` (pixels), ``width`` in points, butt ends."""
        self.draw.line((tuple(a), tuple(b)), fill=_rgb(color), width=max(1, int(round(width * DPI / 72.0))))

    def arrow(self, tail, head, *, color="black", width: float = 1.5, head_size: float = 10.0,
              shrink: float = 2.0) -> None:
        """A line from ``tail`` to ``head`` ending in a filled triangle, as matplotlib draws an annotation's "-|>":
        both ends ``shrink`` points short, the head 0.4 long and 0.2 wide on each side in units of ``head_size``
        points, outlined with the line's ``width`` (points)."""
        (xa, ya), (xb, yb) = tail, head
        d = math.hypot(xb - xa, yb - ya)
        cut = shrink * DPI / 72.0
        if d <= 2 * cut:
            return
        ux, uy = (xb - xa) / d, (yb - ya) / d
        xa, ya, xb, yb = xa + ux * cut, ya + uy * cut, xb - ux * cut, yb - uy * cut
        scale = head_size * DPI / 72.0
        long, half = 0.4 * scale, 0.2 * scale
        bx, by = xb - ux * long, yb - uy * long
        self.line((xa, ya), (bx, by), color=color, width=width)
        self.draw.polygon([(xb, yb), (bx - uy * half, by + ux * half), (bx + uy * half, by - ux * half)],
                          fill=_rgb(color), outline=_rgb(color), width=max(1, int(round(width * DPI / 72.0))))

    def save(self, path) -> None:
        """Write the picture as a palette PNG of `PICTURE_COLOURS` (`eqcheck.report.palette`, median cut: smooth
        shading without bands)."""
        import numpy as np

        from .palette import png_bytes

        Path(path).write_bytes(png_bytes(np.asarray(self.image), colors=PICTURE_COLOURS, method="mediancut"))


def round_length(x: float) -> float:
    """The largest of 1, 2, 5 x 10^k not above ``x`` (1 for x <= 0)."""
    if not (x > 0):
        return 1.0
    e = math.floor(math.log10(x))
    for m in (5, 2, 1):
        if m * 10 ** e <= x:
            return m * 10 ** e
    return 10 ** e


def compose_picture(job: dict, img, width: int, height: int, *, pix, arrows, rings, coms, weights, fscale: float,
                    half_w: float, gdir) -> Path:
    """Labels, gravity direction, scale bar and legend over the rendered ``img`` ((height x width x 3), uint8);
    writes the PNG ``job["out"]``. ``pix(x)``: world point (m) -> picture pixel (column, row); ``arrows`` (from,
    to, rgba, label), ``rings`` (centre, axis, radius, rgba, label), ``coms`` (centre, mass), ``weights`` as
    `eqcheck.report.render` builds them (world, m); ``fscale`` m per N; ``half_w`` half the view's width (m);
    ``gdir`` gravity's direction in the picture plane (right, up)."""
    import numpy as np

    canvas = Canvas(np.ascontiguousarray(img[:, :, :3], dtype=np.uint8))
    fs = 7
    # scale bar (bottom left): a round length in the scenario's unit; drawn first, under the texts
    unit, per = job.get("length_unit", "m"), float(job.get("length_scale", 1.0))
    world_per_px = half_w * 2 / width
    bar = round_length(world_per_px * width * 0.22 / per)
    px = bar * per / world_per_px
    y0 = height - 12
    canvas.line((8, y0), (8 + px, y0), width=2)
    for a, b, rgba, label in arrows:
        if label:
            (xa, ya), (x, y) = pix(a), pix(b)
            d = np.array([x - xa, y - ya])
            d = d / np.linalg.norm(d) if np.linalg.norm(d) > 0 else np.array([1.0, 0.0])
            canvas.text(x + 11 * d[0], y + 9 * d[1], label, size=fs + 1, color=rgba, bold=True, ha="center",
                        va="center", box=True)
    for c, axis, r, rgba, label in rings:
        x, y = pix(c)
        dx = r / half_w * width / 2
        if label:
            canvas.text(x - dx * 0.85, y - dx * 0.85, label, size=fs + 1, color=rgba, bold=True, ha="right",
                        va="bottom", box=True)
    for k, (c, m) in enumerate(coms):
        x, y = pix(c)
        canvas.text(x + 5, y + 11, f"c{k + 1}", size=fs, color="#806000", box=True)
    if job.get("title"):
        canvas.text(6, 6, job["title"], size=fs + 1, va="top", box=True)
    # gravity direction (top right, in the title band)
    g = np.asarray(gdir, float)
    gx, gy = width - 22, 20
    if job["gravity"] and np.linalg.norm(g) > 1e-9:
        d = g / np.linalg.norm(g) * 13
        canvas.arrow((gx - d[0], gy + d[1]), (gx + d[0], gy - d[1]), width=1.5)
        canvas.text(gx - 10, gy, "gravity", size=fs, ha="right", va="center")
    else:
        canvas.text(width - 6, 8, "gravity off", size=fs, ha="right", va="top", box=True)
    canvas.text(8 + px / 2, y0 - 4, f"{bar:g} {unit}", size=fs, ha="center", va="bottom")
    # legend (bottom right)
    items = []
    if any(rgba == FORCE_RGBA for _, _, rgba, _ in arrows):
        items.append(("force on the arm", FORCE_RGBA))
    if weights:
        items.append(("weight m g", WEIGHT_RGBA))
    if rings:
        items.append(("couple (right-hand sense)", MOMENT_RGBA))
    items.append(("centre of mass", COM_RGBA))
    text_y = height - 8
    for label, rgba in reversed(items):
        canvas.text(width - 8, text_y, "\u25A0", size=fs + 1, color=rgba, ha="right", va="bottom")
        canvas.text(width - 22, text_y, label, size=fs, ha="right", va="bottom")
        text_y -= 11
    if fscale > 0 and arrows:
        fbar = round_length(0.25 * half_w * 2 / fscale)
        canvas.text(8, y0 - 16, f"arrows: {fbar:g} N = {fbar * fscale / per:.3g} {unit}", size=fs, va="bottom")
    out = Path(job["out"])
    out.parent.mkdir(parents=True, exist_ok=True)
    canvas.save(out)
    return out
