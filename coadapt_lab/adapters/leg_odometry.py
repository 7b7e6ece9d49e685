"""The body pose without motion capture (docs/hebi-daisy.md): stance-leg odometry with the base
modules' IMUs, the pose source `leg-odometry`.

- Orientation: each base module's housing is fixed to the chassis, so its IMU turns with the
  body; the body's rotation since the trial began is the mean of the base modules' rotations
  since then. The robot must stand level at each trial's start (the reference), and yaw drifts
  with the IMUs' gyros.
- Position: a planted foot does not move, so between two readings the body moves by minus the
  motion of its planted feet (in the world's axes). Planted: among the feet within STANCE_BAND_M
  of the lowest, the largest group that moved alike (within AGREE_M; ties to the group bearing
  the most effort): a foot that drags forward low over the ground in its swing is low but moves
  unlike the others. The height is the low feet's depth below the body, less the foot radius.
  Checked against the simulation's true base path (tests/test_leg_odometry.py): about 96% of the
  distance walked in 10 s of the tripod gait (1.67 of 1.74 m), where taking every low foot as
  planted gave 9%.
  Every slip is counted as a step back: the reward drifts; check it against a tape measure.

`leg-odometry:level` takes the body as level throughout (no IMU: HEBI's imitation group, whose
modules report none).
"""

from __future__ import annotations

import time

import numpy as np

from coadapt_lab.adapters.pose_sources import PoseLost, PoseSource
from coadapt_lab.errors import AdapterError
from coadapt_lab.robots.model import RobotModel
from coadapt_lab.robots.rotations import quat_to_matrix

STANCE_BAND_M = 0.015  # feet this close to the lowest one may be planted
AGREE_M = 0.002  # planted feet move alike, to this, between two readings
TIMEOUT_S = 0.25  # no reading for this long: the pose is lost


def _multiply(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Hamilton product of x y z w quaternions."""
    ax, ay, az, aw = a
    bx, by, bz, bw = b
    return np.array(
        [
            aw * bx + ax * bw + ay * bz - az * by,
            aw * by - ax * bz + ay * bw + az * bx,
            aw * bz + ax * by - ay * bx + az * bw,
            aw * bw - ax * bx - ay * by - az * bz,
        ]
    )


def _conjugate(q: np.ndarray) -> np.ndarray:
    return np.array([-q[0], -q[1], -q[2], q[3]])


class LegOdometryPoseSource(PoseSource):
    name = "leg-odometry"

    def __init__(self, argument: str = ""):
        if argument not in ("", "level"):
            raise AdapterError(
                f"COADAPT_POSE_SOURCE=leg-odometry:{argument}: expected leg-odometry or leg-odometry:level"
            )
        self.level = argument == "level"
        self._model: RobotModel | None = None
        self._base_modules: list[int] = []
        self._imu_start: np.ndarray | None = None  # (n_base, 4) x y z w at the trial's start
        self._feet: np.ndarray | None = None  # (n_feet, 3) relative to the body, world axes
        self._low = np.zeros(0, dtype=bool)
        self._position = np.zeros(3)
        self._orientation = np.array([0.0, 0.0, 0.0, 1.0])
        self._lost: str | None = "no feedback read yet"
        self._read_at = 0.0

    def begin_trial(self, model: RobotModel) -> None:
        """The trial's start is the origin, level, heading +x."""
        self._model = model
        self._base_modules = [model.limb_joints(i)[0] for i in range(len(model.limbs))]
        self._limb_of_joint = np.zeros((len(model.limbs), model.n_joints))  # 1 where a joint is the limb's
        for limb in range(len(model.limbs)):
            self._limb_of_joint[limb, model.limb_joints(limb)] = 1.0
        self._imu_start, self._feet = None, None
        self._position = np.zeros(3)
        self._orientation = np.array([0.0, 0.0, 0.0, 1.0])
        self._lost = "no feedback read yet"

    def feed(self, positions: np.ndarray, efforts: np.ndarray, orientations: np.ndarray | None) -> None:
        if self._model is None:
            return
        if not self.level:
            orientation = self._imu_rotation(orientations)
            if orientation is None:
                self._lost = "the base modules report no orientation (IMU)"
                return
            self._orientation = orientation
        rotation = quat_to_matrix(self._orientation)
        frames = self._model.forward_kinematics(positions)
        feet = np.array([rotation @ frames[name][:3, 3] for name in self._model.contact_points])
        depth = feet[:, 2]
        low = depth <= depth.min() + STANCE_BAND_M
        if self._feet is not None:
            moved = (feet - self._feet)[:, :2]
            planted = self._planted(moved, np.flatnonzero(low & self._low), efforts)
            if len(planted):  # none when the weight passed to other feet between the two readings
                self._position[:2] -= moved[planted].mean(axis=0)
        self._position[2] = self._model.foot_radius - depth[low].mean()
        self._feet, self._low = feet, low
        self._lost, self._read_at = None, time.monotonic()

    def _planted(self, moved: np.ndarray, low: np.ndarray, efforts: np.ndarray) -> np.ndarray:
        """The largest group of low feet that moved alike, the most loaded of equal groups."""
        if not len(low):
            return low
        load = self._limb_of_joint @ np.abs(np.nan_to_num(efforts))  # (n_feet,) N m
        alike = np.linalg.norm(moved[low][:, None] - moved[low][None], axis=2) < AGREE_M
        sizes, loads = alike.sum(axis=1), alike @ load[low]
        best = np.lexsort((-loads, -sizes))[0]
        return low[alike[best]]

    def _imu_rotation(self, orientations: np.ndarray | None) -> np.ndarray | None:
        """The body's rotation since the trial began (x y z w), or None without IMU readings."""
        if orientations is None:
            return None
        wxyz = np.asarray(orientations, dtype=float)[self._base_modules]
        if not np.all(np.isfinite(wxyz)) or np.any(np.linalg.norm(wxyz, axis=1) < 0.5):
            return None
        now = np.roll(wxyz, -1, axis=1)  # x y z w
        if self._imu_start is None:
            self._imu_start = now
        turned = np.array([_multiply(q, _conjugate(q0)) for q, q0 in zip(now, self._imu_start)])
        turned *= np.sign(turned @ turned[0])[:, None]  # q and -q are one rotation: align before averaging
        mean = turned.mean(axis=0)
        return mean / np.linalg.norm(mean)

    def pose(self) -> np.ndarray:
        if self._lost is not None:
            raise PoseLost(self._lost)
        age = time.monotonic() - self._read_at
        if age > TIMEOUT_S:
            raise PoseLost(f"the newest joint reading is {age * 1000:.0f} ms old")
        return np.concatenate([self._position, self._orientation])
