"""eqcheck: a MuJoCo-based verifier of static equilibrium for robot arms.

The package has four layers, imported top-down only:

* `eqcheck.models`   what the arm *is*: CAD parameter files, URDF/MJCF/Simscape readers, units, the MJCF builder;
* `eqcheck.analysis` what the mechanics *says* (no MuJoCo): kinematics, Jacobians, ``tau_eq`` two ways, drift logs;
* `eqcheck.sim`      what MuJoCo *does*: the headless check, wrenches, verdicts, MCAP logs;
* `eqcheck.cli`, `eqcheck.report`  the front end: commands and documents.

Importing ``eqcheck`` loads neither MuJoCo nor matplotlib: the names below are
resolved on first use (``eqcheck.check_scenario`` imports `eqcheck.sim.check`).
"""

from __future__ import annotations

import importlib

__version__ = "0.2.0"

#: public name -> module that defines it (loaded lazily, on first attribute access)
_API = {
    "ArmModel": "eqcheck.models.arm",
    "EqcheckError": "eqcheck.models.errors",
    "InputError": "eqcheck.models.errors",
    "load_arm": "eqcheck.models.mjcf",
    "build_model": "eqcheck.models.mjcf",
    "write_mjcf": "eqcheck.models.mjcf",
    "read_cad": "eqcheck.models.cad",
    "load_scenario": "eqcheck.models.scenario",
    "forward_kinematics": "eqcheck.analysis.kinematics",
    "point_jacobian": "eqcheck.analysis.kinematics",
    "Load": "eqcheck.analysis.wrench",
    "resolve_load": "eqcheck.analysis.wrench",
    "shift_wrench": "eqcheck.analysis.wrench",
    "tau_eq_jacobian": "eqcheck.analysis.statics",
    "tau_eq_recursive": "eqcheck.analysis.statics",
    "forward_statics": "eqcheck.analysis.statics",
    "load_log": "eqcheck.analysis.drift_log",
    "check_scenario": "eqcheck.sim.check",
    "CaseResult": "eqcheck.sim.check",
    "write_log": "eqcheck.sim.mcap_log",
}

__all__ = ["__version__", *_API]


def __getattr__(name: str):
    module = _API.get(name)
    if module is None:
        raise AttributeError(f"module 'eqcheck' has no attribute {name!r}")
    value = getattr(importlib.import_module(module), name)
    globals()[name] = value
    return value


def __dir__():
    return sorted(__all__)
