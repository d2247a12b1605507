"""Unit tables: factors that convert a CAD unit to SI (m, kg, rad, kg m^2, N, N m).

Units are converted at the edges (file readers and writers); everything inside
the project is SI.
"""

from __future__ import annotations

import math
import re

LENGTH = {"m": 1.0, "cm": 1e-2, "mm": 1e-3, "in": 0.0254, "ft": 0.3048}
MASS = {"kg": 1.0, "g": 1e-3, "lbm": 0.45359237}
ANGLE = {"rad": 1.0, "deg": math.pi / 180.0}
FORCE = {"N": 1.0, "lbf": 4.4482216152605, "mN": 1e-3}

KINDS = {"length": LENGTH, "mass": MASS, "angle": ANGLE, "force": FORCE}


def factor(kind: str, unit: str) -> float:
    """SI factor of ``unit`` of ``kind`` ('length', 'mass', 'angle', 'force').

    ValueError names the kind, the unit and the accepted ones.
    """
    table = KINDS[kind]
    if unit not in table:
        raise ValueError(f"unknown {kind} unit {unit!r}; use one of {sorted(table)}")
    return table[unit]


_PRODUCT = re.compile(r"^\s*([A-Za-z]+)\s*\*\s*([A-Za-z]+)\s*\^\s*2\s*$")


def inertia_factor(unit: str) -> float:
    """SI factor of an inertia unit written mass*length^2 (kg*m^2, g*mm^2, lbm*in^2...)."""
    m = _PRODUCT.match(unit)
    if not m or m.group(1) not in MASS or m.group(2) not in LENGTH:
        raise ValueError(
            f"unknown inertia unit {unit!r}; write mass*length^2 with mass in {sorted(MASS)} "
            f"and length in {sorted(LENGTH)}, e.g. 'kg*mm^2'"
        )
    return MASS[m.group(1)] * LENGTH[m.group(2)] ** 2


def torque_factor(unit: str) -> float:
    """SI factor of a torque unit written force*length (N*m, N*mm, lbf*in...)."""
    parts = [p.strip() for p in unit.split("*")]
    if len(parts) != 2 or parts[0] not in FORCE or parts[1] not in LENGTH:
        raise ValueError(
            f"unknown torque unit {unit!r}; write force*length with force in {sorted(FORCE)} "
            f"and length in {sorted(LENGTH)}, e.g. 'N*mm'"
        )
    return FORCE[parts[0]] * LENGTH[parts[1]]
