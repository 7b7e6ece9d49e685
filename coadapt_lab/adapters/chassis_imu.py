"""The chassis's rotation from its base modules' IMUs (docs/hebi-daisy.md). Each base module's
housing is fixed to the chassis, so its IMU turns with the body: the body's rotation since a
reference (a trial's start, where the robot stands level) is the mean of the base modules'
rotations since then. Read by leg odometry for its orientation and by the hebi-daisy adapter for
its tilt stop, whatever the pose source."""

from __future__ import annotations

import numpy as np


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


def reports_orientation(orientations: np.ndarray | None, modules: list[int]) -> bool:
    """Whether these modules' feedback carries IMU orientations (w x y z; NaN without an IMU,
    as on HEBI's imitation group)."""
    if orientations is None:
        return False
    wxyz = np.asarray(orientations, dtype=float)[modules]
    return bool(np.all(np.isfinite(wxyz)) and np.all(np.linalg.norm(wxyz, axis=1) > 0.5))


class ChassisImu:
    def __init__(self, base_modules: list[int]):
        self.base_modules = base_modules  # indices into the modules' feedback
        self._start: np.ndarray | None = None  # (n_base, 4) x y z w at the reference

    def begin(self) -> None:
        """The next reading is the reference (the body level)."""
        self._start = None

    def rotation(self, orientations: np.ndarray | None) -> np.ndarray | None:
        """The body's rotation since the reference (x y z w), or None without IMU readings."""
        if not reports_orientation(orientations, self.base_modules):
            return None
        now = np.roll(np.asarray(orientations, dtype=float)[self.base_modules], -1, axis=1)  # x y z w
        if self._start is None:
            self._start = now
        turned = np.array([_multiply(q, _conjugate(q0)) for q, q0 in zip(now, self._start)])
        turned *= np.sign(turned @ turned[0])[:, None]  # q and -q are one rotation: align before averaging
        mean = turned.mean(axis=0)
        return mean / np.linalg.norm(mean)
