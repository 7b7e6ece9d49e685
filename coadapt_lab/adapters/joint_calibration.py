"""Per-joint sign and zero of a robot's modules (docs/hebi-daisy.md): how each module turns
against the robot description's joint, corrected here, not in the description, which the
simulation shares. A robot ships its stock mounting as a default file (the hebi-daisy adapter:
hardware/daisy/hebi-kit-calibration.toml, HEBI's kit); COADAPT_JOINT_CALIBRATION=FILE.toml
changes the joints it lists, for modules mounted otherwise, and keeps the default's for the rest:

    ["leg2/shoulder"]
    sign = -1      # the module turns the other way round
    zero = 0.05    # rad: what the module reads where the description's joint is at 0

module position = sign * joint position + zero, and back; velocities and efforts take the sign.
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from coadapt_lab.errors import AdapterError
from coadapt_lab.resources import parse_toml

ENV_VAR = "COADAPT_JOINT_CALIBRATION"


@dataclass(frozen=True)
class JointCalibration:
    sign: np.ndarray  # (n,) +1 or -1
    zero: np.ndarray  # (n,) rad
    source: str = "none"  # the file it came from

    @classmethod
    def from_environment(cls, joint_names: list[str], default: Path | None = None) -> JointCalibration:
        """The robot's `default` file (its stock mounting), with COADAPT_JOINT_CALIBRATION's
        entries over it."""
        base = cls.load(default, joint_names) if default else cls.identity(len(joint_names))
        path = os.environ.get(ENV_VAR)
        if not path:
            return base
        lab = cls.load(Path(path), joint_names, base)
        return cls(lab.sign, lab.zero, f"{path} over {base.source}" if default else str(path))

    @classmethod
    def identity(cls, n: int) -> JointCalibration:
        return cls(np.ones(n), np.zeros(n))

    @classmethod
    def load(
        cls, path: Path, joint_names: list[str], base: JointCalibration | None = None
    ) -> JointCalibration:
        """The file's corrections over `base` (identity: every joint sign 1, zero 0); every error
        is one line naming the file and the key."""
        try:
            raw = parse_toml(path.read_text(encoding="utf-8"), path)
        except OSError as exc:
            raise AdapterError(f"{ENV_VAR}={path}: cannot read ({exc.strerror})") from None
        except UnicodeDecodeError as exc:
            raise AdapterError(f"{path}: invalid TOML: {exc}") from None
        base = base or cls.identity(len(joint_names))
        sign, zero = base.sign.copy(), base.zero.copy()
        for joint, table in raw.items():
            if joint not in joint_names or not isinstance(table, dict):
                raise AdapterError(
                    f"{path}: [{joint!r}]: expected a table named for a joint ({joint_names[0]} ... {joint_names[-1]})"
                )
            unknown = set(table) - {"sign", "zero"}
            if unknown:
                raise AdapterError(f"{path}: {joint}.{sorted(unknown)[0]}: expected only sign and zero")
            index = joint_names.index(joint)
            value = table.get("sign", int(sign[index]))
            if value not in (1, -1) or isinstance(value, bool):
                raise AdapterError(f"{path}: {joint}.sign = {value!r}: expected 1 or -1")
            offset = table.get("zero", float(zero[index]))
            if (
                isinstance(offset, bool)
                or not isinstance(offset, (int, float))
                or not math.isfinite(offset)
                or abs(offset) > math.pi
            ):
                raise AdapterError(f"{path}: {joint}.zero = {offset!r}: expected an angle within +-pi rad")
            sign[index], zero[index] = value, float(offset)
        return cls(sign, zero, str(path))

    def to_modules(self, positions: np.ndarray) -> np.ndarray:
        return self.sign * positions + self.zero

    def efforts_to_modules(self, efforts: np.ndarray) -> np.ndarray:
        return self.sign * efforts

    def from_modules(
        self, positions: np.ndarray, velocities: np.ndarray, efforts: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        return self.sign * (positions - self.zero), self.sign * velocities, self.sign * efforts
