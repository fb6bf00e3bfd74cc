"""Stairwells and shafts: holes through a floor slab, found from the surfaces the slabs stage rasterised.

A hole links two storeys: the scan sees neither the floor's top (from the storey above) nor its
underside (the ceiling of the storey below), yet it does see the ceiling over it from the storey
above, so the place was scanned and is not just a room nobody entered. Furniture hides a floor but
not the ceiling under it; lamps and wall tops hide a ceiling in spots and strips, which the
minimum width removes.
"""
from __future__ import annotations

import cv2
import numpy as np
import shapely
from scipy import ndimage
from shapely.geometry.polygon import orient

from cloud2ifc.engine.core.rasters import Grid
from cloud2ifc.engine.model import Slab
from cloud2ifc.engine.products import Level
from cloud2ifc.engine.stages.slabs import mask_outline


#: Points inside the slab count for a hole's edge up to this many cells from it.
RIM_CELLS = 2
#: Share of a hole's edge that must have points inside the slab's thickness near it (its cut edge).
MIN_RIM_SEEN = 0.3
#: Share of the ring just outside a hole where the floor must be seen: a stairwell is open to the
#: floor round it, a room nobody scanned (floor and ceiling below unseen, its ceiling seen through
#: a window from outside) is walled.
MIN_FLOOR_AROUND = 0.4
#: Holes are looked for only in a floor whose underside is seen under at least this share of it.
MIN_UNDERSIDE_COVER = 0.5
#: A traced hole that fills at least this share of its smallest enclosing rectangle is modelled as
#: that rectangle: stairwells and shafts are rectangular, the trace's ragged edge is the scan's.
RECTANGLE_FILL = 0.85


def _disk(radius_cells: int) -> np.ndarray:
    return cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * radius_cells + 1, 2 * radius_cells + 1))


def floor_voids(level: Level, inside_slab: np.ndarray, grid: Grid, min_width_m: float = 0.8,
                min_area_m2: float = 1.5, max_area_m2: float = 15.0, min_rim_seen: float = MIN_RIM_SEEN,
                seen_gap_m: float = 0.2, simplify_m: float = 0.1
                ) -> tuple[list[list[list[float]]], list[tuple[float, float]]]:
    """The holes through `level`'s floor slab as polygons [[x, y], ...] (counter-clockwise, m), and
    for each (the share of its edge where its cut is seen, the share of the ring round it where the
    floor is seen). A hole is a region inside the level's extent
    - where neither the floor nor the underside paired with it (the ceiling below) has points and
      the level's own ceiling has (closed over gaps up to seen_gap_m: lamps, sparse scan lines),
    - at least min_width_m wide (a disk of that diameter fits everywhere in it: wall footprints and
      scan gaps are narrower), min_area_m2 to max_area_m2 large, with the floor seen along at least
      MIN_FLOOR_AROUND of the ring just outside it,
    - whose edge has points inside the slab's thickness (`inside_slab`: cells with points between
      the underside's and the floor's z bands) within RIM_CELLS along at least min_rim_seen of its
      length: the slab's cut edge, seen from above or below. A solid slab has no points inside it,
      so a floor hidden by furniture over a ceiling hidden by lamps is no hole.
    Nothing ([], []) without an underside seen under most of the floor (MIN_UNDERSIDE_COVER: the
    ground floor's "underside" is the terrain outside) or without a ceiling or an extent."""
    under, floor = level.floor_underside, level.floor
    if under is None or level.ceiling is None or level.extent is None or \
            (under.mask & floor.mask).sum() < MIN_UNDERSIDE_COVER * floor.mask.sum():
        return [], []
    cell = grid.cell_m
    seen_above = cv2.morphologyEx(level.ceiling.mask.astype(np.uint8), cv2.MORPH_CLOSE,
                                  _disk(max(1, int(round(seen_gap_m / 2 / cell))))).astype(bool)
    open_through = level.extent & ~floor.mask & ~under.mask & seen_above
    disk = _disk(max(1, int(round(min_width_m / 2 / cell))))
    wide = cv2.morphologyEx(open_through.astype(np.uint8), cv2.MORPH_OPEN, disk)
    # the opening rounds the corners off: grow back within the open cells, up to the disk's radius
    labels, count = ndimage.label(cv2.dilate(wide, disk).astype(bool) & open_through)
    areas = np.bincount(labels.ravel(), minlength=count + 1)[1:] * cell * cell
    near_cut = cv2.dilate(inside_slab.astype(np.uint8), _disk(RIM_CELLS)).astype(bool)
    voids, rims = [], []
    for index in np.flatnonzero(areas >= min_area_m2) + 1:
        region = (labels == index).astype(np.uint8)
        edge = region.astype(bool) & ~cv2.erode(region, _disk(1)).astype(bool)
        rim_seen = float(near_cut[edge].mean())
        ring = cv2.dilate(region, _disk(RIM_CELLS)).astype(bool) & ~region.astype(bool)
        floor_around = float(floor.mask[ring].mean())
        outline = mask_outline(region.astype(bool), grid, simplify_m)
        if rim_seen < min_rim_seen or floor_around < MIN_FLOOR_AROUND or areas[index - 1] > max_area_m2 \
                or len(outline) < 3:
            continue
        traced = shapely.Polygon(outline)
        rectangle = shapely.minimum_rotated_rectangle(traced)
        if traced.area >= RECTANGLE_FILL * rectangle.area:
            outline = [[float(x), float(y)] for x, y in orient(rectangle, 1.0).exterior.coords[:-1]]
        voids.append(outline)
        rims.append((rim_seen, floor_around))
    return voids, rims


def add_floor_voids(slabs: list[Slab], levels: list[Level], inside_slabs: list[np.ndarray], grid: Grid,
                    min_width_m: float, min_area_m2: float, max_area_m2: float, simplify_m: float) -> list[str]:
    """Set the voids (floor_voids) of each level's floor slab (storey "S<k>" for level k, as
    engine.stages.storeys.build_storeys names them); inside_slabs[k]: the cells with points inside
    level k's floor slab. Returns a note per void found, for the warnings."""
    notes = []
    for k, (level, inside_slab) in enumerate(zip(levels, inside_slabs)):
        slab = next((s for s in slabs if s.storey_id == f"S{k}" and s.kind != "roof"), None)
        if slab is None:
            continue
        slab.voids, rims = floor_voids(level, inside_slab, grid, min_width_m, min_area_m2, max_area_m2,
                                       simplify_m=simplify_m)
        for void, rim in zip(slab.voids, rims):
            shape = shapely.Polygon(void)
            notes.append(f"slab {slab.id}: a hole through the floor (stairwell or shaft) of {shape.area:.1f} m2 "
                         f"at x={shape.centroid.x:.2f}, y={shape.centroid.y:.2f} m, its cut edge seen on "
                         f"{rim[0]:.0%} of its edge and the floor round {rim[1]:.0%}: modelled as a void")
    return notes
