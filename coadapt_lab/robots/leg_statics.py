"""Every leg of a legged robot as a serial chain from its chassis, all legs at once: where the
joints, axes, links' centres of mass and feet are at given angles, each foot's Jacobian, the
torques the links' own weight puts on the joints, and the angles that put a foot at a point.
The statics the support check (support.py) and the position loops' feed-forward
(feedforward.py) are built from; numpy over the legs, since they run dozens of times a design
or once a control step."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from coadapt_lab.robots.model import RobotModel


def cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """a x b over the last axis (np.cross's axis handling costs more than the product here)."""
    a0, a1, a2 = a[..., 0], a[..., 1], a[..., 2]
    b0, b1, b2 = b[..., 0], b[..., 1], b[..., 2]
    return np.stack([a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0], axis=-1)


@dataclass(frozen=True)
class LegState:
    """Where the legs' joints, axes, link centres of mass and feet are, in the chassis frame."""

    angles: np.ndarray  # (legs, joints)
    origins: np.ndarray  # (legs, joints, 3)
    axes: np.ndarray  # (legs, joints, 3)
    centres: np.ndarray  # (legs, joints, 3): the centre of mass of the link each joint turns
    feet: np.ndarray  # (legs, 3)

    def jacobians(self) -> np.ndarray:
        """(legs, joints, 3): row j is joint j's torque per newton of force on the foot."""
        return cross(self.axes, self.feet[:, None, :] - self.origins)


class Legs:
    """Every limb as a serial chain from the chassis, all limbs at once (numpy over limbs)."""

    def __init__(self, model: RobotModel):
        self.index = np.array([model.limb_joints(k) for k in range(len(model.limbs))])
        self.offsets = model.joint_offsets[self.index]  # (legs, joints, 4, 4)
        self.skews = model.joint_axis_skews[self.index]
        self.skews_squared = self.skews @ self.skews
        self.axes = np.array([joint.axis for joint in model.joints])[self.index][..., None]
        links = [[model.link(model.joints[j].child).inertial for j in row] for row in self.index]
        self.masses = np.array([[link.mass for link in row] for row in links])
        # each link's centre of mass, homogeneous, as a column: (legs, joints, 4, 1)
        self.centres = np.array([[[*link.com, 1.0] for link in row] for row in links])[..., None]
        feet = [model.contact_points[f"{limb.name}/foot"][1] for limb in model.limbs]
        self.feet = np.array([[*foot, 1.0] for foot in feet])[..., None]
        root = model.link(model.description.root).inertial
        self.root_mass, self.root_centre = root.mass, np.asarray(root.com)
        self.total_mass = self.root_mass + float(self.masses.sum())
        # the mass a joint turns (its link's and every link beyond it)
        self.masses_beyond = np.cumsum(self.masses[:, ::-1], axis=1)[:, ::-1]

    def state(self, angles: np.ndarray) -> LegState:
        turn = angles[..., None, None]
        local = self.offsets.copy()
        local[..., :3, :3] = local[..., :3, :3] @ (
            np.eye(3) + np.sin(turn) * self.skews + (1 - np.cos(turn)) * self.skews_squared
        )
        frames = local.copy()  # each joint's child frame in the chassis frame
        for j in range(1, angles.shape[1]):
            frames[:, j] = frames[:, j - 1] @ local[:, j]
        return LegState(
            angles,
            frames[..., :3, 3],
            (frames[..., :3, :3] @ self.axes)[..., 0],
            (frames @ self.centres)[..., :3, 0],
            (frames[:, -1] @ self.feet)[:, :3, 0],
        )

    def reach(self, angles: np.ndarray, targets: np.ndarray, stance: np.ndarray) -> LegState:
        """The legs with the stance legs' feet moved to `targets` (chassis frame) by Newton on
        each leg's angles, from `angles`. Raises LinAlgError where a leg cannot (straight)."""
        angles = angles.copy()
        for _ in range(20):
            state = self.state(angles)
            error = targets - state.feet[stance]
            if np.abs(error).max() < 1e-9:
                return state
            rows = state.jacobians()[stance]  # foot motion per joint: the transpose of the torque rows
            angles[stance] += np.linalg.solve(np.swapaxes(rows, 1, 2), error[..., None])[..., 0]
        raise np.linalg.LinAlgError("the leg does not reach its foot")

    def gravity_torques(self, state: LegState, gravity: np.ndarray) -> np.ndarray:
        """(legs, joints) each joint's torque from the weight of the links it turns: about joint
        j, (sum over links beyond it of m c - their mass times o_j) x g, along its axis."""
        moments = np.cumsum((self.masses[..., None] * state.centres)[:, ::-1], axis=1)[:, ::-1]
        levers = moments - self.masses_beyond[..., None] * state.origins
        return (state.axes * cross(levers, np.broadcast_to(gravity, levers.shape))).sum(axis=-1)

    def centre_of_mass(self, state: LegState) -> np.ndarray:
        moment = self.root_mass * self.root_centre + (self.masses[..., None] * state.centres).sum(axis=(0, 1))
        return moment / self.total_mass
