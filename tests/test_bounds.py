"""Hostile numbers and structures in input files are bad input at validation, never a failure deep
inside numpy, tomllib or MuJoCo: nesting deeper than any real file, finite numbers whose squares and
products overflow, masses below MuJoCo's mjMINVAL, directions that the plain norm overflows or
underflows. Every refusal names the file, the field and the value; directions are normalised
exactly instead, and the result is checked against the plain normalisation."""

from __future__ import annotations

import math
import re
import textwrap
from pathlib import Path

import mujoco
import numpy as np
import pytest

from arms import RR
from eqcheck.cli.main import main
from eqcheck.models import bounds
from eqcheck.models.cad import read_cad
from eqcheck.models.errors import InputError
from eqcheck.models.mjcf import load_arm
from eqcheck.models.scenario import load_scenario
from eqcheck.models.simscape_m import parse_datafile
from eqcheck.models.simscape_xml import read_import_xml
from eqcheck.models.tomlread import MAX_NESTING, load_toml
from eqcheck.models.transforms import unit_vector

PENDULUM = Path(__file__).resolve().parent.parent / "models" / "pendulum.toml"


def write(d: Path, name: str, text: str) -> Path:
    p = d / name
    p.write_text(textwrap.dedent(text))
    return p


def one_line(err: InputError, file: Path, field: str, *needles) -> None:
    text = str(err)
    assert "\n" not in text and text.startswith(f"{file}: {field}: " if field else f"{file}: "), text
    for n in needles:
        assert n in text, text


# --------------------------------------------------------------------------------------
# nesting
# --------------------------------------------------------------------------------------
@pytest.mark.parametrize("text,field", [
    ("x = " + "[" * 5000 + "]" * 5000, ""),  # tomllib itself recurses too deep
    ("x = " + "[" * (MAX_NESTING + 5) + "]" * (MAX_NESTING + 5), "x" + "[0]" * MAX_NESTING),
    ("x = " + "{a = " * 40 + "1" + "}" * 40, "x" + ".a" * MAX_NESTING),
    ("[" + ".".join(["t"] * 200) + "]\nx = 1", ".".join(["t"] * (MAX_NESTING + 1))),
], ids=["5000 arrays", "37 arrays", "40 inline tables", "200 dotted tables"])
def test_deep_toml_is_one_line(tmp_path, text, field):
    p = tmp_path / "deep.toml"
    p.write_text(text)
    with pytest.raises(InputError) as e:
        load_toml(p)
    one_line(e.value, p, field, "nested too deeply")
    assert len(str(e.value)) < 500


def test_toml_nesting_within_the_limit_is_read(tmp_path):
    p = tmp_path / "ok.toml"
    p.write_text("x = " + "[" * MAX_NESTING + "1" + "]" * MAX_NESTING)
    x = load_toml(p)["x"]
    for _ in range(MAX_NESTING - 1):
        x = x[0]
    assert x == [1]


def test_deep_toml_through_the_cli(tmp_path, capsys):
    p = tmp_path / "arm.toml"
    p.write_text('name = "a"\ngravity = ' + "[" * 5000 + "]" * 5000)
    assert main(["build", str(p), "-o", str(tmp_path / "a.xml")]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "nested too deeply" in err and "Recursion" not in err
    assert not list(tmp_path.glob("a.xml*"))


def test_deep_struct_in_a_simscape_m_file(tmp_path):
    p = tmp_path / "x_DataFile.m"
    p.write_text("smiData.Solid(1).mass = " + "struct('a', " * 3000 + "1" + ")" * 3000 + ";\n")
    with pytest.raises(InputError) as e:
        parse_datafile(p)
    one_line(e.value, p, "line 1", "nested more than 8 levels")
    assert len(str(e.value)) < 400
    # negative control: a struct of a struct parses (and is refused for what it is, not for its depth)
    p.write_text("smiData.Solid(1) = struct('ID', 'x', 'inner', struct('a', 1));\n")
    try:
        parse_datafile(p)
    except InputError as e:
        assert "nested" not in str(e)


def test_deep_instance_tree_in_a_simscape_xml(tmp_path):
    inst = ('<Instance name="i{k}" entityUid="e"><Transform><Rotation>1 0 0 0 1 0 0 0 1</Rotation>'
            "<Translation>0 0 0</Translation></Transform>")
    n = 2000
    xml = ('<SimscapeMultibodyImportXML><RootAssembly name="r"><InstanceTree>'
           + "".join(inst.format(k=k) for k in range(n)) + "</Instance>" * n
           + "</InstanceTree></RootAssembly></SimscapeMultibodyImportXML>")
    p = tmp_path / "deep.xml"
    p.write_text(xml)
    with pytest.raises(InputError, match="nested more than 256 levels"):
        read_import_xml(p)
    p.write_text(xml.replace("".join(inst.format(k=k) for k in range(n)), inst.format(k=0) + inst.format(k=1))
                 .replace("</Instance>" * n, "</Instance>" * 2))
    assert len(list(read_import_xml(p).walk())) == 2


# --------------------------------------------------------------------------------------
# extreme finite numbers
# --------------------------------------------------------------------------------------
def pendulum_with(tmp_path: Path, old: str, new: str) -> Path:
    text = PENDULUM.read_text()
    assert old in text
    return write(tmp_path, "p.toml", text.replace(old, new, 1))


BAD_CAD = [
    ("gravity = [0, -9.81, 0]", "gravity = [0, -1e308, 0]", "gravity[1]", "|acceleration| <= 1e+06"),
    ("mass = 1.0", "mass = 1e-300", "part[1].mass", "below MuJoCo's mjMINVAL"),
    ("inertia = [0.083408333, 0.00015, 0.083408333]", "inertia = [1e-300, 1e-300, 1e-300]", "part[1].inertia",
     "below MuJoCo's mjMINVAL"),
    ("mass = 1.0", "mass = 1e300", "part[1].mass", "|mass| <= 1e+12 kg"),
    ("mass = 1.0", "mass = 1" + "0" * 400, "part[1].mass", "must be finite"),
    ("com = [0, 0.5, 0]", "com = [0, 1e300, 0]", "part[1].com[1]", "|length| <= 1e+06 m"),
    ("translation = [0, 0, 0]", "translation = [1e200, 0, 0]", "joint[0].translation[0]", "|length|"),
    ("inertia = [0.083408333, 0.00015, 0.083408333]", "inertia = [1e200, 1e200, 1e200]", "part[1].inertia[0]",
     "|inertia|"),
    ("gear = 1", "gear = 1e-300", "motor[0].gear", "outside |gear|"),
    ("gear = 1", "gear = 1\nrating = 1e300", "motor[0].rating", "|moment|"),
    ("axis = [0, 0, 1]", "axis = [0, 0, 1]\nlower = -1e300\nupper = 1e300", "joint[0].lower", "|angle|"),
]


@pytest.mark.parametrize("old,new,field,needle", BAD_CAD, ids=[b[1][:30] for b in BAD_CAD])
def test_extreme_cad_numbers_are_bad_input(tmp_path, capsys, old, new, field, needle):
    p = pendulum_with(tmp_path, old, new)
    with pytest.raises(InputError) as e:
        read_cad(p)
    one_line(e.value, p, field, needle)
    out = tmp_path / "p.xml"
    assert main(["build", str(p), "-o", str(out)]) == 2
    assert capsys.readouterr().err.count("\n") == 1 and not out.exists()


@pytest.mark.parametrize("axis,expected", [
    ("[1e308, 1e308, 0]", (math.sqrt(0.5), math.sqrt(0.5), 0.0)),
    ("[0, 0, 1e-320]", (0.0, 0.0, 1.0)),
    ("[-3e-310, 4e-310, 0]", (-0.6, 0.8, 0.0)),
])
def test_extreme_axes_are_directions(tmp_path, axis, expected):
    """The plain norm overflows (inf) or underflows (0) on these; the direction is still exact, and the
    written MJCF compiles to the same axis (no 'nan nan inf')."""
    p = pendulum_with(tmp_path, "axis = [0, 0, 1]", f"axis = {axis}")
    arm = read_cad(p)
    assert np.allclose(arm.joints[0].axis, expected, rtol=0, atol=1e-12)
    assert main(["build", str(p), "-o", str(tmp_path / "p.xml")]) == 0
    xml = (tmp_path / "p.xml").read_text()
    assert "nan" not in xml and "inf" not in xml
    m = mujoco.MjModel.from_xml_path(str(tmp_path / "p.xml"))
    assert np.allclose(m.jnt_axis[0], expected, atol=1e-12)


def test_unit_vector_matches_the_plain_normalisation_where_that_works():
    rng = np.random.default_rng(3)
    for _ in range(200):
        v = rng.normal(size=3) * 10.0 ** rng.uniform(-100, 100)
        assert np.allclose(unit_vector(v), v / np.linalg.norm(v), rtol=1e-15, atol=1e-15)
    for bad in ([0, 0, 0], [np.inf, 0, 0], [np.nan, 1, 0]):
        with pytest.raises(ValueError):
            unit_vector(bad)


BAD_SCENARIO = [
    ("force = [0, -1, 0]", "force = [1e308, 0, 0]", "case[0].load[0].force[0]", "|force| <= 1e+15 N"),
    ("force = [0, -1, 0]", "moment = [0, 0, 1e300]", "case[0].load[0].moment[2]", "|moment|"),
    ("force = [0, -1, 0]", "point = [1e300, 0, 0]", "case[0].load[0].point[0]", "|length|"),
    ("q = [30]", "q = [1e300]", "case[0].q[0]", "|angle| <= 1e+06 rad"),
    ("q = [30]", "q = [30]\ntau_claimed = [1e300]", "case[0].tau_claimed[0]", "|moment|"),
]


@pytest.mark.parametrize("old,new,field,needle", BAD_SCENARIO, ids=[b[1][:24] for b in BAD_SCENARIO])
def test_extreme_scenario_numbers_are_bad_input(tmp_path, old, new, field, needle):
    write(tmp_path, "p.toml", PENDULUM.read_text())
    text = textwrap.dedent("""
        model = "p.toml"
        [units]
        angle = "deg"
        [[case]]
        name = "a"
        q = [30]
        [[case.load]]
        body = "rod"
        force = [0, -1, 0]
    """)
    p = write(tmp_path, "sc.toml", text.replace(old, new, 1))
    with pytest.raises(InputError) as e:
        load_scenario(p)
    one_line(e.value, p, field, needle)
    # negative control: the scenario as written is accepted and its torque is the pendulum's
    ok = write(tmp_path, "ok.toml", text)
    assert load_scenario(ok).cases[0].loads[0].force == (0.0, -1.0, 0.0)


def test_gravity_beyond_bounds_in_mjcf(tmp_path):
    xml = ('<mujoco><option gravity="0 -1e308 0"/><worldbody><body name="a"><joint name="j" type="hinge"/>'
           '<inertial pos="0 0 0" mass="1" diaginertia="1 1 1"/></body></worldbody></mujoco>')
    p = write(tmp_path, "g.xml", xml)
    with pytest.raises(InputError) as e:
        load_arm(p)
    one_line(e.value, p, "gravity[1]", "|acceleration|")
    p = write(tmp_path, "c.xml", xml.replace("-1e308", "-9.81").replace('pos="0 0 0" mass', 'pos="1e200 0 0" mass'))
    with pytest.raises(InputError) as e:
        load_arm(p)
    one_line(e.value, p, "body 'a'.com[0]", "|length|")
    assert load_arm(write(tmp_path, "ok.xml", xml.replace("-1e308", "-9.81"))).gravity == (0.0, -9.81, 0.0)


def test_sweep_options_beyond_bounds(tmp_path, capsys):
    arm = write(tmp_path, "rr.toml", RR)
    for opt, needle in (("--load=link2:1e308,0,0", "|force|"), ("--load=link2:1,0,0@1e300,0,0", "|length|"),
                        ("--payload=link2:1e300", "|mass|"), ("--grid=j1=1e300", "|angle|")):
        assert main(["sweep", str(arm), "-o", str(tmp_path / "o"), opt]) == 2
        err = capsys.readouterr().err
        assert err.count("\n") == 1 and needle in err, err
    assert not (tmp_path / "o").exists()


def test_bounds_are_mujocos_and_keep_products_finite():
    assert bounds.MJ_MINVAL == mujoco.mjMINVAL
    # the largest torque the bounds allow, its square, and a stiffness over the smallest inertia stay finite
    tau = bounds.MAX_FORCE * bounds.MAX_LENGTH + bounds.MAX_MASS * bounds.MAX_ACCELERATION * bounds.MAX_LENGTH
    assert math.isfinite(tau**2) and math.isfinite(tau * bounds.MAX_LENGTH / bounds.MJ_MINVAL)
    assert math.isfinite((tau / bounds.MJ_MINVAL) ** 2 * bounds.MAX_ANGLE**2)
    doc = (Path(__file__).resolve().parent.parent / "models" / "README.md").read_text()
    section = doc[doc.index("## Bounds"):]
    for kind, (limit, unit) in bounds.LIMITS.items():
        assert re.search(rf"{kind}.*{limit:g}".replace("+", r"\+"), section), kind


URDF = """<robot name="r"><link name="world"/>
<link name="a"><inertial><origin xyz="{com}"/><mass value="{mass}"/>
<inertia ixx="1" iyy="1" izz="1" ixy="0" ixz="0" iyz="0"/></inertial></link>
<joint name="j" type="continuous"><parent link="world"/><child link="a"/><axis xyz="{axis}"/></joint></robot>"""


@pytest.mark.parametrize("mass,com,field,needle", [
    ("1e-300", "0 0 0", "link 'a' inertial.mass", "below MuJoCo's mjMINVAL"),  # named by its link
    ("1e300", "0 0 0", "body 'a'.mass", "|mass|"),
    ("1", "1e300 0 0", "body 'a'.com[0]", "|length|"),
])
def test_urdf_numbers_beyond_bounds(tmp_path, mass, com, field, needle):
    p = write(tmp_path, "u.urdf", URDF.format(mass=mass, com=com, axis="0 0 1"))
    with pytest.raises(InputError) as e:
        load_arm(p)
    one_line(e.value, p, field, needle)


@pytest.mark.parametrize("axis,expected", [("1e308 1e308 0", (math.sqrt(0.5), math.sqrt(0.5), 0.0)),
                                           ("0 0 1e-320", (0.0, 0.0, 1.0))])
def test_urdf_extreme_axes_are_directions(tmp_path, axis, expected):
    arm = load_arm(write(tmp_path, "u.urdf", URDF.format(mass="1", com="0 0 0", axis=axis)))
    assert np.allclose(arm.joints[0].axis, expected, atol=1e-12)
