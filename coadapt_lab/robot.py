"""The robot model of one design: links, joints, limits, masses, inertias, forward kinematics.

This is the ONE source of geometry: the URDF for the simulation, the fabrication meshes and the
rerun visuals are all generated from a `RobotModel`, so a segment is the same length everywhere.

Frames (all right-handed, SI units): the base frame is the chassis centre, +x forward, +y left,
+z up. Each leg has a frame per joint whose x axis points along the leg (outwards) and z up at
the stand-still zero pose. Pitch joints turn about -y of their frame, so a positive angle raises
the leg on either side; the base joint turns about -z on the left and +z on the right, so a
positive angle swings the leg forward on either side.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from coadapt_lab.designs import Design
from coadapt_lab.errors import ConfigError
from coadapt_lab.resources import load_robot_description


@dataclass(frozen=True)
class Actuator:
    model: str
    mass: float  # kg
    peak_torque: float  # N*m, stall torque: the start of the torque-speed line
    effort_limit: float  # N*m, the most torque its position controller commands
    position_kp: float  # N*m/rad, position-controller gain
    damping: float  # N*m*s/rad, torque opposing joint speed
    max_speed: float  # rad/s, no-load speed: the torque-speed line reaches zero here
    radius: float  # m
    length: float  # m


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


def _rot_z(angle: float) -> np.ndarray:
    c, s = math.cos(angle), math.sin(angle)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def axis_angle_matrix(axis: np.ndarray, angle: float) -> np.ndarray:
    """Rotation matrix about a unit axis (Rodrigues)."""
    x, y, z = axis
    k = np.array([[0.0, -z, y], [z, 0.0, -x], [-y, x, 0.0]])
    return np.eye(3) + math.sin(angle) * k + (1 - math.cos(angle)) * (k @ k)


def quat_to_matrix(q: np.ndarray) -> np.ndarray:
    """(x, y, z, w) quaternion to a rotation matrix."""
    x, y, z, w = np.asarray(q, dtype=float) / np.linalg.norm(q)
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
            [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
            [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
        ]
    )


def _req(table: dict[str, Any], key: str, where: str) -> Any:
    if key not in table:
        raise ConfigError(f"{where}: missing key {key!r}")
    return table[key]


class RobotModel:
    """Kinematic and inertial description of one design of a robot."""

    def __init__(self, design: Design, robot: str = "daisy"):
        self.design = design
        self.robot = robot
        description = load_robot_description(robot)
        where = f"hardware/{robot}/robot.toml"
        self._where = where
        self.actuators = {
            name: Actuator(
                model=name,
                mass=float(_req(a, "mass", where)),
                peak_torque=float(_req(a, "peak_torque", where)),
                effort_limit=float(_req(a, "effort_limit", where)),
                position_kp=float(_req(a, "position_kp", where)),
                damping=float(_req(a, "damping", where)),
                max_speed=float(_req(a, "max_speed", where)),
                radius=float(_req(a, "radius", where)),
                length=float(_req(a, "length", where)),
            )
            for name, a in description["actuators"].items()
        }
        chassis = description["chassis"]
        self.chassis_size = tuple(float(v) for v in _req(chassis, "size", where))
        self.chassis_mass = float(_req(chassis, "mass", where))
        segment = description["segment"]
        self.tube_outer_radius = 0.5 * float(_req(segment, "outer_diameter", where))
        self.tube_inner_radius = 0.5 * float(_req(segment, "inner_diameter", where))
        self.tube_density = float(_req(segment, "density", where))
        self.fittings_mass = float(_req(segment, "fittings_mass", where))
        self.bracket_mass = float(_req(description["hip"], "bracket_mass", where))
        self.foot_mass = float(_req(description["foot"], "mass", where))
        self.foot_radius = float(_req(description["foot"], "radius", where))
        joints = {j["name"]: j for j in description["joints"]}
        self._joint_specs = joints
        self.leg_specs = description["legs"]
        self.links: list[Link] = []
        self.joints: list[Joint] = []
        self._build()

    # construction ------------------------------------------------------------------------
    def tube_mass(self, length: float) -> float:
        area = math.pi * (self.tube_outer_radius**2 - self.tube_inner_radius**2)
        return area * length * self.tube_density

    def _fittings(self, length: float) -> list[tuple[float, np.ndarray, np.ndarray]]:
        """The two tube-end fittings of a segment, half the fittings' mass at each end."""
        half = 0.5 * self.fittings_mass
        point = _sphere_inertia(half, self.tube_outer_radius)
        return [(half, np.zeros(3), point), (half, np.array([length, 0.0, 0.0]), point)]

    def _build(self) -> None:
        sx, sy, sz = self.chassis_size
        base_actuator = self.actuators[self._joint_specs["base"]["actuator"]]
        n_legs = len(self.leg_specs)
        # Base actuators are bolted to the chassis, so their mass is the chassis's.
        parts = [(self.chassis_mass, np.zeros(3), _box_inertia(self.chassis_mass, sx, sy, sz))]
        for leg in self.leg_specs:
            angle = math.radians(leg["mount_angle_deg"])
            pos = leg["mount_radius"] * np.array([math.cos(angle), math.sin(angle), 0.0])
            cyl = _cylinder_x_inertia(base_actuator.mass, base_actuator.radius, base_actuator.length)
            parts.append((base_actuator.mass, pos, cyl))
        self.links.append(Link("chassis", (Shape("box", (0.0, 0.0, 0.0), (sx, sy, sz)),), combine(parts)))
        legs = self.design.legs()
        if len(legs) != n_legs:
            raise ConfigError(f"design has {len(legs)} legs, robot {self.robot} has {n_legs}")
        for leg, leg_design in zip(self.leg_specs, legs):
            self._build_leg(leg, leg_design)

    def _build_leg(self, leg: dict[str, Any], leg_design: Any) -> None:
        name = leg["name"]
        side = 1.0 if leg["side"] == "left" else -1.0
        angle = math.radians(leg["mount_angle_deg"])
        radius = float(leg["mount_radius"])
        base, shoulder, elbow = (self._joint_specs[k] for k in ("base", "shoulder", "elbow"))
        shoulder_act = self.actuators[shoulder["actuator"]]
        elbow_act = self.actuators[elbow["actuator"]]
        pitch_axis = (0.0, -1.0, 0.0)
        r_out, r_in = self.tube_outer_radius, self.tube_inner_radius

        # hip: the shoulder actuator, turned by the base joint
        offset = float(shoulder["offset"])
        hip_shapes = (
            # The shoulder actuator sits beside the chassis and never meets the ground first.
            Shape(
                "cylinder",
                (offset, 0.0, 0.0),
                (shoulder_act.radius, shoulder_act.length),
                (0.0, 0.0, math.pi / 2),
                collides=False,
            ),
        )
        hip_inertial = combine(
            [
                (
                    shoulder_act.mass,
                    np.array([offset, 0.0, 0.0]),
                    _cylinder_x_inertia(shoulder_act.mass, shoulder_act.radius, shoulder_act.length),
                ),
                (
                    self.bracket_mass,
                    np.array([0.5 * offset, 0.0, 0.0]),
                    _box_inertia(self.bracket_mass, offset, 2 * shoulder_act.radius, 2 * shoulder_act.radius),
                ),
            ]
        )
        self.links.append(Link(f"{name}/hip", hip_shapes, hip_inertial))

        # upper segment: tube from the shoulder axis to the elbow actuator
        l1 = leg_design.upper
        m_tube = self.tube_mass(l1)
        upper_inertial = combine(
            [
                (m_tube, np.array([l1 / 2, 0.0, 0.0]), _cylinder_x_inertia(m_tube, r_out, l1, r_in)),
                *self._fittings(l1),
                (
                    elbow_act.mass,
                    np.array([l1, 0.0, 0.0]),
                    _cylinder_x_inertia(elbow_act.mass, elbow_act.radius, elbow_act.length),
                ),
            ]
        )
        upper_shapes = (
            Shape("cylinder", (l1 / 2, 0.0, 0.0), (r_out, l1)),
            Shape("cylinder", (l1, 0.0, 0.0), (elbow_act.radius, elbow_act.length), (0.0, 0.0, math.pi / 2)),
        )
        self.links.append(Link(f"{name}/upper", upper_shapes, upper_inertial, length=l1))

        # lower segment: tube from the elbow axis to the foot centre
        l2 = leg_design.lower
        m_tube = self.tube_mass(l2)
        lower_inertial = combine(
            [
                (m_tube, np.array([l2 / 2, 0.0, 0.0]), _cylinder_x_inertia(m_tube, r_out, l2, r_in)),
                *self._fittings(l2),
                (self.foot_mass, np.array([l2, 0.0, 0.0]), _sphere_inertia(self.foot_mass, self.foot_radius)),
            ]
        )
        lower_shapes = (
            Shape("cylinder", (l2 / 2, 0.0, 0.0), (r_out, l2)),
            Shape("sphere", (l2, 0.0, 0.0), (self.foot_radius,)),
        )
        self.links.append(Link(f"{name}/lower", lower_shapes, lower_inertial, length=l2))

        half = float(base["half_range"])
        xi = leg_design.base_offset
        base_act = self.actuators[base["actuator"]]
        self.joints += [
            Joint(
                f"{name}/base",
                "chassis",
                f"{name}/hip",
                (radius * math.cos(angle), radius * math.sin(angle), 0.0),
                angle,
                (0.0, 0.0, -side),
                -half + xi,
                half + xi,
                float(base["stand"]),
                float(_req(base, "action_range", self._where)),
                base_act,
            ),
            Joint(
                f"{name}/shoulder",
                f"{name}/hip",
                f"{name}/upper",
                (offset, 0.0, 0.0),
                0.0,
                pitch_axis,
                float(shoulder["lower"]),
                float(shoulder["upper"]),
                float(shoulder["stand"]),
                float(_req(shoulder, "action_range", self._where)),
                shoulder_act,
            ),
            Joint(
                f"{name}/elbow",
                f"{name}/upper",
                f"{name}/lower",
                (l1, 0.0, 0.0),
                0.0,
                pitch_axis,
                float(elbow["lower"]),
                float(elbow["upper"]),
                float(elbow["stand"]),
                float(_req(elbow, "action_range", self._where)),
                elbow_act,
            ),
        ]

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
            + ["base/vx", "base/vy", "base/vz", "base/roll", "base/pitch", "base/yaw", "base/height"]
        )

    @property
    def total_mass(self) -> float:
        return sum(link.inertial.mass for link in self.links)

    @property
    def lower_limits(self) -> np.ndarray:
        return np.array([j.lower for j in self.joints])

    @property
    def upper_limits(self) -> np.ndarray:
        return np.array([j.upper for j in self.joints])

    @property
    def stand_pose(self) -> np.ndarray:
        """(18,) joint positions of action 0, clipped into each joint's range."""
        return np.clip([j.stand for j in self.joints], self.lower_limits, self.upper_limits)

    @property
    def effort_limits(self) -> np.ndarray:
        return np.array([j.actuator.effort_limit for j in self.joints])

    @property
    def max_speeds(self) -> np.ndarray:
        return np.array([j.actuator.max_speed for j in self.joints])

    def link(self, name: str) -> Link:
        return next(link for link in self.links if link.name == name)

    @property
    def action_low(self) -> np.ndarray:
        """(n,) joint targets of action -1: stand - action_range, within the limits."""
        return np.maximum(self.stand_pose - [j.action_range for j in self.joints], self.lower_limits)

    @property
    def action_high(self) -> np.ndarray:
        """(n,) joint targets of action +1."""
        return np.minimum(self.stand_pose + [j.action_range for j in self.joints], self.upper_limits)

    def action_to_positions(self, action: np.ndarray) -> np.ndarray:
        """Map actions in [-1, 1] to joint targets: 0 is the stand pose, +-1 the ends of each
        joint's working range (piecewise linear, as the range may be cut short by a limit)."""
        a = np.clip(action, -1.0, 1.0)
        stand = self.stand_pose
        return np.where(a >= 0, stand + a * (self.action_high - stand), stand + a * (stand - self.action_low))

    def positions_to_action(self, positions: np.ndarray) -> np.ndarray:
        """Inverse of `action_to_positions` within the working range."""
        stand = self.stand_pose
        up = (positions - stand) / np.maximum(self.action_high - stand, 1e-9)
        down = (positions - stand) / np.maximum(stand - self.action_low, 1e-9)
        return np.clip(np.where(positions >= stand, up, down), -1.0, 1.0)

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
        frames = {"chassis": world}
        for joint, q in zip(self.joints, joint_positions):
            offset = np.eye(4)
            offset[:3, :3] = _rot_z(joint.origin_yaw)
            offset[:3, 3] = joint.origin_xyz
            motion = np.eye(4)
            motion[:3, :3] = axis_angle_matrix(np.array(joint.axis), float(q))
            frames[joint.child] = frames[joint.parent] @ offset @ motion
        for link in self.links:
            if link.name.endswith("/lower"):
                foot = np.eye(4)
                foot[0, 3] = link.length
                frames[link.name.replace("/lower", "/foot")] = frames[link.name] @ foot
        return frames

    def standing_height(self) -> float:
        """Height of the chassis centre when every foot touches flat ground in the stand pose."""
        frames = self.forward_kinematics(self.stand_pose)
        lowest = min(frames[f"{leg['name']}/foot"][2, 3] for leg in self.leg_specs)
        return max(-lowest + self.foot_radius, 0.5 * self.chassis_size[2])
