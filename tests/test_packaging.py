"""Packaging and layering: one import namespace, every package shipped, imports flow down only.

The repository keeps models/, analysis/ and sim/ at the top level; installed, they are
eqcheck.models, eqcheck.analysis and eqcheck.sim (pyproject's package-dir). Layers:
models < analysis < sim < the front end (eqcheck.cli, eqcheck.report); a module may import
its own layer and those below it, never above.
"""

from __future__ import annotations

import ast
import subprocess
import sys
import tomllib
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
PYPROJECT = tomllib.loads((ROOT / "pyproject.toml").read_text())
PACKAGE_DIR = PYPROJECT["tool"]["setuptools"]["package-dir"]
LAYER = {"eqcheck.models": 0, "eqcheck.analysis": 1, "eqcheck.sim": 2, "eqcheck.cli": 3, "eqcheck.report": 3}
OLD_ROOTS = ("models", "analysis", "sim")


def _modules():
    """(dotted name, path) of every module of the installed namespace, from the package-dir mapping."""
    for pkg, folder in PACKAGE_DIR.items():
        base = ROOT / folder
        for path in sorted(base.rglob("*.py")):
            rel = path.relative_to(base).with_suffix("")
            # a mapped subfolder (eqcheck/models is not one: models/ is mapped separately)
            if pkg == "eqcheck" and rel.parts[0] in {p.split(".")[1] for p in PACKAGE_DIR if p.count(".") == 1}:
                continue
            parts = [p for p in rel.parts if p != "__init__"]
            yield ".".join([pkg, *parts]), path


def _layer(module: str) -> int | None:
    for prefix, layer in LAYER.items():
        if module == prefix or module.startswith(prefix + "."):
            return layer
    return None


def test_every_package_is_listed():
    """A folder with an __init__.py that is missing from `packages` imports in an editable install
    but is silently absent from a wheel."""
    listed = set(PYPROJECT["tool"]["setuptools"]["packages"])
    found = {name for name, path in _modules() if path.name == "__init__.py"}
    assert found - listed == set(), f"packages missing from pyproject.toml: {sorted(found - listed)}"
    assert listed - found == set(), f"listed packages without an __init__.py: {sorted(listed - found)}"


def test_imports_flow_down_and_use_the_namespace():
    bad = []
    for name, path in _modules():
        own = _layer(name)
        tree = ast.parse(path.read_text(), str(path))
        for node in ast.walk(tree):
            if isinstance(node, ast.Import):
                targets = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
                targets = [node.module]
            else:
                continue
            for t in targets:
                if t.split(".")[0] in OLD_ROOTS:
                    bad.append(f"{path.relative_to(ROOT)}:{node.lineno} imports {t} (use eqcheck.{t})")
                layer = _layer(t)
                if own is not None and layer is not None and layer > own:
                    bad.append(f"{path.relative_to(ROOT)}:{node.lineno}: {name} imports {t}, a layer above it")
    assert not bad, "\n".join(bad)


def test_analysis_and_models_never_import_mujoco_or_matplotlib():
    """The analytic side is independent of the simulator it is checked against; only the MJCF
    builder and reader in models/ talk to MuJoCo (MjSpec, and its warning handler while reading), lazily where
    they can."""
    allowed = {"eqcheck.models.mjcf", "eqcheck.models.mjcf_assets", "eqcheck.models.urdf", "eqcheck.models.mujoco_log"}
    bad = []
    for name, path in _modules():
        if _layer(name) not in (0, 1) or name in allowed:
            continue
        for node in ast.walk(ast.parse(path.read_text())):
            mods = ([a.name for a in node.names] if isinstance(node, ast.Import)
                    else [node.module] if isinstance(node, ast.ImportFrom) and node.module else [])
            for m in mods:
                if m.split(".")[0] in ("mujoco", "matplotlib"):
                    bad.append(f"{name}:{node.lineno} imports {m}")
    assert not bad, bad


def _run(*args, cwd=None):
    return subprocess.run([sys.executable, "-P", *args], capture_output=True, text=True, cwd=cwd or ROOT.parent)


def test_import_eqcheck_is_light_and_exports_the_api():
    code = ("import sys, eqcheck\n"
            "assert eqcheck.__version__\n"
            "assert not any(m.split('.')[0] in ('mujoco', 'matplotlib') for m in sys.modules), 'heavy import'\n"
            "f = eqcheck.tau_eq_jacobian\n"
            "assert callable(f) and 'mujoco' not in sys.modules\n"
            "assert callable(eqcheck.check_scenario)\n"
            "print(eqcheck.__version__)\n")
    out = _run("-c", code)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == PYPROJECT_VERSION()


def PYPROJECT_VERSION() -> str:
    text = (ROOT / "eqcheck" / "__init__.py").read_text()
    return next(ln.split("=")[1].strip().strip('"') for ln in text.splitlines() if ln.startswith("__version__"))


@pytest.mark.parametrize("old", OLD_ROOTS)
def test_old_top_level_names_are_not_installed(old):
    out = _run("-c", f"import {old}")
    assert out.returncode != 0 and "ModuleNotFoundError" in out.stderr


def test_python_m_eqcheck_and_version():
    out = _run("-m", "eqcheck", "--version")
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == f"eqcheck {PYPROJECT_VERSION()}"
    out = _run("-m", "eqcheck", "--help")
    assert out.returncode == 0 and "COMMAND" in out.stdout


def test_shipped_scenarios_are_found_through_the_package():
    code = ("from eqcheck.sim.check import default_scenarios\n"
            "names = [p.name for p in default_scenarios()]\n"
            "assert 'seed_report.toml' in names, names\n")
    out = _run("-c", code)
    assert out.returncode == 0, out.stderr


def test_drift_log_keeps_its_public_names_after_the_split():
    """analysis/drift_log.py was split by concern (reading, and the analyses in analysis/drift_analysis.py): every
    name either defines is importable from analysis.drift_log as before, the very same object; reading a log loads
    neither the analyses nor the linear model."""
    from eqcheck.analysis import drift_analysis, drift_log, linear

    for name in drift_analysis.__all__:
        assert name in drift_log.__all__ and getattr(drift_log, name) is getattr(drift_analysis, name), name
    assert drift_log.discrete_response is linear.discrete_response
    assert all(hasattr(drift_log, n) for n in drift_log.__all__)
    with pytest.raises(AttributeError):
        drift_log.no_such_name  # noqa: B018
    code = ("import sys; import eqcheck.analysis.drift_log as L; L.load_log; "
            "print(sorted(m for m in sys.modules if m.startswith('eqcheck.analysis')))")
    out = subprocess.run([sys.executable, "-P", "-c", code], capture_output=True, text=True, check=True).stdout
    assert "drift_analysis" not in out and "eqcheck.analysis.linear" not in out, out
