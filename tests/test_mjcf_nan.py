"""A NaN in an MJCF file is bad input named by file, field and value: MuJoCo's parser only warns "XML
contains a 'NaN'" (on stderr, and into ./MUJOCO_LOG.TXT); the warning is captured and the attribute found."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

from eqcheck.models.errors import InputError
from eqcheck.models.mjcf import load_arm

ARM = """<mujoco>{option}<worldbody><body name="{body}" pos="{pos}"><joint name="h" axis="{axis}"/>
<inertial pos="0.2 0 0" mass="{mass}" diaginertia="0.1 0.1 0.1"/>{include}</body></worldbody></mujoco>"""
FINE = dict(option="", body="a", pos="0 0 0", axis="0 1 0", mass="1", include="")

CASES = {  # what is NaN: (the file's fields, the field named, the value)
    "body pos": (dict(pos="0 0 nan"), "body 'a'.pos", "0 0 nan"),
    "inertial mass": (dict(mass="nan"), "body 'a' inertial.mass", "nan"),
    "option gravity": (dict(option='<option gravity="0 0 NaN"/>'), "option.gravity", "0 0 NaN"),
    "joint axis": (dict(axis="0 -nan 1"), "joint 'h'.axis", "0 -nan 1"),
    # a body named "nan" is a name, not a number: the NaN is the mass
    "named nan": (dict(body="nan", mass="nan"), "body 'nan' inertial.mass", "nan"),
}


def write(tmp_path: Path, **fields) -> Path:
    p = tmp_path / "m.xml"
    p.write_text(ARM.format(**{**FINE, **fields}))
    return p


@pytest.mark.parametrize("what", list(CASES))
def test_nan_is_named_by_field_and_value(tmp_path, what, capfd):
    fields, field, value = CASES[what]
    with pytest.raises(InputError) as e:
        load_arm(write(tmp_path, **fields))
    assert e.value.field == field and repr(value) in e.value.message and "NaN" in e.value.message, str(e.value)
    out, err = capfd.readouterr()
    assert out == err == "", "MuJoCo's warning must not reach stderr"


def test_nan_in_an_included_file_names_that_file(tmp_path):
    (tmp_path / "part.xml").write_text('<mujoco><geom type="sphere" size="0.1 nan"/></mujoco>')
    p = write(tmp_path, include='<include file="part.xml"/>')
    with pytest.raises(InputError) as e:
        load_arm(p)
    assert e.value.file == str(tmp_path / "part.xml") and e.value.field == "geom.size", str(e.value)


def test_nan_in_a_file_included_from_a_subfolder_is_found_where_mujoco_finds_it(tmp_path):
    """MuJoCo resolves an include against the main file's folder, then against the including file's: a file
    that only sub/ holds is sub/'s (named); one in both folders is the main folder's (the control: the NaN in
    sub/'s copy is then not MuJoCo's, the model loads)."""
    sub = tmp_path / "sub"
    sub.mkdir()
    (sub / "a.xml").write_text('<mujoco><include file="b.xml"/></mujoco>')
    (sub / "b.xml").write_text('<mujoco><geom type="sphere" size="0.1 nan"/></mujoco>')
    p = write(tmp_path, include='<include file="sub/a.xml"/>')
    with pytest.raises(InputError) as e:
        load_arm(p)
    assert e.value.file == str(sub / "b.xml") and e.value.field == "geom.size", str(e.value)
    (tmp_path / "b.xml").write_text('<mujoco><geom type="sphere" size="0.1"/></mujoco>')
    assert load_arm(p).nq == 1


def test_finite_model_loads_without_a_note(tmp_path, capfd):
    """The negative control: the same file with finite numbers (and a body named "nan") loads, no warning."""
    for fields in (FINE, dict(body="nan")):
        arm = load_arm(write(tmp_path, **fields))
        assert arm.nq == 1 and not [n for n in arm.notes if "MuJoCo warned" in n]
    assert capfd.readouterr() == ("", "")


def test_cli_one_line_exit_2_and_no_mujoco_log(tmp_path):
    p = write(tmp_path, mass="nan")
    cwd = tmp_path / "cwd"
    cwd.mkdir()
    env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}
    res = subprocess.run([sys.executable, "-P", "-m", "eqcheck", "torques", str(p), "--q", "0.1"], cwd=cwd,
                         capture_output=True, text=True, env=env)
    assert res.returncode == 2 and res.stdout == ""
    assert res.stderr.splitlines() == [f"eqcheck torques: error: {p}: body 'a' inertial.mass: must be finite, "
                                       "got 'nan' (NaN)"]
    assert not list(cwd.iterdir()), "nothing written into the working directory (MUJOCO_LOG.TXT)"
