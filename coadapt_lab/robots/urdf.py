"""URDF text generated from a RobotModel, cached per design (the simulation loads the file)."""

from __future__ import annotations

import hashlib
import math
import tempfile
from pathlib import Path
from xml.sax.saxutils import quoteattr

from coadapt_lab.files import atomic_write_bytes
from coadapt_lab.resources import robot_description_path
from coadapt_lab.robots.model import Link, RobotModel, Shape
from coadapt_lab.robots.rotations import matrix_rpy, rpy_matrix


def _urdf_name(name: str) -> str:
    return name.replace("/", "_")


def _origin(xyz: tuple[float, ...], rpy: tuple[float, ...] = (0.0, 0.0, 0.0)) -> str:
    return f'<origin xyz="{" ".join(f"{v:.9g}" for v in xyz)}" rpy="{" ".join(f"{v:.9g}" for v in rpy)}"/>'


def _geometry(shape: Shape) -> tuple[str, tuple[float, ...]]:
    """URDF geometry and the rpy that turns URDF's z-axis cylinders onto our x axis."""
    if shape.kind == "box":
        return f'<box size="{" ".join(f"{v:.9g}" for v in shape.size)}"/>', shape.rpy
    if shape.kind == "cylinder":
        radius, length = shape.size
        # A URDF cylinder runs along z: turn z onto x (a quarter turn about y), then turn x as
        # the shape's rpy does
        onto_x = rpy_matrix(shape.rpy) @ rpy_matrix((0.0, math.pi / 2, 0.0))
        return f'<cylinder radius="{radius:.9g}" length="{length:.9g}"/>', matrix_rpy(onto_x)
    return f'<sphere radius="{shape.size[0]:.9g}"/>', shape.rpy


def _link_xml(link: Link) -> str:
    inertial = link.inertial
    i = inertial.inertia
    parts = [f"  <link name={quoteattr(_urdf_name(link.name))}>"]
    parts.append(
        f'    <inertial>{_origin(inertial.com)}<mass value="{inertial.mass:.9g}"/>'
        f'<inertia ixx="{i[0, 0]:.9g}" ixy="{i[0, 1]:.9g}" ixz="{i[0, 2]:.9g}" '
        f'iyy="{i[1, 1]:.9g}" iyz="{i[1, 2]:.9g}" izz="{i[2, 2]:.9g}"/></inertial>'
    )
    for shape in link.shapes:
        geometry, rpy = _geometry(shape)
        body = f"{_origin(shape.origin, rpy)}<geometry>{geometry}</geometry>"
        parts.append(f"    <visual>{body}</visual>")
        if shape.collides:
            parts.append(f"    <collision>{body}</collision>")
    parts.append("  </link>")
    return "\n".join(parts)


# A planar robot's root hangs from the world by two sliders and a hinge (as PyBullet's MJCF
# loader builds the planar tasks): load the URDF with a fixed base. The two carriages between
# them weigh next to nothing.
PLANAR_JOINTS = (
    ("planar_x", "prismatic", "1 0 0"),
    ("planar_z", "prismatic", "0 0 1"),
    ("planar_pitch", "continuous", "0 1 0"),
)
_CARRIAGE = (
    '<inertial><origin xyz="0 0 0" rpy="0 0 0"/><mass value="1e-06"/>'
    '<inertia ixx="1e-09" ixy="0" ixz="0" iyy="1e-09" iyz="0" izz="1e-09"/></inertial>'
)


def _planar_base(root: str) -> list[str]:
    links = ["planar_world", "planar_carriage_x", "planar_carriage_xz"]
    lines = [f'  <link name="{name}">{_CARRIAGE}</link>' for name in links]
    for (name, kind, axis), parent, child in zip(PLANAR_JOINTS, links, [*links[1:], _urdf_name(root)]):
        lines.append(
            f'  <joint name="{name}" type="{kind}"><parent link="{parent}"/><child link={quoteattr(child)}/>'
            f'{_origin((0.0, 0.0, 0.0))}<axis xyz="{axis}"/>'
            + ('<limit lower="-1e9" upper="1e9" effort="0" velocity="1e9"/>' if kind == "prismatic" else "")
            + "</joint>"
        )
    return lines


def urdf_text(model: RobotModel) -> str:
    lines = ['<?xml version="1.0"?>', f"<robot name={quoteattr(model.robot)}>"]
    if model.planar:
        lines += _planar_base(model.description.root)
    lines += [_link_xml(link) for link in model.links]
    for joint in model.joints:
        lines.append(
            f'  <joint name={quoteattr(_urdf_name(joint.name))} type="revolute">'
            f"<parent link={quoteattr(_urdf_name(joint.parent))}/>"
            f"<child link={quoteattr(_urdf_name(joint.child))}/>"
            f"{_origin(joint.origin_xyz, (0.0, joint.origin_pitch, joint.origin_yaw))}"
            f'<axis xyz="{" ".join(f"{v:.9g}" for v in joint.axis)}"/>'
            f'<limit lower="{joint.lower:.9g}" upper="{joint.upper:.9g}" '
            f'effort="{joint.actuator.effort_limit:.9g}" velocity="{joint.actuator.max_speed:.9g}"/>'
            "</joint>"
        )
    lines.append("</robot>")
    return "\n".join(lines) + "\n"


def urdf_path(model: RobotModel, cache_dir: Path | None = None) -> Path:
    """The URDF file of this design, written once into a cache keyed by design and description."""
    text = urdf_text(model)
    key = hashlib.sha256(text.encode() + robot_description_path(model.robot).read_bytes()).hexdigest()[:16]
    folder = cache_dir or Path(tempfile.gettempdir()) / "coadapt-lab-urdf"
    path = folder / f"{model.robot}-{key}.urdf"
    if not path.exists():
        atomic_write_bytes(path, text.encode())
    return path
