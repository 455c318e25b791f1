"""A small URDF reader: links (inertial, visual and collision geometry) and joints, as data.

Only what the Panda description uses: revolute / prismatic / fixed joints, mesh and box
geometry, `origin xyz rpy`, `mimic`.
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np


def rpy_to_quat(rpy: tuple[float, float, float]) -> np.ndarray:
    """URDF roll-pitch-yaw (fixed axes x, y, z) -> quaternion (w, x, y, z)."""
    r, p, y = (v / 2 for v in rpy)
    cr, sr, cp, sp, cy, sy = np.cos(r), np.sin(r), np.cos(p), np.sin(p), np.cos(y), np.sin(y)
    return np.array(
        [
            cr * cp * cy + sr * sp * sy,
            sr * cp * cy - cr * sp * sy,
            cr * sp * cy + sr * cp * sy,
            cr * cp * sy - sr * sp * cy,
        ]
    )


@dataclass(frozen=True)
class Origin:
    xyz: tuple[float, float, float] = (0.0, 0.0, 0.0)
    rpy: tuple[float, float, float] = (0.0, 0.0, 0.0)

    @property
    def quat(self) -> np.ndarray:
        return rpy_to_quat(self.rpy)


@dataclass(frozen=True)
class Geometry:
    kind: str  # "mesh" | "box"
    origin: Origin
    mesh_uri: str = ""
    box_size: tuple[float, float, float] = (0.0, 0.0, 0.0)  # full size [m]


@dataclass(frozen=True)
class Inertial:
    origin: Origin
    mass: float
    inertia: tuple[float, float, float, float, float, float]  # ixx iyy izz ixy ixz iyz


@dataclass
class Link:
    name: str
    inertial: Inertial | None = None
    visuals: list[Geometry] = field(default_factory=list)
    collisions: list[Geometry] = field(default_factory=list)


@dataclass(frozen=True)
class Joint:
    name: str
    kind: str
    parent: str
    child: str
    origin: Origin
    axis: tuple[float, float, float]
    lower: float
    upper: float
    effort: float
    velocity: float
    mimic: str | None


def _floats(text: str | None, n: int, default: float = 0.0) -> tuple[float, ...]:
    if not text:
        return (default,) * n
    vals = tuple(float(v) for v in text.split())
    if len(vals) != n:
        raise ValueError(f"expected {n} numbers, got {text!r}")
    return vals


def _origin(el: ET.Element | None) -> Origin:
    if el is None:
        return Origin()
    return Origin(_floats(el.get("xyz"), 3), _floats(el.get("rpy"), 3))  # type: ignore[arg-type]


def _geometry(el: ET.Element) -> Geometry | None:
    origin = _origin(el.find("origin"))
    geo = el.find("geometry")
    if geo is None:
        return None
    mesh, box = geo.find("mesh"), geo.find("box")
    if mesh is not None:
        return Geometry("mesh", origin, mesh_uri=mesh.get("filename", ""))
    if box is not None:
        return Geometry("box", origin, box_size=_floats(box.get("size"), 3))  # type: ignore[arg-type]
    return None


@dataclass
class Urdf:
    links: dict[str, Link]
    joints: list[Joint]

    def children(self, link: str) -> list[Joint]:
        return [j for j in self.joints if j.parent == link]

    @property
    def root(self) -> str:
        childs = {j.child for j in self.joints}
        (root,) = [n for n in self.links if n not in childs]
        return root


def read_urdf(path: Path) -> Urdf:
    tree = ET.parse(path).getroot()
    links: dict[str, Link] = {}
    for el in tree.findall("link"):
        link = Link(el.get("name", ""))
        inertial = el.find("inertial")
        if inertial is not None:
            mass_el, inertia_el = inertial.find("mass"), inertial.find("inertia")
            mass = float(mass_el.get("value", 0)) if mass_el is not None else 0.0
            keys = ("ixx", "iyy", "izz", "ixy", "ixz", "iyz")
            inertia = (
                tuple(float(inertia_el.get(k, 0)) for k in keys)
                if inertia_el is not None
                else (0.0,) * 6
            )
            link.inertial = Inertial(_origin(inertial.find("origin")), mass, inertia)  # type: ignore[arg-type]
        link.visuals = [g for v in el.findall("visual") if (g := _geometry(v))]
        link.collisions = [g for c in el.findall("collision") if (g := _geometry(c))]
        links[link.name] = link
    joints = []
    for el in tree.findall("joint"):
        limit, mimic = el.find("limit"), el.find("mimic")
        parent, child = el.find("parent"), el.find("child")
        assert parent is not None and child is not None
        axis_el = el.find("axis")
        joints.append(
            Joint(
                name=el.get("name", ""),
                kind=el.get("type", "fixed"),
                parent=parent.get("link", ""),
                child=child.get("link", ""),
                origin=_origin(el.find("origin")),
                axis=_floats(axis_el.get("xyz") if axis_el is not None else "1 0 0", 3),  # type: ignore[arg-type]
                lower=float(limit.get("lower", 0)) if limit is not None else 0.0,
                upper=float(limit.get("upper", 0)) if limit is not None else 0.0,
                effort=float(limit.get("effort", 0)) if limit is not None else 0.0,
                velocity=float(limit.get("velocity", 0)) if limit is not None else 0.0,
                mimic=mimic.get("joint") if mimic is not None else None,
            )
        )
    return Urdf(links, joints)
