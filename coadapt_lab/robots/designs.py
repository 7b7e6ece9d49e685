"""The design space ξ: names, units, bounds, the original design, validation, scaling, mirroring.

Pure core: numpy only. A `Design` is an immutable, validated point of a `DesignSpace`.
"""

from __future__ import annotations

import json
import math
from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from coadapt_lab.errors import InvalidDesign
from coadapt_lab.robots.description import DesignTarget, robot_description


@dataclass(frozen=True)
class Parameter:
    """One design parameter."""

    name: str
    unit: str  # "m", "rad" or "×" (a factor of a nominal length)
    low: float
    high: float
    original: float
    description: str = ""

    @property
    def display_scale(self) -> tuple[float, str]:
        """(factor, unit) that shows a value as a lab reads it: mm, degrees, or as it is."""
        if self.unit == "m":
            return 1000.0, "mm"
        if self.unit == "rad":
            return 180 / math.pi, "deg"
        return 1.0, self.unit

    def display(self, value: float) -> str:
        """Human units: millimetres for lengths, degrees for angles."""
        if self.unit == "m":
            return f"{value * 1000:.1f} mm"
        if self.unit == "rad":
            return f"{math.degrees(value):+.2f}°"
        return f"{value:g} {self.unit}"


@dataclass(frozen=True)
class Build:
    """What a built prototype was measured to be beyond its design vector (`design as-built`,
    `export-parts`): single targets measured one by one (the two legs of a mirrored pair may
    differ), and the masses of its fabricated segments."""

    settings: tuple[tuple[str, str, float], ...] = ()  # (link or joint, "length"/"offset", m or rad)
    segment_masses: tuple[tuple[str, float], ...] = ()  # (fabricated link, kg)


@dataclass(frozen=True)
class Design:
    """A validated design vector; `values` is in SI units in the space's parameter order;
    `build` what its prototype was measured to be beyond them."""

    space: DesignSpace
    values: tuple[float, ...]
    build: Build = Build()

    @property
    def vector(self) -> np.ndarray:
        """(d,) float64"""
        return np.asarray(self.values, dtype=np.float64)

    def as_dict(self) -> dict[str, float]:
        return {p.name: v for p, v in zip(self.space.parameters, self.values)}

    def to_json(self) -> str:
        return json.dumps(self.as_dict())

    def settings(self) -> dict[tuple[str, str], float]:
        """(link or joint, "length" or "offset") -> value in m or rad: what the design sets on the
        robot (a factor times its scale)."""
        settings = {
            (target.element, target.attribute): value * target.scale
            for targets, value in zip(self.space.targets, self.values)
            for target in targets
        }
        settings.update({(element, attribute): value for element, attribute, value in self.build.settings})
        return settings

    def with_build(self, build: Build) -> Design:
        return Design(self.space, self.values, build)

    def display(self) -> list[tuple[str, str]]:
        return [(p.name, p.display(v)) for p, v in zip(self.space.parameters, self.values)]


class DesignSpace:
    """The bounded box of designs for one robot; each parameter sets link lengths or joint
    offsets (a parameter that sets both legs of a pair mirrors them)."""

    def __init__(self, parameters: Iterable[Parameter], targets: Iterable[tuple[DesignTarget, ...]]):
        self.parameters: tuple[Parameter, ...] = tuple(parameters)
        self.targets: tuple[tuple[DesignTarget, ...], ...] = tuple(targets)
        self.names: tuple[str, ...] = tuple(p.name for p in self.parameters)
        self.low = np.array([p.low for p in self.parameters])
        self.high = np.array([p.high for p in self.parameters])

    @classmethod
    def for_robot(cls, robot: str) -> DesignSpace:
        specs = robot_description(robot).parameters
        parameters = [Parameter(s.name, s.unit, s.low, s.high, s.original, s.description) for s in specs]
        return cls(parameters, [s.sets for s in specs])

    @property
    def dim(self) -> int:
        return len(self.parameters)

    def original(self) -> Design:
        return self.validate([p.original for p in self.parameters])

    def validate(self, values: Any) -> Design:
        """Check length, finiteness and bounds; the error names the parameter, value and bounds."""
        try:
            vector = np.asarray(values, dtype=np.float64)
        except (TypeError, ValueError):
            raise InvalidDesign(f"design must be {self.dim} numbers, got {values!r}") from None
        if vector.shape != (self.dim,):
            raise InvalidDesign(
                f"design must have {self.dim} values ({', '.join(self.names)}), got shape {vector.shape}"
            )
        for p, v in zip(self.parameters, vector):
            if not math.isfinite(v):
                raise InvalidDesign(f"design parameter {p.name} = {v}: expected a finite number")
            if not p.low <= v <= p.high:
                raise InvalidDesign(
                    f"design parameter {p.name} = {v:g} {p.unit}: expected within "
                    f"[{p.low:g}, {p.high:g}] {p.unit}"
                )
        return Design(self, tuple(float(v) for v in vector))

    def from_mapping(self, params: Mapping[str, Any], base: Design | None = None) -> Design:
        """A design from name=value pairs; names missing from `params` come from `base`."""
        unknown = sorted(set(params) - set(self.names))
        if unknown:
            raise InvalidDesign(
                f"unknown design parameter {unknown[0]!r}: expected one of {', '.join(self.names)}"
            )
        if base is None:
            missing = [n for n in self.names if n not in params]
            if missing:
                raise InvalidDesign(f"design parameter {missing[0]} is missing")
        values = []
        for i, name in enumerate(self.names):
            if name in params:
                try:
                    values.append(float(params[name]))
                except (TypeError, ValueError):
                    raise InvalidDesign(
                        f"design parameter {name} = {params[name]!r}: expected a number"
                    ) from None
            else:
                assert base is not None
                values.append(base.values[i])
        return self.validate(values)

    def from_json(self, text: str) -> Design:
        try:
            params = json.loads(text)
        except json.JSONDecodeError as exc:
            raise InvalidDesign(f"design JSON is malformed: {exc}") from None
        if not isinstance(params, dict):
            raise InvalidDesign("design JSON must be an object of parameter names to values")
        return self.from_mapping(params)

    def sample(self, rng: np.random.Generator, n: int) -> np.ndarray:
        """(n, d) designs drawn uniformly within the bounds."""
        return rng.uniform(self.low, self.high, size=(n, self.dim))

    def to_unit(self, vectors: np.ndarray) -> np.ndarray:
        """Scale designs (..., d) from their bounds to [-1, 1]: the networks' design input."""
        return 2.0 * (vectors - self.low) / (self.high - self.low) - 1.0

    def from_unit(self, scaled: np.ndarray) -> np.ndarray:
        """Inverse of `to_unit`."""
        return self.low + (np.asarray(scaled) + 1.0) * 0.5 * (self.high - self.low)

    def clip(self, vectors: np.ndarray) -> np.ndarray:
        return np.clip(vectors, self.low, self.high)
