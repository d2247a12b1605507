"""Simscape Multibody import: the real crust_crawler export and small hand-written exports.

The real export lives outside the repository (../shared/data/simscape from the repo root);
those tests skip with a message when it is absent. World poses are checked with this file's
own forward kinematics of the written CAD file (read back with `models.cad.read_cad`), against
expectations computed here independently: the XML's instance transforms, and Simscape's joint
equation T_F = T_B * J(q) evaluated on numbers parsed here with a regular expression.
"""

from __future__ import annotations

import dataclasses
import math
import re
import tomllib
import xml.etree.ElementTree as ET
from pathlib import Path

import mujoco
import numpy as np
import pytest

from eqcheck.models.cad import read_cad
from eqcheck.models.errors import InputError
from eqcheck.models.mjcf import build_model, write_mjcf
from eqcheck.models.simscape import ImportReport, read_simscape, write_import
from eqcheck.models.simscape_m import parse_datafile

REPO = Path(__file__).resolve().parents[1]
DATA = REPO / "tests" / "data" / "simscape"
CRUST = REPO.parent / "shared" / "data" / "simscape" / "crust_crawler"
CRUST_M = CRUST / "assembly_crust_crawler_DataFile.m"
CRUST_XML = CRUST / "assembly_crust_crawler.xml"
real = pytest.mark.skipif(
    not (CRUST_M.is_file() and CRUST_XML.is_file()),
    reason=f"the real Simscape export is not available at {CRUST} (../shared/data/simscape/crust_crawler "
           "relative to the repository root)")

TOL = 1e-6  # m and rad, as required
# SI factors, written out here (not taken from models.units)
SI = {"mm": 1e-3, "cm": 1e-2, "m": 1.0, "in": 0.0254, "kg": 1.0, "g": 1e-3, "lbm": 0.45359237,
      "kg*mm^2": 1e-6, "kg*m^2": 1.0, "g*cm^2": 1e-7, "lbm*in^2": 0.45359237 * 0.0254 ** 2, "g*mm^2": 1e-9,
      "rad": 1.0, "deg": math.pi / 180}


# -- small geometry, written independently of models.transforms ---------------------------


def rot(axis, angle):
    a = np.asarray(axis, float)
    if not np.any(a):
        return np.eye(3)
    x, y, z = a / np.linalg.norm(a)
    c, s, C = math.cos(angle), math.sin(angle), 1 - math.cos(angle)
    return np.array([[c + x * x * C, x * y * C - z * s, x * z * C + y * s],
                     [y * x * C + z * s, c + y * y * C, y * z * C - x * s],
                     [z * x * C - y * s, z * y * C + x * s, c + z * z * C]])


def T(axis=(0, 0, 0), angle=0.0, t=(0, 0, 0), scale=1.0):
    return rot(axis, angle), np.asarray(t, float) * scale


def mul(*ps):
    R, t = np.eye(3), np.zeros(3)
    for Rb, tb in ps:
        R, t = R @ Rb, R @ tb + t
    return R, t


def inv(p):
    return p[0].T, -p[0].T @ p[1]


def Rz(q):
    return rot((0, 0, 1), q), np.zeros(3)


def Tz(d):
    return np.eye(3), np.array([0.0, 0.0, d])


def quat_mat(q):
    w, x, y, z = np.asarray(q, float) / np.linalg.norm(q)
    return np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
                     [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
                     [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)]])


def rot_angle(R):
    return math.acos(max(-1.0, min(1.0, (np.trace(R) - 1) / 2)))


def assert_pose(got, want, what=""):
    dt = float(np.linalg.norm(got[1] - want[1]))
    dr = rot_angle(got[0].T @ want[0])
    assert dt < TOL and dr < TOL, f"{what}: off by {dt:.3g} m, {dr:.3g} rad"


def body_poses(arm, q):
    """World poses of the bodies of an ArmModel (MuJoCo conventions), own implementation."""
    out, k = [], 0
    for b in arm.bodies:
        pose = (quat_mat(b.quat), np.asarray(b.pos, float))
        if b.parent >= 0:
            pose = mul(out[b.parent], pose)
        for j in b.joints:
            a, c = np.asarray(j.axis), np.asarray(j.anchor)
            if j.kind == "revolute":
                Rj = rot(a, q[k])
                pose = mul(pose, (Rj, c - Rj @ c))
            else:
                pose = mul(pose, (np.eye(3), a * q[k]))
            k += 1
        out.append(pose)
    return out


def part_poses(arm, q, report: ImportReport | None = None):
    """World poses of every CAD part; with ``report``, in the export's world (via ground_pose)."""
    bodies = body_poses(arm, q)
    out = {}
    for b, bp in zip(arm.bodies, bodies):
        for p in b.parts:
            out[p.name] = mul(bp, (quat_mat(p.quat), np.asarray(p.pos, float)))
    if report is not None:
        g = (np.asarray(report.ground_pose[1]), np.asarray(report.ground_pose[0]))
        out = {k: mul(g, v) for k, v in out.items()}
    return out


def imported(tmp_path, name, **kw):
    report = write_import(DATA / f"{name}_DataFile.m", out_toml=tmp_path / f"{name}.toml", **kw)
    return report, read_cad(report.toml)


# -- the real export: independent readings ------------------------------------------------

_LINE = re.compile(r"^smiData\.(\w+)\((\d+)\)\.([\w.]+) = (.*?);(?:\s*%\s*(\S+))?\s*$")


def raw_smidata(path):
    """(array, index) -> {field: value in SI}, by a plain regular expression (the real file only)."""
    out = {}
    for line in Path(path).read_text(encoding="utf-8").splitlines():
        m = _LINE.match(line)
        if not m:
            continue
        array, idx, fieldname, value, unit = m.groups()
        if value.startswith("'"):
            v = value[1:-1]
        else:
            nums = [float(x) for x in value.strip("[]").split()]
            v = np.asarray(nums) * SI[unit] if unit else np.asarray(nums)
        out.setdefault((array, int(idx)), {})[fieldname] = v
    return out


def raw_frames(raw):
    frames = {}
    for (array, _), f in raw.items():
        if array == "RigidTransform" and f["ID"]:
            frames[f["ID"]] = T(f["axis"], float(f["angle"][0]), f["translation"])
    return frames


def xml_world(path):
    """Instance key 'a:b' -> world pose, and instance key -> entityUid, from the XML (own reading)."""
    ns = "{urn:mathworks:SimscapeMultibody:import}"
    root = ET.parse(path).getroot()
    poses, entity = {}, {}

    def walk(el, parent_key, parent_pose):
        for inst in el.findall(f"{ns}Instance"):
            tr = inst.find(f"{ns}Transform")
            R = np.array([float(x) for x in tr.find(f"{ns}Rotation").text.split()]).reshape(3, 3)
            t = np.array([float(x) for x in tr.find(f"{ns}Translation").text.split()])
            key = inst.get("name") if parent_key is None else f"{parent_key}:{inst.get('name')}"
            pose = mul(parent_pose, (R, t))
            poses[key], entity[key] = pose, inst.get("entityUid")
            walk(inst, key, pose)

    walk(root.find(f"{ns}RootAssembly/{ns}InstanceTree"), None, (np.eye(3), np.zeros(3)))
    part_uids = {p.get("uid") for p in root.find(f"{ns}Parts")}
    return poses, entity, part_uids


@pytest.fixture(scope="module")
def crust(tmp_path_factory):
    if not (CRUST_M.is_file() and CRUST_XML.is_file()):
        pytest.skip(f"the real Simscape export is not available at {CRUST}")
    out = tmp_path_factory.mktemp("crust") / "arm.toml"
    report = write_import(CRUST_M, xml=CRUST_XML, out_toml=out)
    return report, read_cad(report.toml)


@real
def test_real_five_revolute_joints_in_a_chain(crust):
    report, arm = crust
    assert arm.nq == 5 and len(report.joints) == 5
    assert all(j.kind == "revolute" for j in arm.joints)
    assert [b.parent for b in arm.bodies] == [-1, 0, 1, 2, 3, 4]  # one chain, one joint per moving body
    assert all(len(b.joints) == 1 for b in arm.bodies[1:])
    assert [(j.base, j.follower) for j in report.joints] == [(f"Assem{k}-1", f"Assem{k + 1}-1") for k in range(1, 6)]
    assert not any(j.inverted for j in report.joints)
    assert report.cut_joints == ()
    assert len(report.parts) == 31 == len(set(report.parts))  # one part per instance, unique names
    assert len(report.welds) == 25  # 31 parts in 6 rigid bodies
    assert report.ground == "Assem1-1/Base-1"


@real
def test_real_total_mass_is_the_sum_over_instances(crust):
    report, arm = crust
    raw = raw_smidata(CRUST_M)
    mass_of = {f["ID"]: float(f["mass"][0]) for (a, _), f in raw.items() if a == "Solid" and f["ID"]}
    _, entity, part_uids = xml_world(CRUST_XML)
    instances = [k for k, e in entity.items() if e in part_uids]
    assert len(instances) == 31
    expected = sum(mass_of[entity[k]] for k in instances)  # each part counted once per instance
    assert arm.total_mass == pytest.approx(expected, rel=1e-12)
    assert report.total_mass == pytest.approx(expected, rel=1e-12)
    assert sorted(k for _, k in report.instances) == sorted(instances)
    # several parts have more than one instance (the Servo-Disc: 10 instances in 4 sub-assemblies)
    assert sum(entity[k] == "Servo-Disc*:*Default" for k in instances) == 10


@real
def test_real_world_poses_equal_the_xml_instance_transforms(crust):
    """At the pose the XML shows, every part of the written model sits where the XML puts it."""
    report, arm = crust
    xml_poses, _, _ = xml_world(CRUST_XML)
    assert report.xml_pose is not None
    got = part_poses(arm, report.xml_pose, report)
    for name, key in report.instances:
        assert_pose(got[name], xml_poses[key], key)
    # and relative to the ground part, without the report's ground_pose
    rel = part_poses(arm, report.xml_pose)
    g_xml = xml_poses["Assem1-1:Base-1"]
    for name, key in report.instances:
        assert_pose(rel[name], mul(inv(g_xml), xml_poses[key]), key)
    assert_pose((np.asarray(report.ground_pose[1]), np.asarray(report.ground_pose[0])), g_xml, "ground")


@real
def test_real_export_pose_and_zero_pose(crust):
    """Zero pose and export pose (Rz.Pos) both follow T_F = T_B * Rz(q), computed here from the raw file."""
    report, arm = crust
    raw = raw_smidata(CRUST_M)
    frames = raw_frames(raw)
    rz = {f["ID"].strip("[]"): float(f["Rz.Pos"][0]) for (a, _), f in raw.items() if a == "RevoluteJoint" and f["ID"]}
    assert report.joint_names == tuple(f"Assem{k}-1:-:Assem{k + 1}-1" for k in range(1, 6))
    export = [rz[n] for n in report.joint_names]
    assert report.export_pose == pytest.approx(export, abs=1e-15)
    assert math.degrees(export[0]) == pytest.approx(122.6014100933125)

    def expected(q):
        world = {"Assem1-1": frames["RootGround[Assem1-1]"]}
        for k in range(1, 6):
            b, f = f"Assem{k}-1", f"Assem{k + 1}-1"
            world[f] = mul(world[b], frames[f"B[{b}:-:{f}]"], Rz(q[k - 1]), inv(frames[f"F[{b}:-:{f}]"]))
        return {i: mul(world[i.split(":")[0]], frames[f"AssemblyGround[{i}]"])
                for i in (k for _, k in report.instances)}

    for q in (export, [0.0] * 5, [0.3, -1.0, 2.0, -0.5, 1.5]):
        want = expected(q)
        got = part_poses(arm, q, report)
        for name, key in report.instances:
            assert_pose(got[name], want[key], f"{key} at q={q}")


@real
def test_real_export_pose_differs_from_the_xml_pose_and_says_so(crust):
    """The data file's Rz.Pos and the XML's transforms are two different poses of the same arm."""
    report, _ = crust
    xml_deg = [math.degrees(v) for v in report.xml_pose]
    assert xml_deg == pytest.approx([162.86948865752382, -43.94534391711671, 98.54896511798908,
                                     122.38741877507523, 46.308949115656596], abs=1e-6)
    warn = [w for w in report.warnings if "differ from the pose of the XML" in w]
    assert len(warn) == 1 and "122.601 deg (data file) vs 162.869 deg (XML)" in warn[0]
    assert not [w for w in report.warnings if w not in warn]  # geometry and mass properties agree
    scen = tomllib.loads(Path(report.scenario).read_text(encoding="utf-8"))
    assert [c["name"] for c in scen["case"]] == ["export pose", "xml pose"]
    assert scen["case"][1]["q"] == pytest.approx(report.xml_pose, abs=0)


@real
def test_real_scenario_file(crust):
    report, arm = crust
    scen = tomllib.loads(Path(report.scenario).read_text(encoding="utf-8"))
    assert Path(report.scenario).name == "arm.scenario.toml"
    assert scen["model"] == "arm.toml"
    assert scen["units"] == {"length": "m", "angle": "rad"}
    case = scen["case"][0]
    assert case["name"] == "export pose" and case["gravity"] is True
    assert case["q"] == list(report.export_pose)
    assert len(case["q"]) == arm.nq


@real
def test_real_cad_file_is_si_gravity_and_unrated_motors(crust):
    report, arm = crust
    text = Path(report.toml).read_text(encoding="utf-8")
    doc = tomllib.loads(text)
    assert doc["units"] == {"length": "m", "mass": "kg", "angle": "rad", "inertia": "kg*m^2"}
    assert doc["gravity"] == [0.0, 0.0, -9.80665]
    assert arm.gravity == (0.0, 0.0, -9.80665)
    assert len(doc["motor"]) == 5 and all("rating" not in m for m in doc["motor"])
    assert text.count("# unrated") == 5
    assert [m.joint for m in arm.motors] == list(arm.joint_names)
    # mixed units of the real file: NewBase.step is given in m and kg*m^2, most parts in mm and kg*mm^2
    nb = next(p for p in doc["part"] if p["name"] == "Assem2-1/NewBase.step-1")
    assert nb["com"] == [-0.00030893410258943361, -0.00044403020031794766, 0.0079397099266352317]
    base = next(p for p in doc["part"] if p["name"] == "Assem1-1/Base-1")
    assert base["inertia"] == pytest.approx([2012.7951810780301e-6, 3251.2643974183306e-6, 2052.3099399021635e-6],
                                            rel=1e-15)


@real
def test_real_mjcf_loads_in_plain_mujoco(crust, tmp_path):
    report, arm = crust
    path = write_mjcf(arm, tmp_path / "arm.xml")
    m = mujoco.MjModel.from_xml_path(str(path))
    assert m.nq == 5 and m.nu == 5
    assert float(np.sum(m.body_mass)) == pytest.approx(report.total_mass, rel=1e-12)
    # this file's forward kinematics agrees with MuJoCo's
    d = mujoco.MjData(m)
    d.qpos[:] = report.export_pose
    mujoco.mj_kinematics(m, d)
    for i, (R, t) in enumerate(body_poses(arm, report.export_pose)):
        assert np.allclose(d.xpos[i + 1], t, atol=1e-12)
        assert np.allclose(d.xmat[i + 1].reshape(3, 3), R, atol=1e-12)


@real
def test_real_scenario_passes_eqcheck_run(crust):
    check = pytest.importorskip("eqcheck.sim.check", reason="eqcheck.sim.check not available")
    from eqcheck.models.scenario import load_scenario

    report, _ = crust
    results = check.check_scenario(load_scenario(report.scenario))
    assert [r.case.name for r in results] == ["export pose", "xml pose"]
    assert all(r.passed for r in results), [(r.case.name, r.verdict) for r in results]


@real
def test_real_without_xml_falls_back_to_the_naming_convention(crust, tmp_path):
    report, arm = crust
    r2 = write_import(CRUST_M, xml=False, out_toml=tmp_path / "arm.toml")
    arm2 = read_cad(r2.toml)
    assert r2.xml is None and r2.xml_pose is None
    assert any("SolidWorks naming convention" in w for w in r2.warnings)
    assert any("Assem2^Assem1-1" in w and "empty sub-assembly" in w for w in r2.warnings)
    assert arm2.bodies == arm.bodies  # the same model, bit for bit
    assert r2.total_mass == report.total_mass


@real
def test_real_xml_found_beside_the_data_file(crust, tmp_path):
    report, arm = crust
    (tmp_path / "a").mkdir()  # an output file's folder must exist (as for every -o FILE)
    r = write_import(CRUST_M, out_toml=tmp_path / "a" / "b.toml")
    assert r.xml == str(CRUST_XML)
    assert any("found beside the data file" in n for n in r.notes)
    assert Path(r.scenario) == tmp_path / "a" / "b.scenario.toml"
    assert tomllib.loads(Path(r.scenario).read_text(encoding="utf-8"))["model"] == "b.toml"


# -- hand-written exports -----------------------------------------------------------------

UNIT_CASES = [("mm", "CoM"), ("cm", "CoM"), ("m", "CoM"), ("in", "CoM"), ("kg", "mass"), ("g", "mass"),
              ("lbm", "mass"), ("kg*mm^2", "MoI"), ("kg*m^2", "MoI"), ("g*cm^2", "MoI"), ("lbm*in^2", "MoI"),
              ("g*mm^2", "PoI"), ("rad", "angle"), ("deg", "angle")]


@pytest.mark.parametrize("unit,fieldname", UNIT_CASES)
def test_each_unit_is_converted_to_si(tmp_path, unit, fieldname):
    array = "RigidTransform" if fieldname == "angle" else "Solid"
    value = "3.5" if fieldname in ("mass", "angle") else "[3.5 -2 0.25]"
    p = tmp_path / "u_DataFile.m"
    p.write_text(f"smiData.{array}(1).{fieldname} = {value};  % {unit}\n", encoding="utf-8")
    f = parse_datafile(p).arrays[array][0].fields[fieldname]
    want = np.array([3.5] if fieldname in ("mass", "angle") else [3.5, -2, 0.25]) * SI[unit]
    assert np.allclose(np.atleast_1d(f.value), want, rtol=1e-15, atol=0)
    assert f.unit == unit


def test_units_file_mixed_line_by_line(tmp_path):
    report, arm = imported(tmp_path, "units")
    doc = tomllib.loads(Path(report.toml).read_text(encoding="utf-8"))
    parts = {p["name"]: p for p in doc["part"]}
    assert parts["Base-1"]["mass"] == 2.0 and parts["Base-1"]["com"] == pytest.approx([0, 0, 0.05])
    assert parts["Base-1"]["inertia"] == pytest.approx([0.02, 0.02, 0.01])
    assert parts["Arm-1"]["mass"] == pytest.approx(0.5) and parts["Arm-1"]["com"] == pytest.approx([0.25, 0, 0])
    assert parts["Arm-1"]["inertia"] == pytest.approx([1e-3, 2e-3, 2e-3])
    lbm, inch = 0.45359237, 0.0254
    assert parts["Forearm-1"]["mass"] == pytest.approx(lbm)
    assert parts["Forearm-1"]["com"] == pytest.approx([6 * inch, 0, 0])
    assert parts["Forearm-1"]["inertia"] == pytest.approx(np.array([1, 3, 3]) * lbm * inch ** 2)
    assert parts["Hand-1"]["products"] == pytest.approx([0, 0, 1e-7])  # PoI in g*mm^2 beside MoI in kg*m^2
    assert arm.total_mass == pytest.approx(2 + 0.5 + lbm + 0.2)
    assert [j.kind for j in report.joints] == ["revolute", "revolute", "prismatic"]
    assert report.export_pose == pytest.approx([math.radians(30), 0.5, 2 * inch])
    # geometry, with every transform in its own unit
    B1, F1 = T(t=(0, 0, 10), scale=0.01), T()
    B2, F2 = T((1, 0, 0), math.pi / 2, (500, 0, 0), 1e-3), T((1, 0, 0), math.pi / 2, (-2, 0, 0), 0.01)
    B3, F3 = T((0, 1, 0), math.pi / 2, (12, 0, 0), inch), T(t=(0, 0, -0.01))
    for q in (report.export_pose, (0, 0, 0), (-1.0, 2.0, -0.3)):
        arm_w = mul(B1, Rz(q[0]), inv(F1))
        fore_w = mul(arm_w, B2, Rz(q[1]), inv(F2))
        hand_w = mul(fore_w, B3, Tz(q[2]), inv(F3))
        got = part_poses(arm, q, report)
        for name, want in (("Arm-1", arm_w), ("Forearm-1", fore_w), ("Hand-1", hand_w)):
            assert_pose(got[name], want, f"{name} at {q}")


def test_quote_styles_give_the_same_export(tmp_path):
    a, b = parse_datafile(DATA / "quotes_single_DataFile.m"), parse_datafile(DATA / "quotes_double_DataFile.m")
    ids = [e.id for e in a.entries("RigidTransform")]
    assert ids == [e.id for e in b.entries("RigidTransform")]
    assert ids[0] == 'B[Bäse ^&.plate 100%-1:-:O\'Brien "arm"-1]'  # '' and "" are quotes; % inside is text
    assert [e.id for e in a.entries("Solid")] == ["Bäse ^&.plate 100%*:*Default", 'O\'Brien "arm"*:*Default']
    ra, arm_a = imported(tmp_path, "quotes_single")
    rb, arm_b = imported(tmp_path, "quotes_double")
    assert arm_a.bodies == arm_b.bodies and arm_a.motors == arm_b.motors
    assert ra.joint_names == ('Bäse ^&.plate 100%-1:-:O\'Brien "arm"-1',)
    assert ra.ground == "Bäse ^&.plate 100%-1"
    m = mujoco.MjModel.from_xml_path(str(write_mjcf(arm_a, tmp_path / "q.xml")))
    assert mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, 'O\'Brien "arm"-1') == 2


def test_rigid_sub_assemblies_with_the_xml(tmp_path):
    report, arm = imported(tmp_path, "subassembly", xml=DATA / "subassembly.xml")
    assert report.warnings == ()
    assert [len(b.parts) for b in arm.bodies] == [2, 3]  # Frame-1 and Upper-1 (with the nested Pair-1)
    assert {p.name for p in arm.bodies[1].parts} == {"Upper-1/Tube-1", "Upper-1/Pair-1/Plate-1",
                                                     "Upper-1/Pair-1/Plate-2"}
    assert "Frame-1/Foot plate" in report.parts  # mapped to 'Plate' by the XML only
    assert [b.mass for b in arm.bodies] == pytest.approx([2.5, 2.0])
    # every part where the XML puts it (the XML is at the export pose, 15 deg)
    xml_poses, _, _ = xml_world(DATA / "subassembly.xml")
    got = part_poses(arm, report.export_pose, report)
    for name, key in report.instances:
        assert_pose(got[name], xml_poses[key], key)
    # combined mass properties of Upper-1, from the parts' world poses (parallel-axis theorem)
    props = {"Tube-1": (1.0, [0.15, 0, 0], [1e-4, 7.5e-3, 7.5e-3]),
             "Pair-1:Plate-1": (0.5, [0, 0, 0.0025], [4e-4, 4e-4, 8e-4]),
             "Pair-1:Plate-2": (0.5, [0, 0, 0.0025], [4e-4, 4e-4, 8e-4])}
    items = []
    for rel, (m, c, i) in props.items():
        R, t = xml_poses[f"Upper-1:{rel}"]
        items.append((m, R @ np.asarray(c) + t, R @ np.diag(i) @ R.T))
    mass = sum(m for m, _, _ in items)
    com = sum(m * c for m, c, _ in items) / mass
    inertia = sum(i + m * (np.dot(c - com, c - com) * np.eye(3) - np.outer(c - com, c - com)) for m, c, i in items)
    bR, bt = body_poses(arm, report.export_pose)[1]
    bR, bt = mul((np.asarray(report.ground_pose[1]), np.asarray(report.ground_pose[0])), (bR, bt))
    assert np.allclose(bR @ np.asarray(arm.bodies[1].com) + bt, com, atol=1e-12)
    assert np.allclose(bR @ np.asarray(arm.bodies[1].inertia) @ bR.T, inertia, atol=1e-12)


def test_rigid_sub_assemblies_without_the_xml_lose_the_unmappable_instance(tmp_path):
    report, arm = imported(tmp_path, "subassembly", xml=False)
    assert any("'Frame-1:Foot plate'" in w and "matches no Solid" in w for w in report.warnings)
    assert "Frame-1/Foot plate" not in report.parts
    assert arm.total_mass == pytest.approx(4.0)  # the 0.5 kg foot plate is missing: the XML is needed


def test_inverted_base_follower_pairs(tmp_path):
    report, arm = imported(tmp_path, "inverted")
    j1, j2 = report.joints
    assert (j1.name, j1.inverted, j1.parent, j1.child) == ("Arm-1:-:Base-1", True, "Base-1", "Arm-1")
    assert (j2.name, j2.inverted) == ("Arm-1:-:Finger-1", False)
    assert report.welds == (("Arm-1", "Tool-1"),)  # the weld [Tool-1:-:Arm-1], also inverted
    assert report.export_pose == pytest.approx([math.radians(40), math.radians(-20)])
    mm = 1e-3
    RG = T((1, 0, 0), 0.3, (10, 20, 30), mm)
    B1, F1 = T((1, 0, 0), math.pi / 2, (100, 0, 50), mm), T((0, 0.6, 0.8), 0.5, (0, 0, 200), mm)
    B2, F2 = T((0.48, 0.6, 0.64), 2.5, (30, -20, 10), mm), T(t=(-300, 0, 0), scale=mm)
    B3, F3 = T((0, 1, 0), 0.9, (250, 10, 0), mm), T((0.8, 0, 0.6), 3.0, (0, 0, 15), mm)
    for q in (report.export_pose, (0.0, 0.0), (-1.3, 2.2)):
        # Simscape: T_F = T_B * Rz(q) with Base-1 the follower, so the arm turns by -q about F1's z
        arm_w = mul(RG, F1, Rz(-q[0]), inv(B1))
        assert_pose(mul(arm_w, B1, Rz(q[0])), mul(RG, F1), "joint equation")
        tool_w = mul(arm_w, F2, inv(B2))  # weld: T_B(Tool) == T_F(Arm)
        finger_w = mul(arm_w, B3, Rz(q[1]), inv(F3))
        got = part_poses(arm, q, report)
        for name, want in (("Base-1", RG), ("Arm-1", arm_w), ("Tool-1", tool_w), ("Finger-1", finger_w)):
            assert_pose(got[name], want, f"{name} at {q}")
    # the ground is placed off the world origin and tilted: gravity in the model's (ground) axes
    assert np.allclose(arm.gravity, RG[0].T @ np.array([0, 0, -9.80665]), atol=1e-15)
    assert np.allclose(report.ground_pose[0], RG[1]) and np.allclose(report.ground_pose[1], RG[0])


def test_prismatic_joint(tmp_path):
    report, arm = imported(tmp_path, "prismatic")
    assert [j.kind for j in arm.joints] == ["prismatic", "revolute"]
    assert report.export_pose == pytest.approx([0.025, math.radians(-35)])
    mm = 1e-3
    RG = T(t=(100, 0, 0), scale=mm)
    B1, F1 = T((0, 1, 0), math.radians(60), (0, 40, 20), mm), T((0.6, 0, 0.8), 1.2, (5, 0, -3), mm)
    B2, F2 = T(t=(10, 10, 10), scale=mm), T((1, 0, 0), 0.7, (0, -50, 0), mm)
    for q in (report.export_pose, (0.0, 0.0), (-0.2, 1.0)):
        carriage = mul(RG, B1, Tz(q[0]), inv(F1))
        pendulum = mul(carriage, B2, Rz(q[1]), inv(F2))
        got = part_poses(arm, q, report)
        assert_pose(got["Carriage-1"], carriage, f"carriage at {q}")
        assert_pose(got["Pendulum-1"], pendulum, f"pendulum at {q}")
    # the slide axis is B1's z axis (tilted 60 deg about y), in world axes
    slide = body_poses(arm, (0, 0))[1][0] @ np.asarray(arm.joints[0].axis)
    assert np.allclose(slide, B1[0][:, 2], atol=1e-15)


def test_cut_joint_is_reported_and_left_out(tmp_path):
    report, arm = imported(tmp_path, "cut")
    assert report.cut_joints == ("Rocker-1:-:Ground-1",)
    assert any("cut joint RevoluteJoint(4)" in w and "left out" in w for w in report.warnings)
    assert arm.nq == 3 and [b.parent for b in arm.bodies] == [-1, 0, 1, 2]
    assert "Rocker-1:-:Ground-1" not in arm.joint_names


def test_unmarked_loop_is_cut_with_a_warning(tmp_path):
    text = (DATA / "cut_DataFile.m").read_text(encoding="utf-8")
    p = tmp_path / "loop_DataFile.m"
    p.write_text("\n".join(ln for ln in text.splitlines() if "chosen as a cut joint" not in ln) + "\n",
                 encoding="utf-8")
    report = write_import(p, out_toml=tmp_path / "loop.toml")
    assert report.cut_joints == ("Rocker-1:-:Ground-1",)
    assert any("does not mark as cut" in w for w in report.warnings)


def test_cut_joint_of_an_unsupported_type_is_left_out(tmp_path):
    text = (DATA / "cut_DataFile.m").read_text(encoding="utf-8")
    text = text.replace("smiData.RevoluteJoint(4).Rz.Pos = 0;  % deg\nsmiData.RevoluteJoint(4).ID",
                        "smiData.SphericalJoint(1).S.Pos.Angle = 0;  % deg\n"
                        "smiData.SphericalJoint(1).S.Pos.Axis = [0 0 1];\nsmiData.SphericalJoint(1).ID")
    assert "SphericalJoint(1).ID = '[Rocker-1:-:Ground-1]'" in text
    p = tmp_path / "sph_DataFile.m"
    p.write_text(text, encoding="utf-8")
    report = write_import(p, out_toml=tmp_path / "sph.toml")
    assert report.cut_joints == ("Rocker-1:-:Ground-1",) and len(report.joints) == 3


@pytest.mark.parametrize("name", ["units", "prismatic", "inverted", "cut", "quotes_single", "subassembly",
                                  "reference_parts"])
def test_hand_written_imports_load_in_mujoco(tmp_path, name):
    report, arm = imported(tmp_path, name)
    m = mujoco.MjModel.from_xml_path(str(write_mjcf(arm, tmp_path / f"{name}.xml")))
    assert m.nq == len(report.joints)
    assert float(np.sum(m.body_mass)) == pytest.approx(report.total_mass, rel=1e-12)
    build_model(arm)


def test_report_is_frozen_and_last_assignment_wins(tmp_path):
    report, _ = imported(tmp_path, "prismatic")
    with pytest.raises(dataclasses.FrozenInstanceError):
        report.parts = ()
    df = parse_datafile(DATA / "prismatic_DataFile.m")
    sized = df.arrays["RigidTransform"][-1]  # sized with null values first, then filled
    assert sized.index == 5 and sized.id == "RootGround[Rail-1]"
    assert sized.fields["translation"].value == pytest.approx((0.1, 0, 0))


def test_struct_sizing_lines(tmp_path):
    text = (DATA / "prismatic_DataFile.m").read_text(encoding="utf-8")
    old = ("smiData.RevoluteJoint(1).Rz.Pos = 0.0;\nsmiData.RevoluteJoint(1).ID = '';\n")
    assert old in text
    p = tmp_path / "s_DataFile.m"
    p.write_text(text.replace(old, "smiData.RevoluteJoint(1) = struct('Rz', 0, \"ID\", '');\n"), encoding="utf-8")
    report = write_import(p, out_toml=tmp_path / "s.toml")
    assert report.export_pose == pytest.approx([0.025, math.radians(-35)])


# -- malformed input: every error names the file and the line ---------------------------------

BASE = DATA / "prismatic_DataFile.m"


def _edit(old, new):
    def f(text):
        assert old in text, old
        return text.replace(old, new, 1)
    return f


MALFORMED = [
    ("unknown unit", _edit("[5 0 -3];  % mm", "[5 0 -3];  % furlong"), "[5 0 -3]", "unknown unit 'furlong'"),
    ("unit of the wrong kind", _edit("mass = 0.8;  % kg", "mass = 0.8;  % mm"), "mass = 0.8", "needs a mass unit"),
    ("missing unit", _edit("mass = 0.8;  % kg", "mass = 0.8;"), "mass = 0.8", "no unit comment"),
    ("unterminated string", _edit("ID = 'Carriage*:*Default';", "ID = 'Carriage*:*Default;"),
     "Carriage*:*Default", "unterminated string"),
    ("not a number", _edit("[800 900 1000];", "[800 9O0 1000];"), "9O0", "expected a number"),
    ("wrong vector length", _edit("[0 40 20];  % mm", "[0 40];  % mm"), "[0 40]", "vector of 3 numbers"),
    ("code is never run", _edit("ID = 'Pendulum*:*Default';", "ID = system('rm -rf ~');"), "system(",
     "never run"),
    ("not an assignment", _edit("%Inertia Type - Custom", "disp(smiData)"), "disp(smiData)", "not an assignment"),
    ("index 0", _edit("smiData.Solid(3).mass = 0.3;", "smiData.Solid(0).mass = 0.3;"), "Solid(0)", "1 or more"),
    ("not finite", _edit("mass = 0.8;  % kg", "mass = NaN;  % kg"), "mass = NaN", "not finite"),
    ("trailing text", _edit("mass = 0.8;  % kg", "mass = 0.8 0.9;  % kg"), "mass = 0.8 0.9", "unexpected text"),
    ("negative mass", _edit("mass = 0.8;  % kg", "mass = -0.8;  % kg"), "mass = -0.8", "mass must be positive"),
    ("non-physical inertia", _edit("[800 900 1000];", "[100 100 1000];"), "[100 100 1000]", "triangle inequality"),
    ("ID without :-:", _edit("'B[Carriage-1:-:Pendulum-1]'", "'B[Carriage-1 Pendulum-1]'"),
     "'B[Carriage-1 Pendulum-1]'", "separated by ':-:'"),
    ("B without F", _edit("'F[Carriage-1:-:Pendulum-1]'", "'F[Carriage-1:-:Pendulum-2]'"),
     "'B[Carriage-1:-:Pendulum-1]'", "no matching F[Carriage-1:-:Pendulum-1]"),
    ("joint without frames", _edit("ID = '[Carriage-1:-:Pendulum-1]'", "ID = '[Carriage-1:-:Ghost-1]'"),
     "[Carriage-1:-:Ghost-1]", "no B[Carriage-1:-:Ghost-1]"),
    ("duplicate ID", _edit("ID = 'Rail*:*Default'", "ID = 'Carriage*:*Default'"), "Solid(2).ID", "duplicate Solid ID"),
    ("unsupported joint type",
     _edit("smiData.RevoluteJoint(1).Rz.Pos = -35;  % deg\nsmiData.RevoluteJoint(1).ID",
           "smiData.SphericalJoint(1).S.Pos.Angle = 10;  % deg\nsmiData.SphericalJoint(1).ID"),
     "SphericalJoint(1).ID", "unsupported joint type SphericalJoint"),
    ("unknown RigidTransform kind", _edit("'RootGround[Rail-1]'", "'Ground[Rail-1]'"), "'Ground[Rail-1]'",
     "unknown kind of RigidTransform ID"),
    ("axis not a unit vector", _edit("axis = [0.6 0 0.8];", "axis = [0.6 0 0.9];"), "[0.6 0 0.9]",
     "unit vector"),
]


@pytest.mark.parametrize("what,edit,marker,message", MALFORMED, ids=[m[0] for m in MALFORMED])
def test_malformed_files_are_rejected_clearly(tmp_path, what, edit, marker, message):
    text = edit(BASE.read_text(encoding="utf-8"))
    lines = [i for i, ln in enumerate(text.splitlines(), start=1) if marker in ln]
    assert lines, marker
    p = tmp_path / "bad_DataFile.m"
    p.write_text(text, encoding="utf-8")
    out = tmp_path / "out" / "arm.toml"
    out.parent.mkdir()
    with pytest.raises(InputError) as e:
        write_import(p, out_toml=out)
    err = e.value
    assert err.file == str(p)
    assert err.field == f"line {lines[-1]}", str(err)
    assert message in err.message, str(err)
    assert "\n" not in str(err)
    assert not out.exists() and not list(tmp_path.glob("out/*"))  # nothing written, no temporary left


def test_malformed_line_message_quotes_the_text(tmp_path):
    p = tmp_path / "x_DataFile.m"
    p.write_text("% header\nsmiData.Solid(1).mass = 1;  % parsec\n", encoding="utf-8")
    with pytest.raises(InputError) as e:
        parse_datafile(p)
    assert str(e.value).startswith(f"{p}: line 2: unknown unit 'parsec'")
    assert "'smiData.Solid(1).mass = 1;  % parsec'" in str(e.value)


def test_disconnected_instance_is_rejected(tmp_path):
    text = BASE.read_text(encoding="utf-8")
    text = text.replace("'B[Carriage-1:-:Pendulum-1]'", "'B[Spare-1:-:Pendulum-1]'")
    text = text.replace("'F[Carriage-1:-:Pendulum-1]'", "'F[Spare-1:-:Pendulum-1]'")
    text = text.replace("'[Carriage-1:-:Pendulum-1]'", "'[Spare-1:-:Pendulum-1]'")
    text = text.replace("'Rail*:*Default'", "'Spare*:*Default'") + "\nsmiData.Solid(4).mass = 1;  % kg\n" \
        "smiData.Solid(4).CoM = [0 0 0];  % mm\nsmiData.Solid(4).MoI = [1 1 1];  % kg*mm^2\n" \
        "smiData.Solid(4).PoI = [0 0 0];  % kg*mm^2\nsmiData.Solid(4).ID = 'Rail*:*Default';\n"
    p = tmp_path / "d_DataFile.m"
    p.write_text(text, encoding="utf-8")
    with pytest.raises(InputError, match="not connected to the ground"):
        read_simscape(p)


def test_output_must_be_toml_and_is_replaced_atomically(tmp_path):
    with pytest.raises(InputError, match=r"must end in \.toml"):
        write_import(BASE, out_toml=tmp_path / "arm.xml")
    out = tmp_path / "arm.toml"
    out.write_text("old", encoding="utf-8")
    write_import(BASE, out_toml=out)
    assert out.read_text(encoding="utf-8").startswith("# CAD parameter file imported")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["arm.scenario.toml", "arm.toml"]


# -- the world as a side of an ID ([:-:inst], [inst:-:]) -------------------------------------


def _world_weld(text, base_is_world):
    side = "[:-:Rail-1]" if base_is_world else "[Rail-1:-:]"
    text = text.replace("'RootGround[Rail-1]'", f"'B{side}'")
    return text.replace(
        f"smiData.RigidTransform(5).ID = 'B{side}';",
        f"smiData.RigidTransform(5).ID = 'B{side}';\n\nsmiData.RigidTransform(6).translation = [0 0 0];  % mm\n"
        f"smiData.RigidTransform(6).angle = 0;  % rad\nsmiData.RigidTransform(6).axis = [0 0 0];\n"
        f"smiData.RigidTransform(6).ID = 'F{side}';")


@pytest.mark.parametrize("base_is_world", [True, False])
def test_ground_welded_to_the_world_by_an_empty_side(tmp_path, base_is_world):
    p = tmp_path / "w_DataFile.m"
    p.write_text(_world_weld(BASE.read_text(encoding="utf-8"), base_is_world), encoding="utf-8")
    report = write_import(p, out_toml=tmp_path / "w.toml")
    # B[:-:Rail-1] is a world frame at 100 mm, F on the rail at its origin; the other way round, inverted
    assert report.ground_pose[0] == pytest.approx((0.1 if base_is_world else -0.1, 0, 0))
    assert report.ground == "Rail-1" and len(report.joints) == 2


def test_nothing_fixed_to_the_world_is_rejected(tmp_path):
    text = BASE.read_text(encoding="utf-8").replace("'[Rail-1:-:Carriage-1]'", "'[:-:Rail-1]'")
    text = text.replace("'B[Rail-1:-:Carriage-1]'", "'B[:-:Rail-1]'").replace("'F[Rail-1:-:Carriage-1]'",
                                                                              "'F[:-:Rail-1]'")
    text = text.replace("'RootGround[Rail-1]'", "'B[Rail-1:-:Carriage-1]'")
    text += ("\nsmiData.RigidTransform(6).translation = [0 0 0];  % mm\nsmiData.RigidTransform(6).angle = 0;  % rad\n"
             "smiData.RigidTransform(6).axis = [0 0 0];\nsmiData.RigidTransform(6).ID = 'F[Rail-1:-:Carriage-1]';\n")
    p = tmp_path / "n_DataFile.m"
    p.write_text(text, encoding="utf-8")
    with pytest.raises(InputError, match="nothing is fixed to the world"):
        read_simscape(p)


# -- property: any frames, either orientation, either joint kind ---------------------------------

from hypothesis import given, settings  # noqa: E402
from hypothesis import strategies as st  # noqa: E402

_num = st.floats(-1.0, 1.0, allow_nan=False)
_frame = st.tuples(st.tuples(_num, _num, _num).filter(lambda a: np.linalg.norm(a) > 0.1),
                   st.floats(-3.0, 3.0), st.tuples(_num, _num, _num))

_TEMPLATE = """\
smiData.RigidTransform({i}).translation = [{t}];  % m
smiData.RigidTransform({i}).angle = {angle!r};  % rad
smiData.RigidTransform({i}).axis = [{axis}];
smiData.RigidTransform({i}).ID = '{id}';
"""


def _unit(a):
    a = np.asarray(a, float)
    return a / np.linalg.norm(a)


@settings(max_examples=25, deadline=None)
@given(root=_frame, fb=_frame, ff=_frame, q=st.floats(-3.0, 3.0), inverted=st.booleans(),
       kind=st.sampled_from(["RevoluteJoint", "PrismaticJoint"]))
def test_property_joint_equation_holds_in_the_written_model(tmp_path_factory, root, fb, ff, q, inverted, kind):
    """T_F = T_B * J(q) for random frames, whichever side the ground is on."""
    pair = "Link-1:-:Base-1" if inverted else "Base-1:-:Link-1"
    frames = [(root, "RootGround[Base-1]"), (fb, f"B[{pair}]"), (ff, f"F[{pair}]")]
    text = "".join(_TEMPLATE.format(i=i + 1, t=" ".join(repr(float(v)) for v in f[2]), angle=float(f[1]),
                                    axis=" ".join(repr(float(v)) for v in _unit(f[0])), id=ident)
                   for i, (f, ident) in enumerate(frames))
    field_name, unit = ("Rz.Pos", "rad") if kind == "RevoluteJoint" else ("Pz.Pos", "m")
    text += f"smiData.{kind}(1).{field_name} = {float(q)!r};  % {unit}\nsmiData.{kind}(1).ID = '[{pair}]';\n"
    for k, name in enumerate(("Base", "Link"), start=1):
        text += (f"smiData.Solid({k}).mass = 1;  % kg\nsmiData.Solid({k}).CoM = [0.1 0 0];  % m\n"
                 f"smiData.Solid({k}).MoI = [1 2 2];  % kg*mm^2\nsmiData.Solid({k}).ID = '{name}*:*Default';\n")
    d = tmp_path_factory.mktemp("prop")
    (d / "p_DataFile.m").write_text(text, encoding="utf-8")
    report = write_import(d / "p_DataFile.m", out_toml=d / "p.toml")
    arm = read_cad(report.toml)
    RG, B, F = (T(_unit(f[0]), float(f[1]), f[2]) for f in (root, fb, ff))
    J = Rz(q) if kind == "RevoluteJoint" else Tz(q)
    link = mul(RG, F, inv(J), inv(B)) if inverted else mul(RG, B, J, inv(F))
    got = part_poses(arm, report.export_pose, report)
    assert report.export_pose == (float(q),) and report.joints[0].inverted == inverted
    assert_pose(got["Base-1"], RG, "base")
    assert_pose(got["Link-1"], link, "link")


# -- reference (massless) parts, six-DoF joints, joints that cannot be represented ---------------------------

def test_massless_reference_parts_and_a_floating_plate(tmp_path):
    """A massless ground part and marker add nothing (a warning lists them); the plate on a six-DoF joint and the
    screw on it are left out, a warning naming each with its mass; the rest is the arm, and it holds."""
    from eqcheck.models.scenario import load_scenario
    from eqcheck.sim.check import check_scenario

    report, arm = imported(tmp_path, "reference_parts")
    massless = next(w for w in report.warnings if w.startswith("massless parts"))
    assert "'Ground-1', 'Marker-1'" in massless
    floating = next(w for w in report.warnings if "six-DoF" in w)
    assert "'Plate-1'" in floating and "Plate-1 (0.5 kg)" in floating and "Screw-1 (0.01 kg)" in floating
    assert "total 0.51 kg" in floating
    assert arm.total_mass == pytest.approx(2 + 1 + 0.5, rel=1e-15) and report.total_mass == pytest.approx(3.5)
    names = {p.name for b in arm.bodies for p in b.parts}
    assert {"Marker-1", "Ground-1"} <= names and not names & {"Plate-1", "Screw-1"}
    # the massless marker changes nothing: link 1's body is exactly link 1
    link = next(b for b in arm.bodies if any(p.name == "Link-1" for p in b.parts))
    assert link.mass == 1.0 and link.com == pytest.approx((0.15, 0, 0))
    # joint 2 (about link 1's -y: B is turned 90 deg about x) holds link 2 alone: m g times the horizontal lever
    # 0.12 cos(q2) of its centre of mass (its 5 mm offset lies along the axis)
    results = check_scenario(load_scenario(report.scenario))
    for r in results:
        assert r.passed and r.mujoco_difference < 1e-9
    q2 = report.export_pose[1]
    lever = 0.12 * math.cos(q2)
    assert abs(results[0].tau_eq[1]) == pytest.approx(0.5 * 9.80665 * abs(lever), rel=1e-9)


def test_six_dof_joint_entry_leaves_its_free_side_out(tmp_path):
    text = (DATA / "reference_parts_DataFile.m").read_text(encoding="utf-8")
    text = text.replace("'SixDofRigidTransform[Plate-1]'", "'B[Link2-1:-:Plate-1]'")
    text = text.replace("\n\n%============= Solid", "\nsmiData.RigidTransform(13).translation = [0 0 0];  % mm\n"
                        "smiData.RigidTransform(13).angle = 0;  % rad\nsmiData.RigidTransform(13).axis = [0 0 0];\n"
                        "smiData.RigidTransform(13).ID = 'F[Link2-1:-:Plate-1]';\n\n%============= Solid", 1)
    text += ("\nsmiData.SixDofJoint(1).Px.Pos = 0;  % mm\nsmiData.SixDofJoint(1).ID = '[Link2-1:-:Plate-1]';\n")
    p = tmp_path / "six_DataFile.m"
    p.write_text(text, encoding="utf-8")
    report = write_import(p, out_toml=tmp_path / "six.toml")
    floating = next(w for w in report.warnings if "six-DoF" in w)
    assert "SixDofJoint(1) [Link2-1:-:Plate-1]" in floating and "total 0.51 kg" in floating
    assert len(report.joints) == 2 and report.total_mass == pytest.approx(3.5)


@pytest.mark.parametrize("array, fields", [
    ("CylindricalJoint", "smiData.CylindricalJoint(1).Rz.Pos = -45;  % deg\nsmiData.CylindricalJoint(1).Pz.Pos = 0;"
                         "  % mm\n"),
    ("PlanarJoint", "smiData.PlanarJoint(1).Rz.Pos = -45;  % deg\n"),
    ("UniversalJoint", "smiData.UniversalJoint(1).Rx.Pos = 0;  % deg\n"),
])
def test_other_joint_types_name_the_joint(tmp_path, array, fields):
    text = (DATA / "reference_parts_DataFile.m").read_text(encoding="utf-8")
    text = text.replace("smiData.RevoluteJoint(2).Rz.Pos = -45;  % deg\nsmiData.RevoluteJoint(2).ID",
                        fields + f"smiData.{array}(1).ID")
    p = tmp_path / "other_DataFile.m"
    p.write_text(text, encoding="utf-8")
    with pytest.raises(InputError) as e:
        write_import(p, out_toml=tmp_path / "other.toml")
    assert f"{array}(1) '[Link-1:-:Link2-1]'" in str(e.value) and "unsupported joint type" in str(e.value)
    assert not (tmp_path / "other.toml").exists()


def test_zero_mass_with_an_inertia_is_not_a_reference_part(tmp_path):
    text = (DATA / "reference_parts_DataFile.m").read_text(encoding="utf-8")
    text = text.replace("smiData.Solid(4).MoI = [0 0 0];", "smiData.Solid(4).MoI = [1 1 1];")
    p = tmp_path / "bad_DataFile.m"
    p.write_text(text, encoding="utf-8")
    with pytest.raises(InputError, match=r"Solid\(4\) 'Marker\*:\*Default': mass must be positive \(or mass, CoM, "
                                         r"MoI and PoI all 0"):
        write_import(p, out_toml=tmp_path / "bad.toml")
