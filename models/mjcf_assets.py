"""MJCF asset files that are missing: what statics can do without, and what it cannot.

Statics needs masses, centres of mass and inertias, never the look of a part. A mesh
file that is missing stops MuJoCo's compiler, so before compiling:

* a mesh geom that adds nothing to any inertia (its body has an explicit
  ``<inertial>`` under ``compiler inertiafromgeom="auto"``, or inertia never comes
  from geoms, or the geom is massless or outside ``inertiagrouprange``, or it is on
  the world body) is dropped with its mesh, and a note says so;
* a mesh geom whose mesh a body's inertia is computed from is an `InputError` naming
  the body, the geom, the mesh and the file: the statics would be wrong without it;
* a texture whose file is missing is dropped (materials stop referring to it).
"""

from __future__ import annotations

import math
from pathlib import Path

import mujoco

from eqcheck.models.errors import InputError

__all__ = ["drop_missing_assets"]


def _resolve(base: Path, folder: str, file: str) -> Path:
    p = Path(file)
    if p.is_absolute():
        return p
    d = Path(folder) if folder else Path()
    return (d if d.is_absolute() else base / d) / p


def _adds_inertia(spec: mujoco.MjSpec, geom) -> bool:
    """True when MuJoCo computes some body's inertia from ``geom`` (compiler inertiafromgeom, group, mass)."""
    body = geom.parent
    if body is None or body.name == "world" or body is spec.worldbody:
        return False
    mode = spec.compiler.inertiafromgeom
    if mode == mujoco.mjtInertiaFromGeom.mjINERTIAFROMGEOM_FALSE:
        return False
    if mode == mujoco.mjtInertiaFromGeom.mjINERTIAFROMGEOM_AUTO and body.explicitinertial:
        return False
    lo, hi = spec.compiler.inertiagrouprange
    if not lo <= geom.group <= hi:
        return False
    mass = geom.mass
    if not math.isnan(mass):
        return mass != 0.0
    return geom.density != 0.0


def drop_missing_assets(spec: mujoco.MjSpec, path: str | Path) -> list[str]:
    """Drop what refers to missing mesh and texture files from ``spec`` (in place); return the notes.

    Raises `InputError` when a body's inertia is computed from a mesh whose file is missing.
    """
    base = Path(path).resolve().parent
    missing = {}
    for m in spec.meshes:
        if m.file:
            f = _resolve(base, spec.meshdir, m.file)
            if not f.is_file():
                missing[m.name] = (m, f)
    notes = []
    if missing:
        dropped = []
        for k, g in enumerate(list(spec.geoms)):
            if g.type != mujoco.mjtGeom.mjGEOM_MESH or g.meshname not in missing:
                continue
            body = g.parent.name if g.parent is not None else "world"
            geom = g.name or f"#{k}"
            _, f = missing[g.meshname]
            if _adds_inertia(spec, g):
                raise InputError(str(path), f"body {body!r} geom {geom!r}",
                                 f"mesh {g.meshname!r}: file {f} not found, and the body's mass and inertia are "
                                 "computed from this mesh (no explicit <inertial>): the statics need them; give "
                                 "the body an <inertial> or provide the mesh file")
            dropped.append(f"{geom} ({body})")
            spec.delete(g)
        for m, _ in missing.values():
            spec.delete(m)
        notes.append(f"mesh files not found ({', '.join(sorted(str(f) for _, f in missing.values()))}): "
                     f"{len(dropped)} mesh geoms dropped ({', '.join(dropped) or 'none'}); every inertia is "
                     "explicit or from other geoms, so the statics do not depend on them")
    gone = []
    for t in list(spec.textures):
        if t.file and not _resolve(base, spec.texturedir, t.file).is_file():
            gone.append(t.name or t.file)
            for mat in spec.materials:
                names = list(mat.textures)
                if t.name and t.name in names:
                    mat.textures = ["" if n == t.name else n for n in names]
            spec.delete(t)
    if gone:
        notes.append(f"texture files not found, textures dropped (visual only): {gone}")
    return notes
