"""What a built prototype was measured to be: its design vector, single lengths or offsets
measured one by one (the two legs of a mirrored pair are never cut exactly alike), and its
segments' masses (from the exported parts, or weighed). The simulation builds the prototype from
this record; the networks see its design vector, each parameter the mean of the targets it sets.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

from coadapt_lab.errors import InvalidDesign
from coadapt_lab.project.directory import Project
from coadapt_lab.project.store import DesignRow
from coadapt_lab.robots.description import DesignTarget

MAX_SEGMENT_MASS = 50.0  # kg: a weighed segment beyond this is a typo (grams given as kg)


def beyond_tolerance(project: Project, reference: dict[str, float], measured: dict[str, float]) -> str | None:
    """Why `measured` is not the design `reference` within ingest.as_built_tolerance_m / _rad
    (lengths in m, factors of a length by their scale, angles in rad), or None."""
    space = project.design_space
    for p, targets in zip(space.parameters, space.targets):
        off = _off(
            project, p, targets[0].scale, measured[p.name] - reference[p.name], p.name, measured[p.name]
        )
        if off:
            return off
    return None


def _off(
    project: Project, parameter: Any, scale: float, difference: float, name: str, value: float
) -> str | None:
    """Why `difference` (in the parameter's unit) is beyond the as-built tolerance, or None."""
    ingest = project.config.ingest
    angle = parameter.unit == "rad"
    tolerance = ingest.as_built_tolerance_rad if angle else ingest.as_built_tolerance_m / scale
    if abs(difference) <= tolerance + 1e-12:
        return None
    return (
        f"{name} = {value:g} {parameter.unit} differs by {abs(difference):g} "
        f"(ingest.as_built_tolerance_{'rad' if angle else 'm'}: expected within {tolerance:g} {parameter.unit})"
    )


def check_as_built(
    project: Project, row: DesignRow, measured: dict[str, float], force: bool
) -> dict[str, float]:
    """The measured design vector, validated and within the configured tolerance of the proposal."""
    space = project.design_space
    design = space.from_mapping(measured, base=space.from_mapping(row.params)).as_dict()
    off = None if force else beyond_tolerance(project, row.params, design)
    if off:
        raise InvalidDesign(f"{off} from {row.label}'s proposal; use --force if it really was built so")
    return design


@dataclass(frozen=True)
class AsBuiltRecord:
    params: dict[str, float]  # the design vector the networks see
    settings: dict[str, float]  # "leg1/upper.length" -> m (or rad), measured apart from its pair
    masses: dict[str, dict[str, Any]]  # fabricated link -> {"kg", "source"}


def updated_record(
    project: Project,
    row: DesignRow,
    params: dict[str, str],
    settings: dict[str, str],
    masses: dict[str, str],
    force: bool,
) -> AsBuiltRecord:
    """The design's as-built record with these measurements added (what was recorded before and
    is not measured again stays). A parameter measured as a whole drops its targets' single
    values; each single value lies within the as-built tolerance of the proposal (unless
    `force`) and within its parameter's bounds."""
    space = project.design_space
    given = check_as_built(project, row, params, force)  # the values given, the rest the proposal's
    vector = {**given, **{k: v for k, v in (row.as_built or {}).items() if k not in params}}
    owner = {_key(t): (i, t) for i, targets in enumerate(space.targets) for t in targets}
    singles = {k: v for k, v in row.as_built_settings.items() if space.names[owner[k][0]] not in params}
    singles.update(
        {target: _single(project, row, owner, target, text, force) for target, text in settings.items()}
    )
    for parameter, targets in zip(space.parameters, space.targets):
        if any(_key(t) in singles for t in targets):
            # measured one by one: its other targets keep what they were, the vector takes the mean
            for t in targets:
                singles.setdefault(_key(t), vector[parameter.name] * t.scale)
            vector[parameter.name] = sum(singles[_key(t)] / t.scale for t in targets) / len(targets)
    return AsBuiltRecord(vector, singles, {**row.segment_masses, **_weighed(project, masses)})


def _key(target: DesignTarget) -> str:
    """How a lab names one target: robot.toml's `sets` entry, e.g. "leg1/upper.length"."""
    return f"{target.element}.{target.attribute}"


def _single(
    project: Project, row: DesignRow, owner: dict[str, tuple[int, Any]], target: str, text: str, force: bool
) -> float:
    """One measured target's value in SI units, checked."""
    if target not in owner:
        raise InvalidDesign(
            f"--set {target}: not a length or offset a design parameter sets; expected one of "
            f"{', '.join(sorted(owner))}"
        )
    index, spec = owner[target]
    parameter = project.design_space.parameters[index]
    value = _number(f"--set {target}", text)
    factor = value / spec.scale
    if not parameter.low <= factor <= parameter.high:
        raise InvalidDesign(
            f"--set {target} = {value:g}: expected within {parameter.name}'s bounds "
            f"[{parameter.low * spec.scale:g}, {parameter.high * spec.scale:g}]"
        )
    off = _off(project, parameter, spec.scale, factor - row.params[parameter.name], target, value)
    if off and not force:
        raise InvalidDesign(f"{off} from {row.label}'s proposal; use --force if it really was built so")
    return value


def _weighed(project: Project, masses: dict[str, str]) -> dict[str, dict[str, Any]]:
    fabricated = [spec.name for spec in project.description.links if spec.fabricated]
    weighed = {}
    for link, text in masses.items():
        if link not in fabricated:
            raise InvalidDesign(
                f"--mass {link}: not a fabricated segment of {project.description.name}; expected one of "
                f"{', '.join(fabricated) or '(none)'}"
            )
        kg = _number(f"--mass {link}", text)
        if not 0 < kg <= MAX_SEGMENT_MASS:
            raise InvalidDesign(f"--mass {link} = {kg:g}: expected kg in (0, {MAX_SEGMENT_MASS:g}]")
        weighed[link] = {"kg": kg, "source": "weighed"}
    return weighed


def _number(what: str, text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise InvalidDesign(f"{what} = {text!r}: expected a number") from None
    if not math.isfinite(value):
        raise InvalidDesign(f"{what} = {text!r}: expected a finite number")
    return value


def record_exported_masses(project: Project, row: DesignRow, masses: dict[str, float], mode: str) -> None:
    """The segments' masses of the parts just exported for this design (the model builds the
    prototype with them), except those weighed since, which stay."""
    record = dict(row.segment_masses)
    for link, kg in masses.items():
        if record.get(link, {}).get("source") != "weighed":
            record[link] = {"kg": round(kg, 5), "source": f"export-parts, {mode} mode"}
    if record != row.segment_masses:
        with project.store.atomic():
            project.store.set_segment_masses(row.id, record)
            project.store.log_event(
                "export-parts",
                f"{row.label} segment masses from its {mode} parts",
                {"segment_masses": record},
            )
