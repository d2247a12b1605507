"""Import a Simscape Multibody CAD export (``*_DataFile.m`` + import XML) as a CAD parameter file.

``write_import(datafile, xml=..., out_toml=...)`` turns an export into

* ``out_toml``: a CAD parameter file in this project's format (`models.cad.read_cad`
  reads it), one ``[[part]]`` per instance, the joints and welds of the export,
  one unrated ``[[motor]]`` per joint, SI units with full-precision numbers;
* ``<stem>.scenario.toml`` beside it: the arm held under gravity at the pose of
  the export (and, when the XML shows a different pose, at that one too).

How the export is read (see ``models/README.md``, "Simscape Multibody exports"):
the data file (`models.simscape_m`) is authoritative for the numbers; the XML
(`models.simscape_xml`) maps instances to parts and is used to cross-check the
geometry, the mass properties and the pose. Without the XML, instances are
matched to parts by the SolidWorks naming convention (``part-N`` is an
instance of ``part``), with a warning.

The tree is built outward from the ground: ``RootGround[inst]`` fixes an
instance in the world, ``AssemblyGround[sub:inst]`` places an instance inside
a rigid sub-assembly (one moving body), a ``B[base:-:follower]`` /
``F[base:-:follower]`` pair is a joint when a joint entry has that ID and a
weld otherwise. A joint turns (revolute, ``Rz``) or slides (prismatic, ``Pz``)
the follower's frame F relative to the base's frame B about / along B's z
axis: ``T_F = T_B * J(q)``. When the follower is nearer the ground than the
base, the joint is inverted: the child (the base) moves by ``-q``, written as
the flipped axis, so that the model's joint coordinate equals Simscape's.
Cut joints (closed loops) are left out with a warning; other joint types are
rejected.

The written model's world frame is the ground part's frame (the CAD format
fixes the ground part at the world origin); ``ImportReport.ground_pose`` places
it in the export's world, and gravity is expressed in its axes.
"""

from __future__ import annotations

import json
import math
import re
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from eqcheck.models.errors import InputError, fmt
from eqcheck.models.outfile import atomic_output, check_output_file
from eqcheck.models.simscape_m import DataFile, Entry, parse_datafile, read_text
from eqcheck.models.simscape_xml import ImportXml, read_import_xml
from eqcheck.models.transforms import axis_angle_to_mat, inertia_matrix, inertia_problem, rot_to_rotvec

WORLD = ""  # an empty side of an ID is the world
DEFAULT_GRAVITY = (0.0, 0.0, -9.80665)
SUPPORTED_JOINTS = {"RevoluteJoint": ("revolute", "Rz.Pos"), "PrismaticJoint": ("prismatic", "Pz.Pos")}
TOLERANCE = 1e-6  # m and rad: agreement expected between the data file and the XML
SEP = ":-:"

Pose = tuple  # (R (3 x 3), t (3,))
_IDENTITY: Pose = (np.eye(3), np.zeros(3))


def _mul(a: Pose, b: Pose) -> Pose:
    return a[0] @ b[0], a[0] @ b[1] + a[1]


def _inv(a: Pose) -> Pose:
    return a[0].T, -a[0].T @ a[1]


def _joint_motion(kind: str | None, q: float) -> Pose:
    if kind == "revolute":
        c, s = math.cos(q), math.sin(q)
        return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]]), np.zeros(3)
    if kind == "prismatic":
        return np.eye(3), np.array([0.0, 0.0, q])
    return _IDENTITY


def _pose_error(a: Pose, b: Pose) -> tuple[float, float]:
    """(translation error m, rotation error rad) between two poses."""
    dr = float(np.linalg.norm(rot_to_rotvec(a[0].T @ b[0])))
    return float(np.linalg.norm(a[1] - b[1])), dr


# -- the report ------------------------------------------------------------------------


@dataclass(frozen=True)
class ImportedJoint:
    """One joint of the imported model.

    ``base``/``follower`` are the Simscape instances ("" = the world); ``parent``/
    ``child`` the model parts (toward / away from the ground). ``inverted`` means
    the follower is the parent: the model's axis is flipped so that the model's
    coordinate still equals Simscape's. ``export_position`` is Rz.Pos / Pz.Pos in
    SI (rad / m); ``xml_position`` the position the XML's instance transforms show
    (None without XML).
    """

    name: str
    kind: str
    parent: str
    child: str
    base: str
    follower: str
    inverted: bool
    export_position: float
    xml_position: float | None
    source: str  # e.g. "RevoluteJoint(1), line 526"


@dataclass(frozen=True)
class ImportReport:
    """What `write_import` wrote and found. Print ``warnings`` (and ``notes``) to the user."""

    datafile: str
    xml: str | None
    toml: str
    scenario: str
    name: str
    ground: str
    parts: tuple[str, ...]  # model part names, one per instance, in the written [[part]] order
    instances: tuple[tuple[str, str], ...]  # (model part name, instance path as in the export), same order
    joints: tuple[ImportedJoint, ...]  # model joint order
    welds: tuple[tuple[str, str], ...]  # (parent part, child part)
    cut_joints: tuple[str, ...]  # IDs of the joints left out to open closed loops
    warnings: tuple[str, ...]
    notes: tuple[str, ...]
    export_pose: tuple[float, ...]  # model joint order, rad / m
    xml_pose: tuple[float, ...] | None  # the pose of the XML's instance transforms, if it fits the data file
    total_mass: float  # kg
    gravity: tuple[float, float, float]  # m/s^2 in the written model's world axes
    ground_pose: tuple[tuple[float, float, float], tuple[tuple[float, float, float], ...]]
    # ^ (translation, rotation rows): the written model's world (the ground part frame) in the export's world

    @property
    def joint_names(self) -> tuple[str, ...]:
        return tuple(j.name for j in self.joints)

    def summary(self) -> str:
        """A few lines for the CLI."""
        kinds = {}
        for j in self.joints:
            kinds[j.kind] = kinds.get(j.kind, 0) + 1
        jt = ", ".join(f"{n} {k}" for k, n in kinds.items()) or "no"
        lines = [
            f"imported {self.datafile}" + (f" with {self.xml}" if self.xml else " (no XML)"),
            f"  {len(self.parts)} parts, {jt} joints, {len(self.welds)} welds, {len(self.cut_joints)} cut joints, "
            f"total mass {self.total_mass:.6g} kg, ground {self.ground!r}",
            f"  wrote {self.toml}",
            f"  wrote {self.scenario}",
        ]
        return "\n".join(lines)


# -- the import, in memory ---------------------------------------------------------------


@dataclass
class _Frame:
    entry: Entry
    kind: str  # "B", "F", "RootGround", "AssemblyGround"
    inner: str
    pose: Pose


@dataclass
class _Connection:
    id: str  # the inner of the ID: "base:-:follower" (RootGround: ":-:inst")
    base: str
    follower: str
    TB: Pose
    TF: Pose
    kind: str | None  # "revolute" | "prismatic" | None (weld)
    position: float
    source: str
    line: int
    joint: Entry | None = None


@dataclass
class _Part:
    key: str  # instance path as the export writes it
    node: str
    chain: tuple[str, ...]
    pose: Pose  # in the node's frame
    solid: Entry
    mass: float
    com: np.ndarray
    inertia: np.ndarray
    line: int
    name: str = ""


@dataclass
class _Node:
    key: str
    parts: list = field(default_factory=list)
    assembly: bool = False
    line: int = 0

    @property
    def rep(self) -> _Part:
        """The part whose frame is the body frame: the heaviest (the first of equals)."""
        best = self.parts[0]
        for p in self.parts[1:]:
            if p.mass > best.mass:
                best = p
        return best


@dataclass
class _Edge:
    conn: _Connection
    parent: str
    child: str
    inverted: bool

    def relative(self, q: float) -> Pose:
        """The child node's frame in the parent node's frame at joint position q."""
        c = self.conn
        t = _mul(_mul(c.TB, _joint_motion(c.kind, q)), _inv(c.TF))
        return _inv(t) if self.inverted else t


@dataclass
class SimscapeImport:
    """An export read and assembled into a tree (nothing written yet); see `read_simscape`."""

    datafile: str
    xml: str | None
    name: str
    version: str | None
    nodes: dict[str, _Node]
    parts: list[_Part]
    edges: list[_Edge]  # tree edges, outward from the world (BFS order); edges[0] fixes the ground node
    ground_node: str
    ground_pose: Pose  # ground part frame in the export's world
    gravity: np.ndarray  # model world axes
    cut_joints: list[str]
    warnings: list[str]
    notes: list[str]
    xml_positions: dict[str, float] | None  # joint id -> position shown by the XML
    units_seen: dict[str, tuple[str, ...]]

    @property
    def joints(self) -> list[_Edge]:
        return [e for e in self.edges if e.conn.kind is not None]

    @property
    def ground(self) -> str:
        return self.nodes[self.ground_node].rep.name

    @property
    def total_mass(self) -> float:
        return float(sum(p.mass for p in self.parts))

    def node_poses(self, q: dict[str, float] | None = None) -> dict[str, Pose]:
        """Every node's frame in the export's world at joint positions ``q`` (id -> SI; default: export)."""
        out = {WORLD: _IDENTITY}
        for e in self.edges:
            pos = e.conn.position if q is None else q.get(e.conn.id, e.conn.position)
            out[e.child] = _mul(out[e.parent], e.relative(pos))
        return out

    def part_poses(self, q: dict[str, float] | None = None) -> dict[str, Pose]:
        """Every part instance's frame (by instance key) in the export's world."""
        nodes = self.node_poses(q)
        return {p.key: _mul(nodes[p.node], p.pose) for p in self.parts}


def _err(df: DataFile, line: int, message: str) -> InputError:
    return InputError(df.path, f"line {line}", message)


def _entry_error(df: DataFile, e: Entry, message: str) -> InputError:
    return _err(df, e.line, f"{e.label} {e.id!r}: {message}" if e.id else f"{e.label}: {message}")


def _rigid_transform(df: DataFile, e: Entry) -> Pose:
    for name in ("translation", "angle", "axis"):
        if e.get(name) is None:
            raise _entry_error(df, e, f"has no {name} (only the Cartesian / Arbitrary Axis methods are read)")
    t = np.asarray(e.get("translation").value, float)
    angle = float(e.get("angle").value)
    axis = np.asarray(e.get("axis").value, float)
    n = float(np.linalg.norm(axis))
    if n == 0.0:
        if angle != 0.0:
            raise _err(df, e.get("axis").line, f"{e.label}: zero rotation axis with nonzero angle {angle!r}")
        return np.eye(3), t
    if abs(n - 1.0) > 1e-6:
        raise _err(df, e.get("axis").line, f"{e.label}: the rotation axis must be a unit vector, |axis| = {n!r}")
    return axis_angle_to_mat(axis / n, angle), t


def _split(df: DataFile, line: int, inner: str, what: str) -> tuple[str, str]:
    n = inner.count(SEP)
    if n != 1:
        raise _err(df, line, f"{what} {inner!r} must name two sides separated by ':-:' "
                             f"(found {n} separators)")
    base, follower = inner.split(SEP)
    return base, follower


_ID_FRAME = re.compile(r"^(B|F|RootGround|AssemblyGround|SixDofRigidTransform)\[(.*)\]$", re.S)
_ID_JOINT = re.compile(r"^\[(.*)\]$", re.S)
_SW_INSTANCE = re.compile(r"^(.*)-\d+$", re.S)


def _resolve_xml(datafile: Path, xml) -> tuple[ImportXml | None, list[str]]:
    notes = []
    if xml is False:
        return None, notes
    if xml is None:
        stem = datafile.name
        for suffix in ("_DataFile.m", ".m"):
            if stem.endswith(suffix):
                stem = stem[: -len(suffix)]
                break
        guess = datafile.with_name(stem + ".xml")
        if not guess.is_file():
            return None, notes
        notes.append(f"using the import XML found beside the data file: {guess}")
        xml = guess
    return read_import_xml(xml), notes


def read_simscape(datafile: str | Path, *, xml=None, gravity=None) -> SimscapeImport:
    """Read an export and build the tree (no files written).

    ``xml``: the import XML; None looks for ``<stem>.xml`` beside ``<stem>_DataFile.m``;
    False uses none (SolidWorks naming convention). ``gravity``: m/s^2 in the
    export's world axes (default Simscape's [0, 0, -9.80665]).
    """
    path = Path(datafile)
    text, utf8 = read_text(path)
    df = parse_datafile(path, text)
    warnings: list[str] = []
    if not utf8:
        warnings.append(f"{path}: not UTF-8; read as Latin-1 (non-ASCII names may not match the XML)")
    xml_doc, notes = _resolve_xml(path, xml)
    if xml_doc is None:
        warnings.append("no import XML: instances are matched to Solids by the SolidWorks naming convention "
                        "(instance 'part-N' is an instance of part 'part'); give the XML to use its mapping "
                        "and to cross-check the geometry")

    known_arrays = {"RigidTransform", "Solid"} | {a for a in df.arrays if a.endswith("Joint")}
    for a in df.arrays:
        if a not in known_arrays:
            warnings.append(f"{df.path}: smiData.{a} is not used by the importer (ignored)")
    for a in known_arrays:
        null = [e.index for e in df.null_entries(a) if e.fields]
        if null:  # the sizing entry is normally overwritten; one left null is odd but harmless
            warnings.append(f"{df.path}: {a}{null} have no ID (null entries, ignored)")

    # -- frames ------------------------------------------------------------------------
    frames: dict[tuple[str, str], _Frame] = {}
    ag: list[_Frame] = []
    floating: dict[str, tuple[str, int]] = {}  # instance on a six-DoF joint -> (where it is said, line)
    for e in df.entries("RigidTransform"):
        m = _ID_FRAME.match(e.id)
        if not m:
            raise _entry_error(df, e, "unknown kind of RigidTransform ID: expected B[base:-:follower], "
                                      "F[base:-:follower], RootGround[instance], AssemblyGround[sub:instance] or "
                                      "SixDofRigidTransform[instance]")
        kind, inner = m.group(1), m.group(2)
        if kind == "SixDofRigidTransform":  # a free-floating instance placed in the world: no holding torque
            if not inner:
                raise _entry_error(df, e, "SixDofRigidTransform[] names no instance")
            floating.setdefault(inner, (f"{e.label} {e.id}, line {e.line}", e.line))
            continue
        fr = _Frame(e, kind, inner, _rigid_transform(df, e))
        if kind in ("B", "F"):
            _split(df, e.line, inner, "the ID")
        elif not inner:
            raise _entry_error(df, e, f"{kind}[] names no instance")
        key = (kind, inner)
        if key in frames:
            raise _entry_error(df, e, f"duplicate ID (also {frames[key].entry.label}, line {frames[key].entry.line})")
        frames[key] = fr
        if kind == "AssemblyGround":
            ag.append(fr)

    # -- joints ------------------------------------------------------------------------
    cut_joints: list[str] = []
    joints: dict[str, tuple[Entry, str]] = {}
    for array, entries in df.arrays.items():
        if not array.endswith("Joint"):
            continue
        for e in entries:
            if not e.id:
                continue
            m = _ID_JOINT.match(e.id)
            if not m:
                raise _entry_error(df, e, "a joint ID must be [base:-:follower]")
            inner = m.group(1)
            _split(df, e.line, inner, "the joint ID")
            if inner in joints:
                other = joints[inner][0]
                raise _entry_error(df, e, f"duplicate joint ID (also {other.label}, line {other.line})")
            joints[inner] = (e, array)
            if e.cut:
                cut_joints.append(inner)
                warnings.append(f"cut joint {array}({e.index}) [{inner}] (line {e.line}) closes a kinematic loop: "
                                "left out (the model is the open tree; the loop constraint is not checked)")
            elif array == "SixDofJoint":  # the side it frees is left out below, with its mass
                for side in inner.split(SEP):
                    if side:
                        floating.setdefault(side, (f"{e.label} [{inner}], line {e.line}", e.line))
            elif array not in SUPPORTED_JOINTS:
                raise _entry_error(df, e, f"unsupported joint type {array}: only RevoluteJoint and PrismaticJoint "
                                          "can be imported (the CAD format has one-degree-of-freedom joints)")

    # -- connections -------------------------------------------------------------------
    conns: list[_Connection] = []
    pairs = sorted({inner for (k, inner) in frames if k in ("B", "F")},
                   key=lambda i: min(frames[(k, i)].entry.index for k in ("B", "F") if (k, i) in frames))
    for inner in pairs:
        b, f = frames.get(("B", inner)), frames.get(("F", inner))
        if b is None or f is None:
            have, miss = (b or f), ("F" if b else "B")
            raise _entry_error(df, have.entry, f"has no matching {miss}[{inner}] frame")
        base, follower = inner.split(SEP)
        if base == follower:
            raise _entry_error(df, b.entry, "connects an instance to itself")
        j = joints.get(inner)
        if j is None:
            conns.append(_Connection(inner, base, follower, b.pose, f.pose, None, 0.0,
                                     f"weld {b.entry.label}/{f.entry.label}, line {b.entry.line}", b.entry.line))
            continue
        je, array = j
        if je.cut or array == "SixDofJoint":
            continue
        kind, pos_field = SUPPORTED_JOINTS[array]
        pf = je.get(pos_field)
        if pf is None:
            warnings.append(f"{je.label} [{inner}] (line {je.line}) has no {pos_field}: export position taken as 0")
            position = 0.0
        else:
            position = float(pf.value)
        conns.append(_Connection(inner, base, follower, b.pose, f.pose, kind, position,
                                 f"{je.label}, line {je.line}", je.line, je))
    for inner, (je, array) in joints.items():
        if ("B", inner) not in frames and not je.cut and array != "SixDofJoint":
            raise _entry_error(df, je, f"no B[{inner}] / F[{inner}] RigidTransform pair defines this joint's frames")
    for (k, inner), fr in frames.items():
        if k == "RootGround":
            conns.append(_Connection(SEP + inner, WORLD, inner, fr.pose, _IDENTITY, None, 0.0,
                                     f"{fr.entry.label} RootGround, line {fr.entry.line}", fr.entry.line))

    # -- nodes and the parts inside them ----------------------------------------------
    nodes: dict[str, _Node] = {}
    for c in conns:
        for side in (c.base, c.follower):
            if side != WORLD and side not in nodes:
                nodes[side] = _Node(side, line=c.line)
    for inner, (je, array) in joints.items():
        if je.cut or array == "SixDofJoint":
            for side in inner.split(SEP):
                if side and side not in nodes:
                    nodes[side] = _Node(side, line=je.line)
    for inner in floating:
        if inner not in nodes:
            nodes[inner] = _Node(inner, line=floating[inner][1])
    known = set(nodes) | {fr.inner for fr in ag}
    parent_of: dict[str, str] = {}
    children: dict[str, list[_Frame]] = {}
    for fr in ag:
        cuts = [i for i, ch in enumerate(fr.inner) if ch == ":"]
        parent = next((fr.inner[:i] for i in reversed(cuts) if fr.inner[:i] in known and fr.inner[:i] != fr.inner),
                      None)
        if parent is None:
            if not cuts:
                raise _entry_error(df, fr.entry, "AssemblyGround[...] must be [sub-assembly:instance]")
            raise _entry_error(df, fr.entry, f"the sub-assembly {fr.inner[:cuts[-1]]!r} is not connected to "
                                             "anything (no RootGround, joint or weld names it)")
        parent_of[fr.inner] = parent
        children.setdefault(parent, []).append(fr)

    solids: dict[str, Entry] = {}
    for e in df.entries("Solid"):
        if e.id in solids:
            raise _entry_error(df, e, f"duplicate Solid ID (also {solids[e.id].label}, line {solids[e.id].line})")
        solids[e.id] = e
    used: set[str] = set()

    def lookup(key: str, name: str, line: int, leaf_in_assembly: bool) -> Entry | None:
        """The Solid of an instance, or None for an (empty) sub-assembly."""
        if xml_doc is not None:
            inst = xml_doc.find(key)
            if inst is None:
                raise _err(df, line, f"instance {key!r} is not in the XML {xml_doc.path}: is it the companion "
                                     "of this data file?")
            if inst.entity in solids:
                return solids[inst.entity]
            if inst.entity in xml_doc.assemblies or inst.rigid or inst.children:
                notes.append(f"instance {key!r} is a sub-assembly with no solids of its own ({inst.entity!r})")
                return None
            raise _err(df, line, f"the XML says instance {key!r} is an instance of {inst.entity!r}, but the data "
                                 "file has no Solid with that ID")
        m = _SW_INSTANCE.match(name)
        base = m.group(1) if m else name
        found = [s for sid, s in solids.items() if sid.split("*:*")[0] == base]
        if len(found) == 1:
            return found[0]
        if len(found) > 1:
            raise _err(df, line, f"instance {key!r} matches several Solids by name "
                                 f"({[s.id for s in found]}): give the import XML")
        if leaf_in_assembly:
            warnings.append(f"instance {key!r} (line {line}) matches no Solid by the SolidWorks naming convention "
                            f"({base!r}) and holds no parts: taken as an empty sub-assembly (its mass, if any, "
                            "is missing)")
            return None
        raise _err(df, line, f"instance {key!r} matches no Solid (looked for {base + '*:*...'!r}); "
                             "give the import XML")

    parts: list[_Part] = []

    def add_part(node: _Node, key: str, chain: tuple[str, ...], pose: Pose, solid: Entry, line: int) -> None:
        used.add(solid.id)
        mass, com, inertia = _mass_properties(df, solid)
        p = _Part(key, node.key, chain, pose, solid, mass, com, inertia, line)
        node.parts.append(p)
        parts.append(p)

    def descend(node: _Node, key: str, chain: tuple[str, ...], pose: Pose) -> None:
        for fr in children.get(key, []):
            sub_pose = _mul(pose, fr.pose)
            name = fr.inner[len(key) + 1:]
            sub_chain = chain + (name,)
            if fr.inner in children:
                descend(node, fr.inner, sub_chain, sub_pose)
                continue
            solid = lookup(fr.inner, name, fr.entry.line, True)
            if solid is not None:
                add_part(node, fr.inner, sub_chain, sub_pose, solid, fr.entry.line)

    for node in nodes.values():
        if node.key in children:
            node.assembly = True
            if xml_doc is not None:
                inst = xml_doc.find(node.key)
                if inst is not None and not inst.rigid:
                    warnings.append(f"the XML does not mark {node.key!r} as a rigid sub-assembly, but the data file "
                                    "places parts in it (AssemblyGround): taken as one rigid body")
            descend(node, node.key, (), _IDENTITY)
        else:
            name = node.key.rsplit(":", 1)[-1]
            solid = lookup(node.key, name, node.line, False)
            if solid is None:
                raise _err(df, node.line, f"{node.key!r} is connected by joints or welds but holds no solids")
            add_part(node, node.key, (), _IDENTITY, solid, node.line)
        if not node.parts:
            raise _err(df, node.line, f"the sub-assembly {node.key!r} holds no solids (the CAD format needs mass)")
    for sid, s in solids.items():
        if sid not in used:
            warnings.append(f"Solid {s.label} {sid!r} (line {s.line}) is used by no instance (ignored)")

    _name_parts(parts)
    massless = [p.name for p in parts if p.mass == 0.0]
    if massless:
        warnings.append(f"massless parts (mass 0, CoM 0, MoI 0: reference parts without material) add nothing to "
                        f"the statics: {massless}")

    # -- the spanning tree, outward from the world -------------------------------------
    root = {k: k for k in [WORLD, *nodes]}

    def find(k):
        while root[k] != k:
            root[k] = root[root[k]]
            k = root[k]
        return k

    tree: list[_Connection] = []
    for c in [c for c in conns if c.kind is None] + [c for c in conns if c.kind is not None]:
        a, b = find(c.base), find(c.follower)
        if a == b:
            what = "joint" if c.kind else "weld"
            cut_joints.append(c.id)
            warnings.append(f"the {what} [{c.id}] ({c.source}) closes a kinematic loop that the export does not mark "
                            "as cut: left out (the model is the open tree; the loop constraint is not checked)")
            continue
        root[a] = b
        tree.append(c)
    order = {id(c): i for i, c in enumerate(conns)}
    tree.sort(key=lambda c: order[id(c)])
    edges: list[_Edge] = []
    reached = {WORLD}
    frontier = [WORLD]
    while frontier:
        nxt = []
        for n in frontier:
            for c in tree:
                if c.base == n and c.follower not in reached:
                    edges.append(_Edge(c, n, c.follower, False))
                elif c.follower == n and c.base not in reached:
                    edges.append(_Edge(c, n, c.base, True))
                else:
                    continue
                reached.add(edges[-1].child)
                nxt.append(edges[-1].child)
        frontier = nxt
    _leave_out_floating(nodes, parts, tree, reached, floating, warnings)
    loose = [k for k in nodes if k not in reached]
    if loose:
        raise _err(df, nodes[loose[0]].line, f"not connected to the ground: {loose} (every instance needs a chain "
                                             "of joints and welds to a RootGround or to the world)")
    world_welds = [e for e in edges if e.parent == WORLD and e.conn.kind is None]
    if not world_welds:
        raise InputError(df.path, "RootGround", "nothing is fixed to the world (no RootGround[...] and no weld to "
                                                "the world): the CAD format needs a ground part")
    ground = world_welds[0]
    edges.remove(ground)
    edges.insert(0, ground)

    poses = {WORLD: _IDENTITY}
    for e in edges:
        poses[e.child] = _mul(poses[e.parent], e.relative(e.conn.position))
    ground_pose = _mul(poses[ground.child], nodes[ground.child].rep.pose)
    g = np.asarray(DEFAULT_GRAVITY if gravity is None else gravity, float)
    if g.shape != (3,) or not np.all(np.isfinite(g)):
        raise InputError("", "gravity", f"must be 3 finite numbers, got {fmt(gravity)}")
    if gravity is None:
        notes.append("gravity is not part of the export: using Simscape's default [0, 0, -9.80665] m/s^2 in the "
                     "export's world axes (CAD assemblies are often Y-up: check, and pass another if needed)")

    imp = SimscapeImport(
        datafile=str(path), xml=None if xml_doc is None else xml_doc.path,
        name=_model_name(path), version=df.version, nodes=nodes, parts=parts, edges=edges,
        ground_node=ground.child, ground_pose=ground_pose, gravity=ground_pose[0].T @ g,
        cut_joints=cut_joints, warnings=warnings, notes=notes, xml_positions=None, units_seen=df.units_seen,
    )
    if xml_doc is not None:
        _cross_check(imp, xml_doc, df)
    return imp


def _leave_out_floating(nodes: dict, parts: list, tree: list, reached: set, floating: dict, warnings: list) -> None:
    """Drop the instances on six-DoF joints that nothing connects to the ground, with what hangs on them.

    A free-floating part has no static holding torque; it is left out of the model (as a cut joint's loop
    is), and a warning names each such part and its mass, so that no weight goes missing silently.
    """
    for start in [k for k in floating if k in nodes and k not in reached]:
        group, frontier = [start], [start]
        while frontier:
            n = frontier.pop()
            for c in tree:
                other = c.follower if c.base == n else c.base if c.follower == n else None
                if other is not None and other in nodes and other not in reached and other not in group:
                    group.append(other)
                    frontier.append(other)
        gone = [p for p in parts if p.node in group]
        mass = sum(p.mass for p in gone)
        names = ", ".join(f"{p.name} ({p.mass:.6g} kg)" for p in gone)
        warnings.append(f"instance {start!r} is on a six-DoF joint ({floating[start][0]}): free-floating, it has no "
                        f"holding torque and is left out of the model with what is connected to it: {names}; "
                        f"total {mass:.6g} kg is not in the statics (attach it in the CAD assembly if it belongs "
                        "to the arm)")
        for p in gone:
            parts.remove(p)
        for n in group:
            del nodes[n]


def _model_name(path: Path) -> str:
    stem = path.name
    for suffix in ("_DataFile.m", ".m"):
        if stem.endswith(suffix):
            return stem[: -len(suffix)] or path.stem
    return path.stem


def _mass_properties(df: DataFile, s: Entry) -> tuple[float, np.ndarray, np.ndarray]:
    for name in ("mass", "CoM", "MoI"):
        if s.get(name) is None:
            raise _entry_error(df, s, f"has no {name} (only the Custom inertia type is read)")
    mass = float(s.get("mass").value)
    com = np.asarray(s.get("CoM").value, float)
    moi = s.get("MoI").value
    poi = s.get("PoI").value if s.get("PoI") is not None else (0.0, 0.0, 0.0)
    if mass == 0.0 and not np.any(com) and not np.any(moi) and not np.any(poi):
        return 0.0, np.zeros(3), np.zeros((3, 3))  # a reference part without material: it adds nothing
    if not mass > 0:
        raise _err(df, s.get("mass").line, f"{s.label} {s.id!r}: mass must be positive (or mass, CoM, MoI and PoI "
                                           f"all 0 for a massless reference part), got mass {mass!r}")
    inertia = inertia_matrix(moi, poi)
    problem = inertia_problem(inertia, semidefinite=True)  # a point mass: its body is checked by the CAD reader
    if problem:
        raise _err(df, s.get("MoI").line, f"{s.label} {s.id!r}: the inertia (MoI {list(moi)}, PoI {list(poi)}, "
                                          f"SI) {problem}")
    return mass, com, inertia


def _name_parts(parts: list[_Part]) -> None:
    """Unique model part names from the instance names: 'node/inst/...' (node alone for a part node)."""
    taken: set[str] = set()
    for p in parts:
        base = "/".join((p.node,) + p.chain)
        name, k = base, 2
        while name in taken:
            name, k = f"{base}#{k}", k + 1
        taken.add(name)
        p.name = name


def _cross_check(imp: SimscapeImport, x: ImportXml, df: DataFile) -> None:
    """Compare the data file with the XML: joint fits, the XML's pose, part poses, mass properties."""
    w = imp.warnings
    world = {WORLD: _IDENTITY}
    for k in imp.nodes:
        inst = x.find(k)
        if inst is not None:
            world[k] = inst.world()
    positions: dict[str, float] = {}
    fits = True
    for e in imp.edges:
        c = e.conn
        if c.base not in world or c.follower not in world:
            fits = False
            continue
        rel = _mul(_inv(_mul(world[c.base], c.TB)), _mul(world[c.follower], c.TF))
        R, t = rel
        if c.kind == "revolute":
            q = math.atan2(R[1, 0], R[0, 0])
            q = c.position + math.remainder(q - c.position, 2 * math.pi)
            off = _pose_error(_joint_motion("revolute", q), rel)
            positions[c.id] = q
        elif c.kind == "prismatic":
            q = float(t[2])
            off = _pose_error(_joint_motion("prismatic", q), rel)
            positions[c.id] = q
        else:
            off = _pose_error(_IDENTITY, rel)
        if max(off) > TOLERANCE:
            fits = False
            what = f"{c.kind} joint" if c.kind else "weld"
            w.append(f"the XML's instance transforms do not fit the {what} [{c.id}] of the data file ({c.source}): "
                     f"off by {off[0]:.3g} m / {off[1]:.3g} rad beyond the joint's own motion")
    if fits:
        imp.xml_positions = positions
        differ = []
        for e in imp.joints:
            c = e.conn
            d = positions[c.id] - c.position
            if abs(d) > TOLERANCE:
                if c.kind == "revolute":
                    differ.append(f"[{c.id}] {math.degrees(c.position):.6g} deg (data file) vs "
                                  f"{math.degrees(positions[c.id]):.6g} deg (XML)")
                else:
                    differ.append(f"[{c.id}] {c.position:.6g} m (data file) vs {positions[c.id]:.6g} m (XML)")
        if differ:
            w.append("the data file's joint positions (Rz.Pos/Pz.Pos, the export pose) differ from the pose of the "
                     "XML's instance transforms: " + "; ".join(differ) + ". The export pose is the data file's; "
                     "the scenario also checks the XML's pose")
        poses = imp.part_poses(positions)
        worst = (0.0, 0.0, "")
        for p in imp.parts:
            inst = x.find(p.key)
            if inst is None:
                continue
            dt, dr = _pose_error(poses[p.key], inst.world())
            if max(dt, dr) > max(worst[0], worst[1]):
                worst = (dt, dr, p.key)
        if max(worst[:2]) > TOLERANCE:
            w.append(f"part poses from the data file differ from the XML's instance transforms at the XML's pose: "
                     f"worst {worst[2]!r}, {worst[0]:.3g} m / {worst[1]:.3g} rad")
    bad = []
    for p in imp.parts:
        xp = x.parts.get(p.solid.id)
        if xp is None:
            continue
        scale = max(float(np.max(np.abs(p.inertia))), 1e-300)
        if (abs(xp.mass - p.mass) > 1e-6 * p.mass or np.max(np.abs(xp.com - p.com)) > TOLERANCE
                or np.max(np.abs(xp.inertia - p.inertia)) > 1e-6 * scale):
            if p.solid.id not in bad:
                bad.append(p.solid.id)
    if bad:
        w.append(f"mass properties differ between the data file and the XML for {bad}: the data file's are used")
    in_file = {p.key for p in imp.parts} | set(imp.nodes)
    missing = [inst.key for inst in x.walk() if inst.entity in x.parts and inst.key not in in_file
               and ":".join(inst.uid_path) not in in_file]
    if missing:
        w.append(f"the XML has part instances the data file does not place (left out): {missing}")


# -- writing -----------------------------------------------------------------------------


def _toml_str(s: str) -> str:
    return json.dumps(s, ensure_ascii=False).replace("\x7f", "\\u007f")


def _f(x: float) -> str:
    x = float(x)
    if not math.isfinite(x):
        raise ValueError(f"non-finite number {x!r}")
    return repr(x + 0.0)  # no "-0.0"


def _vec(v) -> str:
    return "[" + ", ".join(_f(x) for x in v) + "]"


def _rotation(R: np.ndarray) -> str:
    rv = rot_to_rotvec(R)
    angle = float(np.linalg.norm(rv))
    if angle < 1e-300:
        return "{ axis = [0.0, 0.0, 1.0], angle = 0.0 }"
    return f"{{ axis = {_vec(rv / angle)}, angle = {_f(angle)} }}"


def _comment(text: str) -> str:
    return "\n".join("# " + line if line else "#" for line in text.splitlines())


@dataclass
class _Written:
    joints: list  # (edge, name, parent part, child part)
    welds: list  # (parent part, child part)
    parts: list  # _Part, in the written order


def _cad_text(imp: SimscapeImport) -> tuple[str, _Written]:
    out: list[str] = []
    gp = imp.ground_pose
    head = [
        f"CAD parameter file imported by eqcheck from a Simscape Multibody export (Simscape Multibody "
        f"{imp.version or 'version unknown'}):",
        f"  data file: {imp.datafile}",
        f"  import XML: {imp.xml or '(none)'}",
        "Units: SI (m, kg, rad, kg*m^2); numbers are exact doubles (repr), converted from the export's units: "
        + ", ".join(f"{k} {'/'.join(v)}" for k, v in imp.units_seen.items()) + ".",
        "The zero pose is all joints at 0; the export pose (Rz.Pos/Pz.Pos) is in the .scenario.toml beside this file.",
        f"The world frame here is the ground part's frame; in the export's world it sits at translation "
        f"{_vec(gp[1])} m, rotation {_rotation(gp[0])}.",
        "Gravity is expressed in these axes.",
    ]
    if imp.warnings:
        head.append("Import warnings:")
        head += [f"  - {wl}" for wl in imp.warnings]
    out.append(_comment("\n".join(head)))
    out.append("")
    out.append(f"name = {_toml_str(imp.name)}")
    out.append(f"ground = {_toml_str(imp.ground)}")
    out.append(f"gravity = {_vec(imp.gravity)}")
    out.append("")
    out.append("[units]")
    out += ['length = "m"', 'mass = "kg"', 'angle = "rad"', 'inertia = "kg*m^2"']

    written = _Written([], [], [])
    for key in [e.child for e in imp.edges]:
        node = imp.nodes[key]
        rep = node.rep
        for p in [rep] + [p for p in node.parts if p is not rep]:
            written.parts.append(p)
            s = p.solid
            srcu = sorted({f.unit for f in s.fields.values() if f.unit})
            out.append("")
            out.append(_comment(f"instance {p.key!r}: {s.label} {s.id!r} (data file line {s.line}; "
                                f"units there: {', '.join(srcu) or 'none'})"))
            out.append("[[part]]")
            out.append(f"name = {_toml_str(p.name)}")
            out.append(f"mass = {_f(p.mass)}")
            out.append(f"com = {_vec(p.com)}")
            I = p.inertia
            out.append(f"inertia = {_vec([I[0, 0], I[1, 1], I[2, 2]])}")
            out.append(f"products = {_vec([I[1, 2], I[2, 0], I[0, 1]])}")

    joint_lines: list[str] = []
    weld_lines: list[str] = []

    def weld(parent: _Part, child: _Part, X: Pose, why: str) -> None:
        weld_lines.append("")
        weld_lines.append(_comment(why))
        weld_lines.append("[[weld]]")
        weld_lines.append(f"parent = {_toml_str(parent.name)}")
        weld_lines.append(f"child = {_toml_str(child.name)}")
        weld_lines.append(f"translation = {_vec(X[1])}")
        weld_lines.append(f"rotation = {_rotation(X[0])}")
        written.welds.append((parent.name, child.name))

    ground_rep = imp.nodes[imp.ground_node].rep
    taken = {p.name for p in imp.parts}
    for e in imp.edges:
        child_node = imp.nodes[e.child]
        C = child_node.rep
        if e is not imp.edges[0]:
            P = ground_rep if e.parent == WORLD else imp.nodes[e.parent].rep
            A_P = imp.ground_pose if e.parent == WORLD else P.pose
            c = e.conn
            Sp, Sc, sign = (c.TF, c.TB, -1.0) if e.inverted else (c.TB, c.TF, 1.0)
            X0 = _mul(_mul(_inv(A_P), Sp), _mul(_inv(Sc), C.pose))
            if c.kind is None:
                weld(P, C, X0, f"weld [{c.id}] ({c.source})")
            else:
                axis = sign * (C.pose[0].T @ Sc[0][:, 2])
                anchor = C.pose[0].T @ (Sc[1] - C.pose[1])
                name, k = c.id, 2
                while name in taken:
                    name, k = f"{c.id}#{k}", k + 1
                taken.add(name)
                pos = c.position
                shown = f"{math.degrees(pos):.10g} deg" if c.kind == "revolute" else f"{pos:.10g} m"
                joint_lines.append("")
                joint_lines.append(_comment(
                    f"{c.source}: base {c.base or '(world)'!r}, follower {c.follower or '(world)'!r}"
                    + ("; inverted (the follower is the parent): the axis is flipped so q is Simscape's coordinate"
                       if e.inverted else "") + f"; export position {shown}"))
                joint_lines.append("[[joint]]")
                joint_lines.append(f"name = {_toml_str(name)}")
                joint_lines.append(f'type = "{c.kind}"')
                joint_lines.append(f"parent = {_toml_str(P.name)}")
                joint_lines.append(f"child = {_toml_str(C.name)}")
                joint_lines.append(f"translation = {_vec(X0[1])}")
                joint_lines.append(f"rotation = {_rotation(X0[0])}")
                joint_lines.append(f"axis = {_vec(axis)}")
                joint_lines.append(f"anchor = {_vec(anchor)}")
                written.joints.append((e, name, P.name, C.name))
        for p in child_node.parts:
            if p is not C:
                weld(C, p, _mul(_inv(C.pose), p.pose), f"rigid sub-assembly {child_node.key!r}")
    out += joint_lines + weld_lines
    for e, name, _p, _c in written.joints:
        mname, k = f"{name} motor", 2
        while mname in taken:
            mname, k = f"{name} motor#{k}", k + 1
        taken.add(mname)
        unit = "N*m" if e.conn.kind == "revolute" else "N"
        out.append("")
        out.append(_comment(f"unrated: the export has no motor data; add `rating = <continuous {unit}>` "
                            "to check saturation"))
        out.append("[[motor]]")
        out.append(f"name = {_toml_str(mname)}")
        out.append(f"joint = {_toml_str(name)}")
        out.append("gear = 1.0")
    return "\n".join(out) + "\n", written


def _scenario_text(toml_name: str, imp: SimscapeImport, names: tuple[str, ...], export_q, xml_q) -> str:
    out = [_comment(f"The imported arm held under gravity at the export's pose ({imp.datafile}).\n"
                    f"q: rad (revolute) / m (prismatic), model joint order: {', '.join(names)}")]
    out.append(f"model = {_toml_str(toml_name)}")
    out.append("")
    out.append("[units]")
    out.append('length = "m"')
    out.append('angle = "rad"')
    out.append("")
    out.append(_comment("the data file's joint positions (Rz.Pos / Pz.Pos)"))
    out.append("[[case]]")
    out.append('name = "export pose"')
    out.append(f"q = {_vec(export_q)}")
    out.append("gravity = true")
    if xml_q is not None and np.max(np.abs(np.asarray(xml_q) - np.asarray(export_q)), initial=0.0) > TOLERANCE:
        out.append("")
        out.append(_comment("the pose of the import XML's instance transforms (it differs from the data file's)"))
        out.append("[[case]]")
        out.append('name = "xml pose"')
        out.append(f"q = {_vec(xml_q)}")
        out.append("gravity = true")
    return "\n".join(out) + "\n"


def write_import(datafile: str | Path, *, xml=None, out_toml: str | Path, gravity=None) -> ImportReport:
    """Import a Simscape Multibody export: write ``out_toml`` and ``<stem>.scenario.toml`` beside it.

    ``xml``: the import XML (path); None looks for ``<stem>.xml`` beside
    ``<stem>_DataFile.m``; False uses none. ``gravity``: m/s^2 in the export's
    world axes (default [0, 0, -9.80665]). The CAD file is validated with
    `models.cad.read_cad` before anything is put in place; both files are
    written atomically. Bad input raises `InputError` naming the file, the line
    (or field) and the text.
    """
    from eqcheck.models.cad import read_cad

    out = Path(out_toml)
    if out.suffix.lower() != ".toml":
        raise InputError(str(out), "", "the output CAD parameter file must end in .toml")
    scen = out.with_name(out.stem + ".scenario.toml")
    for p in (out, scen):  # the folder must exist, as for every -o FILE (build, plot, report --json)
        check_output_file(p)
    imp = read_simscape(datafile, xml=xml, gravity=gravity)
    cad, written = _cad_text(imp)
    # both files are complete before either appears; the CAD file (validated first) is put in place first
    with atomic_output(scen, "w", newline="\n") as f_scen, atomic_output(out, "w", newline="\n") as f_cad:
        f_cad.write(cad)
        f_cad.flush()
        try:
            arm = read_cad(f_cad.name)  # the temporary file, by name
        except InputError as e:  # a bug here, or data beyond what the importer checks
            raise InputError(imp.datafile, "", f"the imported model does not pass the CAD checks: {e.field}: "
                                               f"{e.message}") from None
        by_name = {name: e for e, name, _p, _c in written.joints}
        parents = {name: (p, c) for _e, name, p, c in written.joints}
        names = arm.joint_names
        export_q = [by_name[n].conn.position for n in names]
        xml_q = None
        if imp.xml_positions is not None:
            xml_q = [imp.xml_positions[by_name[n].conn.id] for n in names]
        f_scen.write(_scenario_text(out.name, imp, names, export_q, xml_q))
    joints = tuple(
        ImportedJoint(
            name=n, kind=by_name[n].conn.kind, parent=parents[n][0], child=parents[n][1],
            base=by_name[n].conn.base, follower=by_name[n].conn.follower, inverted=by_name[n].inverted,
            export_position=by_name[n].conn.position,
            xml_position=None if imp.xml_positions is None else imp.xml_positions[by_name[n].conn.id],
            source=by_name[n].conn.source,
        ) for n in names
    )
    gp = imp.ground_pose
    return ImportReport(
        datafile=imp.datafile, xml=imp.xml, toml=str(out), scenario=str(scen), name=imp.name, ground=imp.ground,
        parts=tuple(p.name for p in written.parts), instances=tuple((p.name, p.key) for p in written.parts),
        joints=joints, welds=tuple(written.welds), cut_joints=tuple(imp.cut_joints),
        warnings=tuple(imp.warnings), notes=tuple(imp.notes), export_pose=tuple(export_q),
        xml_pose=None if xml_q is None else tuple(xml_q), total_mass=imp.total_mass,
        gravity=tuple(float(v) for v in imp.gravity),
        ground_pose=(tuple(float(v) for v in gp[1]), tuple(tuple(float(v) for v in row) for row in gp[0])),
    )
