"""The pose pictures' overlays (eqcheck.report.overlay, Pillow): texts placed where matplotlib places them, the
legend and labels drawn in their colours, and a renderer child that needs no matplotlib. No OpenGL needed: the
overlays are drawn on a synthetic 'rendered' picture."""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest

from eqcheck.report.overlay import (COM_RGBA, FORCE_RGBA, MOMENT_RGBA, WEIGHT_RGBA, Canvas, compose_picture,
                                    font_file, round_length)

W, H = 480, 360


def _matplotlib_box(s, x, y, *, size, ha, va, bold=False):
    """The window extent (x0, y0, x1, y1; pixels, y down) matplotlib gives the same text in a pixel-coordinate axes
    at 100 dpi (the overlay's former drawing)."""
    import matplotlib

    from eqcheck.report.plots import new_figure

    fig = new_figure(W, H, dpi=100, layout=None)
    ax = fig.add_axes((0, 0, 1, 1))
    ax.set_xlim(0, W)
    ax.set_ylim(H, 0)
    ax.axis("off")
    with matplotlib.rc_context({"font.family": "DejaVu Sans"}):
        t = ax.text(x, y, s, fontsize=size, ha=ha, va=va, fontweight="bold" if bold else "normal")
        fig.canvas.draw()
        b = t.get_window_extent(fig.canvas.get_renderer())
    return b.x0, H - b.y1, b.x1, H - b.y0


@pytest.mark.parametrize("ha,va", [("left", "top"), ("center", "center"), ("right", "bottom"), ("left", "baseline")])
def test_texts_are_placed_as_matplotlib_places_them(ha, va):
    """Two independent layouts (Pillow's metrics here, matplotlib's FreeType layout) agree within 1.5 px on where a
    text's box lies for each alignment; negative control: the other horizontal alignment is a text width away."""
    assert font_file() and font_file(bold=True)  # matplotlib's DejaVu Sans, found without importing it
    canvas = Canvas(np.full((H, W, 3), 255, np.uint8))
    for s, size, bold in (("gravity", 7, False), ("couple (right-hand sense)", 7, False), ("F3", 8, True)):
        ours = canvas.text(200, 150, s, size=size, ha=ha, va=va, bold=bold)
        theirs = _matplotlib_box(s, 200, 150, size=size, ha=ha, va=va, bold=bold)
        assert np.allclose(ours, theirs, atol=1.5), (s, ha, va, ours, theirs)
        other = "right" if ha != "right" else "left"
        wrong = canvas.text(200, 150, s, size=size, ha=other, va=va, bold=bold)
        assert abs(wrong[0] - theirs[0]) > (theirs[2] - theirs[0]) / 2 - 1


def test_a_text_is_inked_inside_its_box_on_a_white_label_box():
    img = np.zeros((H, W, 3), np.uint8)  # a black 'rendered' picture: the label's box shows as light grey
    canvas = Canvas(img)
    x0, y0, x1, y1 = canvas.text(100, 100, "c1", size=7, color="#806000", box=True)
    a = np.asarray(canvas.image).astype(int)
    inside = a[int(y0) - 1:int(np.ceil(y1)) + 2, int(x0) - 1:int(np.ceil(x1)) + 2]
    assert inside.max() > 150  # the box (75 % white over black) and the text are there
    ink = (np.abs(a - np.array([0x80, 0x60, 0x00])).sum(axis=2) < 60)
    ys, xs = np.nonzero(ink)
    assert xs.size > 5 and xs.min() >= x0 - 1 and xs.max() <= x1 + 1 and ys.min() >= y0 - 1 and ys.max() <= y1 + 1
    outside = np.delete(a, np.s_[int(y0) - 3:int(np.ceil(y1)) + 4], axis=0)
    assert outside.max() == 0  # nothing drawn elsewhere


def _pix(x):  # world (m, the x-y plane) -> pixel: 100 px per metre, origin at the centre
    return W / 2 + 100 * float(x[0]), H / 2 - 100 * float(x[1])


def _composed(tmp_path, *, arrows=(), rings=(), coms=(), weights=(), gravity=True, name="p.png"):
    from PIL import Image

    job = {"out": str(tmp_path / name), "title": "case   q = (30, -60)", "gravity": gravity, "length_unit": "mm",
           "length_scale": 1e-3}
    img = np.full((H, W, 3), 255, np.uint8)
    compose_picture(job, img, W, H, pix=_pix, arrows=list(arrows), rings=list(rings), coms=list(coms),
                    weights=list(weights), fscale=0.1, half_w=2.4, gdir=(0.0, -9.81))
    return np.asarray(Image.open(job["out"]).convert("RGB")).astype(int)


def _has_colour(a, rgba, region=np.s_[:, :]) -> int:
    c = np.array([round(255 * v) for v in rgba[:3]])
    return int((np.abs(a[region] - c).sum(axis=2) < 40).sum())


def test_legend_shows_what_the_picture_has_and_nothing_else(tmp_path):
    """The legend's colour squares (bottom right) follow the picture's contents; negative control: a picture
    without forces, weights or couples has only the centre-of-mass square."""
    p0, p1 = np.array([0.0, 0.0, 0.0]), np.array([0.5, 0.2, 0.0])
    full = _composed(tmp_path, arrows=[(p0, p1, FORCE_RGBA, "F1"), (p0, p0 - [0, 0.5, 0], WEIGHT_RGBA, "")],
                     rings=[(p0, np.array([0, 0, 1.0]), 0.3, MOMENT_RGBA, "M")], coms=[(p0, 1.0)],
                     weights=[(p0, np.array([0, -9.81, 0]))])
    bare = _composed(tmp_path, coms=[(p0, 1.0)], name="bare.png")
    legend = np.s_[H - 60:, W - 20:]
    for rgba in (FORCE_RGBA, WEIGHT_RGBA, MOMENT_RGBA, COM_RGBA):
        assert _has_colour(full, rgba, legend) > 10, rgba
    assert _has_colour(bare, COM_RGBA, legend) > 10
    for rgba in (FORCE_RGBA, WEIGHT_RGBA, MOMENT_RGBA):
        assert _has_colour(bare, rgba, legend) == 0, rgba
    # the force's label in its colour next to the arrow's head (pixel (290, 160)), not elsewhere
    near = np.s_[140:185, 280:320]
    assert _has_colour(full, FORCE_RGBA, near) > 10 and _has_colour(bare, FORCE_RGBA, near) == 0


def test_gravity_arrow_points_along_gravity_and_the_scale_bar_is_its_length(tmp_path):
    on = _composed(tmp_path, coms=[(np.zeros(3), 1.0)])
    off = _composed(tmp_path, coms=[(np.zeros(3), 1.0)], gravity=False, name="off.png")
    dark = lambda a, region: np.argwhere(a[region].sum(axis=2) < 150)  # noqa: E731
    corner = np.s_[0:40, W - 30:W - 12]  # the gravity arrow, right of its word
    ys = dark(on, corner)[:, 0]
    assert ys.size > 10 and ys.max() - ys.min() >= 18  # a vertical arrow ~26 px long
    head = dark(on, np.s_[ys.max() - 4:ys.max() + 1, W - 30:W - 12])[:, 1]
    tail = dark(on, np.s_[ys.min():ys.min() + 5, W - 30:W - 12])[:, 1]
    assert np.ptp(head) > np.ptp(tail)  # the head (wide) is at the bottom: gravity points down (-y)
    assert dark(off, np.s_[21:40, W - 30:W - 12]).size == 0  # negative control: gravity off, no arrow (only words)
    # scale bar: half_w = 2.4 m over 240 px -> 0.01 m per px; 0.22 of the width is 1.056 m -> a 1000 mm bar, 100 px
    bar = dark(on, np.s_[H - 13:H - 11, 0:200])[:, 1]
    assert abs((bar.max() - bar.min() + 1) - 100) <= 1
    assert round_length(1056) == 1000 and round_length(0.3) == 0.2 and round_length(0.0) == 1.0


def test_the_renderer_child_draws_without_matplotlib(tmp_path):
    """The child's drawing path (eqcheck.report.render + overlay, Pillow) imports no matplotlib."""
    code = f"""
import sys, numpy as np
import eqcheck.report.render as r
r._warm_up_drawing()
from eqcheck.report.overlay import compose_picture
compose_picture({{"out": {str(tmp_path / "c.png")!r}, "title": "t", "gravity": True}}, np.zeros((60, 80, 3), np.uint8),
                80, 60, pix=lambda x: (40.0, 30.0), arrows=[], rings=[], coms=[], weights=[], fscale=0.0, half_w=1.0,
                gdir=(0.0, -1.0))
print(sorted(m for m in sys.modules if m.split('.')[0] == 'matplotlib'))
"""
    out = subprocess.run([sys.executable, "-P", "-c", code], capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == "[]" and (tmp_path / "c.png").is_file()


def test_no_shadow_map_unless_a_light_casts_a_shadow():
    """A model whose lights cast no shadow (the shipped arms have none; the headlight casts none) renders without
    MuJoCo's shadow map; a light that casts one keeps the map (control), and the buffer fits the picture."""
    import mujoco

    from eqcheck.report.render import picture_settings

    def model(lights: str):
        return mujoco.MjModel.from_xml_string(f"<mujoco><worldbody>{lights}<geom size='0.1'/></worldbody></mujoco>")

    for lights, size in (("", 0), ("<light castshadow='false'/>", 0), ("<light castshadow='true'/>", 4096),
                         ("<light castshadow='false'/><light castshadow='true'/>", 4096)):
        m = model(lights)
        assert m.vis.quality.shadowsize == 4096  # MuJoCo's default
        picture_settings(m, 1200, 800)
        assert m.vis.quality.shadowsize == size, lights
        assert (m.vis.global_.offwidth, m.vis.global_.offheight) == (1200, 800)
        assert m.opt.disableflags & int(mujoco.mjtDisableBit.mjDSBL_CONTACT)


def test_a_text_of_two_lines_is_drawn_on_two_lines_where_matplotlib_puts_them():
    """A label with a newline (a case name or load label from a file can hold one): both lines drawn, one under
    the other, in a box of matplotlib's size (within 1.5 px); control: the one-line text is about half as tall."""
    canvas = Canvas(np.full((H, W, 3), 255, np.uint8))
    two = canvas.text(200, 150, "F1\nsecond line", size=8, ha="center", va="center")
    theirs = _matplotlib_box("F1\nsecond line", 200, 150, size=8, ha="center", va="center")
    assert np.allclose(two, theirs, atol=1.5), (two, theirs)
    one = canvas.text(200, 300, "F1", size=8, ha="center", va="center")
    taller = (two[3] - two[1]) / (one[3] - one[1])
    assert taller > 1.7 and taller < 2.6, taller
    ink = np.asarray(canvas.image)[int(two[1]) - 1:int(two[3]) + 2].min(axis=(1, 2)) < 128
    rows = np.flatnonzero(ink)
    assert rows.size and np.any(np.diff(rows) > 1)  # two bands of ink with white between them


@pytest.mark.parametrize("label, lines", [("odd\r\nname", 2), ("a\rb", 2), ("x\x1cy", 1), ("p\x85q", 1),
                                          ("tab\there", 1), ("plain", 1)])
def test_control_characters_in_a_label_are_drawn_not_refused(label, lines):
    """A case name from a file may hold CR LF, CR or other control characters, which Pillow's layout refuses
    ('raqm_layout() failed'): CR LF and CR break the line, the others show as U+FFFD, and the text is drawn
    (control: a plain label is unchanged)."""
    from eqcheck.report.format import printable

    shown = printable(label)
    assert shown.count("\n") == lines - 1 and not any(ord(c) < 32 and c != "\n" for c in shown)
    assert (shown == label) == (label == "plain")
    canvas = Canvas(np.full((H, W, 3), 255, np.uint8))
    box = canvas.text(200, 150, label, size=8, ha="center", va="center")
    assert box[3] > box[1] and np.asarray(canvas.image).min() < 128  # drawn: ink on the picture
