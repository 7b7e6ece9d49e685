"""The robot model of one design: links, joints, limits, masses, inertias, forward kinematics.

This is the ONE source of geometry: the URDF for the simulation, the fabrication meshes and the
rerun visuals are all generated from a `RobotModel`, so a segment is the same length everywhere.
The body plan itself is data (robot_description.py, hardware/<robot>/robot.toml); the text below
describes Daisy's.

Frames (all right-handed, SI units): the base frame is the chassis centre, +x forward, +y left,
+z up. Each leg has a frame per joint whose x axis points along the leg (outwards) and z up at
the stand-still zero pose. Pitch joints turn about -y of their frame, so a positive angle raises
the leg on either side; the base joint turns about -z on the left and +z on the right, so a
positive angle swings the leg forward on either side.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Iterable
from dataclasses import dataclass

import numpy as np

from coadapt_lab.robots.description import Actuator, LimbSpec, LinkSpec, PartSpec, robot_description
from coadapt_lab.robots.designs import Design
from coadapt_lab.robots.rotations import quat_to_matrix, rot_y, rot_z, rpy_matrix


@dataclass(frozen=True)
class Shape:
    """A primitive in a link's frame: a box (size), a cylinder along x (radius, length), a sphere."""

    kind: str  # box | cylinder | sphere
    origin: tuple[float, float, float]  # m, centre in the link frame
    size: tuple[float, ...]  # box: (x, y, z); cylinder: (radius, length); sphere: (radius,)
    rpy: tuple[float, float, float] = (0.0, 0.0, 0.0)  # rad, orientation in the link frame
    collides: bool = True  # False: visual only (keeps the contact count, and the sim, fast)


@dataclass(frozen=True)
class Inertial:
    mass: float  # kg
    com: tuple[float, float, float]  # m, in the link frame
    inertia: np.ndarray  # (3, 3) kg*m^2 about the COM, link-frame axes


@dataclass(frozen=True)
class Link:
    name: str  # e.g. "leg3/upper"
    shapes: tuple[Shape, ...]
    inertial: Inertial
    length: float = 0.0  # m, joint axis to joint axis (segments only)


@dataclass(frozen=True)
class Joint:
    name: str  # e.g. "leg3/shoulder"
    parent: str
    child: str
    origin_xyz: tuple[float, float, float]  # m, in the parent's frame
    origin_yaw: float  # rad, about the parent's z
    origin_pitch: float  # rad, then about the yawed y
    axis: tuple[float, float, float]
    lower: float  # rad
    upper: float  # rad
    stand: float  # rad, the pose of action 0
    action_range: float  # rad: actions +-1 command stand +- this, within the limits
    actuator: Actuator


def _box_inertia(mass: float, x: float, y: float, z: float) -> np.ndarray:
    return mass / 12.0 * np.diag([y * y + z * z, x * x + z * z, x * x + y * y])


def _cylinder_x_inertia(mass: float, radius: float, length: float, inner: float = 0.0) -> np.ndarray:
    """Solid (or hollow, with `inner`) cylinder whose axis is x."""
    axial = 0.5 * mass * (radius**2 + inner**2)
    transverse = mass / 12.0 * (3 * (radius**2 + inner**2) + length**2)
    return np.diag([axial, transverse, transverse])


def _sphere_inertia(mass: float, radius: float) -> np.ndarray:
    return np.eye(3) * 0.4 * mass * radius**2


def combine(parts: list[tuple[float, np.ndarray, np.ndarray]]) -> Inertial:
    """Mass, COM and inertia about the COM of rigidly joined (mass, com, inertia) parts."""
    mass = sum(m for m, _, _ in parts)
    com = sum(m * c for m, c, _ in parts) / mass
    inertia = np.zeros((3, 3))
    for m, c, i in parts:
        d = c - com
        inertia += i + m * (np.dot(d, d) * np.eye(3) - np.outer(d, d))
    return Inertial(mass=float(mass), com=tuple(float(v) for v in com), inertia=inertia)


def _part_inertia(part: PartSpec, mass: float, length: float) -> np.ndarray:
    """Inertia about the part's centre in the link frame (the actuator's cylinder along x, as
    the model has always taken it)."""
    if part.shape == "box":
        return _box_inertia(mass, *part.size)
    if part.shape == "sphere":
        return _sphere_inertia(mass, part.size[0])
    if part.shape == "tube":
        return _cylinder_x_inertia(mass, part.size[0], length, part.size[1])
    return _cylinder_x_inertia(mass, part.size[0], part.size[1])


def _part_mass(part: PartSpec, length: float) -> float:
    if part.mass is not None:
        return part.mass
    assert part.density is not None
    if part.shape == "capsule":
        radius = part.size[0]
        return (math.pi * radius**2 * length + 4 / 3 * math.pi * radius**3) * part.density
    outer, inner = part.size
    return math.pi * (outer**2 - inner**2) * length * part.density


def _capsule(part: PartSpec, length: float) -> tuple[list[Shape], list[tuple[float, np.ndarray, np.ndarray]]]:
    """A capsule from its origin along its x: a cylinder and a sphere at each end (URDF has no
    capsule; the contacts are the same), with the masses split by volume (the end caps' two
    hemispheres weighed as half-spheres at the ends)."""
    radius = part.size[0]
    rotation = rpy_matrix(part.rpy)
    start = np.asarray(part.origin)
    direction = rotation[:, 0]
    mass = _part_mass(part, length)
    cylinder_share = length / (length + 4 / 3 * radius)
    m_cylinder, m_cap = mass * cylinder_share, 0.5 * mass * (1 - cylinder_share)
    centre = start + 0.5 * length * direction
    ends = (start, start + length * direction)
    shapes = [Shape("cylinder", tuple(float(v) for v in centre), (radius, length), part.rpy, part.collides)]
    shapes += [
        Shape("sphere", tuple(float(v) for v in end), (radius,), collides=part.collides) for end in ends
    ]
    inertia = rotation @ _cylinder_x_inertia(m_cylinder, radius, length) @ rotation.T
    masses = [(m_cylinder, centre, inertia)] + [(m_cap, end, _sphere_inertia(m_cap, radius)) for end in ends]
    return shapes, masses


MJCF_FROMTO_MARGIN = 0.04  # m: Bullet's collision margin, which PyBullet's loader adds to a fromto capsule


def mjcf_loader_inertial(
    mass: float, boxes: list[tuple[np.ndarray, np.ndarray]], rotation: np.ndarray, com: np.ndarray
) -> Inertial:
    """A link's inertial as PyBullet's MJCF loader makes it, on which the paper's planar bodies
    ran (its code loads them with loadMJCF, as pybullet_envs does): the mass at `com` (the link's
    frame, or the centre of a capsule the MJCF gives by its end points), not at its shapes'
    centre, and the inertia of a solid box filling the axis-aligned bounding box of its shapes'
    bounding boxes, in the axes of the MJCF body (here `rotation` from the link's frame, at the
    zero pose). `boxes` are (centre, half extents) in those axes. Measured on PyBullet 3.2.7's
    loadMJCF; tests/test_planar_robots.py holds it to PyBullet."""
    low = np.min([centre - half for centre, half in boxes], axis=0)
    high = np.max([centre + half for centre, half in boxes], axis=0)
    in_body_axes = _box_inertia(mass, *(high - low))
    return Inertial(mass, tuple(float(v) for v in com), rotation.T @ in_body_axes @ rotation)


def _frozen(values: object) -> np.ndarray:
    """A float array nobody can write into."""
    array = np.array(values, dtype=float)
    array.setflags(write=False)
    return array


class RobotModel:
    """Kinematic and inertial description of one design of a robot."""

    def __init__(self, design: Design, robot: str = "daisy"):
        self.design = design
        self.robot = robot
        self.description = robot_description(robot)
        settings = design.settings()
        # links' lengths, and capsule parts' (LINK.PART) that a design parameter sets
        self.lengths = {e: v for (e, attribute), v in settings.items() if attribute == "length"}
        offsets = {e: v for (e, attribute), v in settings.items() if attribute == "offset"}
        # what the MJCF loader's spread needs (mjcf_loader_inertial); a solid robot skips it
        self._root_rotations = (
            self._rotations_in_root() if self.description.inertials == "mjcf-loader" else {}
        )
        self.links = [self._link(spec) for spec in self.description.links]
        self.joints = [
            Joint(
                spec.name,
                spec.parent,
                spec.child,
                (self._along(spec.parent, spec.at), *spec.origin[1:]) if spec.at is not None else spec.origin,
                spec.yaw,
                spec.pitch,
                spec.axis,
                spec.lower + offsets.get(spec.name, 0.0),
                spec.upper + offsets.get(spec.name, 0.0),
                spec.stand,
                spec.action_range,
                spec.actuator,
            )
            for spec in self.description.joints
        ]
        self.contact_points = self._contact_points()  # frame -> (link, centre, radius): the feet

    # construction ------------------------------------------------------------------------
    def _along(self, link: str, fraction: float) -> float:
        return fraction * self.lengths[link]

    def _part_origin(self, link: str, part: PartSpec) -> tuple[float, float, float]:
        if part.shape == "tube":
            return (0.5 * self.lengths[link], 0.0, 0.0)
        if part.at is not None:
            return (self._along(link, part.at), *part.origin[1:])
        return part.origin

    def _segment_scale(self, spec: LinkSpec, length: float) -> dict[int, float]:
        """id(part) -> factor on its mass, where the build records the mass of this fabricated
        segment: the segment's own parts (neither an actuator nor the foot) are scaled together
        to it, so their distribution along the segment stays the description's."""
        recorded = dict(self.design.build.segment_masses).get(spec.name)
        if recorded is None:
            return {}
        own = [p for p in spec.parts if p.actuator is None and p.name != "foot" and p.shape != "capsule"]
        modelled = sum(_part_mass(part, length) for part in own)
        return {id(part): recorded / modelled for part in own}

    def _contact_points(self) -> dict[str, tuple[str, tuple[float, float, float], float]]:
        """Frame name (`legN/foot`) -> (link, centre in the link frame, radius) of every part the
        description names `foot`."""
        found = {}
        for spec in self.description.links:
            for part in spec.parts:
                if part.name == "foot":
                    frame = f"{spec.limb}/foot" if spec.limb else "foot"
                    found[frame] = (spec.name, self._part_origin(spec.name, part), part.size[0])
        return found

    def _rotations_in_root(self) -> dict[str, np.ndarray]:
        """Each link's frame in the root's at the zero pose: the joints' origin turns down the tree."""
        joint_to = {spec.child: spec for spec in self.description.joints}

        def rotation(link: str) -> np.ndarray:
            if link not in joint_to:
                return np.eye(3)
            spec = joint_to[link]
            return rotation(spec.parent) @ rpy_matrix((0.0, spec.pitch, spec.yaw))

        return {spec.name: rotation(spec.name) for spec in self.description.links}

    def _link(self, spec: LinkSpec) -> Link:
        length = self.lengths.get(spec.name, 0.0)
        segment_scale = self._segment_scale(spec, length)
        shapes: list[Shape] = []
        masses: list[tuple[float, np.ndarray, np.ndarray]] = []
        to_root = self._root_rotations.get(spec.name)
        bounding_boxes = []  # (centre, half extents) of each capsule, in the root's axes
        mjcf_com: np.ndarray | None = None  # the link's mass, in its frame (mjcf_loader_inertial)
        for part in spec.parts:
            if part.shape == "capsule":
                own = part.length or self.lengths.get(f"{spec.name}.{part.name}", length)
                capsule_shapes, capsule_masses = _capsule(part, own)
                shapes += capsule_shapes if part.visible or part.collides else []
                masses += capsule_masses
                if to_root is None:
                    continue
                axes = rpy_matrix(part.rpy)  # the capsule's, in the link frame: its x is the axis
                centre = np.asarray(part.origin) + 0.5 * own * axes[:, 0]
                radius = part.size[0]
                half = np.abs(to_root @ axes) @ np.array([0.5 * own + radius, radius, radius])
                if part.mjcf_fromto:
                    half = half + MJCF_FROMTO_MARGIN
                    mjcf_com = centre if mjcf_com is None else mjcf_com  # the first such capsule's
                bounding_boxes.append((to_root @ centre, half))
                continue
            origin = self._part_origin(spec.name, part)
            mass = _part_mass(part, length) * segment_scale.get(id(part), 1.0)
            masses.append((mass, np.array(origin), _part_inertia(part, mass, length)))
            if part.visible or part.collides:
                size = (part.size[0], length) if part.shape == "tube" else part.size
                kind = "cylinder" if part.shape == "tube" else part.shape
                shapes.append(Shape(kind, origin, size, part.rpy, collides=part.collides))
        if to_root is not None:  # the MJCF loader's spread: capsules only (robots/description.py)
            mass = sum(m for m, _, _ in masses)
            com = np.zeros(3) if mjcf_com is None else mjcf_com
            inertial = mjcf_loader_inertial(mass, bounding_boxes, to_root, com)
            return Link(spec.name, tuple(shapes), inertial, length)
        return Link(spec.name, tuple(shapes), combine(masses), length=length)

    # queries -----------------------------------------------------------------------------
    @property
    def n_joints(self) -> int:
        return len(self.joints)

    @property
    def joint_names(self) -> list[str]:
        return [j.name for j in self.joints]

    @property
    def observation_names(self) -> tuple[str, ...]:
        """The robot's observation layout (DESIGN.md §5), the same for the simulation, the
        robot's adapter and episode files."""
        return tuple(
            [f"{j}/position" for j in self.joint_names]
            + [f"{j}/velocity" for j in self.joint_names]
            + [f"base/{name}" for name in self.description.observation_base]
        )

    @property
    def total_mass(self) -> float:
        return sum(link.inertial.mass for link in self.links)

    # Per-joint arrays, computed once per model (the simulation reads them at every step) and
    # read-only, so no caller can change the model by writing into one.
    @functools.cached_property
    def lower_limits(self) -> np.ndarray:
        return _frozen([j.lower for j in self.joints])

    @functools.cached_property
    def upper_limits(self) -> np.ndarray:
        return _frozen([j.upper for j in self.joints])

    @functools.cached_property
    def stand_pose(self) -> np.ndarray:
        """(18,) joint positions of action 0, clipped into each joint's range."""
        return _frozen(np.clip([j.stand for j in self.joints], self.lower_limits, self.upper_limits))

    @functools.cached_property
    def effort_limits(self) -> np.ndarray:
        return _frozen([j.actuator.effort_limit for j in self.joints])

    @functools.cached_property
    def max_speeds(self) -> np.ndarray:
        return _frozen([j.actuator.max_speed for j in self.joints])

    def link(self, name: str) -> Link:
        return next(link for link in self.links if link.name == name)

    @functools.cached_property
    def action_low(self) -> np.ndarray:
        """(n,) joint targets of action -1: stand - action_range, within the limits."""
        return _frozen(np.maximum(self.stand_pose - [j.action_range for j in self.joints], self.lower_limits))

    @functools.cached_property
    def action_high(self) -> np.ndarray:
        """(n,) joint targets of action +1."""
        return _frozen(np.minimum(self.stand_pose + [j.action_range for j in self.joints], self.upper_limits))

    @functools.cached_property
    def _action_ranges(self) -> tuple[tuple[float, float, float], ...]:
        """(stand pose, range up to action +1, range down to action -1) of each joint as floats."""
        stand = self.stand_pose
        up, down = self.action_high - stand, stand - self.action_low
        return tuple(zip(stand.tolist(), up.tolist(), down.tolist()))

    def joint_targets(self, action: Iterable[float]) -> list[float]:
        """Map one action in [-1, 1] per joint to joint targets (rad): 0 is the stand pose, +-1 the
        ends of each joint's working range (piecewise linear, as the range may be cut short by a
        limit). Plain Python: the control loop calls it at every step, faster than numpy's calls."""
        targets = []
        for (stand, up, down), a in zip(self._action_ranges, action):
            a = 1.0 if a > 1.0 else -1.0 if a < -1.0 else a
            targets.append(stand + a * (up if a >= 0 else down))
        return targets

    def joint_torques(self, action: Iterable[float]) -> list[float]:
        """A torque-controlled robot's action in [-1, 1] per joint as joint torques (N*m): each
        joint's effort limit times the clipped action, as the paper's code drives its planar robots."""
        return [
            limit * (1.0 if a > 1.0 else -1.0 if a < -1.0 else a)
            for limit, a in zip(self._effort_limit_floats, action)
        ]

    @functools.cached_property
    def _effort_limit_floats(self) -> list[float]:
        return self.effort_limits.tolist()

    @property
    def command_unit(self) -> str:
        """What an action commands on this robot, as the name of its unit: rad (targets) or N*m."""
        return "N*m" if self.description.control == "torque" else "rad"

    @property
    def command_name(self) -> str:
        """What an action commands on this robot: a joint's target, or its torque."""
        return "torque" if self.description.control == "torque" else "target"

    def action_to_commands(self, actions: np.ndarray) -> np.ndarray:
        """What one action (n,) or each row of a (T, n) array commands: joint targets (rad) on a
        position-controlled robot, joint torques (N*m) on a torque-controlled one."""
        if self.description.control == "torque":
            return np.clip(np.asarray(actions, dtype=np.float64), -1.0, 1.0) * self.effort_limits
        return self.action_to_positions(actions)

    def action_to_positions(self, actions: np.ndarray) -> np.ndarray:
        """`joint_targets` of one action (n,) or of each row of a (T, n) array."""
        a = np.asarray(actions, dtype=np.float64)
        rows = a.reshape(-1, a.shape[-1]).tolist()
        return np.array([self.joint_targets(row) for row in rows]).reshape(a.shape)

    def positions_to_action(self, positions: np.ndarray) -> np.ndarray:
        """Inverse of `action_to_positions` within the working range."""
        stand = self.stand_pose
        up = (positions - stand) / np.maximum(self.action_high - stand, 1e-9)
        down = (positions - stand) / np.maximum(stand - self.action_low, 1e-9)
        return np.clip(np.where(positions >= stand, up, down), -1.0, 1.0)

    def root_clearance(self, base_poses: np.ndarray) -> np.ndarray:
        """(T,) height (m) above the ground (z = 0) of the lowest point of the root link's
        colliding shapes, for (T, 7) poses (x, y, z, qx, qy, qz, qw) of its frame: about zero
        where the chassis touches the ground, whatever its centre's height (a tilted chassis
        drags on a corner)."""
        poses = np.atleast_2d(np.asarray(base_poses, dtype=np.float64))
        x, y, z, w = (poses[:, 3:7] / np.linalg.norm(poses[:, 3:7], axis=1, keepdims=True)).T
        # the world z of each root-frame axis: the third row of the rotation matrix, (T, 3)
        up_rows = np.stack([2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)], axis=1)
        return self._root_lowest(up_rows, poses[:, 2])

    def root_lowest(self, up: np.ndarray) -> float:
        """The height along `up` (a unit vector in the root's frame) of the root's lowest colliding
        point over its frame's origin (negative: below it); root_clearance with the origin at 0."""
        return float(self._root_lowest(np.asarray(up, dtype=float)[None], np.zeros(1))[0])

    def _root_lowest(self, up_rows: np.ndarray, heights: np.ndarray) -> np.ndarray:
        lowest = np.full(len(heights), np.inf)
        for shape in self.link(self.description.root).shapes:
            if shape.collides:
                lowest = np.minimum(lowest, _lowest_points(up_rows, heights, shape))
        return lowest

    def forward_kinematics(
        self, joint_positions: np.ndarray, base_pose: np.ndarray | None = None
    ) -> dict[str, np.ndarray]:
        """World 4x4 transform of every link frame (and each leg's foot centre, `legN/foot`).

        joint_positions: (18,) rad in `joint_names` order; base_pose: (7,) x y z qx qy qz qw.
        """
        world = np.eye(4)
        if base_pose is not None:
            world[:3, :3] = quat_to_matrix(base_pose[3:7])
            world[:3, 3] = base_pose[:3]
        frames = {self.description.root: world}
        # every joint's motion at once (Rodrigues, vectorised), then one product per joint:
        # leg odometry runs this at the modules' 200 Hz
        axes = self.joint_axis_skews
        q = np.asarray(joint_positions, dtype=float)[:, None, None]
        motion = np.zeros((len(self.joints), 4, 4))
        motion[:, :3, :3] = np.eye(3) + np.sin(q) * axes + (1 - np.cos(q)) * (axes @ axes)
        motion[:, 3, 3] = 1.0
        local = self.joint_offsets @ motion
        for joint, transform in zip(self.joints, local):
            frames[joint.child] = frames[joint.parent] @ transform
        for frame, (link, origin, _) in self.contact_points.items():
            point = np.eye(4)
            point[:3, 3] = origin
            frames[frame] = frames[link] @ point
        return frames

    def ground_contacts(
        self, joint_positions: np.ndarray, base_poses: np.ndarray, touch: float
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """What touches the ground at each of T steps, from (T, n) joint angles and (T, 7) base
        poses: (T, limbs) whether each foot is within `touch` (m) of it, (T, limbs, 3) the feet's
        centres, (T,) whether the root's colliding shapes are, (T,) whether any other link's are
        (a leg on the ground anywhere but its foot)."""
        frames = [self.forward_kinematics(q, pose) for q, pose in zip(joint_positions, base_poses)]
        feet = np.array([[step[f"{limb.name}/foot"][:3, 3] for limb in self.limbs] for step in frames])
        radii = np.array([self.contact_points[f"{limb.name}/foot"][2] for limb in self.limbs])
        foot_shapes = {(link, tuple(origin)) for link, origin, _ in self.contact_points.values()}
        root, body = np.zeros(len(frames), dtype=bool), np.zeros(len(frames), dtype=bool)
        for link in self.links:
            world = np.array([step[link.name] for step in frames])
            for shape in link.shapes:
                if not shape.collides or (
                    shape.kind == "sphere" and (link.name, shape.origin) in foot_shapes
                ):
                    continue
                down = _lowest_points(world[:, 2, :3], world[:, 2, 3], shape) < touch
                if link.name == self.description.root:
                    root |= down
                else:
                    body |= down
        return feet[..., 2] - radii < touch, feet, root, body

    @functools.cached_property
    def joint_axis_skews(self) -> np.ndarray:
        """(n, 3, 3) cross-product matrices of the joints' unit axes."""
        return np.array(
            [[[0.0, -z, y], [z, 0.0, -x], [-y, x, 0.0]] for x, y, z in (j.axis for j in self.joints)]
        )

    @functools.cached_property
    def joint_offsets(self) -> np.ndarray:
        """(n, 4, 4) each joint's fixed transform from its parent's frame (its origin)."""
        offsets = np.tile(np.eye(4), (len(self.joints), 1, 1))
        for offset, joint in zip(offsets, self.joints):
            offset[:3, :3] = rot_z(joint.origin_yaw)
            if joint.origin_pitch:
                offset[:3, :3] = offset[:3, :3] @ rot_y(joint.origin_pitch)
            offset[:3, 3] = joint.origin_xyz
        return offsets

    @property
    def limbs(self) -> tuple[LimbSpec, ...]:
        return self.description.limbs

    def limb_joints(self, limb: int) -> list[int]:
        """Indices of the joints of limb number `limb`."""
        prefix = f"{self.description.limbs[limb].name}/"
        return [j for j, joint in enumerate(self.joints) if joint.name.startswith(prefix)]

    @property
    def base_joints(self) -> list[int]:
        """Each limb's first joint: its module's housing is fixed to the chassis."""
        return [self.limb_joints(limb)[0] for limb in range(len(self.limbs))]

    @property
    def foot_radius(self) -> float:
        return max(radius for _, _, radius in self.contact_points.values())

    @property
    def chassis_size(self) -> tuple[float, ...]:
        """The root link's box (the chassis)."""
        root = self.description.link(self.description.root)
        return next(p.size for p in root.parts if p.shape == "box")

    @property
    def planar(self) -> bool:
        """The root moves in the x-z plane only (x, z and pitch)."""
        return self.description.base == "planar"

    def standing_height(self, pose: np.ndarray | None = None) -> float:
        """Height of the root's origin when the body rests on flat ground in `pose` (the stand
        pose if None): on its feet where it has any, else on its lowest colliding shape."""
        frames = self.forward_kinematics(self.stand_pose if pose is None else pose)
        if self.contact_points:
            lowest = min(frames[name][2, 3] - radius for name, (_, _, radius) in self.contact_points.items())
            return max(-lowest, 0.5 * self.chassis_size[2])
        return -min(
            _lowest_point(frames[link.name], shape)
            for link in self.links
            for shape in link.shapes
            if shape.collides
        )


def _lowest_point(frame: np.ndarray, shape: Shape) -> float:
    """World z of the lowest point of a shape on a link at `frame` (4x4)."""
    return float(_lowest_points(frame[2:3, :3], frame[2:3, 3], shape)[0])


def _lowest_points(up_rows: np.ndarray, link_z: np.ndarray, shape: Shape) -> np.ndarray:
    """(T,) world z of the lowest point of a shape on a link, from the third row of the link's
    rotation matrix (T, 3) and the world z of its frame (T,), at T poses."""
    centre_z = link_z + up_rows @ np.asarray(shape.origin)
    axes_z = up_rows @ rpy_matrix(shape.rpy)  # the world z of the shape's own axes
    if shape.kind == "sphere":
        return centre_z - shape.size[0]
    if shape.kind == "box":
        return centre_z - np.abs(axes_z) @ (0.5 * np.asarray(shape.size))
    radius, length = shape.size  # a cylinder along its x
    along = np.clip(np.abs(axes_z[:, 0]), 0.0, 1.0)
    return centre_z - 0.5 * length * along - radius * np.sqrt(1.0 - along * along)
