"""MuJoCo's warnings, captured, and what an MJCF file's warning points at.

MuJoCo's default warning handler prints ``WARNING: ...`` and a blank line to stderr and
appends ``MUJOCO_LOG.TXT`` in the current directory. `captured` installs a handler that
collects the texts instead (the handler is global to the process; `eqcheck.sim.mujoco_warnings`
uses the same one around simulations) and restores the previous one. Reading an MJCF file
with a NaN in a numeric attribute, MuJoCo only warns "XML contains a 'NaN'": `nan_attribute`
finds the element and the attribute, so that the error names the field and the value.
"""

from __future__ import annotations

import contextlib
import math
from pathlib import Path

import mujoco

from eqcheck.models.mjcf_files import model_trees

__all__ = ["captured", "nan_attribute"]

# attributes that name or refer to something (never read as numbers by MuJoCo: a body may be named "nan")
_NAMES = frozenset("""name class childclass joint joint1 joint2 jointinparent body body1 body2 site site1 site2
geom geom1 geom2 tendon tendon1 tendon2 actuator mesh material texture hfield skin file target objname objtype
reftype refname prefix plugin instance key value cranksite slidersite refsite model meshdir texturedir assetdir
type mode builtin content_type tag""".split())


@contextlib.contextmanager
def captured():
    """``with captured() as messages:`` MuJoCo's warning texts during the block, in order (list of str)."""
    messages: list[str] = []
    previous = mujoco.get_mju_user_warning()
    mujoco.set_mju_user_warning(messages.append)  # list.append: safe from rollout's worker threads
    try:
        yield messages
    finally:
        mujoco.set_mju_user_warning(previous)


def _is_nan(token: str) -> bool:
    try:
        return math.isnan(float(token))
    except ValueError:
        return False


def nan_attribute(path: str | Path) -> tuple[str, str, str] | None:
    """(file, field, value) of the first numeric attribute of the MJCF file ``path`` (or of a file it
    includes) that holds a NaN, or None. ``field`` is ``<element>.<attribute>``, the element named by its
    own name (``body 'a'``) or by its nearest named ancestor and its tag (``body 'a' inertial``); the root
    ``<mujoco>`` is not named (``option.gravity``)."""
    for file, root in model_trees(path):
        stack = [(root, None)]
        while stack:
            el, where = stack.pop()
            name = el.get("name")
            here = "" if where is None else f"{el.tag} {name!r}" if name else f"{where} {el.tag}".strip()
            for attr, value in el.attrib.items():
                if attr not in _NAMES and any(_is_nan(t) for t in value.split()):
                    return str(file), f"{here}.{attr}", value
            stack.extend((child, here) for child in reversed(list(el)))
    return None
