"""Base quantities computed from the model geometry (metres, m2, m3)."""
from __future__ import annotations

import numpy as np
import shapely

from cloud2ifc.engine.model import Opening, Slab, Space, Wall


def body_outline(wall: Wall, face_ends_m: np.ndarray) -> list[list[float]]:
    """The wall body's plan outline in the wall's frame (x along the axis from its start, y to the
    left), counter-clockwise: a quadrilateral with its long sides on the faces at +-thickness/2.
    face_ends_m: one wall's (2 ends, 2 faces) array from engine.ifc.walls.wall_body_ends."""
    h = wall.thickness / 2
    (start_left, start_right), (end_left, end_right) = face_ends_m
    return [[float(start_right), -h], [float(end_right), -h], [float(end_left), h], [float(start_left), h]]


def opening_in_wall(wall: Wall, opening: Opening, storey_elevation: float,
                    face_ends_m=None) -> tuple[float, float, float]:
    """(width m, height m, plan area m2) of the part of `opening` inside the wall's body: width is
    its u range clipped to the body's centreline, height its z range (storey elevation + sill)
    clipped to the wall's base..top, plan area the part of the body's plan outline inside its u range
    (exact at mitred ends). face_ends_m: the body's (2 ends, 2 faces) ends along the axis
    (engine.ifc.walls.wall_body_ends); None for a body from axis end to axis end."""
    if face_ends_m is None:
        face_ends_m = [[0.0, 0.0], [wall.length, wall.length]]
    body = shapely.Polygon(body_outline(wall, face_ends_m))
    middle_start, middle_end = (sum(face_ends_m[0]) / 2, sum(face_ends_m[1]) / 2)
    u0, u1 = opening.u_start_m, opening.u_start_m + opening.width_m
    width = max(min(u1, middle_end) - max(u0, middle_start), 0.0)
    strip = shapely.box(u0, -wall.thickness, u1, wall.thickness)
    z_bottom = storey_elevation + opening.sill_m
    z0, z1 = max(z_bottom, wall.base_z), min(z_bottom + opening.height_m, wall.base_z + wall.height)
    return width, max(z1 - z0, 0.0), body.intersection(strip).area


def wall_quantities(wall: Wall, openings: list[Opening], storey_elevation: float,
                    face_ends_m=None) -> dict[str, float]:
    """Qto_WallBaseQuantities of the wall's body: Length (of the body's centreline: the mean of its
    two faces, so that Length x Width x Height is its volume), Width, Height, GrossSideArea,
    NetSideArea (on the centre plane, minus the openings), GrossVolume, NetVolume (minus the
    openings' part inside the body). face_ends_m: as in opening_in_wall.
    Openings are assumed not to overlap each other (detected openings never do)."""
    if face_ends_m is None:
        face_ends_m = [[0.0, 0.0], [wall.length, wall.length]]
    length = (face_ends_m[1][0] - face_ends_m[0][0] + face_ends_m[1][1] - face_ends_m[0][1]) / 2
    gross_area = length * wall.height
    cuts = [opening_in_wall(wall, o, storey_elevation, face_ends_m) for o in openings]
    cut_area = sum(w * h for w, h, _ in cuts)
    cut_volume = sum(h * plan for _, h, plan in cuts)
    return {"Length": float(length), "Width": wall.thickness, "Height": wall.height,
            "GrossSideArea": float(gross_area), "NetSideArea": float(gross_area - cut_area),
            "GrossVolume": float(gross_area * wall.thickness),
            "NetVolume": float(gross_area * wall.thickness - cut_volume)}


def opening_quantities(opening: Opening, depth_m: float) -> dict[str, float]:
    """Qto_OpeningElementBaseQuantities: Width, Height, Depth (of the void body), Area."""
    return {"Width": opening.width_m, "Height": opening.height_m, "Depth": depth_m,
            "Area": opening.width_m * opening.height_m}


def slab_quantities(slab: Slab) -> dict[str, float]:
    """Qto_SlabBaseQuantities: Width (thickness), Perimeter, GrossArea, NetArea, GrossVolume, NetVolume
    (net: less the voids, the parts of them inside the outline)."""
    polygon = shapely.Polygon(slab.outline)
    net = polygon.difference(shapely.union_all([shapely.Polygon(v) for v in slab.voids])).area if slab.voids \
        else polygon.area
    return {"Width": slab.thickness, "Perimeter": polygon.length, "GrossArea": polygon.area,
            "NetArea": net, "GrossVolume": polygon.area * slab.thickness, "NetVolume": net * slab.thickness}


def space_quantities(space: Space) -> dict[str, float]:
    """Qto_SpaceBaseQuantities: Height, GrossPerimeter, GrossFloorArea (of the outline),
    NetFloorArea (the detected area_m2 when given, else the outline's), GrossVolume."""
    polygon = shapely.Polygon(space.outline)
    net = space.area_m2 if space.area_m2 > 0 else polygon.area
    return {"Height": space.height_m, "GrossPerimeter": polygon.length, "GrossFloorArea": polygon.area,
            "NetFloorArea": net, "GrossVolume": polygon.area * space.height_m}
