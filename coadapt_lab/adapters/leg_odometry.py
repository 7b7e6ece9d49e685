"""The body pose without motion capture (docs/hebi-daisy.md): stance-leg odometry with the base
modules' IMUs, the pose source `leg-odometry`.

- Orientation: the chassis's rotation since the trial began, from the base modules' IMUs
  (chassis_imu.py). The robot must stand level at each trial's start (the reference), and yaw
  drifts with the IMUs' gyros.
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

from coadapt_lab.adapters.chassis_imu import ChassisImu
from coadapt_lab.adapters.pose_sources import PoseLost, PoseSource
from coadapt_lab.errors import AdapterError
from coadapt_lab.robots.model import RobotModel
from coadapt_lab.robots.rotations import quat_to_matrix

STANCE_BAND_M = 0.015  # feet this close to the lowest one may be planted
AGREE_M = 0.002  # planted feet move alike, to this, between two readings
TIMEOUT_S = 0.25  # no reading for this long: the pose is lost


class LegOdometryPoseSource(PoseSource):
    name = "leg-odometry"

    def __init__(self, argument: str = ""):
        if argument not in ("", "level"):
            raise AdapterError(
                f"COADAPT_POSE_SOURCE=leg-odometry:{argument}: expected leg-odometry or leg-odometry:level"
            )
        self.level = argument == "level"
        self.measures_orientation = not self.level
        self._model: RobotModel | None = None
        self._imu = ChassisImu([])
        self._feet: np.ndarray | None = None  # (n_feet, 3) relative to the body, world axes
        self._low = np.zeros(0, dtype=bool)
        self._position = np.zeros(3)
        self._orientation = np.array([0.0, 0.0, 0.0, 1.0])
        self._lost: str | None = "no feedback read yet"
        self._read_at = 0.0

    def begin_trial(self, model: RobotModel) -> None:
        """The trial's start is the origin, level, heading +x."""
        self._model = model
        self._imu = ChassisImu(model.base_joints)
        self._limb_of_joint = np.zeros((len(model.limbs), model.n_joints))  # 1 where a joint is the limb's
        for limb in range(len(model.limbs)):
            self._limb_of_joint[limb, model.limb_joints(limb)] = 1.0
        self._imu.begin()
        self._feet = None
        self._position = np.zeros(3)
        self._orientation = np.array([0.0, 0.0, 0.0, 1.0])
        self._lost = "no feedback read yet"

    def feed(self, positions: np.ndarray, efforts: np.ndarray, orientations: np.ndarray | None) -> None:
        if self._model is None:
            return
        if not self.level:
            orientation = self._imu.rotation(orientations)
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

    def pose(self) -> np.ndarray:
        if self._lost is not None:
            raise PoseLost(self._lost)
        age = time.monotonic() - self._read_at
        if age > TIMEOUT_S:
            raise PoseLost(f"the newest joint reading is {age * 1000:.0f} ms old")
        return np.concatenate([self._position, self._orientation])
