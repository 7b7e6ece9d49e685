"""Per-joint sign and zero of a robot's modules (docs/hebi-daisy.md): a module mounted unlike
the robot description (turned over, or with its zero elsewhere) is corrected here, not in the
description, which the simulation shares. COADAPT_JOINT_CALIBRATION=FILE.toml:

    ["leg2/shoulder"]
    sign = -1      # the module turns the other way round
    zero = 0.05    # rad: what the module reads where the description's joint is at 0

module position = sign * joint position + zero, and back; velocities and efforts take the sign.
"""

from __future__ import annotations

import math
import os
import tomllib
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from coadapt_lab.errors import AdapterError

ENV_VAR = "COADAPT_JOINT_CALIBRATION"


@dataclass(frozen=True)
class JointCalibration:
    sign: np.ndarray  # (n,) +1 or -1
    zero: np.ndarray  # (n,) rad
    source: str = "none"  # the file it came from

    @classmethod
    def from_environment(cls, joint_names: list[str]) -> JointCalibration:
        path = os.environ.get(ENV_VAR)
        return cls.load(Path(path), joint_names) if path else cls.identity(len(joint_names))

    @classmethod
    def identity(cls, n: int) -> JointCalibration:
        return cls(np.ones(n), np.zeros(n))

    @classmethod
    def load(cls, path: Path, joint_names: list[str]) -> JointCalibration:
        """The file's corrections; every error is one line naming the file and the key."""
        try:
            raw = tomllib.loads(path.read_text(encoding="utf-8"))
        except OSError as exc:
            raise AdapterError(f"{ENV_VAR}={path}: cannot read ({exc.strerror})") from None
        except (UnicodeDecodeError, tomllib.TOMLDecodeError) as exc:
            raise AdapterError(f"{path}: invalid TOML: {exc}") from None
        sign, zero = np.ones(len(joint_names)), np.zeros(len(joint_names))
        for joint, table in raw.items():
            if joint not in joint_names or not isinstance(table, dict):
                raise AdapterError(
                    f"{path}: [{joint!r}]: expected a table named for a joint ({joint_names[0]} ... {joint_names[-1]})"
                )
            unknown = set(table) - {"sign", "zero"}
            if unknown:
                raise AdapterError(f"{path}: {joint}.{sorted(unknown)[0]}: expected only sign and zero")
            index = joint_names.index(joint)
            value = table.get("sign", 1)
            if value not in (1, -1) or isinstance(value, bool):
                raise AdapterError(f"{path}: {joint}.sign = {value!r}: expected 1 or -1")
            offset = table.get("zero", 0.0)
            if isinstance(offset, bool) or not isinstance(offset, (int, float)) or not math.isfinite(offset):
                raise AdapterError(f"{path}: {joint}.zero = {offset!r}: expected a finite angle in rad")
            sign[index], zero[index] = value, float(offset)
        return cls(sign, zero, str(path))

    def to_modules(self, positions: np.ndarray) -> np.ndarray:
        return self.sign * positions + self.zero

    def from_modules(
        self, positions: np.ndarray, velocities: np.ndarray, efforts: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        return self.sign * (positions - self.zero), self.sign * velocities, self.sign * efforts
