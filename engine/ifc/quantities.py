"""Base quantities computed from the model geometry (metres, m2, m3)."""
from __future__ import annotations

import shapely

from engine.model import Opening, Slab, Space, Wall


def opening_in_wall(wall: Wall, opening: Opening, storey_elevation: float) -> tuple[float, float]:
    """(width, height) in metres of the part of `opening` inside the wall's extent: its u range
    clipped to [0, wall length] and its z range (storey elevation + sill) to the wall's base..top."""
    u0, u1 = max(opening.u_start_m, 0.0), min(opening.u_start_m + opening.width_m, wall.length)
    z_bottom = storey_elevation + opening.sill_m
    z0, z1 = max(z_bottom, wall.base_z), min(z_bottom + opening.height_m, wall.base_z + wall.height)
    return max(u1 - u0, 0.0), max(z1 - z0, 0.0)


def wall_quantities(wall: Wall, openings: list[Opening], storey_elevation: float) -> dict[str, float]:
    """Qto_WallBaseQuantities: Length, Width, Height, GrossSideArea, NetSideArea (one side, minus
    the openings), GrossVolume, NetVolume (minus the openings' part inside the wall).
    Openings are assumed not to overlap each other (detected openings never do)."""
    gross_area = wall.length * wall.height
    cut_area = sum(w * h for w, h in (opening_in_wall(wall, o, storey_elevation) for o in openings))
    return {"Length": wall.length, "Width": wall.thickness, "Height": wall.height,
            "GrossSideArea": gross_area, "NetSideArea": gross_area - cut_area,
            "GrossVolume": gross_area * wall.thickness, "NetVolume": (gross_area - cut_area) * wall.thickness}


def opening_quantities(opening: Opening, depth_m: float) -> dict[str, float]:
    """Qto_OpeningElementBaseQuantities: Width, Height, Depth (of the void body), Area."""
    return {"Width": opening.width_m, "Height": opening.height_m, "Depth": depth_m,
            "Area": opening.width_m * opening.height_m}


def slab_quantities(slab: Slab) -> dict[str, float]:
    """Qto_SlabBaseQuantities: Width (thickness), Perimeter, GrossArea, NetArea, GrossVolume, NetVolume."""
    polygon = shapely.Polygon(slab.outline)
    return {"Width": slab.thickness, "Perimeter": polygon.length, "GrossArea": polygon.area,
            "NetArea": polygon.area, "GrossVolume": polygon.area * slab.thickness,
            "NetVolume": polygon.area * slab.thickness}


def space_quantities(space: Space) -> dict[str, float]:
    """Qto_SpaceBaseQuantities: Height, GrossPerimeter, GrossFloorArea (of the outline),
    NetFloorArea (the detected area_m2 when given, else the outline's), GrossVolume."""
    polygon = shapely.Polygon(space.outline)
    net = space.area_m2 if space.area_m2 > 0 else polygon.area
    return {"Height": space.height_m, "GrossPerimeter": polygon.length, "GrossFloorArea": polygon.area,
            "NetFloorArea": net, "GrossVolume": polygon.area * space.height_m}
