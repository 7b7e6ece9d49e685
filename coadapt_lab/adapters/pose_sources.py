"""Where a real robot's body pose comes from (docs/hebi-daisy.md): plug-ins of the entry-point
group `coadapt_lab.pose_sources`, chosen with COADAPT_POSE_SOURCE=NAME[:ARGUMENT].

- `udp-json:HOST:PORT`: a motion-capture bridge (a lab script reading OptiTrack NatNet, Vicon or
  VRPN) sends one UDP datagram per frame, a JSON object
  `{"position": [x, y, z], "orientation": [qx, qy, qz, qw]}` in metres, z up, any fixed x-y,
  with an optional `"seq"` (a frame number that grows) or `"time"` (s, any origin): a datagram
  older than the newest one taken, arriving late, is dropped. Whatever else arrives (not JSON,
  not a pose, too large, too deep) is counted in `rejected` and never stops the receiver.
- `leg-odometry`: no motion capture: the pose from the stance legs' kinematics and the base
  modules' IMUs (adapters/leg_odometry.py); it drifts with every slip. `leg-odometry:level` takes
  the body as level (no IMU: HEBI's imitation group, whose default source it is).

A source whose newest pose is older than its timeout is lost: the adapter stops the trial.
"""

from __future__ import annotations

import json
import math
import os
import socket
import threading
import time
from importlib.metadata import entry_points
from typing import Any

import numpy as np

from coadapt_lab.adapters.registry import import_target
from coadapt_lab.errors import AdapterError

GROUP = "coadapt_lab.pose_sources"
ENV_VAR = "COADAPT_POSE_SOURCE"


class PoseLost(Exception):
    """The source has no pose newer than its timeout."""


class PoseSource:
    """What a plug-in provides: `pose()`, and `start`/`close` where it holds a resource (a socket).
    A source that measures from the modules' own feedback (leg odometry) also hears, from the
    adapter, `begin_trial` (the robot model, at the start of each trial) and `feed` (every
    feedback reading, at 200 Hz); the others ignore them."""

    name = ""
    measures_orientation = True  # its poses carry the body's tilt (the tilt stop reads it)

    def start(self) -> None:
        pass

    def begin_trial(self, model: Any) -> None:
        pass

    def feed(self, positions: np.ndarray, efforts: np.ndarray, orientations: np.ndarray | None) -> None:
        """positions: (n,) rad and efforts (n,) N m in the model's joint order; orientations:
        (n, 4) w x y z per module as HEBI reports them (NaN where a module has no IMU), or None."""

    def pose(self) -> np.ndarray:
        """(7,) x y z qx qy qz qw, the newest; raises PoseLost."""
        raise NotImplementedError

    def close(self) -> None:
        pass


class UdpJsonPoseSource(PoseSource):
    """Poses as JSON datagrams on a UDP port, read on a background thread."""

    name = "udp-json"

    def __init__(self, argument: str = "127.0.0.1:9870", timeout_s: float = 0.25):
        host, _, port = argument.rpartition(":")
        try:
            self.address = (host or "127.0.0.1", int(port))
        except ValueError:
            raise AdapterError(f"{ENV_VAR}=udp-json:{argument}: expected udp-json:HOST:PORT") from None
        self.timeout_s = timeout_s
        self._latest: tuple[float, np.ndarray] | None = None
        self._lock = threading.Lock()
        self._socket: socket.socket | None = None
        self._thread: threading.Thread | None = None
        self.rejected = 0  # datagrams that were not a pose
        self.late = 0  # datagrams older than the newest pose taken
        self._order: float | None = None  # the newest pose's seq or time

    def start(self) -> None:
        self._socket = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        try:
            self._socket.bind(self.address)
        except OSError as exc:
            raise AdapterError(
                f"pose source udp-json cannot listen on {self.address[0]}:{self.address[1]}: {exc.strerror}"
            ) from None
        self._socket.settimeout(0.05)
        self._thread = threading.Thread(target=self._receive, name="pose-source", daemon=True)
        self._thread.start()

    def _receive(self) -> None:
        while self._socket is not None:
            try:
                data = self._socket.recv(65536)
            except TimeoutError:
                continue
            except OSError:
                return
            parsed = _parse_pose(data)
            if parsed is None:
                self.rejected += 1
                continue
            pose, order = parsed
            if order is not None and self._order is not None and order <= self._order:
                self.late += 1
                continue
            self._order = order if order is not None else self._order
            with self._lock:
                self._latest = (time.monotonic(), pose)

    def pose(self) -> np.ndarray:
        with self._lock:
            latest = self._latest
        if latest is None:
            raise PoseLost(f"no pose received on udp {self.address[0]}:{self.address[1]}")
        age = time.monotonic() - latest[0]
        if age > self.timeout_s:
            raise PoseLost(
                f"the newest pose is {age * 1000:.0f} ms old (timeout {self.timeout_s * 1000:.0f} ms)"
            )
        return latest[1].copy()

    def close(self) -> None:
        sock, self._socket = self._socket, None
        if sock is not None:
            sock.close()
        if self._thread is not None:
            self._thread.join(timeout=1.0)


MAX_DATAGRAM_BYTES = 4096  # a pose is about 150 bytes


def _number(value: Any) -> float:
    """A JSON number as a float; booleans, strings and numbers beyond float are not coordinates."""
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise TypeError("not a number")
    return float(value)


def _parse_pose(data: bytes) -> tuple[np.ndarray, float | None] | None:
    """A datagram's pose and its order (seq or time, where given), or None when it is not one:
    any failure at all is a rejected datagram, never the receiver's end."""
    if len(data) > MAX_DATAGRAM_BYTES:
        return None
    try:
        message = json.loads(data)
        pose = np.array([_number(v) for v in [*message["position"], *message["orientation"]]])
        order = message.get("seq", message.get("time"))
        order = None if order is None else _number(order)
    except Exception:  # not JSON, too deep, not a pose, a number beyond float: a bad datagram
        return None
    if (
        pose.shape != (7,)
        or not np.all(np.isfinite(pose))
        or (order is not None and not math.isfinite(order))
        or not math.isclose(np.linalg.norm(pose[3:]), 1.0, abs_tol=1e-3)
    ):
        return None
    return pose, order


# also found in a checkout that is not installed (the entry points name the same classes)
BUILT_IN = {
    "udp-json": "coadapt_lab.adapters.pose_sources:UdpJsonPoseSource",
    "leg-odometry": "coadapt_lab.adapters.leg_odometry:LegOdometryPoseSource",
}


def open_pose_source(spec: str | None = None) -> Any:
    """The source COADAPT_POSE_SOURCE (or `spec`) names, NAME[:ARGUMENT]; AdapterError if unknown."""
    spec = spec if spec is not None else os.environ.get(ENV_VAR, "")
    if not spec:
        raise AdapterError(
            f"no pose source: set {ENV_VAR} (udp-json:HOST:PORT for motion capture, leg-odometry without it; docs/hebi-daisy.md)"
        )
    name, _, argument = spec.partition(":")
    found = dict(BUILT_IN)
    found.update({ep.name: ep.value for ep in entry_points(group=GROUP)})
    if name not in found:
        raise AdapterError(
            f"{ENV_VAR}={spec}: unknown pose source {name!r}: expected one of {', '.join(sorted(found))}"
        )
    try:
        cls = import_target(found[name])
    except (ImportError, AttributeError) as exc:
        raise AdapterError(f"pose source {name!r} ({found[name]}) cannot be loaded: {exc}") from None
    return cls(argument) if argument else cls()
