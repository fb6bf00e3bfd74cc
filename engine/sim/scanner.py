"""A terrestrial laser scanner simulator: procedural buildings with exact truth -> point clouds.

Scene model
-----------
`make_building` draws a building from a seed: a rectangular or L-shaped footprint (10-20 m x 8-15 m),
2-3 storeys of 2.6-3.4 m on slabs 0.2-0.35 m thick, exterior walls on the footprint's edges (axes meet
at the corners), a main interior wall along the building and cross walls from the façade to it
(T-junctions: every interior axis ends on another wall's axis), optionally one cross wall at 60-75 deg,
doors in interior walls, windows in the façade (one per room span at least) and an entrance door.
The truth is an `engine.model.Building` in the local frame: rotated by `rotation_deg` about z and
placed at `survey_offset` (Building.origin), exactly like the cloud.

`make_scene` turns a Building (truth, or any Building) into oriented boxes: walls cut into solid
pieces around their openings, a glass pane in every window, slabs (L footprints as two boxes),
the terrain around the building, and optionally furniture (tables on legs, cabinets and shelves
against walls, all in front of no door and no tall one in front of a window) and ceiling lamps.

`scan_building` casts rays from stations: 1-3 per room at scanner height, plus optional stations
5-10 m in front of the façade on the terrain. Each station sweeps a regular azimuth x elevation grid
(constant angular step, elevation -60..+90 deg as on common phase scanners), keeps the nearest hit
within [min_range_m, max_range_m] and adds Gaussian range noise along the ray. Rays are grouped in
angular tiles; each tile tests only the boxes inside its cone, nearest first, and stops once every
ray of the tile has a hit nearer than the next box can be.

What is realistic: occlusion and shadows behind furniture, one-sided exterior walls where no
outside station looks at them, range-dependent density (points thin out with distance and at
grazing angles), window reveals, door and window openings that show what lies beyond them, sparse
returns from glass (a fraction of the rays return, the rest pass through), closed doors (optional:
a leaf flush with one face), slab edges on the façade, one point cloud per station (`scan_index`),
survey coordinates with float32 local offsets.
Optional, as real surveys have them (BuildingSpec / ScanSpec options, all off by default so that
the default buildings stay byte for byte what they were; `realistic_spec` turns them all on):
clutter at any angle, door leaves open at any angle, hedges, vehicles, fences and a neighbour's
facade; raised outside stations; terrain above, below or sloping past the ground floor on
foundation walls, a basement, a split-level wing, parapets; registration error per station,
mixed pixels at depth edges, range noise growing with range, far returns lost, coarse stations,
far stray points and glitch points at the survey zero.
What is not: every surface is a perfect plane (no plaster bumps, skirting boards, radiators or
window frames; a door leaf is a plain box), no people or moving objects, no stairs, intensity is
only a function of the incidence angle and no colour is simulated.

Why this file is over 600 lines: it is the test buildings' whole generator (the
procedural building and its truth, its scene of boxes, the scanner), and conftest and the benchmarks
key their cached simulations on this one file's hash. Splitting it into buildings / scene / scanner
modules is the next step when it grows again.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field, replace

import numpy as np
import shapely
from shapely.geometry import LineString, Point, Polygon, box as shapely_box
from shapely.ops import unary_union

from cloud2ifc.engine.model import Building, Opening, PointCloud, Slab, Space, Storey, Wall

SOLID, GLASS = 0, 1


# ------------------------------------------------------------------------------------------
# Building description and truth
# ------------------------------------------------------------------------------------------
@dataclass
class BuildingSpec:
    """A procedural building. Every random choice comes from `seed`.

    storeys: number of storeys; rotation_deg: rotation of the whole building about z (deg);
    survey_offset: survey coordinates (m) of the local origin; non_orthogonal_wall: one interior
    wall per storey at 60-75 deg to the façade; furniture: tables, cabinets, shelves (scene only,
    not truth); ceiling_lamps: lamps under the ceilings (scene only); footprint: "rect" or "L";
    entrance_door: an exterior door on the ground storey; terrain_drop_m: how far the terrain lies
    below the ground-floor top (m); closed_door_fraction: share of the doors closed (scene only): a
    4 cm leaf flush with one face, the side drawn at random, so that from the other side the door
    is a recess with its reveals and head; size ranges are (min, max) in metres.

    Clutter and site (all off by default; scene only unless said):
    clutter_per_room: that many more pieces per room at any angle (desks, chairs, free-standing
    shelves, cabinets) plus 1-2 more shelves or cabinets against walls; open_door_fraction: share
    of the doors that are not closed whose 4 cm leaf stands open at 5-175 deg on its hinge;
    outdoor_objects: hedges, parked vehicles and fences 1.2-12 m from the building;
    neighbour_distance_m: a neighbour's facade (no windows, 6-10 m high) this far from one side
    (None: none); terrain_slope_pct: the terrain rises this much (%) along one of the building's
    axes, drawn from the seed (terrain_drop_m then holds at the building's centre; negative:
    the terrain lies above the ground floor); foundation_walls: the façade continues down into the
    terrain and the terrain stops at the building instead of passing under it (implied by a
    slope, raised terrain, a basement or a split level); parapet_height_m: a 0.2 m parapet this
    high around every roof (0: none; not a storey, not a wall in the truth).
    In the truth: basement: a storey "Level -1" (id S-1) under the ground floor, same footprint,
    doors but no windows, 2.3-2.7 m high; split_level: a wing on one side whose one storey
    "Level 0.5" (id S0.5) lies half a storey above the ground floor (its own floor and roof slab,
    three exterior walls with windows, one room; the façade windows it covers are left out).
    stairwell: a stair void 1.1-1.3 m x 2.6-3.2 m through each floor above the ground floor, in a
    room of that storey over a room of the storey below (the slab's `voids`), drawn from its own
    random stream (the rest of the building is the same with or without); in the scene a flight of
    solid steps rises through it from the floor below, and a 1 m balustrade guards its other sides.
    roof_room: a room on the roof (a penthouse): a storey "Level n" (id S<n>) over the top storey,
    on the roof slab, 1-2 m in from the first façade side, four 0.2 m exterior walls with windows and
    a door onto the roof, its own roof slab; drawn from its own random stream (the rest of the
    building is the same with or without).
    garage_step_m: a ground-floor room (a garage, drawn from its own random stream) whose floor
    lies this much lower than the rest of the ground floor (0.15-0.5 m in real houses; 0: none):
    in the truth a floor slab "SL0G" of storey S0 under the room at -garage_step_m (still one
    storey); in the scene the ground slab is cut there and a 5 cm step face runs round the room
    from the garage floor up to the ground floor.
    mezzanine: the ground storey 2.2-2.6 m taller (a double-height hall) with a gallery over part
    of its largest room: in the truth a storey "Level 0.5" (id S0.5) on the gallery's floor
    2.5-2.9 m up, under the hall's ceiling, with its slab and one space and no walls of its own;
    in the scene a 1 m balustrade along its open edges; drawn from its own random streams.
    window_frames (scene only): every window gets a frame (FRAME_WIDTH_M wide, FRAME_DEPTH_M deep)
    holding its glass, at a depth drawn per wall (anywhere from flush with one face to flush with the
    other), so the reveal is seen in front of the frame and, through the glass, behind it.
    """

    storeys: int = 2
    seed: int = 0
    rotation_deg: float = 0.0
    survey_offset: tuple[float, float, float] = (0.0, 0.0, 0.0)
    non_orthogonal_wall: bool = False
    furniture: bool = False
    ceiling_lamps: bool = False
    footprint: str = "rect"
    entrance_door: bool = True
    terrain_drop_m: float = 0.3
    closed_door_fraction: float = 0.0
    length_range_m: tuple[float, float] = (10.0, 20.0)
    depth_range_m: tuple[float, float] = (8.0, 15.0)
    storey_height_range_m: tuple[float, float] = (2.6, 3.4)
    slab_thickness_range_m: tuple[float, float] = (0.2, 0.35)
    exterior_thickness_range_m: tuple[float, float] = (0.25, 0.5)
    interior_thickness_range_m: tuple[float, float] = (0.08, 0.25)
    clutter_per_room: int = 0
    open_door_fraction: float = 0.0
    outdoor_objects: bool = False
    neighbour_distance_m: float | None = None
    terrain_slope_pct: float = 0.0
    foundation_walls: bool = False
    parapet_height_m: float = 0.0
    basement: bool = False
    split_level: bool = False
    stairwell: bool = False
    window_frames: bool = False
    roof_room: bool = False
    garage_step_m: float = 0.0
    mezzanine: bool = False


#: A window frame's profile (m): its width in the opening's plane and its depth across the wall.
FRAME_WIDTH_M, FRAME_DEPTH_M = 0.06, 0.07


@dataclass
class _WallDraft:
    start: np.ndarray
    end: np.ndarray
    thickness: float
    external: bool


def make_building(spec: BuildingSpec = BuildingSpec()) -> Building:
    """The exact truth of the building described by `spec` (deterministic for spec.seed).

    Returns a Building in the local frame (rotated by spec.rotation_deg about the local origin)
    with Building.origin = spec.survey_offset.
    """
    if spec.storeys < 1:
        raise ValueError(f"BuildingSpec.storeys must be >= 1, got {spec.storeys}")
    if spec.footprint not in ("rect", "L"):
        raise ValueError(f'BuildingSpec.footprint must be "rect" or "L", got {spec.footprint!r}')
    rng = np.random.default_rng(spec.seed)
    length = float(rng.uniform(*spec.length_range_m))
    depth = float(rng.uniform(*spec.depth_range_m))
    t_ext = round(float(rng.uniform(*spec.exterior_thickness_range_m)), 2)
    corners = _footprint_axes(spec.footprint, length, depth, rng)

    building = Building(name=f"Synthetic building (seed {spec.seed})",
                        origin=[float(v) for v in spec.survey_offset])
    outer = Polygon(corners).buffer(t_ext / 2, join_style="mitre")
    outer_outline = _ccw_outline(outer)
    inner = Polygon(corners).buffer(-t_ext / 2, join_style="mitre")

    elevation = 0.0
    slab_t = round(float(rng.uniform(*spec.slab_thickness_range_m)), 2)
    for s in range(spec.storeys):
        height = round(float(rng.uniform(*spec.storey_height_range_m)), 2)
        if s == 0 and spec.mezzanine:   # a double-height ground storey
            height = round(height + float(np.random.default_rng([spec.seed, 83]).uniform(2.2, 2.6)), 2)
        sid = f"S{s}"
        building.storeys.append(Storey(id=sid, name=f"Level {s}", elevation=elevation, height=height,
                                       wall_band_bottom_m=elevation, wall_band_top_m=elevation + height))
        building.slabs.append(Slab(id=f"SL{s}", kind="floor" if s == 0 else "intermediate", top_z=elevation,
                                   thickness=slab_t, outline=outer_outline, storey_id=sid))
        _add_storey_layout(building, str(s), sid, elevation, height, corners, length, depth, t_ext, inner, spec,
                           rng, entrance=s == 0 and spec.entrance_door)
        slab_t = round(float(rng.uniform(*spec.slab_thickness_range_m)), 2)
        elevation = round(elevation + height + slab_t, 3)
    top = building.storeys[-1]
    building.slabs.append(Slab(id=f"SL{spec.storeys}", kind="roof", top_z=top.elevation + top.height + slab_t,
                               thickness=slab_t, outline=outer_outline, storey_id=top.id))
    if spec.stairwell:
        _add_stairwells(building, np.random.default_rng([spec.seed, 67]))
    if spec.basement:
        _add_basement(building, corners, length, depth, t_ext, inner, outer_outline, spec, rng)
    if spec.split_level:
        _add_split_level(building, corners, t_ext, spec, rng)
    if spec.roof_room:
        _add_roof_room(building, corners, t_ext, spec.storeys, np.random.default_rng([spec.seed, 73]))
    if spec.garage_step_m > 0:
        _add_garage(building, spec.garage_step_m, np.random.default_rng([spec.seed, 79]))
    if spec.mezzanine:
        _add_mezzanine(building, np.random.default_rng([spec.seed, 85]))
    if spec.rotation_deg:
        rotate_building(building, spec.rotation_deg)
    return building


def _add_storey_layout(building: Building, label: str, sid: str, elevation: float, height: float, corners,
                       length: float, depth: float, t_ext: float, inner: Polygon, spec: BuildingSpec, rng, *,
                       entrance: bool, windows: bool = True) -> None:
    """One storey's walls (façade on the footprint axes, interior layout), openings and rooms."""
    drafts = [_WallDraft(np.array(corners[i]), np.array(corners[(i + 1) % len(corners)]), t_ext, True)
              for i in range(len(corners))]
    drafts += _interior_layout(corners, length, depth, spec, rng)
    walls = []
    for i, d in enumerate(drafts):
        walls.append(Wall(id=f"W{label}-{i}", storey_id=sid, start=[float(v) for v in d.start],
                          end=[float(v) for v in d.end], thickness=d.thickness, base_z=elevation,
                          height=height, is_external=d.external))
    building.walls += walls
    building.openings += _place_openings(walls, label, rng, entrance=entrance, windows=windows)
    building.spaces += _spaces(walls, inner, sid, label, height)


#: Stairwell voids: width and length ranges (m) and the clearance kept from the rooms' walls (m).
STAIRWELL_WIDTH_M = (1.1, 1.3)
STAIRWELL_LENGTH_M = (2.6, 3.2)
STAIRWELL_CLEARANCE_M = 0.15


def _add_stairwells(building: Building, rng) -> None:
    """A stairwell void (axis-parallel: the building is not rotated yet) in the floor slab of every
    storey above the ground floor, where a room of that storey lies over a room of the storey below:
    at a random place where it fits in the largest such overlap (either way round). ValueError when
    it fits nowhere."""
    storeys = sorted(building.storeys, key=lambda st: st.elevation)
    for below, above in zip(storeys, storeys[1:]):
        size = (float(rng.uniform(*STAIRWELL_LENGTH_M)), float(rng.uniform(*STAIRWELL_WIDTH_M)))
        overlaps = sorted((Polygon(a.outline).intersection(Polygon(b.outline)).buffer(-STAIRWELL_CLEARANCE_M)
                           for a in building.spaces_of(above.id) for b in building.spaces_of(below.id)),
                          key=lambda g: -g.area)
        void = None
        for region in (g for g in overlaps if not g.is_empty):
            x0, y0, x1, y1 = region.bounds
            cx, cy = (a.ravel() for a in np.meshgrid(np.arange(x0, x1, 0.1), np.arange(y0, y1, 0.1)))
            options = [shapely.box(cx - lx / 2, cy - ly / 2, cx + lx / 2, cy + ly / 2) for lx, ly in (size, size[::-1])]
            fits = np.concatenate([o[shapely.contains(region, o)] for o in options])
            if len(fits):
                void = fits[int(rng.integers(0, len(fits)))]
                break
        if void is None:
            raise ValueError(f"no room of {above.id} over a room of {below.id} fits a "
                             f"{size[0]:.2f} x {size[1]:.2f} m stairwell")
        slab = next(sl for sl in building.slabs if sl.storey_id == above.id and sl.kind != "roof")
        slab.voids.append(_ccw_outline(void))


def _add_basement(building: Building, corners, length, depth, t_ext, inner, outer_outline, spec, rng) -> None:
    """Storey "Level -1" under the ground floor's slab: the same footprint, its own interior layout,
    doors but no windows; the ground floor's slab becomes an intermediate one."""
    ground_slab = building.slabs[0]
    height = round(float(rng.uniform(2.3, 2.7)), 2)
    elevation = round(ground_slab.bottom_z - height, 3)
    slab_t = round(float(rng.uniform(*spec.slab_thickness_range_m)), 2)
    ground_slab.kind = "intermediate"
    building.storeys.insert(0, Storey(id="S-1", name="Level -1", elevation=elevation, height=height,
                                      wall_band_bottom_m=elevation, wall_band_top_m=elevation + height))
    building.slabs.insert(0, Slab(id="SL-1", kind="floor", top_z=elevation, thickness=slab_t, outline=outer_outline,
                                  storey_id="S-1"))
    _add_storey_layout(building, "-1", "S-1", elevation, height, corners, length, depth, t_ext, inner, spec, rng,
                       entrance=False, windows=False)


def _add_split_level(building: Building, corners, t_ext: float, spec: BuildingSpec, rng) -> None:
    """A wing against the façade side corners[1] -> corners[2] whose one storey ("Level 0.5") has its
    floor half way between the ground floor and the floor above (or the roof): its floor and roof
    slabs, three exterior walls ending on the façade axis, windows, one room. Façade windows behind
    the wing are left out."""
    a, b = np.asarray(corners[1], float), np.asarray(corners[2], float)
    side = float(np.hypot(*(b - a)))
    d = (b - a) / side
    out = np.array([d[1], -d[0]])  # CCW axes: right of the side is outside
    span = round(float(rng.uniform(3.5, min(7.0, side - 1.0))), 2)
    u0 = round(float(rng.uniform(0.5, side - span - 0.5)), 2)
    reach = round(float(rng.uniform(3.0, 5.0)), 2)
    ground = next(st for st in building.storeys if st.id == "S0")
    above = min((sl for sl in building.slabs if sl.top_z > ground.elevation + 1e-6), key=lambda sl: sl.top_z)
    elevation = round(ground.elevation + (above.top_z - ground.elevation) / 2, 2)
    height = round(float(rng.uniform(2.4, 2.8)), 2)
    floor_t = round(float(rng.uniform(*spec.slab_thickness_range_m)), 2)
    roof_t = round(float(rng.uniform(*spec.slab_thickness_range_m)), 2)

    def rect(ua, ub, oa, ob):  # plan rectangle in the side's frame: along d from a, across outwards
        return Polygon([a + d * ua + out * oa, a + d * ub + out * oa, a + d * ub + out * ob, a + d * ua + out * ob])

    sid, label = "S0.5", "0.5"
    building.storeys.append(Storey(id=sid, name="Level 0.5", elevation=elevation, height=height,
                                   wall_band_bottom_m=elevation, wall_band_top_m=elevation + height))
    # the wing's slabs reach from the façade's outer face to the wing walls' outer faces
    outline = _ccw_outline(rect(u0 - t_ext / 2, u0 + span + t_ext / 2, t_ext / 2, reach + t_ext / 2))
    building.slabs.append(Slab(id="SL0.5", kind="floor", top_z=elevation, thickness=floor_t, outline=outline,
                               storey_id=sid))
    building.slabs.append(Slab(id="SL0.5R", kind="roof", top_z=round(elevation + height + roof_t, 3),
                               thickness=roof_t, outline=outline, storey_id=sid))
    # three walls with the wing on their left, the first starting and the last ending on the façade axis
    p0, p1 = a + d * u0, a + d * (u0 + span)
    ends = [p0, p0 + out * reach, p1 + out * reach, p1]
    walls = [Wall(id=f"W{label}-{i}", storey_id=sid, start=[float(v) for v in ends[i]],
                  end=[float(v) for v in ends[i + 1]], thickness=t_ext, base_z=elevation, height=height,
                  is_external=True) for i in range(3)]
    building.walls += walls
    building.openings += _place_openings(walls, label, rng, entrance=False)
    room = rect(u0 + t_ext / 2, u0 + span - t_ext / 2, t_ext / 2, reach - t_ext / 2)
    building.spaces += _spaces(walls, room, sid, label, height)
    # the façade windows the wing covers (any storey the wing's height reaches) are walled up
    z0, z1 = elevation - floor_t, elevation + height + roof_t
    facade = {w.id: w for w in building.walls if w.is_external and w.storey_id != sid
              and np.allclose(w.start, a) and np.allclose(w.end, b)}
    building.openings = [o for o in building.openings if not (
        o.wall_id in facade and o.u_start_m < u0 + span + 0.3 and o.u_start_m + o.width_m > u0 - 0.3
        and building.opening_bottom_z(o) < z1 and building.opening_bottom_z(o) + o.height_m > z0)]
    building.storeys.sort(key=lambda st: st.elevation)


def _add_garage(building: Building, step_m: float, rng) -> None:
    """A ground-floor room drawn from `rng` (of those of at least 12 m2) whose floor lies `step_m`
    lower: a floor slab "SL0G" of storey S0 under it, as thick as the ground slab (a rectangular room:
    the scene cuts it out of the ground slab in rectangles)."""
    ground = next(sl for sl in building.slabs if sl.id == "SL0")
    rooms = [sp for sp in building.spaces if sp.storey_id == "S0" and sp.area_m2 >= 12.0 and len(sp.outline) == 4]
    if not rooms:
        raise ValueError("garage_step_m: the ground floor has no rectangular room of 12 m2 or more")
    room = rooms[int(rng.integers(0, len(rooms)))]
    building.slabs.append(Slab(id="SL0G", kind="floor", top_z=ground.top_z - step_m, thickness=ground.thickness,
                               outline=[list(p) for p in room.outline], storey_id="S0"))


#: A gallery's floor slab and its balustrade (height, thickness), m.
GALLERY_SLAB_M, GALLERY_BALUSTRADE_M = 0.2, (1.0, 0.05)


def _add_mezzanine(building: Building, rng) -> None:
    """A gallery over part of the ground storey's largest room (storey S0.5 "Level 0.5"): a strip
    1.8-2.6 m deep (at most 40 % of the room) along the longer side of the room's bounding box,
    its floor 2.5-2.9 m over the ground floor, under the room's ceiling; its slab, one space."""
    ground = next(st for st in building.storeys if st.id == "S0")
    room = Polygon(max((sp for sp in building.spaces if sp.storey_id == "S0"), key=lambda sp: sp.area_m2).outline)
    x0, y0, x1, y1 = room.bounds
    along_x = x1 - x0 >= y1 - y0
    depth = min(float(rng.uniform(1.8, 2.6)), 0.4 * min(x1 - x0, y1 - y0))
    strip = shapely_box(x0, y0, x1, y0 + depth) if along_x else shapely_box(x0, y0, x0 + depth, y1)
    gallery = room.intersection(strip)
    elevation = round(ground.elevation + float(rng.uniform(2.5, 2.9)), 2)
    height = round(ground.elevation + ground.height - elevation, 3)
    building.storeys.append(Storey(id="S0.5", name="Level 0.5", elevation=elevation, height=height,
                                   wall_band_bottom_m=elevation, wall_band_top_m=elevation + height))
    outline = _ccw_outline(gallery)
    building.slabs.append(Slab(id="SL0.5M", kind="floor", top_z=elevation, thickness=GALLERY_SLAB_M, outline=outline,
                               storey_id="S0.5"))
    building.spaces.append(Space(id="SP0.5M", storey_id="S0.5", name="Gallery", outline=outline,
                                 area_m2=float(gallery.area), height_m=height))
    building.storeys.sort(key=lambda st: st.elevation)


def _gallery_edges(truth: Building) -> list[LineString]:
    """The open edges of the gallery (slab SL0.5M): those not on a wall of the room it lies in."""
    gallery = next((sl for sl in truth.slabs if sl.id == "SL0.5M"), None)
    if gallery is None:
        return []
    room = unary_union([Polygon(sp.outline) for sp in truth.spaces if sp.storey_id == "S0"])
    open_edges = Polygon(gallery.outline).boundary.difference(room.boundary.buffer(0.01))
    return [g for g in getattr(open_edges, "geoms", [open_edges]) if g.length > 0.1]


def _lowered_floors(truth: Building, slab: Slab) -> list[Slab]:
    """The floor slabs of `slab`'s storey lying lower than it inside its outline (a garage floor
    a step down): the scene cuts them out of `slab`."""
    if slab.kind != "floor":
        return []
    return [o for o in truth.slabs if o is not slab and o.kind == "floor" and o.storey_id == slab.storey_id
            and o.top_z < slab.top_z]


def rotate_building(building: Building, angle_deg: float) -> None:
    """Rotate every plan coordinate of `building` in place about the local origin by angle_deg."""
    c, s = math.cos(math.radians(angle_deg)), math.sin(math.radians(angle_deg))

    def rot(p):
        return [c * p[0] - s * p[1], s * p[0] + c * p[1]]

    for w in building.walls:
        w.start, w.end = rot(w.start), rot(w.end)
    for slab in building.slabs:
        slab.outline = [rot(p) for p in slab.outline]
        slab.voids = [[rot(p) for p in void] for void in slab.voids]
    for sp in building.spaces:
        sp.outline = [rot(p) for p in sp.outline]


#: A roof room's walls: thickness (m).
ROOF_ROOM_WALL_M = 0.2


def _add_roof_room(building: Building, corners, t_ext: float, storeys: int, rng) -> None:
    """A room on the roof slab (storey S<storeys>, "Level <storeys>"): a rectangle 3.5-6 m along the
    façade side corners[0] -> corners[1], 3-4 m deep, 1-2 m in from that side's inner face; four
    exterior walls (the room on their left), windows and a door onto the roof, its own roof slab.
    ValueError when it does not fit on the roof."""
    a, b = np.asarray(corners[0], float), np.asarray(corners[1], float)
    side = float(np.hypot(*(b - a)))
    d = (b - a) / side
    inward = np.array([-d[1], d[0]])   # CCW axes: left of the side is inside
    roof = next(sl for sl in building.slabs if sl.kind == "roof")
    span = round(float(rng.uniform(3.5, min(6.0, side - 3.0))), 2)
    u0 = round(float(rng.uniform(1.5, side - span - 1.5)), 2)
    set_in = round(float(t_ext / 2 + rng.uniform(1.0, 2.0)), 2)
    reach = round(float(rng.uniform(3.0, 4.0)), 2)
    height = round(float(rng.uniform(2.4, 2.8)), 2)
    roof_t = round(float(rng.uniform(0.2, 0.3)), 2)
    p0 = a + d * u0 + inward * set_in
    ends = [p0, p0 + d * span, p0 + d * span + inward * reach, p0 + inward * reach]
    axes = Polygon(ends)
    if not Polygon(corners).buffer(-t_ext / 2 - 0.5).contains(axes.buffer(ROOF_ROOM_WALL_M / 2)):
        raise ValueError(f"a {span:.2f} x {reach:.2f} m roof room does not fit on the roof")
    sid, label = f"S{storeys}", str(storeys)
    elevation = roof.top_z
    building.storeys.append(Storey(id=sid, name=f"Level {storeys}", elevation=elevation, height=height,
                                   wall_band_bottom_m=elevation, wall_band_top_m=elevation + height))
    building.slabs.append(Slab(id=f"SL{storeys}R", kind="roof", top_z=round(elevation + height + roof_t, 3),
                               thickness=roof_t, storey_id=sid,
                               outline=_ccw_outline(axes.buffer(ROOF_ROOM_WALL_M / 2, join_style="mitre"))))
    walls = [Wall(id=f"W{label}-{i}", storey_id=sid, start=[float(v) for v in ends[i]],
                  end=[float(v) for v in ends[(i + 1) % 4]], thickness=ROOF_ROOM_WALL_M, base_z=elevation,
                  height=height, is_external=True) for i in range(4)]
    building.walls += walls
    building.openings += _place_openings(walls, label, rng, entrance=True)
    building.spaces += _spaces(walls, axes.buffer(-ROOF_ROOM_WALL_M / 2, join_style="mitre"), sid, label, height)


def _footprint_axes(kind, length, depth, rng) -> list[tuple[float, float]]:
    """Counter-clockwise corner points of the exterior wall axes."""
    if kind == "rect":
        return [(0.0, 0.0), (length, 0.0), (length, depth), (0.0, depth)]
    notch_x = round(float(rng.uniform(0.3, 0.45)) * length, 2)
    notch_y = round(float(rng.uniform(0.25 * depth, max(0.25 * depth, min(0.45 * depth, depth - 5.5)))), 2)
    return [(0.0, 0.0), (length, 0.0), (length, depth - notch_y), (length - notch_x, depth - notch_y),
            (length - notch_x, depth), (0.0, depth)]


def _interior_layout(corners, length, depth, spec, rng) -> list[_WallDraft]:
    """A main wall along x and cross walls from the façade to it: 3-6 rooms."""
    back_depth_limit = depth if spec.footprint == "rect" else corners[2][1]
    back_x_limit = length if spec.footprint == "rect" else corners[3][0]
    y_main = round(float(rng.uniform(0.4, 0.6)) * back_depth_limit, 2)
    if spec.footprint == "L":
        y_main = round(float(rng.uniform(2.8, max(2.8, back_depth_limit - 2.6))), 2)
    t_main = round(float(rng.uniform(max(0.15, spec.interior_thickness_range_m[0]),
                                     spec.interior_thickness_range_m[1])), 2)
    drafts = [_WallDraft(np.array([0.0, y_main]), np.array([length, y_main]), t_main, False)]
    # rooms no wider than about 9 m; 3-6 rooms in all
    min_front, min_back = int(length // 9.0), int(back_x_limit // 9.0)
    while True:
        n_front, n_back = int(rng.integers(min_front, 3)), int(rng.integers(min_back, 3))
        if 1 <= n_front + n_back <= 4:
            break
    strips = [[0.0, y_main, length, n_front], [y_main, depth, back_x_limit, n_back]]
    gap = 2.6
    tilted_strip, angle = -1, 0.0
    if spec.non_orthogonal_wall:
        # the steepest lean (smallest angle) that still leaves two rooms of `gap` width in the strip
        for k in rng.permutation(2):
            y0, y1, x_max, _ = strips[k]
            lo = max(60.0, math.degrees(math.atan2(y1 - y0, max(x_max - 2 * gap, 1e-6))))
            if lo <= 75.0:
                tilted_strip, angle = int(k), math.radians(float(rng.uniform(lo, 75.0)))
                strips[k][3] = max(1, strips[k][3])
                break
    for k, (y0, y1, x_max, n) in enumerate(strips):
        shift = (y1 - y0) / math.tan(angle) if k == tilted_strip else 0.0
        xs = _spread_positions(n, 0.0, x_max - shift, gap, rng)
        lean = 1.0 if rng.random() < 0.5 else -1.0
        for j, x in enumerate(xs):
            t = round(float(rng.uniform(*spec.interior_thickness_range_m)), 2)
            bottom, top = x, x
            if k == tilted_strip:
                if j == 0:
                    # thin, so that its square ends stay inside the walls it meets
                    t = 0.1
                    bottom, top = (x, x + shift) if lean > 0 else (x + shift, x)
                else:
                    bottom = top = x + shift
            drafts.append(_WallDraft(np.array([bottom, y0]), np.array([top, y1]), t, False))
    return drafts


def _spread_positions(n, lo, hi, min_gap, rng) -> list[float]:
    """n positions in (lo, hi), at least min_gap apart and from the ends, randomly jittered."""
    if n == 0:
        return []
    n = min(n, int((hi - lo) // min_gap) - 1)
    if n <= 0:
        return []
    slack = (hi - lo) - (n + 1) * min_gap
    gaps = rng.dirichlet(np.ones(n + 1)) * slack + min_gap
    return [round(float(v), 2) for v in lo + np.cumsum(gaps)[:-1]]


def _junctions(wall: Wall, walls: list[Wall]) -> list[tuple[float, float]]:
    """(u, half-width) of every place along `wall`'s axis that another wall touches."""
    a, d = np.asarray(wall.start), wall.direction
    out = []
    for other in walls:
        if other is wall:
            continue
        for p in (other.start, other.end):
            rel = np.asarray(p) - a
            u = float(rel @ d)
            off = abs(float(rel[0] * d[1] - rel[1] * d[0]))
            if off < 1e-6 and -1e-6 <= u <= wall.length + 1e-6:
                sin = abs(float(d[0] * other.direction[1] - d[1] * other.direction[0]))
                out.append((u, other.thickness / 2 / max(sin, 0.2)))
    return out


def _free_intervals(wall: Wall, walls: list[Wall], clearance: float) -> list[tuple[float, float]]:
    """Stretches of the axis away from junctions and ends, each as (u0, u1)."""
    blocked = [(u - h - clearance, u + h + clearance) for u, h in _junctions(wall, walls)]
    blocked += [(-1.0, clearance), (wall.length - clearance, wall.length + 1.0)]
    blocked.sort()
    free, cursor = [], -1.0
    for b0, b1 in blocked:
        if b0 > cursor:
            free.append((cursor, b0))
        cursor = max(cursor, b1)
    return [(max(a, 0.0), b) for a, b in free if b > a]


def _place_openings(walls: list[Wall], label: str, rng, *, entrance: bool, windows: bool = True) -> list[Opening]:
    """Windows in every façade span between junctions (if `windows`), an entrance door in the first
    façade wall (if `entrance`), one door per interior wall span pair."""
    openings = []
    main = next((w for w in walls if not w.is_external), None)
    for wi, wall in enumerate(walls):
        rects = []
        if wall.is_external:
            for u0, u1 in (_free_intervals(wall, walls, 0.3) if windows else []):
                span = u1 - u0
                n = 0 if span < 1.2 else (1 if span < 5.0 else 2)
                for k in range(n):
                    w = round(float(rng.uniform(0.8, min(1.6, span / n - 0.3))), 2)
                    if w < 0.8:
                        continue
                    slot0 = u0 + k * span / n
                    start = slot0 + float(rng.uniform(0.1, max(0.1, span / n - w - 0.1)))
                    rects.append(("window", start, w, round(float(rng.uniform(1.2, 1.5)), 2),
                                  round(float(rng.uniform(0.8, 1.0)), 2)))
            if entrance and wi == 0:
                rects = _add_door_replacing(rects, wall, walls, rng, width_range=(1.0, 1.2))
        elif wall is main:
            # one door in every span between cross walls
            for u0, u1 in _free_intervals(wall, walls, 0.15):
                if u1 - u0 >= 1.2:
                    rects.append(_door_in(u0, u1, rng))
        else:
            free = [iv for iv in _free_intervals(wall, walls, 0.15) if iv[1] - iv[0] >= 1.2]
            if free:
                rects.append(_door_in(*max(free, key=lambda iv: iv[1] - iv[0]), rng))
        rects.sort(key=lambda r: r[1])
        for j, (kind, u, w, h, sill) in enumerate(rects):
            h = min(h, wall.height - sill - 0.15)
            openings.append(Opening(id=f"O{label}-{wi}-{j}", wall_id=wall.id, kind=kind, u_start_m=round(u, 3),
                                    width_m=w, height_m=round(h, 2), sill_m=sill))
    return openings


def _door_in(u0, u1, rng):
    w = round(float(rng.uniform(0.8, min(1.0, u1 - u0 - 0.2))), 2)
    start = u0 + float(rng.uniform(0.1, max(0.1, u1 - u0 - w - 0.1)))
    return ("door", start, w, round(float(rng.uniform(2.0, 2.2)), 2), 0.0)


def _add_door_replacing(rects, wall, walls, rng, width_range):
    """An entrance door in the widest free span of the façade wall, replacing a window there."""
    u0, u1 = max(_free_intervals(wall, walls, 0.3), key=lambda iv: iv[1] - iv[0])
    if u1 - u0 < width_range[0] + 0.2:
        return rects
    w = round(float(rng.uniform(width_range[0], min(width_range[1], u1 - u0 - 0.2))), 2)
    centre = (u0 + u1) / 2
    kept = [r for r in rects if r[1] + r[2] < u0 - 1e-9 or r[1] > u1 + 1e-9]
    return kept + [("door", centre - w / 2, w, round(float(rng.uniform(2.1, 2.3)), 2), 0.0)]


def _spaces(walls: list[Wall], inner: Polygon, sid: str, s: str, height: float) -> list[Space]:
    """Rooms: the footprint's clear interior minus the interior walls' bodies."""
    bodies = [LineString([w.start, w.end]).buffer(w.thickness / 2, cap_style="flat")
              for w in walls if not w.is_external]
    rooms = inner.difference(unary_union(bodies)) if bodies else inner
    polys = [g for g in getattr(rooms, "geoms", [rooms]) if g.area > 0.5]
    polys.sort(key=lambda p: (round(p.centroid.y, 1), p.centroid.x))
    return [Space(id=f"SP{s}-{k}", storey_id=sid, name=f"Room {s}.{k + 1}", outline=_ccw_outline(p),
                  area_m2=float(p.area), height_m=height) for k, p in enumerate(polys)]


def _ccw_outline(poly: Polygon) -> list[list[float]]:
    poly = shapely.geometry.polygon.orient(shapely.simplify(poly, 1e-6), 1.0)
    return [[round(float(x), 6), round(float(y), 6)] for x, y in list(poly.exterior.coords)[:-1]]


# ------------------------------------------------------------------------------------------
# Scene: oriented boxes
# ------------------------------------------------------------------------------------------
@dataclass
class Scene:
    """Oriented boxes. centres (K, 3); axes (K, 3, 3): rows are each box's unit axes in the local
    frame; half_sizes (K, 3) m along those axes; material (K,) SOLID or GLASS; labels: what each
    box is ("wall W0-1", "glass O0-1-0", "slab SL0", "terrain", "table", ...)."""

    centres: np.ndarray
    axes: np.ndarray
    half_sizes: np.ndarray
    material: np.ndarray
    labels: list[str] = field(default_factory=list)

    def __len__(self) -> int:
        return len(self.centres)


class _SceneBuilder:
    def __init__(self):
        self.c, self.a, self.h, self.m, self.labels = [], [], [], [], []

    def add(self, centre, axes, half, label, material=SOLID):
        self.c.append(np.asarray(centre, float))
        self.a.append(np.asarray(axes, float))
        self.h.append(np.asarray(half, float))
        self.m.append(material)
        self.labels.append(label)

    def add_plan_box(self, centre_xy, direction_xy, length, depth, z0, z1, label, material=SOLID):
        """A box standing on the floor: length along direction_xy, depth across, from z0 to z1."""
        d = np.asarray(direction_xy, float) / np.hypot(*direction_xy)
        axes = [[d[0], d[1], 0.0], [-d[1], d[0], 0.0], [0.0, 0.0, 1.0]]
        self.add([centre_xy[0], centre_xy[1], (z0 + z1) / 2], axes, [length / 2, depth / 2, (z1 - z0) / 2],
                 label, material)

    def scene(self) -> Scene:
        return Scene(np.array(self.c).reshape(-1, 3), np.array(self.a).reshape(-1, 3, 3),
                     np.array(self.h).reshape(-1, 3), np.array(self.m, dtype=np.int8), self.labels)


def make_scene(truth: Building, spec: BuildingSpec | None = None) -> Scene:
    """The boxes a scanner sees for `truth`: walls cut around openings, glass, slabs, terrain, plus
    what spec asks for (placed from spec.seed): closed and open door leaves, furniture, lamps,
    clutter, outdoor objects and a neighbour's facade, a sloping or raised terrain that stops at
    foundation walls, parapets. spec None: none of those."""
    spec = spec or BuildingSpec(furniture=False, ceiling_lamps=False)
    sb = _SceneBuilder()
    closing = np.random.default_rng([spec.seed, 11])
    leaves = np.random.default_rng([spec.seed, 43])
    framing = np.random.default_rng([spec.seed, 53])
    for wall in truth.walls:
        openings = truth.openings_of(wall.id)
        # two draws for every opening whatever its kind: a larger fraction closes the same doors and more
        draws = [closing.random(2) for _ in openings]
        closed = {o.id: (1.0 if side < 0.5 else -1.0) for o, (shut, side) in zip(openings, draws)
                  if o.kind == "door" and shut < spec.closed_door_fraction}
        frames = None
        if spec.window_frames:
            # one depth for the frames of a wall: they are one product set in one construction
            reach = max(wall.thickness / 2 - FRAME_DEPTH_M / 2, 0.0)
            across = float(framing.uniform(-reach, reach))
            frames = {o.id: across for o in openings if o.kind == "window"}
        _add_wall_pieces(sb, wall, openings, closed, frames=frames)
        if spec.open_door_fraction > 0:
            for o in openings:
                # three draws for every door: whether it is open, its angle and its hinge and swing sides
                shut, angle, sides = leaves.random(), leaves.uniform(5.0, 175.0), leaves.integers(0, 4)
                if o.kind == "door" and o.id not in closed and shut < spec.open_door_fraction:
                    _add_open_leaf(sb, wall, o, float(angle), hinge_at_end=bool(sides & 1),
                                   side=1.0 - 2.0 * (sides >> 1))
    for slab in truth.slabs:
        poly = Polygon(slab.outline, slab.voids)
        for lower in _lowered_floors(truth, slab):
            poly = poly.difference(Polygon(lower.outline))
            # the step's face, from the lower floor up, round the room
            _add_outline_band(sb, lower.outline, 0.05, lower.top_z, slab.top_z, f"step {lower.id}")
        for piece in _rectangles_of(poly):
            centre, direction, length, width = piece
            sb.add_plan_box(centre, direction, length, width, slab.bottom_z, slab.top_z, f"slab {slab.id}")
        if slab.voids:
            _add_stairs(sb, truth, slab)
    for edge in _gallery_edges(truth):
        height, thick = GALLERY_BALUSTRADE_M
        top = next(sl for sl in truth.slabs if sl.id == "SL0.5M").top_z
        for a, b in zip(edge.coords[:-1], edge.coords[1:]):
            a, b = np.asarray(a), np.asarray(b)
            sb.add_plan_box((a + b) / 2, b - a, float(np.hypot(*(b - a))), thick, top, top + height, "balustrade")
    site = np.random.default_rng([spec.seed, 41])
    plane = _terrain_plane(truth, spec, site)
    if plane is not None and not _stands_in_terrain(spec):
        poly = Polygon(truth.slabs[0].outline)
        centre, direction, length, width = _rectangles_of(shapely.oriented_envelope(poly))[0]
        z_top = plane[0]
        sb.add_plan_box(centre, direction, length + 40, width + 40, z_top - 0.5, z_top, "terrain")
    elif plane is not None:
        _add_terrain_around(sb, truth, plane)
        _add_foundations(sb, truth, plane)
    if spec.parapet_height_m > 0:
        for slab in truth.slabs:
            if slab.kind == "roof":
                _add_outline_band(sb, slab.outline, 0.2, slab.top_z, slab.top_z + spec.parapet_height_m, "parapet")
    rng = np.random.default_rng([spec.seed, 7])
    if spec.furniture:
        _add_furniture(sb, truth, rng)
    if spec.ceiling_lamps:
        _add_lamps(sb, truth, rng)
    clutter = np.random.default_rng([spec.seed, 47])
    if spec.clutter_per_room > 0:
        _add_clutter(sb, truth, spec.clutter_per_room, clutter)
    if plane is not None and (spec.outdoor_objects or spec.neighbour_distance_m is not None):
        _add_outdoor(sb, truth, spec, plane, clutter)
    return sb.scene()


#: Stairs in a stairwell: the most a step rises (m); the balustrade's height and thickness (m).
STEP_RISE_M = 0.18
BALUSTRADE_M = (1.0, 0.05)


def _add_stairs(sb: _SceneBuilder, truth: Building, slab: Slab) -> None:
    """In each (rectangular) void of `slab`: a flight of solid steps along the void's long side from
    the floor of the storey below up to the slab's top, and a balustrade on the slab round the
    void's other three sides."""
    storey = truth.storey(slab.storey_id)
    floor_below = max(st.elevation for st in truth.storeys if st.elevation < storey.elevation)
    for void in slab.voids:
        centre, direction, length, width = _rectangles_of(shapely.oriented_envelope(Polygon(void)))[0]
        if width > length:
            direction, length, width = np.array([-direction[1], direction[0]]), width, length
        normal = np.array([-direction[1], direction[0]])
        risers = int(math.ceil((slab.top_z - floor_below) / STEP_RISE_M))
        run = length / (risers - 1)  # the last riser climbs onto the slab at the void's edge
        for k in range(risers - 1):
            along = -length / 2 + (k + 0.5) * run
            sb.add_plan_box(centre + along * direction, direction, run, width, floor_below,
                            floor_below + (k + 1) * (slab.top_z - floor_below) / risers, "stair")
        height, thick = BALUSTRADE_M
        for at, side, side_length in ((-length / 2 * direction, normal, width),     # over the flight's foot
                                      (width / 2 * normal, direction, length), (-width / 2 * normal, direction, length)):
            sb.add_plan_box(centre + at, side, side_length, thick, slab.top_z, slab.top_z + height, "balustrade")


def _stands_in_terrain(spec: BuildingSpec) -> bool:
    """True when the terrain must stop at the building (it would otherwise cut through it)."""
    return (spec.foundation_walls or spec.basement or spec.split_level or spec.terrain_slope_pct != 0
            or spec.terrain_drop_m < 0)


def _terrain_plane(truth: Building, spec: BuildingSpec, rng) -> tuple[float, np.ndarray, np.ndarray] | None:
    """The terrain as a plane: (z at the building's centre, that centre (2,), gradient (2,) in m/m)
    spec.terrain_drop_m below the ground floor's top, rising spec.terrain_slope_pct along one of the
    building's axes (drawn from rng); None for a building without slabs."""
    if not truth.slabs:
        return None
    ground = next((sl for sl in truth.slabs if sl.storey_id == "S0"), truth.slabs[0])
    outline = np.asarray(ground.outline, float)
    centre = np.asarray(Polygon(outline).centroid.coords[0])
    gradient = np.zeros(2)
    if spec.terrain_slope_pct:
        edge = outline[1] - outline[0]
        axis = edge / np.hypot(*edge)
        axis = [axis, np.array([-axis[1], axis[0]])][int(rng.integers(0, 2))] * (1.0 if rng.random() < 0.5 else -1.0)
        gradient = axis * spec.terrain_slope_pct / 100.0
    return ground.top_z - spec.terrain_drop_m, centre, gradient


def _plane_z(plane, xy) -> np.ndarray:
    z0, centre, gradient = plane
    return z0 + (np.asarray(xy, float) - centre) @ gradient


def _add_terrain_around(sb: _SceneBuilder, truth: Building, plane, reach_m: float = 20.0,
                        thickness_m: float = 0.5) -> None:
    """The terrain plane from the building's slab outlines out to reach_m beyond them, as tilted boxes
    on the grid of the outlines' corner lines (in the frame of the first slab's first edge)."""
    edge = np.asarray(truth.slabs[0].outline[1], float) - np.asarray(truth.slabs[0].outline[0], float)
    d = edge / np.hypot(*edge)
    n = np.array([-d[1], d[0]])
    plan = unary_union([Polygon(sl.outline) for sl in truth.slabs])
    corners = np.concatenate([np.asarray(sl.outline, float) for sl in truth.slabs])
    xs, ys = np.unique(np.round(corners @ d, 6)), np.unique(np.round(corners @ n, 6))
    xs = np.r_[xs[0] - reach_m, xs, xs[-1] + reach_m]
    ys = np.r_[ys[0] - reach_m, ys, ys[-1] + reach_m]
    _, _, gradient = plane
    normal = np.array([-gradient[0], -gradient[1], 1.0])
    normal /= np.linalg.norm(normal)
    axes = []
    for plan_axis in (d, n):  # each plan axis lifted into the plane
        v = np.array([plan_axis[0], plan_axis[1], 0.0])
        v -= (v @ normal) * normal
        axes.append(v / np.linalg.norm(v))
    box_axes = np.array([axes[0], np.cross(normal, axes[0]), normal])
    plan_scale = [np.hypot(*box_axes[j, :2]) for j in (0, 1)]
    for xa, xb in zip(xs[:-1], xs[1:]):
        for ya, yb in zip(ys[:-1], ys[1:]):
            mid = d * (xa + xb) / 2 + n * (ya + yb) / 2
            if plan.contains(Point(mid)):
                continue
            top = np.array([mid[0], mid[1], float(_plane_z(plane, mid))])
            half = [(xb - xa) / 2 / plan_scale[0], (yb - ya) / 2 / plan_scale[1], thickness_m / 2]
            sb.add(top - normal * thickness_m / 2, box_axes, half, "terrain")


def _add_foundations(sb: _SceneBuilder, truth: Building, plane, depth_m: float = 0.3) -> None:
    """Foundation walls under every lowest floor slab ("floor") down to 0.3 m below the lowest
    terrain along its outline, flush with the slab's edge, where the terrain lies below the slab."""
    for slab in truth.slabs:
        if slab.kind != "floor":
            continue
        low = float(np.min(_plane_z(plane, np.asarray(slab.outline, float)))) - 0.3
        if low < slab.bottom_z:
            _add_outline_band(sb, slab.outline, depth_m, low, slab.bottom_z, "foundation")


def _add_outline_band(sb: _SceneBuilder, outline, depth_m: float, z0: float, z1: float, label: str) -> None:
    """Boxes depth_m wide inside every edge of a counter-clockwise outline, from z0 to z1 (a parapet,
    a foundation wall), their outer faces on the outline."""
    pts = np.asarray(outline, float)
    for a, b in zip(pts, np.roll(pts, -1, axis=0)):
        length = float(np.hypot(*(b - a)))
        if length < 1e-6:
            continue
        d = (b - a) / length
        inward = np.array([-d[1], d[0]])
        sb.add_plan_box((a + b) / 2 + inward * depth_m / 2, d, length, depth_m, z0, z1, label)


def _add_open_leaf(sb: _SceneBuilder, wall: Wall, o: Opening, angle_deg: float, *, hinge_at_end: bool,
                   side: float, leaf_thickness_m: float = 0.04) -> None:
    """A door leaf standing open by angle_deg (0 = shut flush with the face) on its hinge at the
    opening's start or end jamb, on the face of `side` (+1: +normal, -1: -normal)."""
    d, normal = wall.direction, wall.normal
    u_hinge = o.u_start_m + o.width_m if hinge_at_end else o.u_start_m
    hinge = np.asarray(wall.start, float) + d * u_hinge + normal * side * wall.thickness / 2
    towards = -d if hinge_at_end else d  # from the hinge across the opening
    a = math.radians(angle_deg)
    leaf_dir = towards * math.cos(a) + normal * side * math.sin(a)
    width = o.width_m - 0.02
    across = np.array([-leaf_dir[1], leaf_dir[0]])
    offset = leaf_thickness_m / 2 if across @ (normal * side) > 0 else -leaf_thickness_m / 2
    centre = hinge + leaf_dir * width / 2 + across * offset  # the leaf lies on the face's side of its hinge line
    z0 = wall.base_z + o.sill_m
    sb.add_plan_box(centre, leaf_dir, width, leaf_thickness_m, z0 + 0.01, z0 + o.height_m - 0.01, f"leaf {o.id}")


def _add_wall_pieces(sb: _SceneBuilder, wall: Wall, openings: list[Opening],
                     closed_doors: dict[str, float] | None = None, leaf_thickness_m: float = 0.04,
                     frames: dict[str, float] | None = None) -> None:
    """Solid pieces of a wall around its openings, a glass pane in each window, and a leaf in each
    door of `closed_doors` (opening id -> +1 / -1: flush with the face on the side of +normal /
    -normal), `leaf_thickness_m` thick. A window in `frames` (opening id -> offset of the frame's
    centre from the axis along +normal, m) has its glass in a frame there; the others a bare pane
    on the axis."""
    frames = frames or {}
    closed_doors = closed_doors or {}
    d = wall.direction
    ext = wall.thickness / 2 if wall.is_external else 0.0  # façade walls fill their corners
    u_lo, u_hi = -ext, wall.length + ext
    z0, z1 = wall.base_z, wall.base_z + wall.height
    start = np.asarray(wall.start, float)

    def piece(ua, ub, za, zb, label=f"wall {wall.id}", material=SOLID, depth=wall.thickness, across_m=0.0):
        if ub - ua > 1e-6 and zb - za > 1e-6:
            sb.add_plan_box(start + d * (ua + ub) / 2 + wall.normal * across_m, d, ub - ua, depth, za, zb,
                            label, material)

    cursor = u_lo
    for o in sorted(openings, key=lambda o: o.u_start_m):
        oa, ob = o.u_start_m, o.u_start_m + o.width_m
        bottom, top = z0 + o.sill_m, z0 + o.sill_m + o.height_m
        piece(cursor, oa, z0, z1)
        piece(oa, ob, z0, bottom)
        piece(oa, ob, top, z1)
        if o.kind == "window" and o.id in frames:
            across, w = frames[o.id], FRAME_WIDTH_M
            for ua, ub, za, zb in ((oa, oa + w, bottom, top), (ob - w, ob, bottom, top),
                                   (oa + w, ob - w, bottom, bottom + w), (oa + w, ob - w, top - w, top)):
                piece(ua, ub, za, zb, f"frame {o.id}", depth=FRAME_DEPTH_M, across_m=across)
            piece(oa + w, ob - w, bottom + w, top - w, f"glass {o.id}", GLASS, depth=0.02, across_m=across)
        elif o.kind == "window":
            piece(oa, ob, bottom, top, f"glass {o.id}", GLASS, depth=0.02)
        elif o.id in closed_doors:
            piece(oa, ob, bottom, top, f"leaf {o.id}", depth=leaf_thickness_m,
                  across_m=closed_doors[o.id] * (wall.thickness - leaf_thickness_m) / 2)
        cursor = ob
    piece(cursor, u_hi, z0, z1)


def _rectangles_of(poly: Polygon) -> list[tuple[np.ndarray, np.ndarray, float, float]]:
    """Cover an orthogonal polygon (rectangle or L in any rotation, with orthogonal holes parallel
    to it) by rectangles: (centre_xy, direction_xy, length, width) each."""
    coords = np.asarray(poly.exterior.coords)[:-1]
    edge = coords[1] - coords[0]
    direction = edge / np.hypot(*edge)
    normal = np.array([-direction[1], direction[0]])
    local = np.c_[coords @ direction, coords @ normal]
    holes = [np.c_[ring @ direction, ring @ normal] for ring in (np.asarray(r.coords)[:-1] for r in poly.interiors)]
    local_poly = Polygon(local, holes)
    xs = np.unique(np.round(np.concatenate([local[:, 0]] + [h[:, 0] for h in holes]), 6))
    # with holes, each strip is cut a little inside its (rounded) edges, so that no sliver joins the
    # parts either side of a hole; the parts then take the strip's own edges
    inset = 1e-6 if holes else 0.0
    out = []
    for xa, xb in zip(xs[:-1], xs[1:]):
        strip = local_poly.intersection(shapely_box(xa + inset, local[:, 1].min() - 1, xb - inset,
                                                    local[:, 1].max() + 1))
        # only the strip's area counts: an edge on the cut line comes back as a line that would widen the bounds
        parts = [g for g in getattr(strip, "geoms", [strip]) if g.geom_type == "Polygon" and g.area > 1e-9]
        if not parts:
            continue
        merged = shapely.union_all(parts)
        for piece in getattr(merged, "geoms", [merged]):  # a strip across a hole: the parts either side
            x0, y0, x1, y1 = piece.bounds
            if holes:
                x0, x1 = xa, xb
            cx, cy = (x0 + x1) / 2, (y0 + y1) / 2
            out.append((cx * direction + cy * normal, direction, x1 - x0, y1 - y0))
    return out


def _add_furniture(sb: _SceneBuilder, truth: Building, rng) -> None:
    """Per room: cabinets and shelves against walls, a table on legs; never in front of a door,
    tall pieces never in front of a window."""
    for space in truth.spaces:
        storey = truth.storey(space.storey_id)
        z = storey.elevation
        room = Polygon(space.outline)
        keep_clear_door, keep_clear_window = _opening_zones(truth, storey.id)
        taken = [keep_clear_door]
        _add_against_walls(sb, space, taken, keep_clear_window, z, rng, (1, 4))
        _add_table(sb, room, taken, z, rng)


def _add_against_walls(sb: _SceneBuilder, space: Space, taken: list, keep_clear_window, z: float, rng,
                       count_range: tuple[int, int]) -> None:
    """Cabinets, shelves and sideboards against the room's edges, rng.integers(*count_range) of them,
    each off the `taken` areas (extended by what it occupies) and, if tall, off the windows' zone."""
    room = Polygon(space.outline)
    edges = np.asarray(space.outline + space.outline[:1])
    order = rng.permutation(len(edges) - 1)
    n_against = int(rng.integers(*count_range))
    placed = 0
    for i in order:
        if placed >= n_against:
            break
        a, b = edges[i], edges[i + 1]
        seg = b - a
        seg_len = float(np.hypot(*seg))
        if seg_len < 1.5:
            continue
        kind = ["cabinet", "shelf", "sideboard"][int(rng.integers(0, 3))]
        width = float(rng.uniform(0.8, min(2.0, seg_len - 0.4)))
        depth, height = {"cabinet": (0.6, float(rng.uniform(1.8, 2.1))),
                         "shelf": (0.4, float(rng.uniform(1.8, 2.2))),
                         "sideboard": (0.5, float(rng.uniform(0.7, 0.9)))}[kind]
        direction = seg / seg_len
        inward = np.array([-direction[1], direction[0]])  # outline is CCW: left is inside
        for _ in range(10):
            u = float(rng.uniform(0.2 + width / 2, seg_len - 0.2 - width / 2))
            centre = a + direction * u + inward * (depth / 2 + 0.02)
            foot = _plan_rect(centre, direction, width, depth)
            blocked = any(foot.intersects(t) for t in taken)
            if height > 1.0 and foot.intersects(keep_clear_window):
                blocked = True
            if not blocked and room.buffer(1e-6).contains(foot):
                sb.add_plan_box(centre, direction, width, depth, z, z + height, kind)
                taken.append(foot.buffer(0.3))
                placed += 1
                break


def _add_clutter(sb: _SceneBuilder, truth: Building, per_room: int, rng) -> None:
    """Per room: 1-2 more shelves or cabinets against walls and `per_room` pieces at any angle
    (desks with side panels, chairs, free-standing shelves, cabinets), off the door zones and the
    furniture already there; tall pieces off the windows' zone."""
    for space in truth.spaces:
        storey = truth.storey(space.storey_id)
        z = storey.elevation
        room = Polygon(space.outline)
        keep_clear_door, keep_clear_window = _opening_zones(truth, storey.id)
        taken = [keep_clear_door] + _footprints_between(sb, z, z + storey.height)
        _add_against_walls(sb, space, taken, keep_clear_window, z, rng, (1, 3))
        inside = room.buffer(-0.05)
        x0, y0, x1, y1 = room.bounds
        for _ in range(per_room):
            kind = ["desk", "chair", "chair", "shelf", "cabinet"][int(rng.integers(0, 5))]
            length, depth, height = {"desk": (rng.uniform(1.2, 1.8), rng.uniform(0.6, 0.8), rng.uniform(0.72, 0.76)),
                                     "chair": (0.45, 0.45, rng.uniform(0.8, 0.95)),
                                     "shelf": (rng.uniform(0.8, 2.0), rng.uniform(0.3, 0.4), rng.uniform(1.5, 2.2)),
                                     "cabinet": (rng.uniform(0.8, 1.2), rng.uniform(0.5, 0.6), rng.uniform(0.8, 2.0))
                                     }[kind]
            angle = float(rng.uniform(0, np.pi))
            direction = np.array([np.cos(angle), np.sin(angle)])
            for _ in range(15):
                centre = np.array([rng.uniform(x0, x1), rng.uniform(y0, y1)])
                foot = _plan_rect(centre, direction, length, depth)
                if not inside.contains(foot) or any(foot.intersects(t) for t in taken):
                    continue
                if height > 1.0 and foot.intersects(keep_clear_window):
                    continue
                _add_piece(sb, kind, centre, direction, float(length), float(depth), z, float(height))
                taken.append(foot.buffer(0.1))
                break


def _add_piece(sb: _SceneBuilder, kind: str, centre, direction, length: float, depth: float, z: float,
               height: float) -> None:
    """One piece of furniture standing on the floor at z: a desk (top on two side panels), a chair
    (seat on a post, back), or a solid shelf or cabinet."""
    normal = np.array([-direction[1], direction[0]])
    if kind == "desk":
        sb.add_plan_box(centre, direction, length, depth, z + height - 0.03, z + height, "desk")
        for sx in (-1, 1):
            sb.add_plan_box(centre + direction * sx * (length / 2 - 0.015), direction, 0.03, depth, z,
                            z + height - 0.03, "desk side")
    elif kind == "chair":
        seat = z + 0.45
        sb.add_plan_box(centre, direction, length, depth, seat - 0.05, seat, "chair")
        sb.add_plan_box(centre, direction, 0.05, 0.05, z, seat - 0.05, "chair post")
        sb.add_plan_box(centre - normal * (depth / 2 - 0.02), direction, length, 0.04, seat, z + height, "chair back")
    else:
        sb.add_plan_box(centre, direction, length, depth, z, z + height, kind)


def _footprints_between(sb: _SceneBuilder, z0: float, z1: float) -> list[Polygon]:
    """Plan rectangles of the upright furniture boxes built so far that stand between z0 and z1."""
    out = []
    for c, axes, half, label in zip(sb.c, sb.a, sb.h, sb.labels):
        if label in FURNITURE_LABELS and z0 - 1e-6 <= c[2] - half[2] and c[2] + half[2] <= z1 + 1e-6:
            out.append(_plan_rect(c[:2], axes[0, :2], 2 * half[0], 2 * half[1]))
    return out


#: Labels of the furniture boxes (make_scene's furniture and clutter).
FURNITURE_LABELS = frozenset({"cabinet", "shelf", "sideboard", "table", "table leg", "desk", "desk side", "chair",
                              "chair post", "chair back"})


def _add_outdoor(sb: _SceneBuilder, truth: Building, spec: BuildingSpec, plane, rng) -> None:
    """Outdoor objects standing on the terrain plane: if spec.outdoor_objects 1-3 hedges, 1-3 parked
    vehicles and 1-2 fences 1.2-12 m from the building's plan, at any angle (hedges and fences mostly
    parallel to a side); and a neighbour's facade spec.neighbour_distance_m from one side."""
    plan = unary_union([Polygon(sl.outline) for sl in truth.slabs])
    edge = np.asarray(truth.slabs[0].outline[1], float) - np.asarray(truth.slabs[0].outline[0], float)
    d = edge / np.hypot(*edge)
    n = np.array([-d[1], d[0]])
    taken = [plan.buffer(1.2)]
    reach = plan.buffer(12.0)

    def place(length, depth, height, label, parallel):
        for _ in range(30):
            if parallel:
                direction = [d, n][int(rng.integers(0, 2))]
            else:
                a = rng.uniform(0, np.pi)
                direction = np.array([np.cos(a), np.sin(a)])
            x0, y0, x1, y1 = reach.bounds
            centre = np.array([rng.uniform(x0, x1), rng.uniform(y0, y1)])
            foot = _plan_rect(centre, direction, length, depth)
            if reach.contains(foot) and not any(foot.intersects(t) for t in taken):
                corners = np.asarray(foot.exterior.coords)[:-1]
                ground = _plane_z(plane, corners)
                # sunk to the lowest corner's ground, so that no corner floats on a slope
                _add_outdoor_box(sb, label, centre, direction, length, depth, float(ground.min()), height)
                taken.append(foot.buffer(0.5))
                return

    if spec.neighbour_distance_m is not None:
        outline = np.asarray(truth.slabs[0].outline, float)
        local = np.c_[outline @ d, outline @ n]
        k = int(rng.integers(0, 4))  # which side of the building's bounding rectangle
        across, along, col = (n, d, 1) if k < 2 else (d, n, 0)
        sign = 1.0 if k % 2 == 0 else -1.0
        # the facade's near face spec.neighbour_distance_m from the building's outermost point
        offset = (local[:, col].max() if sign > 0 else local[:, col].min()) + sign * (spec.neighbour_distance_m + 0.2)
        span = local[:, 1 - col]
        length = float(span.max() - span.min()) + float(rng.uniform(2.0, 10.0))
        centre = along * (span.max() + span.min()) / 2 + across * offset
        corners = np.asarray(_plan_rect(centre, along, length, 0.4).exterior.coords)[:-1]
        ground = float(_plane_z(plane, corners).min()) - 0.3
        _add_outdoor_box(sb, "neighbour facade", centre, along, length, 0.4, ground, float(rng.uniform(6.0, 10.0)))
        # the other objects stand between the building and the facade
        near_side = _plan_rect(centre - across * sign * 500.2, along, 2000.0, 1000.0)
        reach = reach.intersection(near_side)
    if spec.outdoor_objects:
        for _ in range(int(rng.integers(1, 4))):
            place(rng.uniform(3.0, 10.0), rng.uniform(0.6, 1.2), rng.uniform(0.8, 2.0), "hedge", rng.random() < 0.7)
        for _ in range(int(rng.integers(1, 4))):
            place(rng.uniform(4.2, 4.8), rng.uniform(1.7, 1.9), rng.uniform(1.4, 1.6), "vehicle", False)
        for _ in range(int(rng.integers(1, 3))):
            place(rng.uniform(5.0, 15.0), 0.03, rng.uniform(1.0, 1.8), "fence", rng.random() < 0.7)


def _add_outdoor_box(sb: _SceneBuilder, label: str, centre, direction, length, depth, ground_z, height) -> None:
    """An outdoor object on the ground at ground_z; a vehicle is a body with a narrower cabin on top."""
    if label == "vehicle":
        sb.add_plan_box(centre, direction, length, depth, ground_z + 0.3, ground_z + 0.95, "vehicle")
        sb.add_plan_box(centre - direction * 0.2, direction, length * 0.55, depth - 0.1, ground_z + 0.95,
                        ground_z + height, "vehicle cabin")
    else:
        sb.add_plan_box(centre, direction, length, depth, ground_z, ground_z + height, label)


def _add_table(sb, room: Polygon, taken, z, rng) -> None:
    """A table (top on four legs) somewhere free in the room."""
    length, width = float(rng.uniform(1.2, 2.0)), float(rng.uniform(0.7, 1.0))
    core = room.buffer(-0.9)
    if core.is_empty:
        return
    x0, y0, x1, y1 = core.bounds
    angle = float(rng.uniform(0, np.pi))
    direction = np.array([np.cos(angle), np.sin(angle)])
    for _ in range(20):
        centre = np.array([rng.uniform(x0, x1), rng.uniform(y0, y1)])
        foot = _plan_rect(centre, direction, length, width)
        if room.buffer(-0.5).contains(foot) and not any(foot.intersects(t) for t in taken):
            top = z + 0.75
            sb.add_plan_box(centre, direction, length, width, top - 0.04, top, "table")
            normal = np.array([-direction[1], direction[0]])
            for sx in (-1, 1):
                for sy in (-1, 1):
                    leg = centre + direction * sx * (length / 2 - 0.06) + normal * sy * (width / 2 - 0.06)
                    sb.add_plan_box(leg, direction, 0.05, 0.05, z, top - 0.04, "table leg")
            taken.append(foot.buffer(0.6))
            return


def _opening_zones(truth: Building, storey_id: str):
    """Plan areas to keep free: 1 m in front of doors on both sides; 0.7 m in front of windows."""
    doors, windows = [], []
    for wall in truth.walls_of(storey_id):
        d = wall.direction
        for o in truth.openings_of(wall.id):
            centre = np.asarray(wall.start) + d * o.u_center_m
            reach = 1.0 if o.kind == "door" else 0.7
            rect = _plan_rect(centre, d, o.width_m + 0.2, wall.thickness + 2 * reach)
            (doors if o.kind == "door" else windows).append(rect)
    return unary_union(doors) if doors else Polygon(), unary_union(windows) if windows else Polygon()


def _plan_rect(centre, direction, length, width) -> Polygon:
    d = np.asarray(direction, float)
    n = np.array([-d[1], d[0]])
    c = np.asarray(centre, float)
    pts = [c + sx * d * length / 2 + sy * n * width / 2 for sx, sy in ((-1, -1), (1, -1), (1, 1), (-1, 1))]
    return Polygon(pts)


def _add_lamps(sb: _SceneBuilder, truth: Building, rng) -> None:
    """1-2 ceiling lamps per room: 0.6 m panels 0-0.4 m below the ceiling."""
    for space in truth.spaces:
        storey = truth.storey(space.storey_id)
        ceiling = storey.elevation + storey.height
        core = Polygon(space.outline).buffer(-0.8)
        if core.is_empty:
            continue
        x0, y0, x1, y1 = core.bounds
        for _ in range(int(rng.integers(1, 3))):
            for _ in range(20):
                p = Point(rng.uniform(x0, x1), rng.uniform(y0, y1))
                if core.contains(p):
                    drop = float(rng.uniform(0.0, 0.4))
                    sb.add_plan_box([p.x, p.y], [1.0, 0.0], 0.6, 0.6, ceiling - drop - 0.06, ceiling - drop, "lamp")
                    if drop > 0.01:
                        sb.add_plan_box([p.x, p.y], [1.0, 0.0], 0.01, 0.01, ceiling - drop, ceiling, "lamp cord")
                    break


# ------------------------------------------------------------------------------------------
# Scanner
# ------------------------------------------------------------------------------------------
@dataclass
class ScanSpec:
    """How the building is scanned.

    seed: station placement and noise; stations_per_room: 1-3 stations in every room;
    outside_stations: stations 5-10 m in front of the façade; inside_only_rooms_fraction: fraction
    of the façade sides with no outside station, so the rooms behind them are scanned from inside
    only and their exterior walls are one-sided; angular_step_deg: the scanner's constant angular
    step in azimuth and elevation; range_noise_m: standard deviation of the range noise;
    min_range_m / max_range_m: returns nearer / farther are dropped; glass_return_fraction:
    fraction of rays that return from glass (the rest pass through); scanner_height_m: above the
    floor (or terrain); elevation_min_deg: lowest ray (the tripod hides the rest);
    outside_distance_m: (min, max) distance of outside stations from the façade;
    outside_spacing_m: one outside station per this much façade length.

    Survey realism (all off by default):
    outside_raised_fraction: share of the outside stations on a mast or a neighbour's balcony,
    outside_raised_height_m (min, max) above the terrain instead of scanner_height_m, so that they
    look at the upper storeys' façades; range_noise_per_m: range noise standard deviation added per
    metre of range (m/m); range_half_return_m: range (m) at which half of the returns are lost
    (dark or distant surfaces; None: every return kept), the kept share is 0.5 ** ((r / R) ** 2);
    coarse_station_fraction: share of the stations swept at coarse_step_factor times the angular
    step (quick scans); mixed_pixel_probability: chance that a ray at a depth edge (a neighbour in
    the sweep lies mixed_pixel_min_gap_m or more farther) returns a range between foreground and
    background; registration_error_m: standard deviation (m) of each station's translation error in
    plan (half of it vertically), registration_error_deg: of its rotation about z (a third of it as
    tilt), station 0 being the reference (see `registration_errors`); stray_points: returns at
    stray_range_m (min, max) from a station (reflections, a tree, a distant building);
    origin_glitch_points: points at the survey coordinates (0, 0, 0), i.e. at -origin in the local
    frame (a converter writing a failed return as zero).
    """

    seed: int = 0
    stations_per_room: int = 1
    outside_stations: bool = True
    inside_only_rooms_fraction: float = 0.0
    angular_step_deg: float = 0.5
    range_noise_m: float = 0.002
    min_range_m: float = 0.6
    max_range_m: float = 30.0
    glass_return_fraction: float = 0.03
    scanner_height_m: float = 1.5
    elevation_min_deg: float = -60.0
    outside_distance_m: tuple[float, float] = (5.0, 10.0)
    outside_spacing_m: float = 9.0
    outside_raised_fraction: float = 0.0
    outside_raised_height_m: tuple[float, float] = (3.0, 6.0)
    range_noise_per_m: float = 0.0
    range_half_return_m: float | None = None
    coarse_station_fraction: float = 0.0
    coarse_step_factor: float = 2.0
    mixed_pixel_probability: float = 0.0
    mixed_pixel_min_gap_m: float = 0.05
    registration_error_m: float = 0.0
    registration_error_deg: float = 0.0
    stray_points: int = 0
    stray_range_m: tuple[float, float] = (200.0, 2000.0)
    origin_glitch_points: int = 0


def scanner_stations(truth: Building, scan: ScanSpec, scene: Scene | None = None) -> np.ndarray:
    """(S, 3) station positions in the local frame: per room then outside; deterministic for scan.seed."""
    if not 1 <= scan.stations_per_room <= 3:
        raise ValueError(f"ScanSpec.stations_per_room must be 1-3, got {scan.stations_per_room}")
    rng = np.random.default_rng([scan.seed, 11])
    stations = []
    for space in truth.spaces:
        z = truth.storey(space.storey_id).elevation + scan.scanner_height_m
        room = Polygon(space.outline)
        voids = [v for sl in truth.slabs if sl.storey_id == space.storey_id for v in sl.voids]
        if voids:  # no station over a stairwell
            room = room.difference(unary_union([Polygon(v) for v in voids]))
        stations += _room_stations(room, z, scan.stations_per_room, scene, rng)
    if scan.outside_stations and truth.slabs:
        stations += _outside_stations(truth, scan, scene, rng)
    return np.array(stations, dtype=np.float64).reshape(-1, 3)


def _room_stations(room: Polygon, z, count, scene, rng) -> list[list[float]]:
    core = room.buffer(-0.7)
    if core.is_empty:
        core = room.buffer(-0.3)
    x0, y0, x1, y1 = core.bounds
    candidates = []
    for _ in range(400):
        p = np.array([rng.uniform(x0, x1), rng.uniform(y0, y1), z])
        if core.contains(Point(p[0], p[1])) and (scene is None or not _inside_any(scene, p, margin=0.3)):
            candidates.append(p)
        if len(candidates) >= 40:
            break
    if not candidates:
        c = core.representative_point()
        return [[c.x, c.y, z]]
    candidates = np.array(candidates)
    # spread the stations: the first near the room's middle, the others farthest from the chosen ones
    centroid = np.array([room.centroid.x, room.centroid.y, z])
    chosen = [candidates[np.argmin(np.linalg.norm(candidates - centroid, axis=1))]]
    while len(chosen) < count:
        dist = np.min(np.linalg.norm(candidates[:, None] - np.array(chosen)[None], axis=2), axis=1)
        chosen.append(candidates[np.argmax(dist)])
    return [list(p) for p in chosen]


def _inside_any(scene: Scene, p, margin) -> bool:
    local = np.einsum("kji,ki->kj", scene.axes, p - scene.centres)
    return bool(np.any(np.all(np.abs(local) <= scene.half_sizes + margin, axis=1)))


def _outside_stations(truth: Building, scan: ScanSpec, scene: Scene | None, rng) -> list[list[float]]:
    """Stations in front of each façade side (outer outline edge), on the terrain; a station that
    would stand in an object or not see its façade side is moved nearer (up to 4 tries) or dropped."""
    outline = np.asarray(truth.slabs[0].outline)
    raise_rng = np.random.default_rng([scan.seed, 37])
    n_sides = len(outline)
    n_skip = int(round(scan.inside_only_rooms_fraction * n_sides))
    skipped = set(rng.permutation(n_sides)[:n_skip].tolist())
    footprint = unary_union([Polygon(slab.outline) for slab in truth.slabs])
    out = []
    for i in range(n_sides):
        a, b = outline[i], outline[(i + 1) % n_sides]
        seg = b - a
        length = float(np.hypot(*seg))
        if i in skipped or length < 1.0:
            continue
        d = seg / length
        outward = np.array([d[1], -d[0]])  # CCW outline: right is outside
        n = max(1, int(math.ceil(length / scan.outside_spacing_m)))
        for k in range(n):
            u = (k + 0.5) / n * length + rng.uniform(-0.1, 0.1) * length / n
            dist = rng.uniform(*scan.outside_distance_m)
            height = (raise_rng.uniform(*scan.outside_raised_height_m)
                      if raise_rng.random() < scan.outside_raised_fraction else scan.scanner_height_m)
            foot = a + d * u
            for shrink in (1.0, 0.85, 0.7, 0.55):
                p = foot + outward * dist * shrink
                if footprint.distance(Point(p)) < scan.outside_distance_m[0] * 0.8:
                    break
                ground = _terrain_top(truth, scene, p)
                if ground is None:
                    break
                station = np.array([p[0], p[1], ground + height])
                if scene is None or (not _inside_any(scene, station, margin=0.3)
                                     and _sees(scene, station, foot, dist * shrink)):
                    out.append(list(station))
                    break
    return out


def _terrain_top(truth: Building, scene: Scene | None, xy) -> float | None:
    """Highest top face of the scene's "terrain" boxes above plan point xy (None: no terrain there);
    the ground slab's underside when the scene is unknown or has no terrain."""
    terrain = [k for k, label in enumerate(scene.labels) if label == "terrain"] if scene is not None else []
    if not terrain:
        return truth.slabs[0].bottom_z
    best = None
    for k in terrain:
        axes, half = scene.axes[k], scene.half_sizes[k]
        rel = np.asarray(xy, np.float64)[:2] - scene.centres[k, :2]
        plan = [np.hypot(*axes[j, :2]) for j in (0, 1)]  # a tilted box's axes shorten in plan
        if any(abs(rel @ axes[j, :2]) / plan[j] > half[j] * plan[j] for j in (0, 1)):
            continue
        top = scene.centres[k] + axes[2] * half[2]  # a point of the top face, whose normal is axes[2]
        z = top[2] - (axes[2, 0] * (xy[0] - top[0]) + axes[2, 1] * (xy[1] - top[1])) / axes[2, 2]
        best = z if best is None else max(best, z)
    return best


def _sees(scene: Scene, station: np.ndarray, target_xy, distance_m: float) -> bool:
    """True when a level ray from `station` towards plan point target_xy meets nothing nearer than
    distance_m - 0.5 m (no object or rising ground between the station and its façade)."""
    d = np.array([target_xy[0] - station[0], target_xy[1] - station[1], 0.0])
    d /= max(np.linalg.norm(d), 1e-9)
    t, _, _ = cast_rays(scene, station, d[None], max_range_m=distance_m + 1.0, glass_return_fraction=0.0)
    return not t[0] < distance_m - 0.5


def ray_directions(angular_step_deg: float, elevation_min_deg: float = -60.0,
                   azimuth_offset_deg: float = 0.0) -> np.ndarray:
    """(n_elevation, n_azimuth, 3) unit ray directions of one sweep with a constant angular step."""
    step = math.radians(angular_step_deg)
    az = math.radians(azimuth_offset_deg) + np.arange(int(round(2 * np.pi / step))) * step
    el = np.arange(math.radians(elevation_min_deg), np.pi / 2 - step / 2, step)
    ce = np.cos(el)[:, None]
    return np.stack([ce * np.cos(az)[None], ce * np.sin(az)[None], np.broadcast_to(np.sin(el)[:, None], (len(el), len(az)))],
                    axis=-1)


def cast_rays(scene: Scene, origin: np.ndarray, directions: np.ndarray, *, max_range_m: float = 30.0,
              glass_return_fraction: float = 0.03, ray_keys: np.ndarray | None = None,
              tile_rays: int = 2048, batch_boxes: int = 24) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Nearest hit of rays from one origin against the scene's boxes.

    directions: (M, 3) unit vectors, ideally ordered so that consecutive rays are neighbours
    (tiles of tile_rays consecutive rays share one culling cone). ray_keys: (M,) uniform [0, 1)
    numbers deciding which rays return from glass (a ray returns from glass box k when
    frac(key + 0.618 k) < glass_return_fraction).
    Returns (range_m (M,) with inf for no hit, box index (M,) int with -1 for no hit,
    |cos incidence| (M,)).
    """
    origin = np.asarray(origin, np.float64)
    directions = np.asarray(directions, np.float64).reshape(-1, 3)
    m = len(directions)
    t_best = np.full(m, np.inf)
    k_best = np.full(m, -1, dtype=np.int64)
    cos_best = np.zeros(m)
    if len(scene) == 0 or m == 0:
        return t_best, k_best, cos_best
    if ray_keys is None:
        ray_keys = np.zeros(m)
    local_origin = np.einsum("kji,ki->kj", scene.axes, origin - scene.centres)  # (K, 3)
    # lower bound of the range to each box: distance from the origin to the box
    lower = np.linalg.norm(np.maximum(np.abs(local_origin) - scene.half_sizes, 0.0), axis=1)
    to_centre = scene.centres - origin
    dist_centre = np.linalg.norm(to_centre, axis=1)
    radius = np.linalg.norm(scene.half_sizes, axis=1)
    unit_centre = to_centre / np.maximum(dist_centre, 1e-9)[:, None]
    ang_radius = np.where(dist_centre > radius, np.arcsin(np.clip(radius / np.maximum(dist_centre, 1e-9), 0, 1)),
                          np.pi)
    reachable = lower <= max_range_m
    glass_box = scene.material == GLASS
    for t0 in range(0, m, tile_rays):
        sl = slice(t0, min(m, t0 + tile_rays))
        d = directions[sl]
        mean = d.mean(axis=0)
        norm = np.linalg.norm(mean)
        if norm < 1e-6:
            cand = np.flatnonzero(reachable)
        else:
            axis = mean / norm
            half_angle = float(np.arccos(np.clip((d @ axis).min(), -1, 1)))
            ang = np.arccos(np.clip(unit_centre @ axis, -1, 1))
            cand = np.flatnonzero(reachable & (ang <= half_angle + ang_radius + 1e-6))
        if len(cand) == 0:
            continue
        cand = cand[np.argsort(lower[cand], kind="stable")]
        tb, kb, cb = t_best[sl], k_best[sl], cos_best[sl]
        keys = ray_keys[sl]
        for b0 in range(0, len(cand), batch_boxes):
            if np.all(tb <= lower[cand[b0]]):
                break
            ks = cand[b0:b0 + batch_boxes]
            dl = np.einsum("mi,kji->mkj", d, scene.axes[ks])  # (M, B, 3)
            with np.errstate(divide="ignore", invalid="ignore"):
                inv = 1.0 / np.where(dl == 0.0, 1e-30, dl)
                ta = (-scene.half_sizes[ks] - local_origin[ks]) * inv
                tz = (scene.half_sizes[ks] - local_origin[ks]) * inv
            near = np.minimum(ta, tz)
            t_in = near.max(axis=2)
            t_out = np.maximum(ta, tz).min(axis=2)
            hit = (t_out >= t_in) & (t_in > 1e-9)
            if glass_box[ks].any():
                sees_glass = np.modf(keys[:, None] + 0.6180339887 * ks[None, :])[0] < glass_return_fraction
                hit &= ~glass_box[ks][None, :] | sees_glass
            t_hit = np.where(hit, t_in, np.inf)
            j = np.argmin(t_hit, axis=1)
            rows = np.arange(len(j))
            t_new = t_hit[rows, j]
            better = t_new < tb
            if better.any():
                face_axis = near[rows, j].argmax(axis=1)
                cos_new = np.abs(dl[rows, j, face_axis])
                tb[better] = t_new[better]
                kb[better] = ks[j[better]]
                cb[better] = cos_new[better]
        t_best[sl], k_best[sl], cos_best[sl] = tb, kb, cb
    return t_best, k_best, cos_best


def _tile_order(n_el: int, n_az: int, tile: int) -> np.ndarray:
    """Flat indices of an (n_el, n_az) grid ordered tile by tile (tile x tile blocks)."""
    idx = np.arange(n_el * n_az).reshape(n_el, n_az)
    pe, pa = (-n_el) % tile, (-n_az) % tile
    padded = np.pad(idx, ((0, pe), (0, pa)), constant_values=-1)
    blocks = padded.reshape(padded.shape[0] // tile, tile, padded.shape[1] // tile, tile).transpose(0, 2, 1, 3)
    flat = blocks.reshape(-1)
    return flat[flat >= 0]


def scan_building(truth: Building, scan: ScanSpec = ScanSpec(), scene: Scene | None = None) -> PointCloud:
    """Simulated terrestrial laser scan of `truth` (deterministic for scan.seed).

    scene: the boxes to scan (make_scene(truth, spec) for furniture and lamps); None scans the bare
    building. Returns a PointCloud: float32 xyz in the local frame, origin = truth.origin,
    scan_index = station number, intensity in 0.2-1 from the incidence angle (1 = head-on; 0.2 for
    stray and glitch points), stations = the registered station positions.
    """
    if scene is None:
        scene = make_scene(truth)
    stations = scanner_stations(truth, scan, scene)
    rng = np.random.default_rng([scan.seed, 13])
    effects = np.random.default_rng([scan.seed, 19])
    steps = station_steps(scan, len(stations))
    rotations, translations = registration_errors(scan, len(stations))
    chunks, stations_idx, intensity = [], [], []
    tile = 48
    for s_i, origin in enumerate(stations):
        step = float(steps[s_i])
        grid = ray_directions(step, scan.elevation_min_deg, float(rng.uniform(0, step)))
        n_el, n_az = grid.shape[:2]
        order = _tile_order(n_el, n_az, tile)
        dirs = grid.reshape(-1, 3)[order]
        keys = rng.random(len(dirs))
        t, k, cos = cast_rays(scene, origin, dirs, max_range_m=scan.max_range_m,
                              glass_return_fraction=scan.glass_return_fraction, ray_keys=keys,
                              tile_rays=tile * tile)
        points, ok = scanner_returns(origin, dirs, t, cos, order, (n_el, n_az), step, scan, rng, effects,
                                     rotations[s_i], translations[s_i])
        chunks.append(points.astype(np.float32))
        stations_idx.append(np.full(len(points), s_i, dtype=np.uint16))
        intensity.append((0.2 + 0.8 * cos[ok]).astype(np.float32))
    stray, stray_station = stray_points(stations, np.asarray(truth.origin, np.float64), scan)
    chunks.append(stray.astype(np.float32))
    stations_idx.append(stray_station)
    intensity.append(np.full(len(stray), 0.2, np.float32))
    xyz = np.concatenate(chunks) if chunks else np.zeros((0, 3), np.float32)
    cloud = PointCloud(xyz, origin=np.asarray(truth.origin, np.float64),
                       intensity=np.concatenate(intensity) if intensity else None,
                       scan_index=np.concatenate(stations_idx) if stations_idx else None,
                       source=f"synthetic: {truth.name}, {len(stations)} stations",
                       stations=registered_stations(stations, translations))
    return cloud


def registered_stations(stations: np.ndarray, translations: np.ndarray) -> np.ndarray:
    """(S, 3) the stations where the registration placed them (each one shifted by its translation
    error, as its points are): the positions a scanner's file records."""
    return np.asarray(stations, np.float64).reshape(-1, 3) + np.asarray(translations, np.float64).reshape(-1, 3)


def station_steps(scan: ScanSpec, n_stations: int) -> np.ndarray:
    """(S,) angular step (deg) of every station: scan.angular_step_deg, times coarse_step_factor for
    the coarse_station_fraction of them (drawn from scan.seed)."""
    steps = np.full(n_stations, float(scan.angular_step_deg))
    if scan.coarse_station_fraction > 0 and n_stations:
        coarse = np.random.default_rng([scan.seed, 29]).random(n_stations) < scan.coarse_station_fraction
        steps[coarse] *= scan.coarse_step_factor
    return steps


def registration_errors(scan: ScanSpec, n_stations: int) -> tuple[np.ndarray, np.ndarray]:
    """Each station's registration error: (rotations (S, 3, 3), translations (S, 3) m), drawn from
    scan.seed. A station's points are rotated about the station by its rotation, then shifted by its
    translation. Station 0 is the reference: identity and zero."""
    rng = np.random.default_rng([scan.seed, 23])
    translations = rng.normal(0.0, 1.0, (n_stations, 3)) * scan.registration_error_m * np.array([1.0, 1.0, 0.5])
    angles = np.radians(rng.normal(0.0, 1.0, (n_stations, 3)) * scan.registration_error_deg
                        * np.array([1 / 3, 1 / 3, 1.0]))
    if n_stations:
        translations[0], angles[0] = 0.0, 0.0
    rotations = np.array([_rotation_xyz(*a) for a in angles]).reshape(-1, 3, 3)
    return rotations, translations


def _rotation_xyz(ax: float, ay: float, az: float) -> np.ndarray:
    """Rotation matrix of angles (rad) about x, then y, then z."""
    cx, sx, cy, sy, cz, sz = math.cos(ax), math.sin(ax), math.cos(ay), math.sin(ay), math.cos(az), math.sin(az)
    rx = np.array([[1, 0, 0], [0, cx, -sx], [0, sx, cx]])
    ry = np.array([[cy, 0, sy], [0, 1, 0], [-sy, 0, cy]])
    rz = np.array([[cz, -sz, 0], [sz, cz, 0], [0, 0, 1]])
    return rz @ ry @ rx


def scanner_returns(origin: np.ndarray, dirs: np.ndarray, t: np.ndarray, cos_incidence: np.ndarray,
                    grid_index: np.ndarray, grid_shape: tuple[int, int], step_deg: float, scan: ScanSpec,
                    noise_rng: np.random.Generator, effect_rng: np.random.Generator,
                    rotation: np.ndarray | None = None,
                    translation: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """The points one station records from its rays' exact ranges.

    dirs (M, 3) unit rays, t (M,) exact range (inf: no hit), cos_incidence (M,) |cos| of the angle
    between ray and surface normal; grid_index (M,): each ray's flat index in its (n_elevation,
    n_azimuth) sweep grid_shape of step_deg (to find its neighbours). Applies, as `scan` says:
    mixed pixels at depth edges, range-dependent loss of returns, the min/max range, Gaussian range
    noise (range_noise_m + range_noise_per_m * range), then the station's registration error
    (rotation about the station, translation). Returns (points (m, 3) float64, kept mask (M,)).
    """
    if scan.mixed_pixel_probability > 0:
        t = _mixed_pixels(t, cos_incidence, grid_index, grid_shape, math.radians(step_deg),
                          scan.mixed_pixel_probability, scan.mixed_pixel_min_gap_m, effect_rng)
    ok = np.isfinite(t) & (t >= scan.min_range_m) & (t <= scan.max_range_m)
    if scan.range_half_return_m is not None:
        share = 0.5 ** ((np.where(ok, t, 0.0) / scan.range_half_return_m) ** 2)
        ok &= effect_rng.random(len(t)) < share
    r = t[ok]
    sigma = scan.range_noise_m + scan.range_noise_per_m * r if scan.range_noise_per_m else scan.range_noise_m
    r = r + noise_rng.normal(0.0, sigma, len(r))
    local = dirs[ok] * r[:, None]
    if rotation is not None:
        local = local @ np.asarray(rotation).T
    points = np.asarray(origin, np.float64) + local
    if translation is not None:
        points = points + translation
    return points, ok


def _mixed_pixels(t: np.ndarray, cos_incidence: np.ndarray, grid_index: np.ndarray, grid_shape: tuple[int, int],
                  step_rad: float, probability: float, min_gap_m: float, rng: np.random.Generator) -> np.ndarray:
    """Ranges with mixed pixels: a ray at a depth edge returns, with `probability`, a range drawn
    uniformly between its own and its farthest sweep neighbour's (4-neighbourhood, azimuth
    wrapping): the beam's footprint straddles the edge. A depth edge is a jump to that neighbour of
    min_gap_m more than three times what a continuous surface gives at the ray's incidence
    (t * step * tan(incidence)), so that a floor seen at a grazing angle has none."""
    n_el, n_az = grid_shape
    position = np.full(n_el * n_az, -1, np.int64)
    position[grid_index] = np.arange(len(grid_index))
    e, a = np.divmod(grid_index, n_az)
    finite = np.isfinite(t)
    far = np.full(len(t), -np.inf)
    for de, da in ((0, 1), (0, -1), (1, 0), (-1, 0)):
        ne, na = e + de, (a + da) % n_az
        inside = (ne >= 0) & (ne < n_el)
        nb = np.where(inside, position[np.clip(ne, 0, n_el - 1) * n_az + na], -1)
        valid = (nb >= 0) & finite
        valid[valid] &= np.isfinite(t[nb[valid]])
        far[valid] = np.maximum(far[valid], t[nb[valid]])
    c = np.clip(cos_incidence, 1e-3, 1.0)
    continuous = 3.0 * np.where(finite, t, 0.0) * step_rad * np.sqrt(1.0 - c * c) / c
    edge = finite & (far - t >= min_gap_m + continuous)
    mixed = edge & (rng.random(len(t)) < probability)
    out = t.copy()
    out[mixed] += rng.random(int(mixed.sum())) * (far[mixed] - t[mixed])
    return out


def stray_points(stations: np.ndarray, origin: np.ndarray, scan: ScanSpec) -> tuple[np.ndarray, np.ndarray]:
    """Far and glitch returns in the local frame: scan.stray_points at scan.stray_range_m from random
    stations (elevation -10..60 deg), and scan.origin_glitch_points at the survey zero (-origin).
    Returns (points (n, 3) float64, station index (n,) uint16)."""
    rng = np.random.default_rng([scan.seed, 31])
    n_far, n_glitch = int(scan.stray_points), int(scan.origin_glitch_points)
    if len(stations) == 0 or n_far + n_glitch == 0:
        return np.zeros((0, 3)), np.zeros(0, np.uint16)
    which = rng.integers(0, len(stations), n_far + n_glitch)
    az = rng.uniform(0, 2 * np.pi, n_far)
    el = np.radians(rng.uniform(-10.0, 60.0, n_far))
    r = rng.uniform(*scan.stray_range_m, n_far)
    d = np.column_stack([np.cos(el) * np.cos(az), np.cos(el) * np.sin(az), np.sin(el)])
    far = stations[which[:n_far]] + d * r[:, None]
    glitch = np.broadcast_to(-np.asarray(origin, np.float64), (n_glitch, 3))
    return np.concatenate([far, glitch]), which.astype(np.uint16)


def simulate(spec: BuildingSpec = BuildingSpec(), scan: ScanSpec = ScanSpec()) -> tuple[PointCloud, Building]:
    """Make the building of `spec`, scan it as `scan` says; returns (cloud, truth)."""
    truth = make_building(spec)
    cloud = scan_building(truth, scan, make_scene(truth, spec))
    return cloud, truth


def simple_building(seed: int = 0, storeys: int = 2) -> tuple[PointCloud, Building]:
    """An axis-aligned building without clutter, scanned from every room and from outside."""
    return simulate(BuildingSpec(storeys=storeys, seed=seed),
                    ScanSpec(seed=seed, stations_per_room=1, outside_stations=True))


def realistic_building(seed: int = 0, storeys: int = 2, closed_door_fraction: float = 0.0
                       ) -> tuple[PointCloud, Building]:
    """A harder survey: rotated 15-40 deg, survey coordinates, furniture, lamps, one wall per storey
    at 60-75 deg, 1-2 stations per room, some façade sides never scanned from outside, and
    `closed_door_fraction` of the doors closed (see BuildingSpec)."""
    rng = np.random.default_rng([seed, 1])
    spec = BuildingSpec(storeys=storeys, seed=seed, rotation_deg=float(rng.uniform(15, 40)),
                        survey_offset=(512000.0 + float(rng.uniform(0, 500)), 5412000.0 + float(rng.uniform(0, 500)),
                                       250.0 + float(rng.uniform(0, 50))),
                        non_orthogonal_wall=True, furniture=True, ceiling_lamps=True,
                        footprint="L" if rng.random() < 0.4 else "rect", closed_door_fraction=closed_door_fraction)
    scan = ScanSpec(seed=seed, stations_per_room=int(rng.integers(1, 3)), outside_stations=True,
                    inside_only_rooms_fraction=float(rng.uniform(0.25, 0.5)))
    return simulate(spec, scan)


#: Sites of `realistic_spec` (issue 19): terrain at the ground floor's level, 0.8 m above it,
#: 1.25 m below it, sloping 6-12 %, with a basement, with a split-level wing.
SITES = ("level", "raised", "sunken", "sloping", "basement", "split level")
#: Sites `realistic_spec` makes only when asked (never drawn for a seed, so that the drawn sites stay
#: as they were): a level site whose ground floor has a garage a step of 0.15-0.5 m down; a site
#: sloping away 15-25 % with the outside stations 8-18 m out on it (those downhill 2-4 m below the
#: ground floor, their points reaching far down the slope); a level site whose ground storey is a
#: double-height hall with a gallery ("Level 0.5") over part of its largest room.
OPT_IN_SITES = ("garage", "steep slope", "mezzanine")


def realistic_spec(seed: int, storeys: int = 2, site: str | None = None) -> tuple[BuildingSpec, ScanSpec]:
    """A survey as hard as the scans users bring, every effect on at a level drawn from `seed`.

    The building: rotated 15-40 deg in survey coordinates, L or rectangular, one wall per storey at
    60-75 deg, furniture, lamps and 2-5 more pieces per room at any angle, 10-30 % of the doors
    closed and most others open at any angle, hedges, vehicles and fences around it, a neighbour's
    facade 3-8 m away (half of the seeds), a parapet (half of the seeds), on `site` (one of SITES
    or OPT_IN_SITES; None: drawn from SITES by the seed; the terrain stops at the foundation walls).
    The scan: 1-2 stations per room, 25-50 % of the façade sides never scanned from outside, outside
    stations 5-15 m out and a fifth to a half of them raised 3-6 m, 20-40 % of the stations swept
    at twice the 0.5 deg step, range noise 2-4 mm plus 0.1-0.4 mm per metre, half the returns lost
    at 30-60 m, max range 60-120 m, mixed pixels at 30-80 % of the depth edges, registration errors
    of 3-15 mm and 0.01-0.05 deg (standard deviations), 20-200 stray points at 100-3000 m and 0-20
    glitch points at the survey zero. Returns (BuildingSpec, ScanSpec) for simulate().
    """
    rng = np.random.default_rng([seed, 101])
    if site is None:
        site = SITES[int(rng.integers(0, len(SITES)))]
    if site not in SITES + OPT_IN_SITES:
        raise ValueError(f"site must be one of {SITES + OPT_IN_SITES}, got {site!r}")
    terrain = {"level": dict(terrain_drop_m=float(rng.uniform(0.05, 0.3))),
               "raised": dict(terrain_drop_m=-0.8),
               "sunken": dict(terrain_drop_m=1.25),
               "sloping": dict(terrain_drop_m=float(rng.uniform(0.1, 0.5)), terrain_slope_pct=float(rng.uniform(6, 12))),
               "basement": dict(terrain_drop_m=float(rng.uniform(0.1, 0.3)), basement=True),
               "split level": dict(terrain_drop_m=float(rng.uniform(0.05, 0.3)), split_level=True)}.get(site)
    opt_in = np.random.default_rng([seed, 89])   # its own stream: the other draws stay those of the drawn sites
    if site == "garage":
        terrain = dict(terrain_drop_m=float(opt_in.uniform(0.05, 0.3)), garage_step_m=float(opt_in.uniform(0.15, 0.5)))
    if site == "steep slope":
        terrain = dict(terrain_drop_m=float(opt_in.uniform(0.1, 0.5)), terrain_slope_pct=float(opt_in.uniform(15, 25)))
    if site == "mezzanine":
        terrain = dict(terrain_drop_m=float(opt_in.uniform(0.05, 0.3)), mezzanine=True)
    spec = BuildingSpec(
        storeys=storeys, seed=seed, rotation_deg=float(rng.uniform(15, 40)),
        survey_offset=(512000.0 + float(rng.uniform(0, 500)), 5412000.0 + float(rng.uniform(0, 500)),
                       250.0 + float(rng.uniform(0, 50))),
        non_orthogonal_wall=True, furniture=True, ceiling_lamps=True,
        footprint="L" if rng.random() < 0.4 else "rect",
        closed_door_fraction=float(rng.uniform(0.1, 0.3)), open_door_fraction=float(rng.uniform(0.6, 1.0)),
        clutter_per_room=int(rng.integers(2, 6)), outdoor_objects=True,
        neighbour_distance_m=float(rng.uniform(3.0, 8.0)) if rng.random() < 0.5 else None,
        parapet_height_m=float(rng.uniform(0.4, 1.1)) if rng.random() < 0.5 else 0.0,
        foundation_walls=True, **terrain)
    scan = ScanSpec(
        seed=seed, stations_per_room=int(rng.integers(1, 3)), outside_stations=True,
        inside_only_rooms_fraction=float(rng.uniform(0.25, 0.5)), outside_distance_m=(5.0, 15.0),
        outside_raised_fraction=float(rng.uniform(0.2, 0.5)), coarse_station_fraction=float(rng.uniform(0.2, 0.4)),
        range_noise_m=float(rng.uniform(0.002, 0.004)), range_noise_per_m=float(rng.uniform(0.0001, 0.0004)),
        range_half_return_m=float(rng.uniform(30, 60)), max_range_m=float(rng.uniform(60, 120)),
        mixed_pixel_probability=float(rng.uniform(0.3, 0.8)),
        registration_error_m=float(rng.uniform(0.003, 0.015)), registration_error_deg=float(rng.uniform(0.01, 0.05)),
        stray_points=int(rng.integers(20, 201)), stray_range_m=(100.0, 3000.0),
        origin_glitch_points=int(rng.integers(0, 21)))
    if site == "steep slope":
        scan = replace(scan, outside_distance_m=(8.0, 18.0))
    return spec, scan
