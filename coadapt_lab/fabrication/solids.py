"""The solids of one leg segment, built in millimetres along +x with joint axes along y from
manifold3d booleans, so each mesh is a closed, outward-oriented 2-manifold: a one-piece segment
(solid mode) or two printed ends around a cut tube (tube mode)."""

from __future__ import annotations

from dataclasses import replace
from typing import Any

import numpy as np
import trimesh
from manifold3d import Manifold, Mesh, OpType

from coadapt_lab.fabrication.template import Interface, SegmentGeometry, SegmentTemplate, bolt_positions

SECTIONS = 64  # facets around a circle: hole volumes within 0.2 % of the true cylinder


# A segment is built as a tree of solids in manifold3d (trimesh's own boolean engine) and made a
# mesh once at the end, not converted to a trimesh and back at every step (bench/export_parts.py,
# same run: tube mode 1.71 -> 1.45 s on the stock design, 1.89 -> 1.57 s on a random one; solid
# mode unchanged at 1.2-1.4 s).
def as_solid(mesh: trimesh.Trimesh) -> Manifold:
    """A closed mesh as a manifold3d solid (for booleans and volumes)."""
    return Manifold(
        Mesh(
            vert_properties=np.asarray(mesh.vertices, dtype=np.float32),
            tri_verts=np.asarray(mesh.faces, dtype=np.uint32),
        )
    )


def _mesh(solid: Manifold) -> trimesh.Trimesh:
    out = solid.to_mesh()
    return trimesh.Trimesh(vertices=out.vert_properties[:, :3], faces=out.tri_verts, process=False)


def _cylinder(radius: float, start: Any, end: Any) -> Manifold:
    return as_solid(
        trimesh.creation.cylinder(
            radius=radius, segment=np.array([start, end], dtype=float), sections=SECTIONS
        )
    )


def _box(low: Any, high: Any) -> Manifold:
    low, high = np.asarray(low, float), np.asarray(high, float)
    return as_solid(trimesh.creation.box(extents=high - low).apply_translation((low + high) / 2))


def _sphere(radius: float, centre: Any) -> Manifold:
    return as_solid(trimesh.creation.icosphere(subdivisions=4, radius=radius).apply_translation(centre))


def _union(solids: list[Manifold]) -> Manifold:
    return Manifold.batch_boolean(solids, OpType.Add)


def _minus(solid: Manifold, cutters: list[Manifold]) -> Manifold:
    """`solid` less every cutter (united first: a hole and its counterbore overlap)."""
    return solid - _union(cutters) if cutters else solid


def _bracket(
    t: SegmentTemplate, interface: Interface, g: SegmentGeometry, distal: bool
) -> tuple[Manifold, list[Manifold], float]:
    """An interface plate flat on an actuator face, its tongue and the web down to the leg's
    plane; returns it, its drills (holes and counterbores) and the x where the web ends towards
    the beam. The proximal plate sits on the +y face (the driving actuator's output), the distal
    one on the -y face (the next actuator's housing)."""
    radius, half = g.distal_actuator if distal else g.proximal_actuator
    axis_x = g.length if distal else 0.0
    toward = -1.0 if distal else 1.0  # from the joint axis towards the beam
    side = -1.0 if distal else 1.0  # which actuator face
    face, outer = side * half, side * (half + interface.thickness)
    reach = radius + t.bracket_clearance + t.web_thickness  # the web's far side from the axis
    w = g.tube_outer
    y_low, y_high = sorted((face, outer))
    plate = _cylinder(interface.plate_diameter / 2, [axis_x, y_low, 0], [axis_x, y_high, 0])
    tongue = _box(
        [min(axis_x, axis_x + toward * reach), y_low, -w], [max(axis_x, axis_x + toward * reach), y_high, w]
    )
    web_x = sorted((axis_x + toward * (reach - t.web_thickness), axis_x + toward * reach))
    web_y = sorted((0.0, outer))
    web = _box([web_x[0], web_y[0], -w], [web_x[1], web_y[1], w])
    drills = []
    for x, z in bolt_positions(interface, axis_x):
        drills.append(_cylinder(interface.bolt_hole_diameter / 2, [x, y_low - 1, z], [x, y_high + 1, z]))
        bore_start = outer - side * interface.counterbore_depth
        drills.append(_cylinder(interface.counterbore_diameter / 2, [x, bore_start, z], [x, outer + side, z]))
    return _union([plate, tongue, web]), drills, axis_x + toward * reach


def _foot(g: SegmentGeometry, at_x: float) -> Manifold:
    """The foot at the segment's end, beside the leg's plane where the description puts it (the
    kit's R8 link ends in an inline output, 20 mm beyond the elbow's face), on an arm as thick as
    the beam."""
    assert g.foot_radius is not None
    foot = _sphere(g.foot_radius, [at_x, g.foot_offset, 0])
    if not g.foot_offset:
        return foot
    arm = _cylinder(g.tube_outer, [at_x, 0, 0], [at_x, g.foot_offset, 0])
    return _union([foot, arm, _sphere(g.tube_outer, [at_x, 0, 0])])


def solid_segment(t: SegmentTemplate, g: SegmentGeometry) -> trimesh.Trimesh:
    """One printed segment: an output bracket, a hollow beam on the leg's plane, and a housing
    bracket or the foot."""
    near, near_drills, start = _bracket(t, t.output, g, distal=False)
    bodies, drills = [near], list(near_drills)
    if g.foot_radius:
        end = g.length
        bodies.append(_foot(g, g.length))
    else:
        far, far_drills, end = _bracket(t, t.housing, g, distal=True)
        bodies.append(far)
        drills += far_drills
    beam = _minus(
        _cylinder(g.tube_outer, [start, 0, 0], [end, 0, 0]),
        [_cylinder(g.tube_outer - t.solid_wall, [start - 1, 0, 0], [end + 1, 0, 0])],
    )
    return _mesh(_minus(_union([*bodies, beam]), drills))


def socket_bottoms(t: SegmentTemplate, g: SegmentGeometry) -> tuple[float, float]:
    """x of where the tube's ends stop in the proximal and distal sockets (tube mode)."""
    near = g.proximal_actuator[0] + t.bracket_clearance + t.web_thickness
    if g.foot_radius:
        return near, g.length - 0.5 * g.foot_radius
    assert g.distal_actuator is not None
    return near, g.length - (g.distal_actuator[0] + t.bracket_clearance + t.web_thickness)


def _socket(
    t: SegmentTemplate, g: SegmentGeometry, bottom: float, toward: float
) -> tuple[Manifold, list[Manifold]]:
    """A collar from a socket bottom at x = bottom along `toward`, with its bore and retention."""
    mouth = bottom + toward * t.socket_depth
    collar = _cylinder(g.tube_outer + t.collar_wall, [bottom, 0, 0], [mouth, 0, 0])
    fit = t.glue_gap if t.retention == "glue" else t.tube_clearance
    cutters = [_cylinder(g.tube_outer + fit / 2, [bottom, 0, 0], [mouth + toward, 0, 0])]
    middle = bottom + toward * t.socket_depth / 2
    top = g.tube_outer + t.collar_wall + 1
    if t.retention == "set-screw":
        cutters.append(_cylinder(t.set_screw_hole / 2, [middle, 0, 0], [middle, 0, top]))
    elif t.retention == "pin":
        cutters.append(_cylinder(t.pin_diameter / 2, [middle, 0, -top], [middle, 0, top]))
    return collar, cutters


def socketed_ends(t: SegmentTemplate, g: SegmentGeometry) -> tuple[trimesh.Trimesh, trimesh.Trimesh]:
    """Tube mode: the two printed ends, in the segment's frame (the tube runs between them). The
    distal end is built at x = 0 and moved to the segment's end afterwards, so the same end of
    two segment lengths is the same mesh, vertex for vertex (the booleans run in float32, whose
    rounding depends on where a solid sits)."""
    near_bottom, _ = socket_bottoms(t, g)
    near, near_drills, _ = _bracket(t, t.output, g, distal=False)
    collar, cutters = _socket(t, g, near_bottom, 1.0)
    proximal = _minus(_union([near, collar]), near_drills + cutters)
    at_origin = replace(g, length=0.0)
    if g.foot_radius:
        far = _foot(g, 0.0)
        far_drills: list[Manifold] = []
    else:
        far, far_drills, _ = _bracket(t, t.housing, at_origin, distal=True)
    collar, cutters = _socket(t, at_origin, socket_bottoms(t, at_origin)[1], -1.0)
    distal = _mesh(_minus(_union([far, collar]), far_drills + cutters))
    return _mesh(proximal), distal.apply_translation([g.length, 0.0, 0.0])
