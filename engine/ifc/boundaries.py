"""Space boundaries (first level): IfcRelSpaceBoundary1stLevel between each space and the walls
and slabs that bound it, each with its surface (IfcConnectionSurfaceGeometry on an
IfcCurveBoundedPlane, in the space's coordinates), as energy and facility tools read them."""
from __future__ import annotations

import numpy as np
import ifcopenshell

from cloud2ifc.engine.model import Space, Wall

#: A space edge bounds a wall when it runs within this angle of the wall's axis (degrees) ...
BOUNDARY_ANGLE_DEG = 5.0
#: ... lies at most this far outside the wall's face (m; room outlines stop short of the faces) ...
BOUNDARY_GAP_M = 0.15
#: ... and runs along it for at least this length (m).
MIN_BOUNDARY_LENGTH_M = 0.10


def wall_boundaries(space: Space, walls: list[Wall], angle_deg: float = BOUNDARY_ANGLE_DEG,
                    gap_m: float = BOUNDARY_GAP_M, min_length_m: float = MIN_BOUNDARY_LENGTH_M):
    """Where the walls bound `space`: [(wall index, (x0, y0), (x1, y1))], the part of a space
    outline edge that runs along a wall (parallel within angle_deg, its ends within thickness/2 +
    gap_m of the axis, overlapping the wall's length by at least min_length_m), from x0 to x1 in
    the direction of the outline (counter-clockwise: the space is on the left)."""
    if not walls or len(space.outline) < 3:
        return []
    outline = np.asarray(space.outline, float)
    a, b = outline, np.roll(outline, -1, axis=0)
    edge = b - a
    edge_length = np.hypot(edge[:, 0], edge[:, 1])
    keep = edge_length > 1e-9
    a, b, edge, edge_length = a[keep], b[keep], edge[keep], edge_length[keep]
    edge_dir = edge / edge_length[:, None]
    start = np.array([w.start for w in walls], float)
    direction = np.array([w.direction for w in walls])
    length = np.array([w.length for w in walls])
    half = np.array([w.thickness for w in walls]) / 2
    parallel = np.abs(edge_dir @ direction.T) >= np.cos(np.radians(angle_deg))  # (edges, walls)

    def along_across(points):  # (edges, walls) distances along and across each wall's axis
        rel = points[:, None, :] - start[None, :, :]
        along = np.einsum("ewk,wk->ew", rel, direction)
        across = np.abs(rel[..., 0] * direction[None, :, 1] - rel[..., 1] * direction[None, :, 0])
        return along, across

    along_a, across_a = along_across(a)
    along_b, across_b = along_across(b)
    near = (across_a <= half + gap_m) & (across_b <= half + gap_m)
    low = np.maximum(np.minimum(along_a, along_b), 0.0)
    high = np.minimum(np.maximum(along_a, along_b), length[None, :])
    bounds = parallel & near & (high - low >= min_length_m)
    result = []
    for e, w in zip(*np.nonzero(bounds)):
        # the overlap as fractions of the edge (the edge is parallel: it runs monotonically along the axis)
        t = np.sort((np.array([low[e, w], high[e, w]]) - along_a[e, w]) / (along_b[e, w] - along_a[e, w]))
        p0, p1 = a[e] + edge[e] * t[0], a[e] + edge[e] * t[1]
        result.append((int(w), (float(p0[0]), float(p0[1])), (float(p1[0]), float(p1[1]))))
    return result


def _plane(model, location, axis=None, ref_direction=None):
    placement = model.createIfcAxis2Placement3D(
        model.createIfcCartesianPoint(tuple(float(v) for v in location)),
        None if axis is None else model.createIfcDirection(tuple(float(v) for v in axis)),
        None if ref_direction is None else model.createIfcDirection(tuple(float(v) for v in ref_direction)))
    return model.createIfcPlane(placement)


def _surface(model, plane, polygon_2d):
    points = [model.createIfcCartesianPoint((float(x), float(y))) for x, y in polygon_2d]
    curve = model.createIfcPolyline(points + [points[0]])
    return model.createIfcConnectionSurfaceGeometry(model.createIfcCurveBoundedPlane(plane, curve, []))


def create_space_boundaries(model: ifcopenshell.file, guids, space: Space, ifc_space, walls: list[Wall],
                            ifc_walls: list, wall_external, floor=None, ceiling=None) -> int:
    """IfcRelSpaceBoundary1stLevel (PHYSICAL) from `ifc_space` to each bounding wall of its storey
    (wall_boundaries; a vertical rectangle from the floor to the space's height, EXTERNAL where the
    wall is external) and to the slabs below and above it: floor, ceiling = (IfcSlab, "INTERNAL" |
    "EXTERNAL" | "EXTERNAL_EARTH") or None, each bounding the space's outline at its floor / its
    height. Coordinates are the space's own (its placement is the storey's). Returns the count."""
    count = 0

    def relate(element, geometry, side, key):
        nonlocal count
        model.create_entity("IfcRelSpaceBoundary1stLevel", GlobalId=guids(f"boundary|{space.id}|{key}"),
                            Name="1stLevel", RelatingSpace=ifc_space, RelatedBuildingElement=element,
                            ConnectionGeometry=geometry, PhysicalOrVirtualBoundary="PHYSICAL",
                            InternalOrExternalBoundary=side)
        count += 1

    for k, (w, p0, p1) in enumerate(wall_boundaries(space, walls)):
        d = np.subtract(p1, p0)
        run = float(np.hypot(*d))
        d /= run
        # x along the edge, y up, so the plane's normal (x cross y) points out of the space
        plane = _plane(model, (p0[0], p0[1], 0.0), (d[1], -d[0], 0.0), (d[0], d[1], 0.0))
        relate(ifc_walls[w], _surface(model, plane, [(0.0, 0.0), (run, 0.0), (run, space.height_m), (0.0, space.height_m)]),
               "EXTERNAL" if wall_external[w] else "INTERNAL", f"{walls[w].id}#{k}")
    for name, bound, z in (("floor", floor, 0.0), ("ceiling", ceiling, space.height_m)):
        if bound is not None:
            relate(bound[0], _surface(model, _plane(model, (0.0, 0.0, z)), space.outline), bound[1], name)
    return count
