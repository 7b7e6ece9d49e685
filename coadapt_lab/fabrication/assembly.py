"""The exported parts put together where the robot model puts its links, and a check that they
can be: no two parts intersect standing, no part cuts into an actuator, and neighbouring legs do
not collide anywhere in the joint ranges the design commands (sampled poses). Also the assembly
preview (assembly.glb): the model's other links with the exported parts in place.

Parts are built in their link's frame in mm (solids.py); a mirrored leg takes the same part
turned over, i.e. reflected through the link's x-z plane.
"""

from __future__ import annotations

from dataclasses import dataclass
from itertools import combinations

import manifold3d
import numpy as np
import trimesh

from coadapt_lab.fabrication.parts import Part
from coadapt_lab.fabrication.solids import SECTIONS, as_solid
from coadapt_lab.fabrication.template import Interface, SegmentTemplate, bolt_positions
from coadapt_lab.robots.meshes import link_meshes
from coadapt_lab.robots.model import RobotModel
from coadapt_lab.robots.rotations import rpy_matrix

OVERLAP_MM3 = 1.0  # an intersection smaller than this is two faces bolted together
N_POSES = 16  # sampled poses for the check of neighbouring legs
COAXIAL_MM = 0.1  # a plate's hole may sit this far off its bolt's axis
REFLECT_Y = np.diag([1.0, -1.0, 1.0, 1.0])


@dataclass(frozen=True)
class Body:
    name: str  # e.g. "leg3/upper" or "leg3/elbow actuator"
    link: str  # the link it rides on
    limb: str | None
    mesh: trimesh.Trimesh  # mm, in the link's frame


def part_bodies(model: RobotModel, parts: list[Part]) -> list[Body]:
    """Every exported part once per link it is (reflected on a mirrored limb); in tube mode the
    printed ends and the cut tube between them."""
    mirrored = {limb.name: limb.mirrored for limb in model.limbs}
    bodies = []
    for part in parts:
        meshes = dict(part.meshes)
        if part.tube_span is not None:
            near, far = part.tube_span
            g = part.geometry
            meshes[f"{part.name} tube"] = trimesh.creation.annulus(
                r_min=g.tube_inner, r_max=g.tube_outer, segment=[[near, 0, 0], [far, 0, 0]], sections=SECTIONS
            )
        whole = trimesh.util.concatenate(list(meshes.values()))  # separate closed pieces
        for link in part.links:
            limb = model.description.link(link).limb
            placed = whole.copy()
            if limb and mirrored[limb]:
                placed.apply_transform(REFLECT_Y)
            bodies.append(Body(f"{link} ({part.name})", link, limb, placed))
    return bodies


def actuator_bodies(model: RobotModel) -> list[Body]:
    """The actuators of the description as cylinders in their links' frames (mm)."""
    mounts = _mount_points(model)
    bodies = []
    for spec in model.description.links:
        for k, part in enumerate(spec.parts):
            if part.actuator is None:
                continue
            origin = np.asarray(model._part_origin(spec.name, part)) * 1000
            mesh = trimesh.creation.cylinder(
                radius=part.actuator.radius * 1000, height=part.actuator.length * 1000, sections=SECTIONS
            )
            placement = np.eye(4)
            placement[:3, :3] = (
                rpy_matrix(part.rpy) @ trimesh.transformations.rotation_matrix(np.pi / 2, [0, 1, 0])[:3, :3]
            )
            placement[:3, 3] = origin
            mesh.apply_transform(placement)
            limb = spec.limb or next(
                (name for name, at in mounts.items() if np.allclose(at, origin / 1000, atol=1e-9)), None
            )
            bodies.append(
                Body(f"{spec.name} actuator {k + 1} ({part.actuator.model})", spec.name, limb, mesh)
            )
    return bodies


def _mount_points(model: RobotModel) -> dict[str, np.ndarray]:
    """Each limb's mount point in its mount link's frame (a base actuator sits there)."""
    frames = model.forward_kinematics(np.zeros(model.n_joints))
    return {
        limb.name: frames[next(j for j in model.joints if j.name.startswith(f"{limb.name}/")).child][:3, 3]
        for limb in model.limbs
    }


def _placed(body: Body, frames: dict[str, np.ndarray]) -> trimesh.Trimesh:
    transform = frames[body.link].copy()
    transform[:3, 3] *= 1000  # the frames are in m, the parts in mm
    return body.mesh.copy().apply_transform(transform)


class _Solids:
    """Placed meshes as manifold3d solids, each converted once: the checks intersect every body
    with many others (trimesh's boolean converts and validates both meshes on every call)."""

    def __init__(self) -> None:
        self._solids: dict[str, manifold3d.Manifold] = {}

    def overlap(self, a: str, b: str, meshes: dict[str, trimesh.Trimesh]) -> float:
        """mm^3 the closed meshes named `a` and `b` share (0 unless their boxes overlap)."""
        low = np.maximum(meshes[a].bounds[0], meshes[b].bounds[0])
        high = np.minimum(meshes[a].bounds[1], meshes[b].bounds[1])
        if np.any(high <= low):
            return 0.0
        return float((self._solid(a, meshes) ^ self._solid(b, meshes)).volume())

    def _solid(self, name: str, meshes: dict[str, trimesh.Trimesh]) -> manifold3d.Manifold:
        if name not in self._solids:
            self._solids[name] = as_solid(meshes[name])
        return self._solids[name]


def assembly_problems(
    model: RobotModel, parts: list[Part], template: SegmentTemplate, n_poses: int = N_POSES, seed: int = 0
) -> list[str]:
    """What stops the parts going together: each problem names the two bodies and the pose."""
    parts_ = part_bodies(model, parts)
    actuators = actuator_bodies(model)
    problems = []
    standing = model.forward_kinematics(model.stand_pose)
    placed = {b.name: _placed(b, standing) for b in parts_ + actuators}
    solids = _Solids()
    for a, b in combinations(parts_, 2):
        volume = solids.overlap(a.name, b.name, placed)
        if volume > OVERLAP_MM3:
            problems.append(f"{a.name} and {b.name} intersect standing ({volume:.0f} mm³)")
    for part in parts_:
        for actuator in actuators:
            volume = solids.overlap(part.name, actuator.name, placed)
            if volume > OVERLAP_MM3:
                problems.append(f"{part.name} cuts into {actuator.name} standing ({volume:.0f} mm³)")
    problems += _neighbour_collisions(model, parts_, actuators, n_poses, seed)
    problems += _bolt_problems(model, parts_, template, standing, placed)
    return problems


def _bolt_problems(
    model: RobotModel,
    bodies: list[Body],
    template: SegmentTemplate,
    frames: dict[str, np.ndarray],
    placed: dict[str, trimesh.Trimesh],
) -> list[str]:
    """Screws where the actuators take them: on the template's bolt circle around each joint
    axis of the model, parallel to it, through the plate that mates there. A probe of the hole's
    diameter less 2 x COAXIAL_MM must pass along every bolt axis without touching the part, so
    each hole is open and coaxial with its bolt within COAXIAL_MM."""
    problems = []
    for body in bodies:
        link = body.link
        driving = next(j for j in model.joints if j.child == link)
        following = next((j for j in model.joints if j.parent == link), None)
        ends = [(template.output, driving, frames[link])]
        if following is not None:
            ends.append((template.housing, following, frames[following.child]))
        # the segment's direction in the world: from its driving axis to its next axis or foot
        far = frames[following.child] if following is not None else frames.get(f"{body.limb}/foot")
        along = frames[link][:3, 0] if far is None else far[:3, 3] - frames[link][:3, 3]
        for interface, joint, frame in ends:
            axis = frame[:3, :3] @ np.asarray(joint.axis, dtype=float)
            centre = frame[:3, 3] * 1000
            if not _bolts_pass(placed[body.name], interface, centre, axis, along):
                problems.append(
                    f"{body.name}: the {interface.kind} plate's holes are not coaxial with the "
                    f"{joint.actuator.model} bolt circle on {joint.name} "
                    f"({interface.bolt_count} x {interface.bolt_circle_diameter:g} mm, within {COAXIAL_MM:g} mm)"
                )
    return problems


def _bolts_pass(
    mesh: trimesh.Trimesh, interface: Interface, centre: np.ndarray, axis: np.ndarray, along: np.ndarray
) -> bool:
    """Whether probes along every bolt axis of `interface` around the actuator axis (`centre`
    in mm, `axis`) miss `mesh` within the plate's reach; the bolt circle's angles count from the
    segment's direction `along`, either way round (a mirrored leg takes the part turned over)."""
    first = along - (along @ axis) * axis
    first /= np.linalg.norm(first)
    second = np.cross(axis, first)
    probe = interface.bolt_hole_diameter / 2 - COAXIAL_MM
    rim = [(probe * np.cos(a), probe * np.sin(a)) for a in np.linspace(0, 2 * np.pi, 8, endpoint=False)]
    reach = 200.0  # mm each side of the actuator's centre: both its faces and the plate
    for turn in (1.0, -1.0):
        origins = []
        for x, z in bolt_positions(interface, 0.0):
            bolt = centre + x * first + turn * z * second
            for u, v in [(0.0, 0.0), *rim]:
                origins.append(bolt + u * first + v * second - reach * axis)
        origins_ = np.array(origins)
        directions = np.tile(axis, (len(origins_), 1))
        hits, rays, _ = mesh.ray.intersects_location(origins_, directions)
        if not len(hits) or np.all(np.einsum("ij,j->i", hits - origins_[rays], axis) > 2 * reach):
            return True
    return False


def _neighbours(model: RobotModel) -> list[tuple[str, str]]:
    """Pairs of limbs mounted next to each other around the body (by mount angle)."""
    angle = {name: float(np.arctan2(at[1], at[0])) for name, at in _mount_points(model).items()}
    order = sorted(angle, key=angle.get)  # type: ignore[arg-type]
    return [(a, b) for a, b in zip(order, order[1:] + order[:1]) if a != b]


def _world_box(body: Body, frames: dict[str, np.ndarray]) -> np.ndarray:
    """(2, 3) mm: a box around `body` in the world, from its own box's corners (never smaller)."""
    transform = frames[body.link]
    corners = trimesh.bounds.corners(body.mesh.bounds) @ transform[:3, :3].T + transform[:3, 3] * 1000
    return np.array([corners.min(axis=0), corners.max(axis=0)])


def _neighbour_collisions(
    model: RobotModel, parts: list[Body], actuators: list[Body], n_poses: int, seed: int
) -> list[str]:
    rng = np.random.default_rng(seed)
    low, high = model.action_low, model.action_high
    found: dict[tuple[str, str], str] = {}
    bodies = parts + actuators
    for a_limb, b_limb in _neighbours(model):
        mine = [b for b in parts if b.limb == a_limb]
        theirs = [b for b in bodies if b.limb == b_limb and b.link != model.description.root]
        for _ in range(n_poses):
            q = rng.uniform(low, high)
            frames = model.forward_kinematics(q)
            boxes = {b.name: _world_box(b, frames) for b in mine + theirs}
            placed: dict[str, trimesh.Trimesh] = {}  # only the bodies whose boxes meet another's
            solids = _Solids()
            for a in mine:
                for b in theirs:
                    if (a.name, b.name) in found or not _boxes_meet(boxes[a.name], boxes[b.name]):
                        continue
                    for body in (a, b):
                        if body.name not in placed:
                            placed[body.name] = _placed(body, frames)
                    volume = solids.overlap(a.name, b.name, placed)
                    if volume > OVERLAP_MM3:
                        pose = ", ".join(
                            f"{n}={v:+.2f}"
                            for n, v in zip(model.joint_names, q)
                            if n.startswith((a_limb, b_limb))
                        )
                        found[(a.name, b.name)] = f"{a.name} hits {b.name} at {pose} rad ({volume:.0f} mm³)"
    return list(found.values())


def _boxes_meet(a: np.ndarray, b: np.ndarray) -> bool:
    return bool(np.all(np.minimum(a[1], b[1]) > np.maximum(a[0], b[0])))


def assembly_scene(model: RobotModel, parts: list[Part]) -> trimesh.Scene:
    """assembly.glb: the standing robot, metres, its fabricated links drawn as the parts."""
    frames = model.forward_kinematics(model.stand_pose)
    fabricated = {link for part in parts for link in part.links}
    scene = trimesh.Scene()
    for name, mesh in link_meshes(model).items():
        if name not in fabricated:
            scene.add_geometry(mesh, node_name=name, geom_name=name, transform=frames[name])
    for body in part_bodies(model, parts):
        mesh = body.mesh.copy().apply_scale(0.001)
        scene.add_geometry(mesh, node_name=body.name, geom_name=body.name, transform=frames[body.link])
    return scene
