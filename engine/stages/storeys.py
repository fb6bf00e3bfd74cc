"""Storeys and slabs from the levels that `engine.slabs.pair_levels` found.

One storey per storey floor: elevation = the floor's top, height = up to the ceiling (the underside of
the slab above), and the z band used for walls, chosen clear of furniture and of the ceiling.
Storeys are named "Level 0", "Level 1", ... from the lowest up (the default level names of BIM
modellers), so the name matches the storey's position whatever the GUI labels say; a split level
between two of them is "Level 0.5" (`storey_names`).
"""
from __future__ import annotations

from dataclasses import replace

from cloud2ifc.engine.model import Slab, Storey, Wall
from cloud2ifc.engine.core.rasters import Grid
from cloud2ifc.engine.core.zhist import ZHistogram
from cloud2ifc.engine.core.progress import StageContext
from cloud2ifc.engine.params import Params
from cloud2ifc.engine.products import Level, SlabSurfaces, StageResult
from cloud2ifc.engine.stages.slabs import footprint_mask, mask_outline, same_ceiling, split_levels, wall_top_z


def wall_band(elevation: float, height: float, bottom_above_floor_m: float = 1.2,
              below_ceiling_m: float = 0.3, min_band_m: float = 0.4) -> tuple[float, float, bool]:
    """The z band (absolute) used to find walls: from `bottom_above_floor_m` above the floor (above
    most furniture) to `below_ceiling_m` under the ceiling (clear of it and of lamps).

    When the storey is too low for that band to be `min_band_m` high, the band becomes the middle
    35 %-85 % of the storey. Returns (bottom_z, top_z, adapted: True when the fallback was used).
    """
    bottom, top = elevation + bottom_above_floor_m, elevation + height - below_ceiling_m
    if top - bottom >= min_band_m:
        return bottom, top, False
    return elevation + 0.35 * height, elevation + 0.85 * height, True


def storey_names(levels: list[Level]) -> list[str]:
    """Storey names: "Level 0", "Level 1", ... from the lowest up; a split level (`split_levels`)
    is "Level k.5" after the storey below it."""
    names, number = [], -1
    for split in split_levels(levels):
        if split:   # a wing half a storey down from the lowest storey is "Level -0.5"
            names.append(f"Level {number}.5" if number >= 0 else "Level -0.5")
        else:
            number += 1
            names.append(f"Level {number}")
    return names


def galleries_over(levels: list[Level], k: int) -> list[Level]:
    """The levels under the same ceiling as level `k` (`same_ceiling`) with a higher floor:
    galleries over its hall."""
    return [g for g in levels if same_ceiling(g, levels[k]) and g.floor.z > levels[k].floor.z]


def build_storeys(levels: list[Level], hist: ZHistogram, grid: Grid, *, bottom_above_floor_m: float = 1.2,
                  below_ceiling_m: float = 0.3, default_slab_thickness_m: float = 0.25,
                  outline_simplify_m: float = 0.1) -> tuple[list[Storey], list[Slab], list[str]]:
    """Storeys (ordered by elevation) and their slabs (floor, intermediate, roof) from `levels`.

    A storey without a ceiling takes its height from the wall tops (flagged "height" in
    Storey.assumed); a slab whose underside is not seen gets `default_slab_thickness_m` (flagged
    "thickness"); the roof's top face is never seen from inside, so its top is its underside plus
    the default thickness. `grid` is the plan grid of the levels' masks. Slab outlines follow each
    level's `extent` (out to the walls' outer faces) when set, else its scanned floor; the roof's
    follows the top level's `ceiling_extent` likewise. Returns
    (storeys, slabs, warnings for Building.warnings).
    """
    storeys: list[Storey] = []
    slabs: list[Slab] = []
    warnings: list[str] = []
    names = storey_names(levels)
    for k, level in enumerate(levels):
        sid = f"S{k}"
        elevation = level.floor.z
        assumed = []
        if level.ceiling is not None:
            height = level.ceiling.z - elevation
        else:
            limit = levels[k + 1].floor.z if k + 1 < len(levels) else None
            height = wall_top_z(hist, elevation, limit) - elevation
            assumed.append("height")
            warnings.append(f"storey {sid}: no ceiling found: storey height {height:.2f} m taken from the wall tops")
        gallery = galleries_over(levels, k)
        # under a gallery the band stops below its slab: its balustrade and furniture are no walls
        under = (min(g.floor_underside.z if g.floor_underside is not None else g.floor.z - default_slab_thickness_m
                     for g in gallery) - elevation if gallery else height)
        bottom, top, adapted = wall_band(elevation, min(height, under), bottom_above_floor_m, below_ceiling_m)
        if adapted:
            warnings.append(f"storey {sid}: only {height:.2f} m high: wall band set to {bottom - elevation:.2f}-"
                            f"{top - elevation:.2f} m above the floor")
        support = level.floor.count + (level.ceiling.count if level.ceiling is not None else 0)
        storeys.append(Storey(id=sid, name=names[k], elevation=float(elevation), height=float(height),
                              wall_band_bottom_m=float(bottom), wall_band_top_m=float(top),
                              confidence=1.0 if level.ceiling is not None else 0.6,
                              point_support=int(support), assumed=assumed))
        under = level.floor_underside
        slab_assumed = [] if under is not None else ["thickness"]
        thickness = elevation - under.z if under is not None else default_slab_thickness_m
        mask = level.floor.mask | (under.mask if under is not None else False)
        extent = level.extent if level.extent is not None else footprint_mask(mask)
        slabs.append(Slab(id=f"SL{k}", kind="floor" if k == 0 else "intermediate", top_z=float(elevation),
                          thickness=float(thickness), outline=mask_outline(extent, grid, outline_simplify_m),
                          storey_id=sid, confidence=1.0 if under is not None else 0.7,
                          point_support=int(level.floor.count + (under.count if under is not None else 0)),
                          assumed=slab_assumed))
    if levels and levels[-1].ceiling is not None:
        top_level = levels[-1]
        ceiling = top_level.ceiling
        slabs.append(Slab(id=f"SL{len(levels)}", kind="roof", top_z=float(ceiling.z + default_slab_thickness_m),
                          thickness=float(default_slab_thickness_m),
                          outline=mask_outline(top_level.ceiling_extent if top_level.ceiling_extent is not None
                                               else footprint_mask(ceiling.mask), grid, outline_simplify_m),
                          storey_id=storeys[-1].id, confidence=0.7, point_support=int(ceiling.count),
                          assumed=["thickness", "top_z"]))
    return storeys, slabs, warnings


def hall_under(gallery: Storey, storeys: list[Storey], same_ceiling_m: float = 0.1) -> Storey | None:
    """The storey among `storeys` whose floor lies below `gallery`'s under the same ceiling (their
    tops within `same_ceiling_m`): the double-height hall a gallery looks into, or None."""
    top = gallery.elevation + gallery.height
    return next((s for s in storeys if s.id != gallery.id and s.elevation < gallery.elevation
                 and abs(s.elevation + s.height - top) <= same_ceiling_m), None)


def leave_out_empty_levels(storeys: list[Storey], walls: list[Wall], same_ceiling_m: float = 0.1
                           ) -> tuple[list[Storey], list[str]]:
    """Decide, after the walls stage, which levels are no storey: one on which no wall stands, unless
    it is a gallery (`hall_under` a storey with walls: the hall's walls are its room), or whose walls close no room
    (`room_polygons`, with the walls beside a split level that close it) and that stands above every
    storey whose walls do. Such a level is marked rejected with its reason
    (`Storey.left_out`), so it is not written as a storey; its slabs go to the storey below in the IFC.

    The decision is made again from the current walls every time: a level this left out before is
    a storey again once walls stand on it; a storey the user rejected or accepted is left as it is.
    Returns (the storeys, copied where changed; warnings saying which level was left out and why)."""
    from cloud2ifc.engine.stages.spaces import closing_walls, room_polygons   # the rooms the spaces stage finds
    out, warnings = [], []
    own = {s.id: [w for w in walls if w.storey_id == s.id and w.status != "rejected"] for s in storeys}
    kept_with_walls = [s for s in storeys if own[s.id] and (s.status != "rejected" or s.left_out)]
    if not kept_with_walls:   # no storey has walls: nothing to tell apart (the elevation stage says so)
        return list(storeys), warnings
    closes_room = {s.id: bool(own[s.id]) and bool(room_polygons(own[s.id] + closing_walls(own[s.id], walls, s)))
                   for s in kept_with_walls}
    # Walls that close no room make a level no storey only above every storey with a room (parapets
    # on a roof terrace): lower down they are a storey whose rooms did not close, which a modeller
    # must see and mend, not lose.
    top_room_z = max((s.elevation for s in kept_with_walls if closes_room[s.id]), default=float("inf"))
    for storey in storeys:
        if storey.left_out:   # decided again from scratch
            storey = replace(storey, status="proposed", left_out="")
        if storey.status != "proposed":
            out.append(storey)
            continue
        mine = own[storey.id]
        reason = ""
        if not mine and hall_under(storey, kept_with_walls, same_ceiling_m) is None:
            reason = "no wall stands on it"
        elif mine and storey.elevation > top_room_z and not closes_room[storey.id]:
            reason = f"its {len(mine)} walls close no room"
        if reason:
            storey = replace(storey, status="rejected", left_out=reason)
            warnings.append(f"level {storey.name or storey.id} at z={storey.elevation:.2f} m left out: {reason}; "
                            f"not a storey (its slab goes to the storey below)")
        out.append(storey)
    return out, warnings


def run(surfaces: SlabSurfaces, params: Params, ctx: StageContext) -> StageResult:
    """Storeys from the levels (parameters `storeys`; the slab thickness and outline of `slabs`).

    Returns products {"storeys": [Storey]}; diagnostics: each storey's id, elevation, height,
    wall band and assumed values."""
    p = params.storeys
    storeys, _, warnings = build_storeys(surfaces.levels, surfaces.histogram, surfaces.grid,
                                         bottom_above_floor_m=p.wall_band_bottom_m,
                                         below_ceiling_m=p.wall_band_below_ceiling_m,
                                         default_slab_thickness_m=params.slabs.default_thickness_m,
                                         outline_simplify_m=params.slabs.outline_simplify_m)
    diagnostics = {"storeys": [{"id": s.id, "elevation": s.elevation, "height": s.height,
                                "wall_band": (s.wall_band_bottom_m, s.wall_band_top_m), "assumed": list(s.assumed)}
                               for s in storeys]}
    return StageResult({"storeys": storeys}, diagnostics, warnings)
