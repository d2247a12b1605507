"""The Markdown report: the committed seed-report document still says what the code computes, the
report command works on other arms (the P-R arm, a user's MJCF) with and without OpenGL, and the
pieces the document leans on (the report's S, the notes' stated figures, the pictures' camera) are
right. No test needs OpenGL: rendering is off, or forced to fail (an unknown MUJOCO_GL backend).
"""

from __future__ import annotations

from pathlib import Path
import difflib
import importlib.util
import math
import sys
import textwrap

import numpy as np
import pytest

from eqcheck.analysis.wrench import Load
from eqcheck.models.errors import InputError
from eqcheck.models.scenario import load_scenario
from eqcheck.sim.check import check_scenario
from eqcheck.cli.main import main
from eqcheck.cli.report import command_line, versions
from eqcheck.report.render import LoadMark, PoseJob, render_poses, view_frame
from eqcheck.analysis.report_s import tau_report_S
from eqcheck.report.markdown import build_markdown
from eqcheck.report.write import comparable, entries_for, numbers

ROOT = Path(__file__).resolve().parent.parent  # the repository
SCENARIOS = [ROOT / "models" / "scenarios" / "seed_report.toml", ROOT / "models" / "scenarios" / "seed_report_extras.toml"]
DOC = ROOT / "docs" / "seed-report.md"
DOC_COMMAND = ("docs", "seed-report.md")  # how docs/seed-report.md is generated: -o docs --name seed-report.md


@pytest.fixture(scope="module")
def seed_entries():
    scs = [load_scenario(p) for p in SCENARIOS]
    return entries_for(scs, [check_scenario(sc) for sc in scs])


# ---------------------------------------------------------------------------------- the committed document
def test_committed_document_numbers_match_the_code(seed_entries):
    """Regenerate docs/seed-report.md without pictures; every line except image lines must be identical."""
    assert DOC.is_file(), "docs/seed-report.md is missing: run the command in its 'Reproduce' section"
    command = command_line(SCENARIOS, ROOT / DOC_COMMAND[0], DOC_COMMAND[1])
    fresh = comparable(build_markdown(seed_entries, command=command))
    committed = comparable(DOC.read_text())
    if fresh != committed:
        a, b = numbers(committed), numbers(fresh)
        first = next((i for i, (x, y) in enumerate(zip(a, b)) if x != y), min(len(a), len(b)))
        diff = "\n".join(list(difflib.unified_diff(committed.splitlines(), fresh.splitlines(), "committed", "code",
                                                   lineterm="", n=0))[:40])
        pytest.fail(f"docs/seed-report.md is out of date (numbers: {len(a)} committed, {len(b)} now; first "
                    f"difference at token {first}: {a[first:first + 3]} vs {b[first:first + 3]}). Regenerate it "
                    f"with:\n  {command}\n{diff}")


def test_document_accounts_for_every_problem_and_has_no_machine_paths(seed_entries):
    text = DOC.read_text()
    for e in seed_entries:
        for r in e.results:
            assert f"### {r.case.name}" in text
            assert f"[{r.case.name}](#case-{r.case.name})" in text  # a row in a summary table
    assert "/work/" not in text and "/tmp/" not in text and "/root/" not in text
    # every picture the document links exists, and they are small
    links = [ln.split("](")[1].split(")")[0] for ln in text.splitlines() if ln.startswith("![")
             for ln in ln.split(" ![")]
    for link in links:
        assert (DOC.parent / link).is_file(), link
    total = sum((DOC.parent / link).stat().st_size for link in set(links))
    assert total < 1_000_000


def test_the_two_document_checks_see_a_changed_number(seed_entries):
    """comparable() keeps every number outside image lines, so a changed digit is caught."""
    text = build_markdown(seed_entries)
    changed = text.replace("1829.2", "1829.3", 1)
    assert changed != text and comparable(changed) != comparable(text)
    assert comparable(text + "\n![x](img/x.png)\n*Picture: no GL*\n") == comparable(text)


def test_stated_figures_convert_to_the_scenario_claims(seed_entries):
    """Each notes figure / divide is the scenario's claim (else building the views raises)."""
    for e in seed_entries:
        for r in e.results:
            cn = e.notes.cases.get(r.case.name)
            assert cn is not None, f"no notes for {r.case.name}"
            if r.case.tau_claimed is None:
                continue
            assert len(cn.stated) == r.arm.nq


def test_wrong_stated_figure_is_an_input_error(tmp_path):
    sc_path = tmp_path / "s.toml"
    sc_path.write_text(textwrap.dedent(f"""
        model = "{(ROOT / 'models' / 'pendulum.toml').as_posix()}"
        [units]
        angle = "deg"
        [[case]]
        name = "p"
        q = [30]
        tau_claimed = [-2.4525]
        """))
    (tmp_path / "notes").mkdir()
    (tmp_path / "notes" / "s.toml").write_text('[case.p]\nstated = ["2.4525"]\ndivide = [1]\n')
    sc = load_scenario(sc_path)
    entries = entries_for([sc], [check_scenario(sc)])
    with pytest.raises(InputError, match="scenario claims"):
        build_markdown(entries)
    (tmp_path / "notes" / "s.toml").write_text('[case.p]\nstated = ["2.4525"]\ndivide = [-1]\nsummary = "{c.nope}"\n')
    entries = entries_for([sc], [check_scenario(sc)])
    with pytest.raises(InputError, match="summary"):
        build_markdown(entries)


def test_lecture_examples_match_the_lecture():
    """The extra rows' hand-entered claims: the pendulum's is -m g (l/2) sin(theta) of the model, and the
    lecture's 2R answer is within its printed digits of tau_eq."""
    sc = load_scenario(SCENARIOS[1])
    res = {r.case.name: r for r in check_scenario(sc)}
    for name in ("pendulum-inverted", "pendulum-hanging"):
        r = res[name]
        rod = r.arm.bodies[-1]
        m, g = rod.mass, np.linalg.norm(r.arm.gravity)
        half = np.linalg.norm(rod.com)
        assert r.case.tau_claimed[0] == pytest.approx(-m * g * half * math.sin(r.case.q[0]), abs=1e-12)
        assert r.tau_eq[0] == pytest.approx(r.case.tau_claimed[0], abs=1e-12)
    r = res["lecture-2r"]
    assert np.max(np.abs(np.array(r.tau_eq) - np.array(r.case.tau_claimed))) <= 0.0005


# ---------------------------------------------------------------------------------- the report's S
def _reconstruction_script():
    spec = importlib.util.spec_from_file_location("reconstruct_seed", ROOT / "tools" / "reconstruct_seed.py")
    mod = importlib.util.module_from_spec(spec)
    sys.modules.setdefault("reconstruct_seed", mod)  # dataclasses look their module up
    spec.loader.exec_module(mod)
    return mod


def test_report_S_matches_the_reconstruction_script_in_mm():
    """tau_report_S on the shipped arm equals the evidence script's 'rep-S' (its own mm arithmetic),
    including the spurious (c - p) x M term of a couple applied off the centre of mass."""
    rs = _reconstruction_script()
    p = rs.infer()
    rr, _ = rs.build_arms(p)
    sc = load_scenario(SCENARIOS[0])
    arm = sc.arms[next(k for k in sc.arms if k.name == "seed_arm_rr.toml")]
    q_deg = (30, 60)
    q = np.radians(q_deg)
    link2 = arm.locate("link2")
    body2, off2 = link2[0], link2[1]
    cases = [
        ((rs.Load("link2", (1000.0, 0, 0), (-0.7, -0.5, 0)),), (Load(body2, off2 + [1.0, 0, 0], (-0.7, -0.5, 0)),)),
        ((rs.Load("link2", (900.0, 0, 0), moment=(0, 0, 1200.0)),),
         (Load(body2, off2 + [0.9, 0, 0], moment=(0, 0, 1.2)),)),
    ]
    for script_loads, loads in cases:
        want = rs.tau(rr, q_deg, script_loads, False, "report")  # N*mm
        got = tau_report_S(arm, q, loads, gravity=False, length=1e-3) * 1000
        assert np.allclose(got, want, rtol=2e-4, atol=2e-3), (got, want)


def test_report_S_loses_the_point_of_application(seed_entries):
    """The deciding fact of the S-matrix section: under the printed S both ex1-p3 variants are equal."""
    res = {r.case.name: r for e in seed_entries for r in e.results}
    a, b = res["ex1-p3a"], res["ex1-p3b"]
    ta = tau_report_S(a.arm, a.case.q, a.loads, gravity=False, length=1e-3)
    tb = tau_report_S(b.arm, b.case.q, b.loads, gravity=False, length=1e-3)
    assert np.allclose(ta, tb, atol=1e-12)
    assert not np.allclose(a.tau_eq, b.tau_eq)
    # a force at the centre of mass is shifted by nothing: both S agree with correct statics
    com = a.arm.bodies[a.loads[1].body].com
    ld = (Load(a.loads[1].body, com, (0.3, -0.2, 0)),)
    from eqcheck.analysis.statics import tau_eq_jacobian

    assert np.allclose(tau_report_S(a.arm, a.case.q, ld, gravity=True, length=1e-3),
                       tau_eq_jacobian(a.arm, np.asarray(a.case.q), ld, gravity=True), atol=1e-12)


# ---------------------------------------------------------------------------------- the command on other arms
def test_report_command_on_the_pr_arm(tmp_path, capsys):
    sc = tmp_path / "pr.toml"
    sc.write_text(textwrap.dedent(f"""
        model = "{(ROOT / 'models' / 'seed_arm_pr.toml').as_posix()}"
        [units]
        length = "mm"
        angle = "deg"
        [[case]]
        name = "slide-and-hold"
        q = [120, 30]
        tau_claimed = [0, 400]
        [[case.load]]
        body = "link2"
        point = [500, 0, 0]
        force = [0.5, -0.2, 0]
        """))
    out = tmp_path / "out"
    assert main(["report", str(sc), "-o", str(out), "--no-render", "--no-plots", "--json", str(tmp_path / "r.json")]) == 0
    text = (out / "report.md").read_text()
    assert "### slide-and-hold" in text and "joint1 (N)" in text and "joint2 (N*mm)" in text
    assert "no picture: rendering switched off" in text
    assert "applied as stated it **does NOT hold in MuJoCo**" in text  # 400 N*mm is not the holding torque
    import json

    d = json.loads((tmp_path / "r.json").read_text())
    assert d["cases"][0]["name"] == "slide-and-hold" and d["cases"][0]["passed"] is True
    assert "wrote" in capsys.readouterr().out


MJCF = """
<mujoco model="two_link_xz">
  <compiler angle="degree"/>
  <option gravity="0 0 -9.81"/>
  <worldbody>
    <body name="upper">
      <joint name="shoulder" type="hinge" axis="0 1 0" range="-170 170"/>
      <geom type="capsule" fromto="0 0 0 0.3 0 0" size="0.02" mass="1"/>
      <body name="fore" pos="0.3 0 0">
        <joint name="elbow" type="hinge" axis="0 1 0"/>
        <geom type="capsule" fromto="0 0 0 0.25 0 0" size="0.015" mass="0.5"/>
        <site name="tip" pos="0.25 0 0"/>
      </body>
    </body>
  </worldbody>
  <actuator><motor joint="shoulder" gear="1"/><motor joint="elbow" gear="2"/></actuator>
</mujoco>
"""


def test_report_command_on_an_mjcf_arm_without_gl(tmp_path):
    """A user's MJCF (hinges about y, gravity -z), a load at a site; rendering forced to fail: the
    report says so and keeps everything else (tables, drift plot)."""
    (tmp_path / "arm.xml").write_text(MJCF)
    sc = tmp_path / "mj.toml"
    sc.write_text(textwrap.dedent("""
        model = "arm.xml"
        [units]
        angle = "deg"
        [[case]]
        name = "reach"
        q = [-30, 45]
        tau_claimed = [1.0, 0.5]
        [[case.load]]
        body = "tip"
        force = [0, 0, -2]
        """))
    out = tmp_path / "out"
    assert main(["report", str(sc), "-o", str(out), "--gl", "no-such-backend"]) == 0
    text = (out / "report.md").read_text()
    assert "no picture: no OpenGL context could be made" in text
    assert "no-such-backend" in text
    assert "### reach" in text and "MuJoCo inverse dynamics" in text
    assert (out / "img" / "mj-reach-drift.png").is_file()
    assert not (out / "img" / "mj-reach-pose.png").exists()
    # the tables hold the same numbers as a run without any picture
    sc_loaded = load_scenario(sc)
    entries = entries_for([sc_loaded], [check_scenario(sc_loaded)])
    assert comparable(text) == comparable(build_markdown(entries, command=command_line([sc], out, "report.md"),
                                                         versions=versions()))


def test_render_never_raises_without_gl(tmp_path):
    job = PoseJob(out=str(tmp_path / "p.png"), model=str(ROOT / "models" / "pendulum.toml"), q=(0.5,), gravity=True,
                  loads=(LoadMark(0, (0, 1, 0), (1, 0, 0), (0, 0, 0), "F"),))
    outcome = render_poses([job], backends=("no-such-backend",), timeout=60)
    assert outcome.backend is None and outcome.written == []
    assert outcome.reason(job.out).startswith("no picture: no OpenGL")
    off = render_poses([job], backends=())
    assert off.reason(job.out) == "no picture: rendering switched off"
    assert render_poses([]).message == "no picture: rendering switched off"


def test_view_frame_looks_along_the_joint_axes():
    # planar R-R about z, gravity -y: look from +z, y up
    n, right, up = view_frame([(0, 0, 1), (0, 0, 1)], [], (0, -9.81, 0))
    assert np.allclose(n, [0, 0, 1]) and np.allclose(up, [0, 1, 0]) and np.allclose(right, [1, 0, 0])
    # P-R (slider along x, hinge about z): still planar
    n, right, up = view_frame([(0, 0, 1)], [(1, 0, 0)], (0, -9.81, 0))
    assert np.allclose(n, [0, 0, 1]) and np.allclose(up, [0, 1, 0])
    # hinges about y, gravity -z (the MJCF arm): look along y, z up, right-handed
    n, right, up = view_frame([(0, 1, 0), (0, 1, 0)], [], (0, 0, -9.81))
    assert np.allclose(np.abs(n), [0, 1, 0]) and np.allclose(up, [0, 0, 1])
    assert np.allclose(np.cross(right, up), n)
    # a spatial arm: an oblique view, still gravity down and an orthonormal frame
    n, right, up = view_frame([(0, 0, 1), (0, 1, 0)], [], (0, 0, -9.81))
    basis = np.array([n, right, up])
    assert np.allclose(basis @ basis.T, np.eye(3)) and up[2] > 0.5


def test_pictures_when_gl_is_available(tmp_path):
    """Optional: with a working GL backend the pose picture is written and shows the red force arrow
    where the load is (right of the pendulum's top for a +x force). Skipped without GL."""
    job = PoseJob(out=str(tmp_path / "p.png"), model=str(ROOT / "models" / "pendulum.toml"), q=(0.0,), gravity=True,
                  loads=(LoadMark(1, (0, 1.0, 0), (5, 0, 0), (0, 0, 0), "F"),), title="t")
    outcome = render_poses([job], timeout=120)
    if outcome.backend is None:
        pytest.skip(f"no OpenGL here: {outcome.message}")
    from PIL import Image

    img = np.asarray(Image.open(job.out).convert("RGB")).astype(int)
    assert img.shape == (360, 480, 3)
    red = (img[:, :, 0] > 150) & (img[:, :, 1] < 60) & (img[:, :, 2] < 60)
    blue = (img[:, :, 2] > 120) & (img[:, :, 0] < 80)
    ys, xs = np.nonzero(red)
    by, bx = np.nonzero(blue)
    assert xs.size > 50 and bx.size > 50
    assert xs.mean() > bx.mean() + 20  # the arrow points to +x, to the right of the upright rod
    assert ys.mean() < by.mean()  # at its top end


def test_pictures_split_over_workers_by_model():
    """Pose jobs go to at most 2 children, every model's jobs to one child (one compile, one renderer), balanced."""
    from eqcheck.report.render import _split

    jobs = [PoseJob(out=f"{m}{k}.png", model=m, q=(0.0,), gravity=True) for m, n in (("a", 6), ("b", 5), ("c", 1),
                                                                                       ("d", 2)) for k in range(n)]
    parts = _split(jobs, 2)
    assert len(parts) == 2 and sorted(map(len, parts)) == [7, 7]
    assert all(len({j.model for j in p} & {j.model for j in q}) == 0 for p in parts for q in parts if p is not q)
    assert sorted(j.out for p in parts for j in p) == sorted(j.out for j in jobs)
    assert len(_split(jobs[:3], 2)) == 1, "one model: one child"



def test_an_early_renderer_child_is_used_or_let_go(tmp_path):
    """The report starts its renderer child before the check; a backend that fails there is tried as before
    (the outcome says why), and a child left without jobs exits."""
    from eqcheck.report.render import prestart_render, start_render

    job = PoseJob(out=str(tmp_path / "p.png"), model=str(ROOT / "models" / "pendulum.toml"), q=(0.5,), gravity=True)
    early = prestart_render(("no-such-backend",))
    outcome = start_render([job], backends=("no-such-backend",), workers=1, early=early)()
    assert outcome.backend is None and outcome.reason(job.out).startswith("no picture: no OpenGL")
    idle = prestart_render(("no-such-backend",))
    assert start_render([], backends=("no-such-backend",), early=idle)().written == []
    assert idle.proc.poll() is not None and not Path(idle.tmp.name).exists()
