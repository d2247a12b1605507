"""Pictures of a holding pose: MuJoCo's offscreen renderer, load arrows, centres of mass.

The parent process (the report) never touches OpenGL: `render_poses` writes one
JSON job file and runs ``python -m eqcheck.report.render JOB`` in a subprocess with
``MUJOCO_GL`` set *before* MuJoCo is imported there (MuJoCo picks its GL
backend at import). It tries EGL first, then OSMesa (both Mesa software
renderers on a machine without a GPU); a backend that cannot make a context,
crashes, or hangs is caught, and the next one is tried. When none works the
outcome says why, and the report prints that instead of the picture. Nothing
here can raise into the report.

What a picture shows (child process, `_render_job`):

* the arm at the pose, from the model's own visual geoms (the CAD file's shapes
  or the user's MJCF), seen along the joint axes when the arm is planar (all
  revolute axes parallel, every slider perpendicular to them), with an
  orthographic camera, the view's "up" as close to -gravity as the view allows;
  otherwise an oblique orthographic view;
* every external force as an arrow (``mjGEOM_ARROW`` scene user geom) from its
  point of application, along the force, one length scale for all forces in the
  picture (printed in the legend);
* every free couple as a circular arrow about its axis (a ring of capsules
  ending in an arrowhead; counter-clockwise as seen for a moment pointing at the
  viewer) centred on the body's centre of mass or the load's point;
* every moving body's centre of mass as a sphere, and with gravity on its weight
  m g as a grey arrow (so the gravity direction is in the picture);
* labels, the gravity direction and a length scale bar, drawn over the rendered
  image with Pillow (`eqcheck.report.overlay`, no matplotlib in the child), which
  also writes the PNG.

Overlays are drawn in front of the arm: orthographic projection along the view
axis does not move a point in the image when it is shifted along that axis, so
each overlay sits at the arm's nearest depth plus a margin.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import tempfile
from dataclasses import asdict, dataclass, field
from pathlib import Path

from .overlay import COM_RGBA, FORCE_RGBA, MOMENT_RGBA, WEIGHT_RGBA

BACKENDS = ("egl", "osmesa")


# ======================================================================================
# parent side: jobs and the subprocess
# ======================================================================================
@dataclass(frozen=True)
class LoadMark:
    """One load to draw, SI: ``body`` arm body index, ``point`` body frame (m), world ``force`` (N),
    ``moment`` (N m), ``label`` (short text next to the arrow)."""

    body: int
    point: tuple[float, float, float]
    force: tuple[float, float, float]
    moment: tuple[float, float, float]
    label: str = ""


@dataclass(frozen=True)
class PoseJob:
    """One picture: the model file, the pose q (SI, model joint order), the loads, gravity on/off."""

    out: str
    model: str
    q: tuple[float, ...]
    gravity: bool
    loads: tuple[LoadMark, ...] = ()
    title: str = ""
    length_unit: str = "m"  # unit of the scale bar
    length_scale: float = 1.0  # metres per length_unit


@dataclass
class RenderOutcome:
    """What happened: per output file either written (``written``) or why not (``failed``)."""

    backend: str | None = None
    renderer: str = ""
    written: list[str] = field(default_factory=list)
    failed: dict[str, str] = field(default_factory=dict)
    attempts: list[str] = field(default_factory=list)

    @property
    def message(self) -> str:
        if self.backend and self.written:
            extra = f", {self.renderer}" if self.renderer else ""
            return f"rendered offscreen by MuJoCo through {self.backend.upper()}{extra}"
        if self.attempts:
            return "no picture: no OpenGL context could be made (" + "; ".join(self.attempts) + ")"
        return "no picture: rendering switched off"

    def reason(self, out: str) -> str | None:
        """None when ``out`` was written, else a one-line reason."""
        if out in self.written:
            return None
        return self.failed.get(out) or self.message


def render_poses(jobs: list[PoseJob], *, width: int = 480, height: int = 360, backends=BACKENDS,
                 timeout: float = 120.0, workers: int = 1) -> RenderOutcome:
    """Render every job in child processes, trying each GL backend in turn. Never raises.

    ``backends``: MUJOCO_GL values to try, in order (``()`` = rendering off); ``workers``: child
    processes rendering at once (see `start_render`).
    """
    return start_render(jobs, width=width, height=height, backends=backends, timeout=timeout, workers=workers)()


class EarlyChild:
    """A renderer child started before its jobs exist (`prestart_render`): it imports MuJoCo, makes its GL
    context and imports Pillow while the parent is still checking, then waits for the path of its job file
    on stdin (`start_render(..., early=...)` sends it)."""

    def __init__(self, backend: str):
        self.backend = backend
        self.tmp = tempfile.TemporaryDirectory(prefix="eqcheck-render-")
        self.proc = _start_child(Path(self.tmp.name) / "-", backend)
        self.used = False

    def send(self, job_file: Path):
        """Give the child its job file; returns the process (or a reason string, as `_start_child`)."""
        self.used = True
        if isinstance(self.proc, str):
            return self.proc
        try:
            self.proc.stdin.write(f"{job_file}\n")
            self.proc.stdin.close()
        except (OSError, ValueError):  # it died already: _finish_child says why
            pass
        self.proc.stdin = None  # closed: communicate() must not flush it
        return self.proc

    def cancel(self) -> None:
        """No job after all: let the child exit (and wait for it), remove its directory. Never raises."""
        if self.used:
            return
        self.used = True
        try:
            if not isinstance(self.proc, str):
                try:
                    self.proc.stdin.close()  # an empty line: the child exits
                except (OSError, ValueError):
                    pass
                self.proc.stdin = None
                _finish_child(self.proc, 30.0)
        except Exception:
            pass
        finally:
            self.tmp.cleanup()


def prestart_render(backends=BACKENDS) -> EarlyChild | None:
    """Start a renderer child with the first of ``backends`` now, its jobs to come (`EarlyChild`); None when
    rendering is off or the child cannot be started (`start_render` then starts one itself). Never raises."""
    if not backends:
        return None
    try:
        return EarlyChild(backends[0])
    except Exception:
        return None


def start_render(jobs: list[PoseJob], *, width: int = 480, height: int = 360, backends=BACKENDS,
                 timeout: float = 120.0, workers: int = 2, early: EarlyChild | None = None):
    """Start rendering in the background; returns ``finish()`` -> `RenderOutcome` (waits). Never raises.

    ``early``: a child of `prestart_render` (started with ``backends[0]``): it renders the first part of the jobs
    (all of them with ``workers=1``); without jobs it is let go.

    The jobs are split over up to ``workers`` child processes, the jobs of one model kept
    together (each child compiles a model once and reuses one renderer and GL context for
    all its pictures), the children balanced by their number of pictures. They start with
    the first backend right away, so that the caller can work meanwhile (the report draws its
    drift plots); ``finish`` waits for them, and renders again with the next backend what a
    child could not (no GL context, a crash, a timeout).
    """
    outcome = RenderOutcome()
    if early is not None and (not jobs or not backends or early.backend != backends[0]):
        early.cancel()
        early = None
    if not jobs or not backends:
        return lambda: outcome
    try:
        tmp = early.tmp if early is not None else tempfile.TemporaryDirectory(prefix="eqcheck-render-")
        files = []
        for k, part in enumerate(_split(jobs, max(1, int(workers)))):
            f = Path(tmp.name) / f"jobs{k}.json"
            f.write_text(json.dumps({"width": int(width), "height": int(height), "jobs": [asdict(j) for j in part]}))
            files.append(f)
        started = [(f, early.send(f) if k == 0 and early is not None else _start_child(f, backends[0]))
                   for k, f in enumerate(files)]
    except Exception as e:  # never crash the report
        if early is not None:
            early.cancel()
        outcome.attempts.append(f"renderer setup failed: {_one_line(e)}")
        return lambda: outcome

    def finish() -> RenderOutcome:
        try:
            renderers, tried = [], []
            for f, child in started:
                res, why = _finish_child(child, timeout)
                used = backends[0]
                for backend in backends[1:] if res is None else ():
                    tried.append(f"{used}: {why}")
                    used = backend
                    res, why = _finish_child(_start_child(f, backend), timeout)
                    if res is not None:
                        break
                if res is None:
                    tried.append(f"{used}: {why}")
                    continue
                outcome.backend = outcome.backend or used
                renderers.append(res.get("renderer", ""))
                outcome.written += [o for o in res.get("written", []) if Path(o).is_file()]
                outcome.failed.update(res.get("failed", {}))
            outcome.renderer = next((r for r in renderers if r), "")
            outcome.attempts = list(dict.fromkeys(tried))
        except Exception as e:  # never crash the report
            outcome.attempts.append(f"renderer failed: {_one_line(e)}")
        finally:
            tmp.cleanup()
        return outcome

    return finish


def _split(jobs: list[PoseJob], n: int) -> list[list[PoseJob]]:
    """The jobs in at most ``n`` parts, whole models, the largest models first onto the smallest part."""
    by_model: dict[str, list[PoseJob]] = {}
    for j in jobs:
        by_model.setdefault(j.model, []).append(j)
    parts: list[list[PoseJob]] = [[] for _ in range(min(n, len(by_model)))]
    for group in sorted(by_model.values(), key=len, reverse=True):
        min(parts, key=len).extend(group)
    return [p for p in parts if p]


def _start_child(job_file: Path, backend: str):
    """``python -m eqcheck.report.render JOB_FILE`` with MUJOCO_GL = ``backend``, in the job file's directory; a
    job file named ``-``: the child waits for the path of its job file on stdin (`EarlyChild`)."""
    env = dict(os.environ)
    env["MUJOCO_GL"] = backend
    if backend in ("egl", "osmesa"):
        env["PYOPENGL_PLATFORM"] = backend
    env.setdefault("MPLBACKEND", "Agg")
    try:
        later = job_file.name == "-"
        return subprocess.Popen([sys.executable, "-P", "-m", "eqcheck.report.render", "-" if later else str(job_file)],
                                env=env, cwd=str(job_file.parent), stdin=subprocess.PIPE if later else subprocess.DEVNULL,
                                stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    except OSError as e:
        return _one_line(e)


def _finish_child(child, timeout: float):
    """(result dict, "") of a child started by `_start_child`, or (None, why)."""
    if isinstance(child, str):
        return None, child
    try:
        out, err = child.communicate(timeout=timeout)
    except subprocess.TimeoutExpired:
        child.kill()
        child.communicate()
        return None, f"timed out after {timeout:g} s"
    last = [ln for ln in out.splitlines() if ln.startswith("{")]
    if child.returncode != 0 or not last:
        lines = [ln for ln in (err or "").splitlines() if ln.strip()]
        why = lines[-1].strip() if lines else f"exit status {child.returncode}"
        return None, why[:200]
    try:
        return json.loads(last[-1]), ""
    except json.JSONDecodeError as e:
        return None, f"unreadable child output ({e})"


def _one_line(e: BaseException) -> str:
    return f"{type(e).__name__}: {' '.join(str(e).split())}"[:200]


# ======================================================================================
# child side (MUJOCO_GL is already set in the environment)
# ======================================================================================


def _child_main(job_arg: str) -> int:
    """Render the jobs of the JSON file ``job_arg``, or (``-``) of the file whose path comes on stdin: a child
    started early makes its GL context and imports what it draws with while the parent is still checking."""
    import mujoco  # MUJOCO_GL decides the backend here

    # make one GL context first: a missing backend fails here, before any job
    renderer_name = _probe_gl(mujoco)
    _warm_up_drawing()
    if job_arg == "-":
        job_arg = sys.stdin.readline().strip()
        if not job_arg:  # the parent has nothing to render after all
            print(json.dumps({"written": [], "failed": {}, "renderer": renderer_name}))
            return 0
    spec = json.loads(Path(job_arg).read_text())
    width, height = spec["width"], spec["height"]
    written, failed = [], {}
    models: dict[str, tuple] = {}
    calibrated = False
    for job in spec["jobs"]:
        out = job["out"]
        try:
            if job["model"] not in models:
                models[job["model"]] = _load(job["model"], width, height)
            if not calibrated:  # on the first renderer: no probe model and no context of its own
                global ARROW_FACTOR
                ARROW_FACTOR = _calibrate_arrow(models[job["model"]][1], models[job["model"]][0])
                calibrated = True
            _render_job(job, *models[job["model"]], width=width, height=height)
            written.append(out)
        except Exception as e:  # one bad picture must not lose the others
            failed[out] = _one_line(e)
    for _, rend, _ in models.values():
        try:
            rend.close()
        except Exception:
            pass
    print(json.dumps({"written": written, "failed": failed, "renderer": renderer_name}))
    return 0


def _probe_gl(mujoco) -> str:
    """Make (and free) a GL context of the backend MUJOCO_GL names: raises when it cannot. Returns the GL
    renderer's name ("" when it cannot be read)."""
    ctx = mujoco.GLContext(64, 64)
    try:
        ctx.make_current()
        return _gl_renderer_name()
    finally:
        ctx.free()


def _warm_up_drawing() -> None:
    """Import what the overlays are drawn with (Pillow, `eqcheck.report.overlay`) and open their fonts before the
    jobs come."""
    try:
        from .overlay import Canvas

        import numpy as np

        c = Canvas(np.zeros((4, 4, 3), np.uint8))
        for size, bold in ((7, False), (8, False), (8, True)):
            c.text(0, 0, "c", size=size, bold=bold)
    except Exception:  # the first picture reports it
        pass


ARROW_FACTOR = 1.0  # drawn length of an mjGEOM_ARROW connector / the distance asked for (measured)


def _calibrate_arrow(rend, model) -> float:
    """Drawn length / requested length of a connector arrow, measured in a probe picture (``rend``, the renderer
    of ``model``, with nothing but the arrow in its scene).

    MuJoCo versions differ in how long an mjGEOM_ARROW of a given connector length is
    drawn (this one: half); measuring it keeps the arrows' lengths true to the force scale.
    """
    import mujoco
    import numpy as np

    skybox = mujoco.mjtRndFlag.mjRND_SKYBOX
    scn = rend.scene
    keep = int(scn.flags[skybox])
    try:
        data = mujoco.MjData(model)
        mujoco.mj_forward(model, data)
        rend.update_scene(data)
        scn.ngeom = 0  # the arrow alone, on the background
        scn.flags[skybox] = 0
        g = _next_geom(scn)
        _init(g, mujoco.mjtGeom.mjGEOM_ARROW, (1.0, 0.0, 0.0, 1.0), emission=1.0)
        mujoco.mjv_connector(g, mujoco.mjtGeom.mjGEOM_ARROW, 0.03, np.zeros(3), np.array([1.0, 0.0, 0.0]))
        for cam in scn.camera:
            cam.pos[:] = [0.5, 0.0, 5.0]
            cam.forward[:] = [0.0, 0.0, -1.0]
            cam.up[:] = [0.0, 1.0, 0.0]
            cam.orthographic = 1
            cam.frustum_center, cam.frustum_width = 0.0, 0.75
            cam.frustum_bottom, cam.frustum_top = -0.75, 0.75
            cam.frustum_near, cam.frustum_far = 0.1, 10.0
        img = rend.render().astype(int)
        red = (img[:, :, 0] > 100) & (img[:, :, 0] > 2 * img[:, :, 1] + 20)
        cols = np.flatnonzero(red.any(axis=0))
        if cols.size < 2:
            return 1.0
        f = (cols.max() - cols.min() + 1) / img.shape[1] * 1.5
        for exact in (0.5, 1.0):  # pixel rounding of the pointed tip: snap to the known conventions
            if abs(f - exact) <= 0.05 * exact:
                return exact
        return float(f) if 0.2 < f < 3.0 else 1.0
    except Exception:
        return 1.0
    finally:
        scn.flags[skybox] = keep


GL_RENDERER = 0x1F01  # glGetString's name of the renderer


def _gl_renderer_name() -> str:
    """The current GL context's renderer (glGetString). Through the GL library PyOpenGL already loaded for
    MuJoCo's backend (its platform), not by importing PyOpenGL's GL module (~0.2 s of wrappers)."""
    try:
        GL = sys.modules.get("OpenGL.GL")
        if GL is not None:
            name = GL.glGetString(GL.GL_RENDERER)
        else:
            import ctypes

            from OpenGL import platform

            fn = platform.PLATFORM.GL.glGetString
            fn.restype, fn.argtypes = ctypes.c_char_p, [ctypes.c_uint]
            name = fn(GL_RENDERER)
        return name.decode() if isinstance(name, bytes) else str(name or "")
    except Exception:
        return ""


def picture_settings(model, width: int, height: int) -> None:
    """Set ``model`` (an MjModel, changed in place) up for pictures of ``width`` x ``height`` px: an offscreen
    buffer that large, no contacts, and no shadow map when no light casts a shadow (the headlight casts none):
    MuJoCo's default 4096 x 4096 map cost ~30 CPU-ms per renderer in a software GL, for nothing drawn."""
    import mujoco

    model.vis.global_.offwidth = max(int(model.vis.global_.offwidth), width)
    model.vis.global_.offheight = max(int(model.vis.global_.offheight), height)
    model.opt.disableflags |= int(mujoco.mjtDisableBit.mjDSBL_CONTACT)
    if not model.light_castshadow[:model.nlight].any():
        model.vis.quality.shadowsize = 0


def _load(path: str, width: int, height: int):
    import mujoco

    from eqcheck.models.mjcf import compile_for, load_arm

    arm = load_arm(path)
    model = compile_for(path, arm)
    picture_settings(model, width, height)
    # room for the model's geoms and what the pictures add (arrows, rings of 26 capsules, spheres, the backdrop)
    rend = mujoco.Renderer(model, height, width, max_geom=4000 + 4 * int(model.ngeom))
    return model, rend, arm


def view_frame(axes_revolute, axes_prismatic, gravity):
    """Camera basis for a pose: (n toward the viewer, right, up), unit vectors (world).

    Planar arm (all revolute axes parallel to n, sliders perpendicular to n, or only
    sliders spanning a plane): look along -n, with up = -gravity projected on the view
    plane (or the plane's second axis). Otherwise an oblique view.
    """
    import numpy as np

    g = np.asarray(gravity, float)
    up_pref = -g / np.linalg.norm(g) if np.linalg.norm(g) > 0 else np.array([0.0, 0.0, 1.0])
    n = None
    rev = [np.asarray(a, float) / np.linalg.norm(a) for a in axes_revolute]
    pri = [np.asarray(a, float) / np.linalg.norm(a) for a in axes_prismatic]
    if rev and all(np.linalg.norm(np.cross(rev[0], a)) < 1e-6 for a in rev):
        cand = rev[0]
        if all(abs(np.dot(cand, a)) < 1e-6 for a in pri):
            n = cand
    elif not rev and pri:
        cand = None
        for a in pri:
            c = np.cross(pri[0], a)
            if np.linalg.norm(c) > 1e-6:
                cand = c / np.linalg.norm(c)
                break
        if cand is None:  # all sliders parallel: a plane containing them and gravity
            c = np.cross(pri[0], up_pref)
            cand = c / np.linalg.norm(c) if np.linalg.norm(c) > 1e-6 else _perpendicular(pri[0])
        if all(abs(np.dot(cand, a)) < 1e-6 for a in pri):
            n = cand
    if n is None:  # oblique: from the front-right, above
        up = up_pref
        side = _perpendicular(up)
        n = np.cos(0.6) * (np.cos(0.8) * side + np.sin(0.8) * np.cross(up, side)) + np.sin(0.6) * up
        n = n / np.linalg.norm(n)
    else:
        # look from the side the revolute axes point to (positive rotations counter-clockwise)
        n = n / np.linalg.norm(n)
    up = up_pref - np.dot(up_pref, n) * n
    if np.linalg.norm(up) < 1e-6:
        up = _perpendicular(n)
    up = up / np.linalg.norm(up)
    right = np.cross(up, n)
    return n, right / np.linalg.norm(right), up


def _perpendicular(v):
    import numpy as np

    v = np.asarray(v, float)
    t = np.array([1.0, 0.0, 0.0]) if abs(v[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    p = np.cross(v, t)
    return p / np.linalg.norm(p)


def _render_job(job: dict, model, rend, arm, *, width: int, height: int) -> None:
    import mujoco
    import numpy as np

    from eqcheck.sim.model import name_map

    data = mujoco.MjData(model)
    q = np.asarray(job["q"], float)
    if len(q) != arm.nq:
        raise ValueError(f"pose has {len(q)} values, the arm has {arm.nq} joints")
    names = name_map(model, arm)  # arm joints and bodies by name: MuJoCo's order may differ
    data.qpos[:] = names.qpos(q)
    mujoco.mj_forward(model, data)
    # joint axes in world (MuJoCo's xaxis), kinds from the arm
    rev, pri = [], []
    for j in range(model.njnt):
        t = model.jnt_type[j]
        if t == mujoco.mjtJoint.mjJNT_HINGE:
            rev.append(data.xaxis[j].copy())
        elif t == mujoco.mjtJoint.mjJNT_SLIDE:
            pri.append(data.xaxis[j].copy())
    gvec = np.asarray(arm.gravity, float)
    n, right, up = view_frame(rev, pri, gvec)

    # what to draw (world): loads, centres of mass, weights
    loads = []
    for ld in job["loads"]:
        b = int(names.body_id[int(ld["body"])])
        p = data.xpos[b] + data.xmat[b].reshape(3, 3) @ np.asarray(ld["point"], float)
        com = data.xipos[b].copy()
        loads.append((p, np.asarray(ld["force"], float), np.asarray(ld["moment"], float), ld.get("label", ""), com))
    moving = [i for i, b in enumerate(arm.bodies) if arm.moves(i) and b.mass > 0]
    coms = [(data.xipos[names.body_id[i]].copy(), arm.bodies[i].mass) for i in moving]
    weights = [(c, m * gvec) for c, m in coms] if job["gravity"] and np.linalg.norm(gvec) > 0 else []

    # extent of the arm in the view plane (geom centres +- bounding radius)
    pts = [data.xpos[b] for b in range(1, model.nbody)] + [c for c, _ in coms] + [p for p, *_ in loads]
    rad = []
    for gi in range(model.ngeom):
        if model.geom_rgba[gi, 3] == 0 or model.geom_group[gi] > 2:
            continue
        pts.append(data.geom_xpos[gi])
        rad.append(float(model.geom_rbound[gi]))
    P = np.array(pts)
    u, v, w = P @ right, P @ up, P @ n
    span = max(float(np.ptp(u)), float(np.ptp(v)), 1e-3)
    # geoms: extend the box by their size along the view plane, capped (rbound of a long bar is half its length)
    arm_lo = np.array([u.min(), v.min()])
    arm_hi = np.array([u.max(), v.max()])
    for gi in range(model.ngeom):
        if model.geom_rgba[gi, 3] == 0 or model.geom_group[gi] > 2:
            continue
        c = data.geom_xpos[gi]
        R = data.geom_xmat[gi].reshape(3, 3)
        half = _geom_half_extent(model, gi, R, right, up)
        cu, cv = c @ right, c @ up
        arm_lo = np.minimum(arm_lo, [cu - half[0], cv - half[1]])
        arm_hi = np.maximum(arm_hi, [cu + half[0], cv + half[1]])
    span = max(float(np.max(arm_hi - arm_lo)), 1e-3)

    fmax = max([np.linalg.norm(f) for _, f, *_ in loads] + [np.linalg.norm(f) for _, f in weights] + [0.0])
    flen = 0.28 * span  # the largest force arrow
    fscale = flen / fmax if fmax > 0 else 0.0  # m per N
    arrows = []  # (from, to, rgba, label)
    for p, f, m, label, com in loads:
        if np.linalg.norm(f) > 0:
            arrows.append((p, p + f * fscale, FORCE_RGBA, label))
    for c, f in weights:
        arrows.append((c, c + f * fscale, WEIGHT_RGBA, ""))
    rings = []  # (centre, axis (unit), radius, rgba, label)
    for p, f, m, label, com in loads:
        if np.linalg.norm(m) > 0:
            centre = com if np.linalg.norm(f) == 0 else p
            rings.append((centre, m / np.linalg.norm(m), 0.085 * span, MOMENT_RGBA, label))

    # frame: everything that is drawn
    ext_pts = [arm_lo, arm_hi]
    for a, b, *_ in arrows:
        ext_pts += [np.array([a @ right, a @ up]), np.array([b @ right, b @ up])]
    for c, ax, r, *_ in rings:
        ext_pts += [np.array([c @ right - r, c @ up - r]), np.array([c @ right + r, c @ up + r])]
    E = np.array(ext_pts)
    lo, hi = E.min(axis=0), E.max(axis=0)
    margin = 0.08 * max(float(np.max(hi - lo)), 1e-3)
    lo, hi = lo - margin, hi + margin
    height_span = hi[1] - lo[1]
    lo[1] -= 0.14 * height_span  # room for the legend and the scale bar at the bottom
    hi[1] += 0.12 * height_span  # room for the title and the gravity direction at the top
    cu, cv = (lo + hi) / 2
    half_w, half_h = (hi - lo) / 2
    aspect = width / height
    if half_w / half_h > aspect:
        half_h = half_w / aspect
    else:
        half_w = half_h * aspect
    # the bands must stay at least ~40 px high whatever the aspect correction did
    band = 42 / height * 2 * half_h
    need_hi, need_lo = float(E[:, 1].max()) + margin + band, float(E[:, 1].min()) - margin - band
    if cv + half_h < need_hi or cv - half_h > need_lo:
        half_h = max(half_h, (need_hi - need_lo) / 2)
        cv = (need_hi + need_lo) / 2
        half_w = max(half_w, half_h * aspect)
        half_h = half_w / aspect
    depth_front = float(w.max()) + 0.05 * span
    depth = max(float(np.ptp(w)), span) * 4 + 1.0
    centre = cu * right + cv * up + float(np.mean(w)) * n

    def front(x):  # move a world point to the front plane (same image position)
        return x + (depth_front - float(np.dot(x, n))) * n

    rend.update_scene(data)
    scn = rend.scene
    width_geom = 0.012 * span
    # backdrop: white, far behind everything
    back = centre - (depth * 0.45) * n
    _add_box(scn, back, right, up, n, (half_w * 3, half_h * 3, 1e-3 * span), (1.0, 1.0, 1.0, 1.0), emission=1.0)
    for a, b, rgba, _ in arrows:
        _add_arrow(scn, front(a), front(b), width_geom, rgba)
    for c, ax, r, rgba, _ in rings:
        _add_ring(scn, front(c), ax, r, width_geom * 0.8, rgba, view_n=n, right=right, up=up)
    for c, _ in coms:
        _add_sphere(scn, front(c) + 0.01 * span * n, 0.022 * span, COM_RGBA)
    # camera: orthographic, looking along -n
    pos = centre + (depth * 0.5) * n
    for cam in scn.camera:
        cam.pos[:] = pos
        cam.forward[:] = -n
        cam.up[:] = up
        cam.orthographic = 1
        cam.frustum_center = 0.0
        cam.frustum_width = half_w
        cam.frustum_bottom = -half_h
        cam.frustum_top = half_h
        cam.frustum_near = 0.01 * depth
        cam.frustum_far = depth * 1.5
    for li in range(scn.nlight):
        if scn.lights[li].headlight:
            scn.lights[li].pos[:] = pos
            scn.lights[li].dir[:] = -n
    img = rend.render().copy()

    def pix(x):  # world -> pixel (column, row)
        du, dv = float(np.dot(x, right)) - cu, float(np.dot(x, up)) - cv
        return width / 2 + du / half_w * width / 2, height / 2 - dv / half_h * height / 2

    from .overlay import compose_picture

    compose_picture(job, img, width, height, pix=pix, arrows=arrows, rings=rings, coms=coms, weights=weights,
                    fscale=fscale, half_w=half_w, gdir=(float(gvec @ right), float(gvec @ up)))


def _geom_half_extent(model, gi, R, right, up):
    """Half extents of geom gi along ``right`` and ``up`` (box exact, others by their size)."""
    import mujoco
    import numpy as np

    t = model.geom_type[gi]
    s = model.geom_size[gi]
    if t == mujoco.mjtGeom.mjGEOM_BOX:
        half = np.abs(R.T @ right) @ s, np.abs(R.T @ up) @ s
    elif t in (mujoco.mjtGeom.mjGEOM_CAPSULE, mujoco.mjtGeom.mjGEOM_CYLINDER):
        zr, zu = abs(R[:, 2] @ right), abs(R[:, 2] @ up)
        half = s[1] * zr + s[0], s[1] * zu + s[0]
    elif t == mujoco.mjtGeom.mjGEOM_SPHERE:
        half = s[0], s[0]
    elif t == mujoco.mjtGeom.mjGEOM_ELLIPSOID:
        half = np.abs(R.T @ right) @ s, np.abs(R.T @ up) @ s
    else:
        r = float(model.geom_rbound[gi])
        half = r, r
    return float(half[0]), float(half[1])


def _next_geom(scn):
    if scn.ngeom >= scn.maxgeom:
        raise RuntimeError("scene is full")
    g = scn.geoms[scn.ngeom]
    scn.ngeom += 1
    return g


def _init(g, gtype, rgba, emission=0.3):
    import mujoco
    import numpy as np

    mujoco.mjv_initGeom(g, gtype, np.zeros(3), np.zeros(3), np.eye(3).reshape(-1),
                        np.asarray(rgba, np.float32))
    g.emission = emission
    g.category = mujoco.mjtCatBit.mjCAT_DECOR


def _add_arrow(scn, a, b, width, rgba, gtype=None):
    import mujoco
    import numpy as np

    g = _next_geom(scn)
    a = np.asarray(a, float)
    b = np.asarray(b, float)
    _init(g, gtype or mujoco.mjtGeom.mjGEOM_ARROW, rgba)
    # ask for the length that is drawn as |b - a| (see _calibrate_arrow)
    mujoco.mjv_connector(g, gtype or mujoco.mjtGeom.mjGEOM_ARROW, width, a, a + (b - a) / ARROW_FACTOR)


def _add_sphere(scn, c, r, rgba):
    import mujoco
    import numpy as np

    g = _next_geom(scn)
    mujoco.mjv_initGeom(g, mujoco.mjtGeom.mjGEOM_SPHERE, np.array([r, r, r]), np.asarray(c, float),
                        np.eye(3).reshape(-1), np.asarray(rgba, np.float32))
    g.emission = 0.4
    g.category = mujoco.mjtCatBit.mjCAT_DECOR


def _add_box(scn, c, right, up, n, half, rgba, emission=0.0):
    import mujoco
    import numpy as np

    g = _next_geom(scn)
    mat = np.column_stack([right, up, n]).reshape(-1)
    mujoco.mjv_initGeom(g, mujoco.mjtGeom.mjGEOM_BOX, np.asarray(half, float), np.asarray(c, float), mat,
                        np.asarray(rgba, np.float32))
    g.emission = emission
    g.specular = 0.0
    g.category = mujoco.mjtCatBit.mjCAT_DECOR


def _add_ring(scn, c, axis, r, width, rgba, *, view_n, right, up):
    """A circular arrow about ``axis`` (right-hand sense), 300 degrees, ending in an arrowhead."""
    import mujoco
    import numpy as np

    axis = np.asarray(axis, float)
    e1 = right - np.dot(right, axis) * axis
    if np.linalg.norm(e1) < 1e-6:
        e1 = up - np.dot(up, axis) * axis
    e1 /= np.linalg.norm(e1)
    e2 = np.cross(axis, e1)
    angles = np.linspace(np.radians(20), np.radians(312), 26)
    pts = [c + r * (np.cos(a) * e1 + np.sin(a) * e2) for a in angles]
    for a, b in zip(pts[:-2], pts[1:-1]):
        g = _next_geom(scn)
        _init(g, mujoco.mjtGeom.mjGEOM_CAPSULE, rgba)
        mujoco.mjv_connector(g, mujoco.mjtGeom.mjGEOM_CAPSULE, width, a, b)
    start = c + r * (np.cos(np.radians(310)) * e1 + np.sin(np.radians(310)) * e2)
    tip = c + r * (np.cos(np.radians(358)) * e1 + np.sin(np.radians(358)) * e2)
    _add_arrow(scn, start, tip, width * 3.5, rgba)




if __name__ == "__main__":
    if len(sys.argv) != 2:
        print("usage: python -m eqcheck.report.render JOBFILE.json|- (internal: used by eqcheck.report.write; '-': "
              "the job file's path comes on stdin)", file=sys.stderr)
        raise SystemExit(2)
    raise SystemExit(_child_main(sys.argv[1]))
