"""Tiny URDF writer: the simulator's robots and objects are generated, not shipped as files."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field

Rgba = tuple[float, float, float, float]
Vec3 = tuple[float, float, float]


def _v(values: Sequence[float]) -> str:
    return " ".join(f"{float(v):.6g}" for v in values)


@dataclass(frozen=True, slots=True)
class Box:
    size: Vec3


@dataclass(frozen=True, slots=True)
class Cylinder:
    radius: float
    length: float  # along the shape's local z


@dataclass(frozen=True, slots=True)
class Sphere:
    radius: float


@dataclass(frozen=True, slots=True)
class Mesh:
    filename: str
    scale: Vec3


Geometry = Box | Cylinder | Sphere | Mesh


@dataclass(frozen=True, slots=True)
class Part:
    """One visual (and optionally collision) primitive of a link."""

    geometry: Geometry
    xyz: Vec3 = (0.0, 0.0, 0.0)
    rpy: Vec3 = (0.0, 0.0, 0.0)
    rgba: Rgba = (0.7, 0.7, 0.7, 1.0)
    collide: bool = True
    visible: bool = True


@dataclass(slots=True)
class Link:
    name: str
    parts: list[Part] = field(default_factory=list)
    mass: float = 0.0
    inertia: float = 0.01  # diagonal inertia; the robots are kinematic, objects are small


@dataclass(frozen=True, slots=True)
class Joint:
    name: str
    kind: str  # revolute, prismatic, fixed
    parent: str
    child: str
    xyz: Vec3 = (0.0, 0.0, 0.0)
    rpy: Vec3 = (0.0, 0.0, 0.0)
    axis: Vec3 = (0.0, 0.0, 1.0)
    lower: float = 0.0
    upper: float = 0.0


def _geometry(g: Geometry) -> str:
    if isinstance(g, Box):
        return f'<box size="{_v(g.size)}"/>'
    if isinstance(g, Cylinder):
        return f'<cylinder radius="{g.radius:.6g}" length="{g.length:.6g}"/>'
    if isinstance(g, Sphere):
        return f'<sphere radius="{g.radius:.6g}"/>'
    return f'<mesh filename="{g.filename}" scale="{_v(g.scale)}"/>'


def robot_urdf(name: str, links: Sequence[Link], joints: Sequence[Joint] = ()) -> str:
    out = [f'<?xml version="1.0"?>\n<robot name="{name}">']
    for link in links:
        out.append(f'  <link name="{link.name}">')
        out.append(
            f'    <inertial><origin xyz="0 0 0"/><mass value="{link.mass:.6g}"/>'
            f'<inertia ixx="{link.inertia:.6g}" ixy="0" ixz="0" iyy="{link.inertia:.6g}" '
            f'iyz="0" izz="{link.inertia:.6g}"/></inertial>'
        )
        for i, part in enumerate(link.parts):
            origin = f'<origin xyz="{_v(part.xyz)}" rpy="{_v(part.rpy)}"/>'
            geom = _geometry(part.geometry)
            if part.visible:
                out.append(
                    f"    <visual>{origin}<geometry>{geom}</geometry>"
                    f'<material name="{link.name}_m{i}"><color rgba="{_v(part.rgba)}"/></material>'
                    "</visual>"
                )
            if part.collide:
                out.append(f"    <collision>{origin}<geometry>{geom}</geometry></collision>")
        out.append("  </link>")
    for j in joints:
        limit = ""
        if j.kind in ("revolute", "prismatic"):
            limit = (
                f'<limit lower="{j.lower:.6g}" upper="{j.upper:.6g}" effort="100" velocity="10"/>'
            )
        out.append(
            f'  <joint name="{j.name}" type="{j.kind}"><parent link="{j.parent}"/>'
            f'<child link="{j.child}"/><origin xyz="{_v(j.xyz)}" rpy="{_v(j.rpy)}"/>'
            f'<axis xyz="{_v(j.axis)}"/>{limit}</joint>'
        )
    out.append("</robot>\n")
    return "\n".join(out)
