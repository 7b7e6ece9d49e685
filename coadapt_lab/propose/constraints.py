"""What a proposal must respect besides the design space's bounds: parameters the lab holds
fixed this round (`--fix`), what the workshop can build (a length resolution, allowed stock
values) and the designs found infeasible (a keep-out distance around each)."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np

from coadapt_lab.errors import ConfigError, InvalidDesign
from coadapt_lab.robots.designs import DesignSpace

INFEASIBLE_PENALTY = 1e6  # per unit of keep-out distance intruded: far below any real objective


@dataclass(frozen=True)
class Constraints:
    space: DesignSpace
    fixed: Mapping[str, float]  # name -> SI value held during the search
    length_resolution: float  # m; 0 = continuous
    allowed_values: Mapping[str, Sequence[float]]  # name -> the only buildable values
    infeasible: np.ndarray  # (k, d) designs (SI) marked infeasible
    keep_out: float  # distance in the [-1, 1]-scaled design space

    def __post_init__(self) -> None:
        space = self.space
        for name, values in self.allowed_values.items():
            if name not in space.names:
                raise ConfigError(f"coadapt.toml: allowed_values.{name}: unknown design parameter")
            p = space.parameters[space.names.index(name)]
            if min(values) < p.low or max(values) > p.high:
                raise ConfigError(
                    f"coadapt.toml: allowed_values.{name}: values must lie within "
                    f"[{p.low:g}, {p.high:g}] {p.unit}"
                )
        for name, value in self.fixed.items():
            space.from_mapping({name: value}, base=space.original())  # names and bounds checked

    # the box the optimiser searches ------------------------------------------------------
    @property
    def free(self) -> np.ndarray:
        """(d,) bool: the parameters the optimiser moves."""
        return np.array([n not in self.fixed for n in self.space.names])

    def bounds(self) -> tuple[np.ndarray, np.ndarray]:
        free = self.free
        if not free.any():
            raise InvalidDesign("--fix holds every design parameter: nothing is left to optimise")
        return self.space.low[free], self.space.high[free]

    def expand(self, free_values: np.ndarray) -> np.ndarray:
        """(m, n_free) -> (m, d) full designs with the fixed parameters filled in."""
        full = np.empty((len(free_values), self.space.dim))
        full[:, self.free] = free_values
        for name, value in self.fixed.items():
            full[:, self.space.names.index(name)] = value
        return full

    # fabrication -------------------------------------------------------------------------
    def snap(self, designs: np.ndarray) -> np.ndarray:
        """(m, d) -> (m, d): allowed values where listed, else lengths rounded to the resolution
        (staying inside the bounds); fixed parameters are left as the lab gave them."""
        snapped = np.array(designs, dtype=float, copy=True)
        for i, p in enumerate(self.space.parameters):
            if p.name in self.fixed:
                continue
            if p.name in self.allowed_values:
                choices = np.asarray(self.allowed_values[p.name])
                snapped[:, i] = choices[np.abs(snapped[:, i, None] - choices).argmin(axis=1)]
            elif p.unit == "m" and self.length_resolution > 0:
                r = self.length_resolution
                steps = np.round(snapped[:, i] / r)
                steps = np.clip(steps, np.ceil(p.low / r - 1e-9), np.floor(p.high / r + 1e-9))
                snapped[:, i] = steps * r
        return snapped

    @property
    def snaps(self) -> bool:
        return bool(self.allowed_values) or self.length_resolution > 0

    # infeasible designs ------------------------------------------------------------------
    def intrusion(self, designs: np.ndarray) -> np.ndarray:
        """(m,) how far (scaled units) each design lies inside a keep-out ball; 0 when clear."""
        if not len(self.infeasible) or self.keep_out <= 0:
            return np.zeros(len(designs))
        a = self.space.to_unit(np.asarray(designs))
        b = self.space.to_unit(self.infeasible)
        distance = np.linalg.norm(a[:, None, :] - b[None, :, :], axis=2).min(axis=1)
        return np.maximum(self.keep_out - distance, 0.0)

    def penalise(self, designs: np.ndarray, values: np.ndarray) -> np.ndarray:
        """Values pushed far down inside a keep-out ball, more so the deeper, so a swarm that
        starts inside one still has a slope to climb out along."""
        intrusion = self.intrusion(designs)
        return np.where(intrusion > 0, values - INFEASIBLE_PENALTY * (1 + intrusion), values)
