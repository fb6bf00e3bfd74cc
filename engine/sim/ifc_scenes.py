"""Simulated laser scans of real building designs read from IFC files, with the truth from the IFC.

    truth = ifc_truth("AC20-FZK-Haus.ifc")            # storeys, walls, openings, spaces (engine.model)
    scene = ifc_scene("AC20-FZK-Haus.ifc")            # triangles (n, 3, 3) + material per triangle
    cloud, truth = scan_ifc("AC20-FZK-Haus.ifc", seed=0)

Truth
-----
Storey elevations are the IfcBuildingStorey.Elevation values (in both sample files the top of the
structural floor slab; a finish floor may lie 1-2 cm above it). A wall's centreline and thickness come
from its body geometry (opening subtraction disabled) expressed in the wall's own frame (placement and
Axis direction): thickness = extent across the axis, centreline = the middle line, and its ends = where
that middle line leaves the footprint (so a mitred corner ends at the centreline intersection). The Axis
itself is not trusted: ArchiCAD puts it on a face. Openings (IfcRelVoidsElement) take their size and
position from the opening element's geometry clipped to the wall; the kind comes from the filling
(IfcRelFillsElement: IfcDoor / IfcWindow). Slabs: one per horizontal level (a structural slab and
its finish floor are one level, topped by the finish); pitched roof slabs are not levels.

Elements that a scan-based detector cannot be scored on are kept but tagged in `Element.assumed`:
  "truth:not_straight_prismatic"  wall whose body is not a straight box-like prism (gables under a
                                  pitched roof, curved or stepped walls)
  "truth:not_across_wall_band"   wall that does not span the storey's wall band, 1.2-1.7 m above the
                                  floor by default (knee walls, parapets, bulkheads above a ceiling)
  "truth:no_room"                 storey (and its walls and openings) with no room that gets a station
  "truth:lining_of_another_wall"  the thinner of two walls standing face to face (a lining or stud wall
                                  against a masonry wall): a scan sees one solid, not two walls
`scoring_truth(truth)` keeps only the untagged elements.

Scan
----
Every triangle is projected into each station's spherical (elevation x azimuth) pixel grid, the rays of
the pixels inside its angular bounding box are intersected exactly with it (Moller-Trumbore with the
ray origin at the station), and each pixel keeps its nearest hit: occlusion is exact, points lie on the
true surfaces up to the range noise. Doors are left out (open doors); glass returns a ray with
probability `glass_return_fraction` per glass triangle it crosses, otherwise the ray passes through.
Stations: one or more per room (an IfcSpace with a ceiling above it) at the scanner height above its
floor, at the point farthest from its boundary and from furniture-size objects; optional stations
around the building on the terrain (the IfcSite body, or an assumed ground plane).

Why this file is over 600 lines: reading an IFC design's truth (storeys, walls with their
faces, openings, spaces) and triangulating its scene are one job, both read from the same
ifcopenshell shapes; the scanner itself is shared with scanner.py.
"""
from __future__ import annotations

import copy
import functools
import math
import os
from dataclasses import dataclass, field

import numpy as np
import shapely
from shapely.geometry import LineString, MultiPoint, Polygon

from cloud2ifc.engine.errors import InputError
from cloud2ifc.engine.model import Building, Opening, PointCloud, Slab, Space, Storey, Wall
from cloud2ifc.engine.sim.scanner import (GLASS, SOLID, ScanSpec, registered_stations, registration_errors,
                                          scanner_returns, station_steps, stray_points)

#: IFC classes left out of the scanned scene: voids, rooms, open doors and non-physical objects.
SCENE_EXCLUDED = ("IfcOpeningElement", "IfcSpace", "IfcDoor", "IfcAnnotation", "IfcVirtualElement",
                  "IfcGrid", "IfcDistributionPort")
#: Objects smaller than this in plan (m) count as furniture-size obstacles when placing stations.
OBSTACLE_MAX_EXTENT_M = 4.0

TAG_NOT_PRISMATIC = "truth:not_straight_prismatic"
TAG_LOW_WALL = "truth:not_across_wall_band"
TAG_NO_ROOM = "truth:no_room"
TAG_LINING = "truth:lining_of_another_wall"


@dataclass
class IfcScene:
    """Triangles of an IFC model in the local frame.

    triangles: (n, 3, 3) float64 metres, local frame (world minus `origin`); material: (n,) int8,
    engine.synthetic.SOLID or GLASS; product: (n,) int32 index into `labels` ("IfcWall 2XPy...");
    classes: IFC class per label; origin: (3,) float64 IFC world coordinates of the local zero.
    """

    triangles: np.ndarray
    material: np.ndarray
    product: np.ndarray
    labels: list[str]
    classes: list[str]
    origin: np.ndarray
    warnings: list[str] = field(default_factory=list)

    def __len__(self) -> int:
        return len(self.triangles)


# ------------------------------------------------------------------------------------------
# Reading and triangulating
# ------------------------------------------------------------------------------------------
def _open(path):
    import ifcopenshell
    path = os.fspath(path)
    if not os.path.isfile(path):
        raise InputError(path, "IFC file not found")
    try:
        return ifcopenshell.open(path)
    except Exception as exc:  # ifcopenshell raises several kinds for unreadable files
        raise InputError(path, f"not a readable IFC file ({exc})") from None


def _settings(openings: bool = True):
    import ifcopenshell.geom
    s = ifcopenshell.geom.settings()
    s.set("use-world-coords", True)
    if not openings:
        s.set("disable-opening-subtractions", True)
    return s


def _mesh(shape) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(verts (v, 3), faces (f, 3), glass (f,) bool) of an ifcopenshell shape in metres."""
    g = shape.geometry
    verts = np.asarray(g.verts, dtype=np.float64).reshape(-1, 3)
    faces = np.asarray(g.faces, dtype=np.int64).reshape(-1, 3)
    ids = np.asarray(g.material_ids, dtype=np.int64)
    transparency = np.array([m.transparency for m in g.materials] + [0.0])
    glass = transparency[ids] > 0.5 if len(ids) == len(faces) else np.zeros(len(faces), bool)
    return verts, faces, glass


@functools.lru_cache(maxsize=4)
def _triangulated(path: str, mtime: float):
    """Every product's world-coordinate triangles (with openings subtracted), as a dict
    step id -> (verts, faces, glass), and the model."""
    import ifcopenshell.geom
    model = _open(path)
    exclude = [e for cls in SCENE_EXCLUDED for e in model.by_type(cls)]
    it = ifcopenshell.geom.iterator(_settings(), model, max(1, min(2, os.cpu_count() or 1)), exclude=exclude)
    meshes = {}
    if it.initialize():
        while True:
            shape = it.get()
            meshes[shape.id] = _mesh(shape)
            if not it.next():
                break
    if not meshes:
        raise InputError(path, "no product with a body geometry that ifcopenshell can triangulate")
    return model, meshes


def _load(path):
    path = os.path.abspath(os.fspath(path))
    if not os.path.isfile(path):
        raise InputError(path, "IFC file not found")
    return _triangulated(path, os.path.getmtime(path))


def _local_origin(model, meshes) -> np.ndarray:
    """IFC world point used as the local zero: the lower-left corner (whole metres) of the walls'
    plan extent, z = 0 so that storey elevations stay as the file gives them."""
    walls = [meshes[w.id()][0] for w in model.by_type("IfcWall") if w.id() in meshes]
    pts = np.concatenate(walls) if walls else np.concatenate([m[0] for m in meshes.values()])
    lo = np.round(pts[:, :2].min(axis=0), 3)  # so that -1e-9 does not floor to -1
    return np.array([math.floor(lo[0]), math.floor(lo[1]), 0.0])


def ifc_scene(path, ground_z: float | None = None) -> IfcScene:
    """Triangles of every physical product of the IFC file `path` (walls with their openings cut out,
    no doors, no spaces, no opening elements), in the local frame of `ifc_truth(path)`.

    Returns an IfcScene; glass faces (surface style transparency > 0.5) are marked GLASS.
    When the site has no body, a ground plane is added at `ground_z` (m; None: the lowest elevation
    of a storey with rooms - 0.15 m, a site level with the ground floor) and the scene's warnings
    say so. The plane passes under the whole building: keep it below the lowest floor's slab.
    """
    model, meshes = _load(path)
    origin = _local_origin(model, meshes)
    tris, mats, prods, labels, classes = [], [], [], [], []
    for k, (step_id, (verts, faces, glass)) in enumerate(sorted(meshes.items())):
        entity = model.by_id(step_id)
        tris.append(verts[faces] - origin)
        mats.append(np.where(glass, GLASS, SOLID).astype(np.int8))
        prods.append(np.full(len(faces), len(labels), np.int32))
        labels.append(f"{entity.is_a()} {entity.GlobalId}")
        classes.append(entity.is_a())
    warnings = []
    if not any(c == "IfcSite" for c in classes):
        elevations = [s.Elevation or 0.0 for s in model.by_type("IfcBuildingStorey")
                      if _storey_has_spaces(model, s)] or [0.0]
        ground_z = min(elevations) - 0.15 if ground_z is None else float(ground_z)
        allpts = np.concatenate([t.reshape(-1, 3) for t in tris])
        x0, y0 = allpts[:, :2].min(0) - 15.0
        x1, y1 = allpts[:, :2].max(0) + 15.0
        quad = np.array([[x0, y0, ground_z], [x1, y0, ground_z], [x1, y1, ground_z], [x0, y1, ground_z]])
        tris.append(quad[[[0, 1, 2], [0, 2, 3]]])
        mats.append(np.zeros(2, np.int8))
        prods.append(np.full(2, len(labels), np.int32))
        labels.append("terrain (assumed)")
        classes.append("terrain")
        warnings.append(f"{path}: no site body; assumed a ground plane at z = {ground_z:.2f} m")
    return IfcScene(np.concatenate(tris), np.concatenate(mats), np.concatenate(prods), labels, classes,
                    origin, warnings)


def _storey_has_spaces(model, storey) -> bool:
    import ifcopenshell.util.element as ue
    return any(ue.get_aggregate(s) == storey for s in model.by_type("IfcSpace"))


# ------------------------------------------------------------------------------------------
# Truth
# ------------------------------------------------------------------------------------------
def ifc_truth(path, *, scanner_height_m: float = 1.5, wall_band_bottom_m: float = 1.2) -> Building:
    """The storeys, slabs, walls, openings and spaces of the IFC file `path` as an
    engine.model.Building in the local frame (Building.origin = the IFC world point of the local zero).

    scanner_height_m: height above the floor of the room stations (a space is a room, and gets a
    station, when a ceiling lies above that point); walls that do not span the band from
    wall_band_bottom_m to wall_band_bottom_m + 0.5 m above their storey's elevation are tagged
    TAG_LOW_WALL. Elements a scan cannot be scored on are tagged in `assumed` (see the module
    docstring). Raises InputError naming the file when it is missing or unreadable.
    """
    path = os.fspath(path)
    _load(path)  # raises InputError for a missing or unreadable file
    full = os.path.abspath(path)
    return copy.deepcopy(_truth(path, os.path.getmtime(full), scanner_height_m, wall_band_bottom_m))


@functools.lru_cache(maxsize=4)
def _truth(path: str, mtime: float, scanner_height_m: float, wall_band_bottom_m: float) -> Building:
    import ifcopenshell.geom
    import ifcopenshell.util.element as ue
    import ifcopenshell.util.unit as uu
    model, meshes = _load(path)
    scale = uu.calculate_unit_scale(model)
    origin = _local_origin(model, meshes)
    truth = Building(name=os.path.basename(path), origin=[float(v) for v in origin])
    ifc_storeys = sorted(model.by_type("IfcBuildingStorey"), key=lambda s: s.Elevation or 0.0)
    if not ifc_storeys:
        raise InputError(path, "no IfcBuildingStorey")
    storey_of = {}
    for s in ifc_storeys:
        storey = Storey(id=s.GlobalId, name=s.Name or "", elevation=float(s.Elevation or 0.0) * scale)
        truth.storeys.append(storey)
        storey_of[s.id()] = storey

    scene = ifc_scene(path)
    for sp in model.by_type("IfcSpace"):
        parent = ue.get_aggregate(sp) or ue.get_container(sp)
        if parent is None or parent.id() not in storey_of:
            continue
        space = _space_truth(sp, origin)
        if space is None:
            continue
        space.storey_id = storey_of[parent.id()].id
        truth.spaces.append(space)
    rooms = {sp.id for sp in truth.spaces if _has_ceiling(scene, sp, truth, scanner_height_m)}
    for sp in truth.spaces:
        if sp.id not in rooms:
            sp.assumed.append(TAG_NO_ROOM)

    for i, storey in enumerate(truth.storeys):
        spaces = [sp for sp in truth.spaces if sp.storey_id == storey.id and sp.id in rooms]
        if spaces:
            storey.height = float(np.median([sp.height_m for sp in spaces]))
        else:
            storey.assumed.append(TAG_NO_ROOM)
            nxt = truth.storeys[i + 1].elevation if i + 1 < len(truth.storeys) else storey.elevation + 3.0
            storey.height = nxt - storey.elevation
            storey.assumed.append("height")

    settings = _settings(openings=False)
    for w in model.by_type("IfcWall"):
        container = ue.get_container(w)
        if container is None or container.id() not in storey_of or w.Representation is None:
            continue
        storey = storey_of[container.id()]
        try:
            verts, _, _ = _mesh(ifcopenshell.geom.create_shape(settings, w))
        except RuntimeError:
            truth.warnings.append(f"{path}: wall {w.GlobalId} has no body that triangulates; left out")
            continue
        wall, frame = _wall_truth(w, verts - origin, storey, scale, wall_band_bottom_m)
        if TAG_NO_ROOM in storey.assumed:
            wall.assumed.append(TAG_NO_ROOM)
        truth.walls.append(wall)
        for rel in w.HasOpenings or ():
            opening = _opening_truth(rel.RelatedOpeningElement, wall, frame, storey, origin, path, truth)
            if opening is not None:
                if TAG_NO_ROOM in storey.assumed:
                    opening.assumed.append(TAG_NO_ROOM)
                truth.openings.append(opening)
    _tag_linings(truth.walls)
    truth.slabs = _slab_truth(model, meshes, origin, truth, path)
    truth.warnings.extend(scene.warnings)
    return truth


def _slab_truth(model, meshes, origin, truth: Building, path, level_tol_m: float = 0.05) -> list[Slab]:
    """One Slab per horizontal level: the horizontal IfcSlabs whose tops lie within level_tol_m of each
    other (a structural slab and the finish floor on it) become one slab whose top is the highest top
    (what a scanner sees), whose thickness reaches the lowest bottom and whose outline is the union of
    their footprints. Sloped slabs (pitched roofs) are left out, with a warning; the level under them
    is "intermediate", not "roof"."""
    pieces, sloped_top = [], -np.inf
    for slab in model.by_type("IfcSlab"):
        if slab.id() not in meshes:
            continue
        verts, faces, _ = meshes[slab.id()]
        verts = verts - origin
        z = verts[:, 2]
        top, bottom = z.max(), z.min()
        if not np.all((np.abs(z - top) < 0.003) | (np.abs(z - bottom) < 0.003)):
            truth.warnings.append(f"{path}: slab {slab.GlobalId} ({slab.Name}) is not horizontal: "
                                  "left out of the slab truth")
            sloped_top = max(sloped_top, top)
            continue
        pieces.append((top, bottom, _footprint(verts, faces), slab.PredefinedType == "ROOF"))
    pieces.sort(key=lambda p: p[0])
    groups: list[list] = []
    for piece in pieces:
        if groups and piece[0] - groups[-1][0][0] <= level_tol_m:
            groups[-1].append(piece)
        else:
            groups.append([piece])
    slabs = []
    for n, group in enumerate(groups):
        top = max(p[0] for p in group)
        footprint = shapely.union_all([p[2] for p in group if p[2] is not None])
        if footprint.is_empty:
            continue
        if footprint.geom_type != "Polygon":
            footprint = max(footprint.geoms, key=lambda g: g.area)
        outline = np.asarray(shapely.geometry.polygon.orient(footprint.simplify(0.01), 1.0).exterior.coords)[:-1]
        topmost = n == len(groups) - 1 and sloped_top < top  # under a pitched roof it is a floor
        kind = "floor" if n == 0 else "roof" if (topmost or any(p[3] for p in group)) else "intermediate"
        below = [s for s in truth.storeys if s.elevation <= top + 0.1]
        storey = below[-1] if below else truth.storeys[0]
        slabs.append(Slab(id=f"slab@{top:.3f}", kind=kind, top_z=float(top),
                          thickness=float(top - min(p[1] for p in group)), outline=outline.round(4).tolist(),
                          storey_id=storey.id))
    return slabs


def _footprint(verts: np.ndarray, faces: np.ndarray):
    """Union of a mesh's triangles projected on the plan (a shapely geometry), or None."""
    tri = verts[faces][:, :, :2]
    area2 = (tri[:, 1, 0] - tri[:, 0, 0]) * (tri[:, 2, 1] - tri[:, 0, 1]) - \
            (tri[:, 2, 0] - tri[:, 0, 0]) * (tri[:, 1, 1] - tri[:, 0, 1])
    polys = shapely.polygons(tri[np.abs(area2) > 1e-8])
    if len(polys) == 0:
        return None
    return shapely.union_all(polys).buffer(0.001).buffer(-0.001)


def _tag_linings(walls: list[Wall], contact_m: float = 0.01, min_overlap: float = 0.5) -> None:
    """Tag TAG_LINING on the thinner wall of each pair in the same storey that stand face to face:
    parallel, centrelines (t1 + t2) / 2 apart within contact_m, overlapping along the axis by at least
    min_overlap of the thinner wall's length."""
    for i, a in enumerate(walls):
        for b in walls[i + 1:]:
            if a.storey_id != b.storey_id or abs(a.direction @ b.normal) > 0.02:
                continue
            gap = abs((np.subtract(b.start, a.start)) @ a.normal)
            if abs(gap - (a.thickness + b.thickness) / 2) > contact_m:
                continue
            ua = sorted([0.0, a.length])
            ub = sorted([(np.subtract(b.start, a.start)) @ a.direction, (np.subtract(b.end, a.start)) @ a.direction])
            thin, thick = (a, b) if a.thickness < b.thickness else (b, a)
            overlap = min(ua[1], ub[1]) - max(ua[0], ub[0])
            if overlap >= min_overlap * thin.length and TAG_LINING not in thin.assumed:
                thin.assumed.append(TAG_LINING)


def _space_truth(sp, origin) -> Space | None:
    import ifcopenshell.geom
    try:
        verts, faces, _ = _mesh(ifcopenshell.geom.create_shape(_settings(), sp))
    except RuntimeError:
        return None
    verts = verts - origin
    outline = _footprint(verts, faces)
    if outline is None:
        return None
    outline = outline.simplify(0.002)
    if outline.geom_type != "Polygon":
        outline = max(outline.geoms, key=lambda g: g.area)
    outline = shapely.geometry.polygon.orient(outline, 1.0)
    coords = np.asarray(outline.exterior.coords)[:-1]
    return Space(id=sp.GlobalId, name=" ".join(x for x in (sp.Name, sp.LongName) if x),
                 outline=coords.round(4).tolist(), area_m2=float(outline.area),
                 height_m=float(np.ptp(verts[:, 2])), confidence=1.0,
                 assumed=[], point_support=0) if outline.area > 0.05 else None


def _has_ceiling(scene: IfcScene, space: Space, truth: Building, scanner_height_m: float) -> bool:
    """True when a vertical ray from the space's station height hits something within the space's
    height + 1 m (a room, not a roof terrace or a courtyard)."""
    p = Polygon(space.outline).representative_point()
    floor = truth.storey(space.storey_id).elevation
    origin = np.array([p.x, p.y, floor + scanner_height_m])
    t = _ray_hits(scene.triangles - origin, np.array([0.0, 0.0, 1.0]))
    return bool(np.isfinite(t) and t < space.height_m + 1.0)


def _ray_hits(rel: np.ndarray, d: np.ndarray) -> float:
    """Nearest hit distance of one ray from the origin along unit vector d with triangles rel (n, 3, 3)."""
    a, b, c, t_num = _triangle_terms(rel)
    det = a @ d
    with np.errstate(divide="ignore", invalid="ignore"):
        u, v, t = (b @ d) / det, (c @ d) / det, t_num / det
        ok = (np.abs(det) > 1e-12) & (u >= 0) & (v >= 0) & (u + v <= 1) & (t > 1e-6)
    return float(t[ok].min()) if ok.any() else math.inf


def _wall_direction(w) -> np.ndarray:
    """Unit plan direction (2,) of the wall's own x axis: its polyline Axis turned by its placement
    (the placement x axis when there is no polyline Axis)."""
    import ifcopenshell.util.placement as up
    m = up.get_local_placement(w.ObjectPlacement)
    direction = np.array([1.0, 0.0])
    for rep in w.Representation.Representations:
        if rep.RepresentationIdentifier == "Axis":
            for item in rep.Items:
                if item.is_a("IfcPolyline") and len(item.Points) >= 2:
                    p0 = np.array(item.Points[0].Coordinates[:2], float)
                    p1 = np.array(item.Points[-1].Coordinates[:2], float)
                    if np.hypot(*(p1 - p0)) > 1e-9:
                        direction = (p1 - p0) / np.hypot(*(p1 - p0))
    world_dir = m[:3, :3] @ np.array([direction[0], direction[1], 0.0])
    world_dir = world_dir[:2] / max(np.hypot(*world_dir[:2]), 1e-12)
    return world_dir


def _wall_truth(w, verts: np.ndarray, storey: Storey, scale: float, wall_band_bottom_m: float):
    """The Wall (centreline, thickness, base, height, tags) of IFC wall `w` from its body vertices
    (local frame, openings not subtracted); also the frame (start (2,), direction (2,), normal (2,))
    used for its openings."""
    import ifcopenshell.util.element as ue
    d = _wall_direction(w)
    n = np.array([-d[1], d[0]])
    x, y, z = verts[:, :2] @ d, verts[:, :2] @ n, verts[:, 2]
    tol = 0.002
    y0, y1, z0, z1 = y.min(), y.max(), z.min(), z.max()
    prismatic = bool(np.all((np.abs(z - z0) < tol) | (np.abs(z - z1) < tol)) and
                     np.all((np.abs(y - y0) < tol) | (np.abs(y - y1) < tol)))
    yc = (y0 + y1) / 2
    hull = MultiPoint(np.column_stack([x, y])).convex_hull
    cut = hull.intersection(LineString([(x.min() - 1, yc), (x.max() + 1, yc)]))
    xs = np.asarray(cut.coords)[:, 0] if not cut.is_empty else np.array([x.min(), x.max()])
    start = xs.min() * d + yc * n
    end = xs.max() * d + yc * n
    psets = ue.get_psets(w)
    external = psets.get("Pset_WallCommon", {}).get("IsExternal")
    wall = Wall(id=w.GlobalId, storey_id=storey.id, start=start.round(5).tolist(), end=end.round(5).tolist(),
                thickness=float(y1 - y0), base_z=float(z0), height=float(z1 - z0),
                is_external=bool(external) if external is not None else None)
    if not prismatic:
        wall.assumed.append(TAG_NOT_PRISMATIC)
    if z0 > storey.elevation + wall_band_bottom_m or z1 < storey.elevation + wall_band_bottom_m + 0.5:
        wall.assumed.append(TAG_LOW_WALL)
    layers = _layer_thickness(w)
    if layers is not None and abs(layers * scale - wall.thickness) > 0.005:
        wall.assumed.append(f"truth:layer_set_thickness_{layers * scale:.3f}_differs_from_body")
    return wall, (start, d, n)


def _layer_thickness(w) -> float | None:
    import ifcopenshell.util.element as ue
    mat = ue.get_material(w)
    if mat is not None and mat.is_a("IfcMaterialLayerSetUsage"):
        return float(sum(layer.LayerThickness for layer in mat.ForLayerSet.MaterialLayers))
    return None


def _opening_truth(opening_el, wall: Wall, frame, storey: Storey, origin, path, truth) -> Opening | None:
    """The Opening of an IfcOpeningElement in `wall`: its geometry's extent along the wall axis and in
    height, clipped to the wall; kind from the filling."""
    import ifcopenshell.geom
    try:
        verts, _, _ = _mesh(ifcopenshell.geom.create_shape(_settings(), opening_el))
    except RuntimeError:
        truth.warnings.append(f"{path}: opening {opening_el.GlobalId} has no geometry; left out")
        return None
    verts = verts - origin
    start, d, _ = frame
    u = (verts[:, :2] - start) @ d
    u0, u1 = max(u.min(), 0.0), min(u.max(), wall.length)
    z0 = max(verts[:, 2].min(), wall.base_z)
    z1 = min(verts[:, 2].max(), wall.base_z + wall.height)
    if u1 - u0 < 0.05 or z1 - z0 < 0.05:
        return None
    fillings = [rel.RelatedBuildingElement for rel in opening_el.HasFillings or ()]
    sill = max(0.0, z0 - storey.elevation)
    assumed = []
    if fillings and fillings[0].is_a("IfcDoor"):
        kind, ident = "door", fillings[0].GlobalId
    elif fillings and fillings[0].is_a("IfcWindow"):
        kind, ident = "window", fillings[0].GlobalId
    else:
        kind, ident = ("door" if sill <= 0.1 else "window"), opening_el.GlobalId
        assumed.append("kind")
    return Opening(id=ident, wall_id=wall.id, kind=kind, u_start_m=float(u0), width_m=float(u1 - u0),
                   height_m=float(z1 - max(z0, storey.elevation)), sill_m=float(sill), assumed=assumed)


def scoring_truth(truth: Building) -> Building:
    """A copy of `truth` with only the elements a scan-based detector is scored on: storeys with a
    room, straight prismatic walls reaching the wall band in those storeys, and their openings."""
    out = copy.deepcopy(truth)
    tagged = lambda e: any(a.startswith("truth:") and not a.startswith("truth:layer") for a in e.assumed)  # noqa: E731
    out.storeys = [s for s in out.storeys if not tagged(s)]
    out.walls = [w for w in out.walls if not tagged(w)]
    kept = {w.id for w in out.walls}
    out.openings = [o for o in out.openings if o.wall_id in kept and not tagged(o)]
    out.spaces = [s for s in out.spaces if not tagged(s)]
    return out


# ------------------------------------------------------------------------------------------
# Scanner
# ------------------------------------------------------------------------------------------
def _triangle_terms(rel: np.ndarray):
    """Per-triangle constants of the Moller-Trumbore test for rays from the origin: for a ray
    direction d, det = d.a, u = d.b / det, v = d.c / det, t = t_num / det."""
    v0 = rel[:, 0]
    e1 = rel[:, 1] - v0
    e2 = rel[:, 2] - v0
    c = np.cross(e1, v0)
    return np.cross(e2, e1), np.cross(v0, e2), c, np.einsum("ij,ij->i", e2, c)


def _angular_boxes(rel: np.ndarray, a_terms, n_el: int, n_az: int, el_min: float, step_el: float,
                   az0: float):
    """Pixel rows [i_lo, i_hi] and columns [j_lo, j_hi] (columns may pass n_az: wrap them) that
    can see each triangle (n, 3, 3, relative to the station); empty boxes have i_hi < i_lo."""
    step_az = 2 * np.pi / n_az
    rho = np.hypot(rel[..., 0], rel[..., 1])
    az = np.arctan2(rel[..., 1], rel[..., 0])
    el = np.arctan2(rel[..., 2], rho)
    wrap = lambda a: (a + np.pi) % (2 * np.pi) - np.pi  # noqa: E731
    d01, d12, d20 = wrap(az[:, 1] - az[:, 0]), wrap(az[:, 2] - az[:, 1]), wrap(az[:, 0] - az[:, 2])
    winding = d01 + d12 + d20
    encircles = (np.abs(winding) > np.pi) | np.any(rho < 1e-9, axis=1)
    a_lo = az[:, 0] + np.minimum(0, np.minimum(d01, d01 + d12))
    a_hi = az[:, 0] + np.maximum(0, np.maximum(d01, d01 + d12))
    el_lo, el_hi = el.min(axis=1), el.max(axis=1)
    # an edge's elevation has one extremum between its ends: z/rho is stationary where
    # (dz*b/2 - z0*a) s + (dz*c - z0*b/2) = 0 with rho^2(s) = a s^2 + b s + c
    for i0, i1 in ((0, 1), (1, 2), (2, 0)):
        p0, e = rel[:, i0], rel[:, i1] - rel[:, i0]
        qa = e[:, 0] ** 2 + e[:, 1] ** 2
        qb = 2 * (p0[:, 0] * e[:, 0] + p0[:, 1] * e[:, 1])
        qc = p0[:, 0] ** 2 + p0[:, 1] ** 2
        den = e[:, 2] * qb / 2 - p0[:, 2] * qa
        with np.errstate(divide="ignore", invalid="ignore"):
            s = (p0[:, 2] * qb / 2 - e[:, 2] * qc) / den
        inside = np.isfinite(s) & (s > 0) & (s < 1)
        p = p0 + np.where(inside, s, 0.0)[:, None] * e
        e_el = np.arctan2(p[:, 2], np.hypot(p[:, 0], p[:, 1]))
        el_lo = np.where(inside, np.minimum(el_lo, e_el), el_lo)
        el_hi = np.where(inside, np.maximum(el_hi, e_el), el_hi)
    # a triangle around the station's vertical reaches the pole on the side where it crosses it
    a, _, _, t_num = a_terms
    with np.errstate(divide="ignore", invalid="ignore"):
        crossing_z = t_num / a[:, 2]
    el_hi = np.where(encircles & (crossing_z >= 0), np.pi / 2, el_hi)
    el_lo = np.where(encircles & ~(crossing_z >= 0), -np.pi / 2, el_lo)
    eps = 1e-9
    i_lo = np.maximum(np.ceil((el_lo - el_min) / step_el - eps), 0).astype(np.int64)
    i_hi = np.minimum(np.floor((el_hi - el_min) / step_el + eps), n_el - 1).astype(np.int64)
    j_lo = np.ceil((a_lo - az0) / step_az - eps).astype(np.int64)
    j_hi = np.floor((a_hi - az0) / step_az + eps).astype(np.int64)
    j_hi = np.minimum(j_hi, j_lo + n_az - 1)
    j_lo = np.where(encircles, 0, j_lo)
    j_hi = np.where(encircles, n_az - 1, j_hi)
    return i_lo, i_hi, j_lo, j_hi


def render_station(triangles: np.ndarray, material: np.ndarray, station: np.ndarray, *,
                   angular_step_deg: float = 0.5, elevation_min_deg: float = -60.0,
                   azimuth_offset_deg: float = 0.0, glass_return_fraction: float = 0.03,
                   rng: np.random.Generator | None = None, max_pairs: int = 2_000_000):
    """Nearest hit per pixel of one scanner station's spherical grid (exact occlusion).

    triangles: (n, 3, 3) metres; material: (n,) SOLID/GLASS; station: (3,) ray origin. The grid has a
    constant elevation step of angular_step_deg from elevation_min_deg up to (not including) +90 deg,
    and 360/angular_step_deg azimuth columns from azimuth_offset_deg. A glass triangle stops a ray with
    probability glass_return_fraction (drawn from rng), otherwise the ray passes through it.
    max_pairs: (pixel, triangle) pairs tested at once, which bounds memory (about 200 bytes each).
    Returns (range_m (n_el, n_az) float64 with inf where nothing was hit, triangle index (n_el, n_az)
    int64 with -1, directions (n_el, n_az, 3)).
    """
    rng = rng if rng is not None else np.random.default_rng(0)
    step_el = math.radians(angular_step_deg)
    n_az = int(round(360.0 / angular_step_deg))
    el_min = math.radians(elevation_min_deg)
    n_el = int(math.floor((np.pi / 2 - el_min) / step_el - 1e-9)) + 1
    n_el -= int(el_min + (n_el - 1) * step_el >= np.pi / 2 - 1e-12)
    az0 = math.radians(azimuth_offset_deg)
    el = el_min + np.arange(n_el) * step_el
    az = az0 + np.arange(n_az) * (2 * np.pi / n_az)
    cos_el, sin_el, cos_az, sin_az = np.cos(el), np.sin(el), np.cos(az), np.sin(az)

    rel = np.asarray(triangles, np.float64) - np.asarray(station, np.float64)
    terms = _triangle_terms(rel)
    i_lo, i_hi, j_lo, j_hi = _angular_boxes(rel, terms, n_el, n_az, el_min, step_el, az0)
    # columns start in [0, n_az); a box that passes the seam becomes two pieces
    shift = np.where(j_lo < 0, n_az, 0)
    j_lo, j_hi = j_lo + shift, j_hi + shift
    wraps = j_hi >= n_az
    tri = np.concatenate([np.arange(len(rel)), np.flatnonzero(wraps)])
    p_i_lo, p_i_hi = i_lo[tri], i_hi[tri]
    p_j_lo = np.concatenate([j_lo, np.zeros(int(wraps.sum()), np.int64)])
    p_j_hi = np.concatenate([np.minimum(j_hi, n_az - 1), j_hi[wraps] - n_az])
    size = np.maximum(p_i_hi - p_i_lo + 1, 0) * np.maximum(p_j_hi - p_j_lo + 1, 0)

    # nearest first, so that most later triangles fall behind hits already found; the lower bound
    # of a triangle's range is the larger of its plane's and its bounding box's distance
    normal = terms[0] / np.maximum(np.linalg.norm(terms[0], axis=1), 1e-300)[:, None]
    plane_dist = np.abs(np.einsum("ij,ij->i", rel[:, 0], normal))
    box_dist = np.linalg.norm(np.maximum(np.maximum(rel.min(axis=1), -rel.max(axis=1)), 0.0), axis=1)
    lower_tri = np.maximum(plane_dist, box_dist)
    order = np.argsort(lower_tri[tri], kind="stable")
    order = order[size[order] > 0]
    tri, size = tri[order], size[order]
    p_i_lo, p_i_hi, p_j_lo, p_j_hi = p_i_lo[order], p_i_hi[order], p_j_lo[order], p_j_hi[order]
    lower = lower_tri[tri]
    a, b, c, t_num = terms
    glass = material == GLASS

    tile = 16
    n_ti, n_tj = -(-n_el // tile), -(-n_az // tile)
    tile_far = np.full(n_ti * n_tj, np.inf)  # farthest hit in each tile (inf while a pixel has none)
    best_t = np.full(n_el * n_az, np.inf)
    best_k = np.full(n_el * n_az, -1, dtype=np.int64)
    ends = np.cumsum(size)
    first = 0
    while first < len(tri):
        last = max(first + 1, int(np.searchsorted(ends, ends[first] - size[first] + max_pairs, "right")))
        ps = np.arange(first, last)
        # (piece, tile) pairs, dropping tiles whose every pixel already has a nearer hit
        ti0, tj0 = p_i_lo[ps] // tile, p_j_lo[ps] // tile
        ntc = p_j_hi[ps] // tile - tj0 + 1
        ntiles = (p_i_hi[ps] // tile - ti0 + 1) * ntc
        q = np.repeat(ps, ntiles)
        local = np.arange(len(q)) - np.repeat(np.cumsum(ntiles) - ntiles, ntiles)
        nt = np.repeat(ntc, ntiles)
        ti, tj = np.repeat(ti0, ntiles) + local // nt, np.repeat(tj0, ntiles) + local % nt
        visible = tile_far[ti * n_tj + tj] > lower[q]
        q, ti, tj = q[visible], ti[visible], tj[visible]
        r0, r1 = np.maximum(p_i_lo[q], ti * tile), np.minimum(p_i_hi[q], ti * tile + tile - 1)
        c0, c1 = np.maximum(p_j_lo[q], tj * tile), np.minimum(p_j_hi[q], tj * tile + tile - 1)
        nc = c1 - c0 + 1
        cnt = (r1 - r0 + 1) * nc
        owner = np.repeat(np.arange(len(q)), cnt)
        local = np.arange(len(owner)) - np.repeat(np.cumsum(cnt) - cnt, cnt)
        ncp = nc[owner]
        i = r0[owner] + local // ncp
        j = c0[owner] + local % ncp
        k = tri[q[owner]]
        pix = i * n_az + j
        keep = best_t[pix] > lower_tri[k]
        k, i, j, pix = k[keep], i[keep], j[keep], pix[keep]
        dx, dy, dz = cos_el[i] * cos_az[j], cos_el[i] * sin_az[j], sin_el[i]
        det = dx * a[k, 0] + dy * a[k, 1] + dz * a[k, 2]
        with np.errstate(divide="ignore", invalid="ignore"):
            inv = 1.0 / det
            u = (dx * b[k, 0] + dy * b[k, 1] + dz * b[k, 2]) * inv
            v = (dx * c[k, 0] + dy * c[k, 1] + dz * c[k, 2]) * inv
            t = t_num[k] * inv
            hit = (np.abs(det) > 1e-15) & (u >= 0) & (v >= 0) & (u + v <= 1) & (t > 1e-6)
        if glass_return_fraction < 1:
            g = hit & glass[k]
            if g.any():
                hit[g] = rng.random(int(g.sum())) < glass_return_fraction
        pix, t, k = pix[hit], t[hit], k[hit]
        np.minimum.at(best_t, pix, t)
        won = t == best_t[pix]
        best_k[pix[won]] = k[won]
        padded = np.full((n_ti * tile, n_tj * tile), -np.inf)
        padded[:n_el, :n_az] = best_t.reshape(n_el, n_az)
        tile_far = padded.reshape(n_ti, tile, n_tj, tile).max(axis=(1, 3)).reshape(-1)
        first = last
    dirs = np.stack([cos_el[:, None] * cos_az[None], cos_el[:, None] * sin_az[None],
                     np.broadcast_to(sin_el[:, None], (n_el, n_az))], axis=-1)
    return best_t.reshape(n_el, n_az), best_k.reshape(n_el, n_az), dirs


def _product_boxes(scene: IfcScene) -> tuple[np.ndarray, np.ndarray]:
    """(lo (P, 3), hi (P, 3)) axis-aligned bounds of each product of the scene."""
    pts_lo = scene.triangles.min(axis=1)
    pts_hi = scene.triangles.max(axis=1)
    lo = np.full((len(scene.labels), 3), np.inf)
    hi = np.full((len(scene.labels), 3), -np.inf)
    np.minimum.at(lo, scene.product, pts_lo)
    np.maximum.at(hi, scene.product, pts_hi)
    return lo, hi


def room_stations(truth: Building, scene: IfcScene, *, stations_per_room: int = 1,
                  scanner_height_m: float = 1.5, grid_m: float = 0.2,
                  rng: np.random.Generator | None = None) -> np.ndarray:
    """(S, 3) stations: `stations_per_room` in every room (a truth space without TAG_NO_ROOM), at
    scanner_height_m above its storey's floor. The first is the candidate (on a grid_m grid, randomly
    shifted by rng) farthest from the room's boundary and from furniture-size objects; the others
    are spread farthest from the chosen ones among candidates with at least half that clearance."""
    rng = rng if rng is not None else np.random.default_rng(0)
    lo, hi = _product_boxes(scene)
    size = hi[:, :2] - lo[:, :2]
    small = np.array([c not in ("IfcWall", "IfcWallStandardCase", "IfcSlab", "IfcCovering", "IfcSite",
                                "IfcRoof", "terrain") for c in scene.classes]) & np.all(size < OBSTACLE_MAX_EXTENT_M, axis=1)
    stations = []
    for space in truth.spaces:
        if TAG_NO_ROOM in space.assumed:
            continue
        room = Polygon(space.outline)
        z = truth.storey(space.storey_id).elevation + scanner_height_m
        x0, y0, x1, y1 = room.bounds
        sx, sy = rng.uniform(0, grid_m, 2)
        gx, gy = np.meshgrid(np.arange(x0 + sx, x1, grid_m), np.arange(y0 + sy, y1, grid_m))
        cand = np.column_stack([gx.ravel(), gy.ravel()])
        points = shapely.points(cand)
        inside = shapely.contains(room, points)
        cand, points = cand[inside], points[inside]
        if len(cand) == 0:
            p = room.representative_point()
            stations.append([p.x, p.y, z])
            continue
        clearance = shapely.distance(room.exterior, points)
        near_z = small & (lo[:, 2] < z + 0.3) & (hi[:, 2] > z - 1.2)
        if near_z.any():
            gap = np.maximum(np.maximum(lo[near_z, None, :2] - cand[None], cand[None] - hi[near_z, None, :2]), 0)
            clearance = np.minimum(clearance, np.hypot(gap[..., 0], gap[..., 1]).min(axis=0))
        chosen = [int(np.argmax(clearance))]
        pool = np.flatnonzero(clearance >= 0.5 * clearance[chosen[0]])
        while len(chosen) < stations_per_room and len(pool) > len(chosen):
            dist = np.min(np.linalg.norm(cand[pool, None] - cand[chosen][None], axis=2), axis=1)
            chosen.append(int(pool[np.argmax(dist)]))
        stations += [[cand[c, 0], cand[c, 1], z] for c in chosen]
    return np.array(stations, np.float64).reshape(-1, 3)


def terrain_stations(truth: Building, scene: IfcScene, *, distance_m: float = 6.0, spacing_m: float = 9.0,
                     scanner_height_m: float = 1.5, rng: np.random.Generator | None = None) -> np.ndarray:
    """(S, 3) stations on the terrain around the building: along each side of the walls' minimum
    rotated rectangle, distance_m out (nearer, down to 2 m, where the terrain ends sooner), one per
    spacing_m of side length (positions jittered by rng), scanner_height_m above the ground found by
    a vertical ray; none where no ground is found."""
    rng = rng if rng is not None else np.random.default_rng(0)
    ends = np.array([p for w in truth.walls for p in (w.start, w.end)])
    if len(ends) < 3:
        return np.zeros((0, 3))
    rect = MultiPoint(ends).minimum_rotated_rectangle
    corners = np.asarray(shapely.geometry.polygon.orient(rect, 1.0).exterior.coords)[:-1]
    top = scene.triangles[..., 2].max() + 1.0
    out = []
    for n in range(len(corners)):
        a, b = corners[n], corners[(n + 1) % len(corners)]
        length = float(np.hypot(*(b - a)))
        if length < 1.0:
            continue
        d = (b - a) / length
        outward = np.array([d[1], -d[0]])
        count = max(1, int(math.ceil(length / spacing_m)))
        for m in range(count):
            along = a + d * (m + 0.5 + rng.uniform(-0.15, 0.15)) * length / count
            for dist in np.unique(np.clip([distance_m, distance_m * 0.6, distance_m * 0.35], 2.0, None))[::-1]:
                p = along + outward * dist
                t = _ray_hits(scene.triangles - np.array([p[0], p[1], top]), np.array([0.0, 0.0, -1.0]))
                if np.isfinite(t):
                    out.append([p[0], p[1], top - t + scanner_height_m])
                    break
    return np.array(out, np.float64).reshape(-1, 3)


def scan_ifc(path, *, seed: int = 0, stations_per_room: int = 1, angular_step_deg: float = 0.5,
             range_noise_m: float = 0.002, glass_return_fraction: float = 0.03, outside_stations: bool = True,
             scan: ScanSpec | None = None, ground_z: float | None = None) -> tuple[PointCloud, Building]:
    """Simulated terrestrial laser scan of the IFC model `path`; returns (cloud, truth).

    Stations: `stations_per_room` per room and, when outside_stations, around the building.
    angular_step_deg: the scanner's constant angular step; range_noise_m: standard deviation of the
    Gaussian range noise; glass_return_fraction: chance that glass stops a ray. The other scanner
    values (min/max range, scanner height, lowest elevation, outside distance and spacing, and the
    survey realism: range-dependent noise and loss, coarse stations, mixed pixels, registration
    errors, stray and glitch points) come from `scan` (ScanSpec defaults when None; its raised
    outside stations are not used here); ground_z: the assumed terrain's z when the site has no body
    (see `ifc_scene`). Deterministic for a seed.
    The cloud is in the truth's local frame (cloud.origin = truth.origin), scan_index = station.
    """
    base = scan or ScanSpec()
    spec = ScanSpec(**{**base.__dict__, "seed": seed, "stations_per_room": stations_per_room,
                       "angular_step_deg": angular_step_deg, "range_noise_m": range_noise_m,
                       "glass_return_fraction": glass_return_fraction, "outside_stations": outside_stations})
    if stations_per_room < 1:
        raise ValueError(f"stations_per_room must be at least 1, got {stations_per_room}")
    truth = ifc_truth(path, scanner_height_m=spec.scanner_height_m)
    scene = ifc_scene(path, ground_z)
    rng = np.random.default_rng([spec.seed, 17])
    stations = room_stations(truth, scene, stations_per_room=spec.stations_per_room,
                             scanner_height_m=spec.scanner_height_m, rng=rng)
    if spec.outside_stations:
        outside = terrain_stations(truth, scene, distance_m=float(np.mean(spec.outside_distance_m)),
                                   spacing_m=spec.outside_spacing_m, scanner_height_m=spec.scanner_height_m,
                                   rng=rng)
        stations = np.concatenate([stations, outside])
    if len(stations) == 0:
        raise InputError(path, "no room with a ceiling to put a scanner station in, and no outside station")
    effects = np.random.default_rng([spec.seed, 19])
    normals = np.cross(scene.triangles[:, 1] - scene.triangles[:, 0], scene.triangles[:, 2] - scene.triangles[:, 0])
    normals /= np.maximum(np.linalg.norm(normals, axis=1), 1e-300)[:, None]
    steps = station_steps(spec, len(stations))
    rotations, translations = registration_errors(spec, len(stations))
    chunks, index = [], []
    for s_i, station in enumerate(stations):
        step = float(steps[s_i])
        t, k, dirs = render_station(scene.triangles, scene.material, station,
                                    angular_step_deg=step, elevation_min_deg=spec.elevation_min_deg,
                                    azimuth_offset_deg=float(rng.uniform(0, step)),
                                    glass_return_fraction=spec.glass_return_fraction, rng=rng)
        dirs, k = dirs.reshape(-1, 3), k.reshape(-1)
        cos = np.where(k >= 0, np.abs(np.einsum("ij,ij->i", dirs, normals[np.maximum(k, 0)])), 0.0)
        points, _ = scanner_returns(station, dirs, t.reshape(-1), cos, np.arange(t.size), t.shape, step, spec,
                                    rng, effects, rotations[s_i], translations[s_i])
        chunks.append(points.astype(np.float32))
        index.append(np.full(len(points), s_i, np.uint16))
    stray, stray_station = stray_points(stations, np.asarray(truth.origin, np.float64), spec)
    chunks.append(stray.astype(np.float32))
    index.append(stray_station)
    cloud = PointCloud(np.concatenate(chunks), origin=np.asarray(truth.origin, np.float64),
                       scan_index=np.concatenate(index),
                       source=f"simulated scan of {os.path.basename(os.fspath(path))}, {len(stations)} stations",
                       warnings=list(scene.warnings), stations=registered_stations(stations, translations))
    return cloud, truth
