"""`eqcheck import-simscape` then `eqcheck run` on the real CrustCrawler export (one command to a checked model)."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import mujoco
import pytest

REPO = Path(__file__).resolve().parent.parent
DATA = REPO.parent / "shared" / "data" / "simscape" / "crust_crawler"
DATAFILE = DATA / "assembly_crust_crawler_DataFile.m"


def _cli(*args):
    return subprocess.run([sys.executable, "-P", "-m", "eqcheck", *args], capture_output=True, text=True, cwd=REPO)


@pytest.fixture
def imported(tmp_path):
    if not DATAFILE.is_file():
        pytest.skip(f"real Simscape export not found at {DATAFILE} (../shared/data is absent)")
    res = _cli("import-simscape", str(DATAFILE), "-o", str(tmp_path / "arm.toml"))
    assert res.returncode == 0, res.stderr
    assert "5 revolute joints" in res.stdout
    return tmp_path


def test_import_then_run_passes_and_mjcf_loads(imported):
    res = _cli("run", str(imported / "arm.scenario.toml"), "--no-log")
    assert res.returncode == 0, res.stdout + res.stderr
    assert "2/2 analytic cases pass" in res.stdout
    res = _cli("build", str(imported / "arm.toml"), "-o", str(imported / "arm.xml"))
    assert res.returncode == 0, res.stderr
    model = mujoco.MjModel.from_xml_path(str(imported / "arm.xml"))
    assert model.njnt == 5 and model.nu == 5


def test_import_bad_gravity_and_missing_file_exit_2(tmp_path):
    res = _cli("import-simscape", str(tmp_path / "none_DataFile.m"), "-o", str(tmp_path / "a.toml"))
    assert res.returncode == 2 and "Traceback" not in res.stderr and res.stderr.count("\n") == 1
    if DATAFILE.is_file():
        res = _cli("import-simscape", str(DATAFILE), "--gravity", "0,-9.8", "-o", str(tmp_path / "a.toml"))
        assert res.returncode == 2 and "--gravity" in res.stderr
    assert not (tmp_path / "a.toml").exists()


def test_help():
    res = _cli("import-simscape", "--help")
    assert res.returncode == 0 and "smiData" in res.stdout
