"""Space boundaries (first level): IfcRelSpaceBoundary1stLevel between each space and the walls,
slabs, doors and windows that bound it (a door's or window's boundary has its wall's as parent),
each with its surface (IfcConnectionSurfaceGeometry on an
IfcCurveBoundedPlane, in the space's coordinates), as energy and facility tools read them."""
from __future__ import annotations

import numpy as np
import ifcopenshell

from cloud2ifc.engine.ifc.entities import new
from cloud2ifc.engine.model import Opening, Space, Wall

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


def _surface(model, shapes, plane, polygon_2d):
    curve = shapes.polyline(polygon_2d, closed=True)
    return new(model, "IfcConnectionSurfaceGeometry",
               SurfaceOnRelatingElement=new(model, "IfcCurveBoundedPlane", BasisSurface=plane, OuterBoundary=curve,
                                            InnerBoundaries=[]))


def create_space_boundaries(model: ifcopenshell.file, guids, shapes, space: Space, ifc_space, walls: list[Wall],
                            ifc_walls: list, wall_external, floor=None, ceiling=None,
                            openings_by_wall: dict[str, list[Opening]] | None = None,
                            fillings: dict | None = None) -> int:
    """IfcRelSpaceBoundary1stLevel (PHYSICAL) from `ifc_space` to each bounding wall of its storey
    (wall_boundaries; a vertical rectangle from the floor to the space's height, EXTERNAL where the
    wall is external), to the doors and windows in that part of the wall (their clear opening,
    clipped to the wall's boundary, on the wall boundary's plane; parent: the wall's boundary;
    fillings: {opening id: IfcDoor or IfcWindow}) and to the slabs below and above it: floor,
    ceiling = (IfcSlab, "INTERNAL" | "EXTERNAL" | "EXTERNAL_EARTH") or None, each bounding the
    space's outline at its floor / its height. Coordinates are the space's own (its placement is
    the storey's); shapes: the exporter's ShapeBuilder. Returns the count."""
    count = 0
    openings_by_wall, fillings = openings_by_wall or {}, fillings or {}

    def relate(element, plane, polygon_2d, side, key, parent=None):
        nonlocal count
        count += 1
        return new(model, "IfcRelSpaceBoundary1stLevel", GlobalId=guids(f"boundary|{space.id}|{key}"),
                   Name="1stLevel", RelatingSpace=ifc_space, RelatedBuildingElement=element,
                   ConnectionGeometry=_surface(model, shapes, plane, polygon_2d), PhysicalOrVirtualBoundary="PHYSICAL",
                   InternalOrExternalBoundary=side, ParentBoundary=parent)

    def rectangle(x0, x1, z0, z1):
        return [(x0, z0), (x1, z0), (x1, z1), (x0, z1)]

    for k, (w, p0, p1) in enumerate(wall_boundaries(space, walls)):
        wall = walls[w]
        d = np.subtract(p1, p0)
        run = float(np.hypot(*d))
        d /= run
        side = "EXTERNAL" if wall_external[w] else "INTERNAL"
        # x along the edge, y up, so the plane's normal (x cross y) points out of the space
        plane = new(model, "IfcPlane", Position=shapes.axes((p0[0], p0[1], 0.0), (d[1], -d[0], 0.0), (d[0], d[1], 0.0)))
        parent = relate(ifc_walls[w], plane, rectangle(0.0, run, 0.0, space.height_m), side, f"{wall.id}#{k}")
        for opening in openings_by_wall.get(wall.id, []):
            ends = [(np.asarray(wall.start) + wall.direction * u - p0) @ d
                    for u in (opening.u_start_m, opening.u_start_m + opening.width_m)]
            x0, x1 = max(min(ends), 0.0), min(max(ends), run)
            z0, z1 = opening.sill_m, min(opening.sill_m + opening.height_m, space.height_m)
            if x1 - x0 > 1e-6 and z1 - z0 > 1e-6 and opening.id in fillings:
                relate(fillings[opening.id], plane, rectangle(float(x0), float(x1), z0, z1), side,
                       f"{opening.id}#{k}", parent)
    for name, bound, z in (("floor", floor, 0.0), ("ceiling", ceiling, space.height_m)):
        if bound is not None:
            relate(bound[0], new(model, "IfcPlane", Position=shapes.axes((0.0, 0.0, z))), space.outline, bound[1], name)
    return count
