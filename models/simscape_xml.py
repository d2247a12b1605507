"""Read the ``<SimscapeMultibodyImportXML>`` file that a ``*_DataFile.m`` was derived from.

What the importer takes from it (all converted to SI with ``<DataUnits>``):

* the instance tree: every ``<Instance>`` with its name, uid, ``entityUid`` (the
  part or sub-assembly it is an instance of), ``rigid`` and ``grounded`` flags,
  and its ``<Transform>`` in its parent's frame (the root assembly's frame for
  the top level). ``<Rotation>`` holds 9 numbers, row-major; its columns are
  the instance's axes in the parent frame;
* the parts (``<Parts>/<Part>``) with their mass properties (mass, centre of
  mass, ``Ixx Iyy Izz Iyz Izx Ixy`` about the centre of mass, part axes);
* the sub-assembly definitions (``<Assemblies>/<Assembly>`` uids).

Uses `xml.etree.ElementTree` only; a malformed file is an `InputError`.
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from eqcheck.models.errors import InputError, fmt, not_a_file
from eqcheck.models.transforms import inertia_matrix

XML_LENGTH = {"meter": 1.0, "centimeter": 1e-2, "millimeter": 1e-3, "inch": 0.0254, "foot": 0.3048}
XML_MASS = {"kilogram": 1.0, "gram": 1e-3, "pound": 0.45359237, "pound-mass": 0.45359237}
MAX_NESTING = 256  # instances inside instances (sub-assemblies): far above any CAD assembly, below Python's recursion limit


@dataclass(frozen=True, eq=False)
class XmlInstance:
    """One ``<Instance>``; ``rotation``/``translation`` place it in its parent's frame (SI)."""

    name: str
    uid: str
    entity: str
    rigid: bool
    grounded: bool
    rotation: np.ndarray
    translation: np.ndarray
    path: tuple[str, ...]  # instance names from the top level down to this one
    uid_path: tuple[str, ...]
    parent: "XmlInstance | None" = field(default=None, repr=False)
    children: list = field(default_factory=list, repr=False)

    @property
    def key(self) -> str:
        return ":".join(self.path)

    def world(self) -> tuple[np.ndarray, np.ndarray]:
        """(R, t) of this instance in the root assembly's frame."""
        R, t = self.rotation, self.translation
        p = self.parent
        while p is not None:
            R, t = p.rotation @ R, p.rotation @ t + p.translation
            p = p.parent
        return R, t


@dataclass(frozen=True)
class XmlPart:
    uid: str
    name: str
    mass: float
    com: np.ndarray
    inertia: np.ndarray  # 3 x 3 about the centre of mass, part axes


@dataclass(frozen=True, eq=False)
class ImportXml:
    path: str
    root_name: str
    created: str
    instances: tuple[XmlInstance, ...]  # the top level
    parts: dict[str, XmlPart]
    assemblies: frozenset[str]
    _index: dict = field(default_factory=dict, repr=False)

    def walk(self):
        """Every instance, depth first, in file order."""
        stack = list(reversed(self.instances))
        while stack:
            inst = stack.pop()
            yield inst
            stack.extend(reversed(inst.children))

    def find(self, key: str) -> XmlInstance | None:
        """The instance whose name path or uid path, joined with ':', is ``key``."""
        return self._index.get(key)


def _local(tag: str) -> str:
    return tag.rsplit("}", 1)[-1]


def _child(el, name):
    for c in el:
        if _local(c.tag) == name:
            return c
    return None


def _children(el, name):
    return [c for c in el if _local(c.tag) == name]


def _numbers(file: str, where: str, el, n: int) -> np.ndarray:
    if el is None or el.text is None:
        raise InputError(file, where, f"missing (expected {n} numbers)")
    try:
        vals = [float(x) for x in el.text.split()]
    except ValueError:
        raise InputError(file, where, f"expected {n} numbers, got {fmt(el.text.strip())}") from None
    if len(vals) != n:
        raise InputError(file, where, f"expected {n} numbers, got {len(vals)}: {fmt(el.text.strip())}")
    a = np.asarray(vals)
    if not np.all(np.isfinite(a)):
        raise InputError(file, where, f"numbers must be finite, got {fmt(el.text.strip())}")
    return a


def read_import_xml(path: str | Path) -> ImportXml:
    """Read a Simscape Multibody import XML file (SI out)."""
    file = str(path)
    problem = not_a_file(file)
    if problem is not None:
        raise problem
    try:
        root = ET.parse(file).getroot()
    except FileNotFoundError:
        raise InputError(file, "", "file not found") from None
    except IsADirectoryError:
        raise InputError(file, "", "is a directory, not a file") from None
    except ET.ParseError as e:
        raise InputError(file, "", f"not valid XML: {e}") from None
    if _local(root.tag) != "SimscapeMultibodyImportXML":
        raise InputError(file, _local(root.tag), "not a <SimscapeMultibodyImportXML> file")
    du = _child(root, "DataUnits")
    mass_unit = du.get("mass", "kilogram") if du is not None else "kilogram"
    length_unit = du.get("length", "meter") if du is not None else "meter"
    if mass_unit not in XML_MASS:
        raise InputError(file, "DataUnits@mass", f"unknown mass unit {fmt(mass_unit)}; known: {sorted(XML_MASS)}")
    if length_unit not in XML_LENGTH:
        raise InputError(file, "DataUnits@length",
                         f"unknown length unit {fmt(length_unit)}; known: {sorted(XML_LENGTH)}")
    M, L = XML_MASS[mass_unit], XML_LENGTH[length_unit]
    created = _child(root, "Created")
    created_text = " ".join(f"{k}={v}" for k, v in (created.attrib.items() if created is not None else ()))
    ra = _child(root, "RootAssembly")
    if ra is None:
        raise InputError(file, "RootAssembly", "missing")
    tree = _child(ra, "InstanceTree")
    if tree is None:
        raise InputError(file, "RootAssembly/InstanceTree", "missing")

    index: dict[str, XmlInstance] = {}

    def read_instance(el, parent: XmlInstance | None) -> XmlInstance:
        name = el.get("name")
        uid = el.get("uid", name)
        where = "/".join((parent.path if parent else ()) + (str(name),))
        if parent is not None and len(parent.path) >= MAX_NESTING:
            raise InputError(file, f"Instance {'/'.join(parent.path[:3])}/.../{name}",
                             f"instances nested more than {MAX_NESTING} levels deep")
        if not name:
            raise InputError(file, f"Instance {where}", "has no name")
        entity = el.get("entityUid")
        if not entity:
            raise InputError(file, f"Instance {where}", "has no entityUid (the part or sub-assembly it instantiates)")
        tr = _child(el, "Transform")
        if tr is None:
            raise InputError(file, f"Instance {where}/Transform", "missing")
        R = _numbers(file, f"Instance {where}/Transform/Rotation", _child(tr, "Rotation"), 9).reshape(3, 3)
        t = _numbers(file, f"Instance {where}/Transform/Translation", _child(tr, "Translation"), 3) * L
        if np.max(np.abs(R @ R.T - np.eye(3))) > 1e-6 or np.linalg.det(R) < 0:
            raise InputError(file, f"Instance {where}/Transform/Rotation", "is not a rotation matrix")
        inst = XmlInstance(
            name=name, uid=uid, entity=entity, rigid=el.get("rigid", "false").lower() == "true",
            grounded=el.get("grounded", "false").lower() == "true", rotation=R, translation=t,
            path=(parent.path if parent else ()) + (name,),
            uid_path=(parent.uid_path if parent else ()) + (uid,), parent=parent,
        )
        for key in (":".join(inst.path), ":".join(inst.uid_path)):
            index.setdefault(key, inst)
        for c in _children(el, "Instance"):
            inst.children.append(read_instance(c, inst))
        return inst

    top = tuple(read_instance(el, None) for el in _children(tree, "Instance"))
    if not top:
        raise InputError(file, "RootAssembly/InstanceTree", "has no instances")

    parts: dict[str, XmlPart] = {}
    parts_el = _child(root, "Parts")
    for el in _children(parts_el, "Part") if parts_el is not None else ():
        uid = el.get("uid") or el.get("name")
        where = f"Part {uid}"
        mp = _child(el, "MassProperties")
        if mp is None:
            continue
        mass = float(_numbers(file, f"{where}/MassProperties/Mass", _child(mp, "Mass"), 1)[0]) * M
        com = _numbers(file, f"{where}/MassProperties/CenterOfMass", _child(mp, "CenterOfMass"), 3) * L
        i6 = _numbers(file, f"{where}/MassProperties/Inertia", _child(mp, "Inertia"), 6) * M * L * L
        parts[uid] = XmlPart(uid, el.get("name", uid), mass, com, inertia_matrix(i6[:3], i6[3:]))
    asm_el = _child(root, "Assemblies")
    assemblies = frozenset(el.get("uid") or el.get("name") for el in
                           (_children(asm_el, "Assembly") if asm_el is not None else ()))
    return ImportXml(file, ra.get("name", ""), created_text, top, parts, assemblies, index)
