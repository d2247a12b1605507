"""Input errors quote the user's numbers in the file's own units, with the unit (QA B6): a CAD inertia in g*mm^2
is reported in g*mm^2, not as the SI eigenvalues; an MJCF ref="0.3" in degrees as 0.3 deg, not 0.00524 rad."""

from __future__ import annotations

import textwrap

import pytest

from eqcheck.cli.main import main
from eqcheck.models.errors import InputError
from eqcheck.models.mjcf import load_arm

CAD = """
ground = "base"
[units]
length = "mm"
mass = "g"
{inertia_unit}
[[part]]
name = "base"
mass = 500
inertia = [1e5, 1e5, 1e5]
[[part]]
name = "link"
mass = 200
com = [100, 0, 0]
inertia = {moments}
products = {products}
[[joint]]
name = "j"
type = "revolute"
parent = "base"
child = "link"
axis = [0, 0, 1]
"""


def cad(tmp_path, moments, products="[0, 0, 0]", inertia_unit=""):
    p = tmp_path / "arm.toml"
    p.write_text(textwrap.dedent(CAD.format(moments=moments, products=products, inertia_unit=inertia_unit)))
    return p


@pytest.mark.parametrize("moments,products,inertia_unit,words", [
    # the default inertia unit, mass*length^2: g*mm^2; SI would read 0.001 + 0.008 < 0.01
    ("[1e6, 8e6, 1e7]", "[0, 0, 0]", "", "principal moments 1e+06 + 8e+06 < 1e+07 g*mm^2"),
    ("[2e6, 3e7, 3e7]", "[1e5, -2e5, 3e7]", "", "g*mm^2)"),
    ("[1, 8, 10]", "[0, 0, 0]", 'inertia = "kg*cm^2"', "principal moments 1 + 8 < 10 kg*cm^2"),
])
def test_cad_inertia_errors_in_the_files_units(tmp_path, capsys, moments, products, inertia_unit, words):
    path = cad(tmp_path, moments, products, inertia_unit)
    with pytest.raises(InputError) as e:
        load_arm(path)
    msg = str(e.value)
    assert "part[1].inertia" in msg and words in msg, msg
    assert "0.001 +" not in msg and "0.0001 +" not in msg  # not the SI figures
    assert main(["torques", str(path), "--q", "0"]) == 2
    err = capsys.readouterr().err
    assert words in err and len(err.splitlines()) == 1


def test_cad_principal_moments_of_a_non_definite_inertia_in_the_files_units(tmp_path):
    with pytest.raises(InputError, match=r"not positive semi-definite \(principal moments \[-1\.71069e\+07, "
                                         r"3\.0001e\+07, 4\.91059e\+07\] g\*mm\^2\)"):
        load_arm(cad(tmp_path, "[2e6, 3e7, 3e7]", "[1e5, -2e5, 3e7]"))
    load_arm(cad(tmp_path, "[2e6, 3e7, 3e7]", "[1e5, -2e5, 3e5]"))  # negative control: a physical one loads


MJCF = """<mujoco>{compiler}<worldbody><body name="a"><joint name="h1" axis="0 1 0"/>
<joint name="h2" axis="1 0 0" ref="0.3"/><geom size="0.1" pos="0.2 0 0" mass="1"/></body></worldbody></mujoco>"""


@pytest.mark.parametrize("compiler,shown", [("", "ref = 0.3 deg"), ('<compiler angle="degree"/>', "ref = 0.3 deg"),
                                            ('<compiler angle="radian"/>', "ref = 0.3 rad")])
def test_mjcf_ref_error_in_the_files_angle_unit(tmp_path, compiler, shown):
    p = tmp_path / "ref.xml"
    p.write_text(MJCF.format(compiler=compiler))
    with pytest.raises(InputError) as e:
        load_arm(p)
    assert "joint 'h2'" in str(e.value) and shown + " " in str(e.value), str(e.value)
    assert "0.00523599" not in str(e.value) and "0.005235987755982988" not in str(e.value)
