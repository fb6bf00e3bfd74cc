"""Walls: IfcWall with Axis and Body representations, an IfcWallType with an IfcMaterialLayerSet
per distinct thickness, IfcMaterialLayerSetUsage on each wall, IfcRelConnectsPathElements at
corners and T-junctions, Pset_WallCommon and Qto_WallBaseQuantities."""
from __future__ import annotations

import numpy as np
import ifcopenshell
import shapely

from cloud2ifc.engine.ifc.entities import new, relationship
from cloud2ifc.engine.ifc.properties import SharedPropertySets, add_quantity_set
from cloud2ifc.engine.ifc.quantities import body_outline, wall_quantities
from cloud2ifc.engine.model import Opening, Wall


#: Wall thicknesses are modelled in steps of this size (m): one wall type per step.
WALL_THICKNESS_STEP_M = 0.005


def modelled_thickness_m(thickness_m: float, step_m: float = WALL_THICKNESS_STEP_M) -> float:
    """The thickness a wall is modelled with: the measured one rounded to the nearest step_m
    (at least one step). The body, the layer set and the type name all use this one value."""
    return round(max(round(thickness_m / step_m), 1) * step_m, 6)


def wall_type_name(thickness_m: float) -> str:
    """Type name of walls of this (modelled) thickness: 0.24 -> "Wall 240 mm"."""
    return f"Wall {round(modelled_thickness_m(thickness_m) * 1000)} mm"


def create_wall_types(model: ifcopenshell.file, guids, walls: list[Wall], material) -> dict[str, ifcopenshell.entity_instance]:
    """One IfcWallType per distinct modelled thickness, each with a one-layer IfcMaterialLayerSet of
    exactly that thickness in `material`. Returns {type name: IfcWallType}."""
    types = {}
    for thickness in sorted({modelled_thickness_m(w.thickness) for w in walls}):
        name = wall_type_name(thickness)
        wall_type = new(model, "IfcWallType", GlobalId=guids(f"IfcWallType:{name}"), Name=name,
                        PredefinedType="STANDARD")
        relationship(model, guids, "IfcRelAssociatesMaterial", [wall_type], one_layer_set(model, name, material, thickness))
        types[name] = wall_type
    return types


def one_layer_set(model: ifcopenshell.file, name: str, material, thickness_m: float):
    """IfcMaterialLayerSet `name` of one layer of `material`, thickness_m thick (a wall or slab type's)."""
    layer = new(model, "IfcMaterialLayer", Material=material, LayerThickness=float(thickness_m))
    return new(model, "IfcMaterialLayerSet", MaterialLayers=[layer], LayerSetName=name)


def infer_external(walls: list[Wall], probe_m: float = 0.25) -> np.ndarray:
    """Whether each wall of one storey is on the outside of the storey's footprint (the convex
    hull of all its walls' faces): True when a point `probe_m` beyond either face, at the wall's
    middle, lies outside the hull. Returns a bool array, one per wall."""
    if not walls:
        return np.zeros(0, bool)
    start = np.array([w.start for w in walls], float)
    end = np.array([w.end for w in walls], float)
    half = np.array([w.thickness for w in walls]) / 2
    direction = end - start
    direction /= np.maximum(np.hypot(direction[:, 0], direction[:, 1]), 1e-12)[:, None]
    normal = np.stack([-direction[:, 1], direction[:, 0]], axis=1)
    corners = np.concatenate([start + normal * half[:, None], start - normal * half[:, None],
                              end + normal * half[:, None], end - normal * half[:, None]])
    hull = shapely.convex_hull(shapely.multipoints(corners)).buffer(1e-6)
    middle = (start + end) / 2
    offset = normal * (half + probe_m)[:, None]
    left = shapely.contains_xy(hull, *(middle + offset).T)
    right = shapely.contains_xy(hull, *(middle - offset).T)
    return ~(left & right)


def find_joins(walls: list[Wall], tolerance_m: float = 0.05) -> list[tuple[int, str, int, str]]:
    """Geometric joins between the walls of one storey: (i, "ATSTART"/"ATEND", j, connection) where
    wall i's axis end is within tolerance_m (plus half the thicker wall, for walls detected up to
    the other's face) of wall j's axis end (connection "ATSTART"/"ATEND") or of the interior of
    wall j's axis (connection "ATPATH", a T-junction). Each end-to-end pair is listed once."""
    n = len(walls)
    if n < 2:
        return []
    ends = np.array([[w.start, w.end] for w in walls], float)  # (n, 2 ends, 2)
    thickness = np.array([w.thickness for w in walls])
    points = ends.reshape(-1, 2)
    owner = np.repeat(np.arange(n), 2)
    names = ("ATSTART", "ATEND")
    joins = []
    reach = tolerance_m + np.maximum(thickness[owner][:, None], thickness[owner][None, :]) / 2
    gap = np.hypot(*(points[:, None, :] - points[None, :, :]).transpose(2, 0, 1))
    end_to_end = (gap <= reach) & (owner[:, None] < owner[None, :])
    joined_end = np.zeros((2 * n, n), bool)  # point p already joined to wall j end-to-end
    for a, b in zip(*np.nonzero(end_to_end)):
        joins.append((int(owner[a]), names[a % 2], int(owner[b]), names[b % 2]))
        joined_end[a, owner[b]] = joined_end[b, owner[a]] = True
    # end of one wall on the interior of another (T-junction)
    start, direction = ends[:, 0], ends[:, 1] - ends[:, 0]
    length = np.maximum(np.hypot(direction[:, 0], direction[:, 1]), 1e-12)
    direction = direction / length[:, None]
    rel = points[:, None, :] - start[None, :, :]  # (2n, n, 2)
    along = np.einsum("pjk,jk->pj", rel, direction)
    across = np.abs(rel[..., 0] * direction[None, :, 1] - rel[..., 1] * direction[None, :, 0])
    inside = (along > tolerance_m) & (along < length[None, :] - tolerance_m)
    on_path = inside & (across <= tolerance_m + thickness[None, :] / 2) & (owner[:, None] != np.arange(n)[None, :])
    on_path &= ~joined_end
    for p, j in zip(*np.nonzero(on_path)):
        joins.append((int(owner[p]), names[p % 2], int(j), "ATPATH"))
    return joins


#: Walls whose directions differ by less than this are collinear: their bodies meet square (butt).
COLLINEAR_ANGLE_DEG = 5.0
#: A mitre may move a body end at most this many times the thicker wall's thickness beyond the
#: axis end (very acute corners): beyond that the walls meet square and a note says so.
MAX_MITRE_EXTENSION = 4.0
#: Shortest body face (m) left after trimming a wall at its junctions.
MIN_FACE_LENGTH_M = 0.001


def wall_body_ends(walls: list[Wall], joins: list[tuple[int, str, int, str]],
                   collinear_angle_deg: float = COLLINEAR_ANGLE_DEG,
                   max_mitre_extension: float = MAX_MITRE_EXTENSION) -> tuple[np.ndarray, list[str]]:
    """Where each wall's body ends so that joined walls meet cleanly, from `joins` (find_joins).

    Returns (ends, notes): ends[k, e, f] is the distance in metres along wall k's axis from its
    start to the end of its body at axis end e (0 start, 1 end) on face f (0 the left face at
    +thickness/2, 1 the right face); without a join it is the axis end (0 or length). notes say
    where a junction could not be modelled cleanly.
    - Two walls meeting end to end (an L corner) are mitred: both bodies end on the line through
      the corner of their outer faces and the corner of their inner faces, so the outer corner is
      closed and the bodies do not overlap, whatever their thicknesses. Collinear walls meet square.
    - A wall ending on the side of another (ATPATH, a T-junction) ends on that wall's near face.
    - At a point where three or more wall ends meet, the thickest collinear pair runs through
      (square ends) and the others end on its face.
    """
    n = len(walls)
    ends = np.zeros((n, 2, 2))
    if n == 0:
        return ends, []
    start = np.array([w.start for w in walls], float)
    direction = np.array([w.direction for w in walls])
    normal = np.stack([-direction[:, 1], direction[:, 0]], axis=1)
    half = np.array([w.thickness for w in walls]) / 2
    length = np.array([w.length for w in walls])
    ends[:, 1, :] = length[:, None]
    sin_collinear = np.sin(np.radians(collinear_angle_deg))
    notes = []
    end_index = {"ATSTART": 0, "ATEND": 1}

    def away(k, e):  # unit vector from wall k's end e into its body
        return direction[k] if e == 0 else -direction[k]

    def face_cut(k, q, u):
        """Distances along wall k's axis where its left and right face lines cross the line q + s u."""
        cross = direction[k, 0] * u[1] - direction[k, 1] * u[0]
        if abs(cross) < sin_collinear:
            return None
        result = []
        for side in (1.0, -1.0):
            rel = q - (start[k] + normal[k] * side * half[k])
            result.append((rel[0] * u[1] - rel[1] * u[0]) / cross)
        return np.array(result)

    def end_on_face(k, e, j):
        """Wall k's end e stops on the face of wall j on k's side of j."""
        side = np.sign((start[k] + direction[k] * length[k] / 2 - start[j]) @ normal[j])
        cut = face_cut(k, start[j] + normal[j] * side * half[j], direction[j]) if side else None
        if cut is not None:
            ends[k, e] = cut

    def mitre(i, ei, j, ej):
        away_i, away_j = away(i, ei), away(j, ej)
        if abs(direction[i, 0] * direction[j, 1] - direction[i, 1] * direction[j, 0]) < sin_collinear:
            return  # collinear (straight on or folded back): square ends at the axis point
        out_i, out_j = -np.sign(normal[i] @ away_j), -np.sign(normal[j] @ away_i)
        corners = []
        for sign in (1.0, -1.0):  # outer faces' corner, then inner faces' corner
            p, q = start[i] + normal[i] * sign * out_i * half[i], start[j] + normal[j] * sign * out_j * half[j]
            rel = q - p
            a = (rel[0] * direction[j, 1] - rel[1] * direction[j, 0]) / \
                (direction[i, 0] * direction[j, 1] - direction[i, 1] * direction[j, 0])
            corners.append(p + a * direction[i])
        cut_line = corners[1] - corners[0]
        if np.hypot(*cut_line) < 1e-9:
            return
        cut_line /= np.hypot(*cut_line)
        cut_i, cut_j = face_cut(i, corners[0], cut_line), face_cut(j, corners[0], cut_line)
        limit = max_mitre_extension * 2 * max(half[i], half[j])
        if cut_i is None or cut_j is None or np.abs(cut_i - ends[i, ei]).max() > limit \
                or np.abs(cut_j - ends[j, ej]).max() > limit:
            notes.append(f"walls {walls[i].id} and {walls[j].id} meet at too acute an angle for a mitre: "
                         "square ends at their axis point")
            return
        ends[i, ei], ends[j, ej] = cut_i, cut_j

    # wall ends that meet end to end form nodes (union-find over (wall, end) keys)
    parent: dict[tuple[int, int], tuple[int, int]] = {}

    def root(key):
        while parent.setdefault(key, key) != key:
            key = parent[key]
        return key

    on_path: dict[tuple[int, int], list[int]] = {}
    for i, end_i, j, end_j in joins:
        a = (i, end_index[end_i])
        if end_j == "ATPATH":
            on_path.setdefault(a, []).append(j)
        else:
            parent[root(a)] = root((j, end_index[end_j]))
    nodes: dict[tuple[int, int], list[tuple[int, int]]] = {}
    for key in sorted(parent):
        nodes.setdefault(root(key), []).append(key)
    for members in nodes.values():
        members = [m for m in members if m not in on_path]
        if len(members) == 2:
            mitre(*members[0], *members[1])
        elif len(members) > 2:
            pairs = [(min(half[a[0]], half[b[0]]), -a[0], -b[0], a, b) for x, a in enumerate(members)
                     for b in members[x + 1:] if away(*a) @ away(*b) < -np.cos(np.radians(collinear_angle_deg))]
            if not pairs:
                notes.append("walls " + ", ".join(walls[k].id for k, _ in members) +
                             " meet at one point without a straight pair: their bodies overlap there")
                continue
            *_, a, b = max(pairs)
            through = a[0] if half[a[0]] >= half[b[0]] else b[0]
            for k, e in members:
                if (k, e) not in (a, b):
                    end_on_face(k, e, through)
    for (k, e), targets in sorted(on_path.items()):
        point = start[k] + direction[k] * length[k] * e
        across = [abs((point - start[j]) @ normal[j]) for j in targets]
        end_on_face(k, e, targets[int(np.argmin(across))])
    short = np.nonzero((ends[:, 1, :] - ends[:, 0, :]).min(axis=1) < MIN_FACE_LENGTH_M)[0]
    for k in short:
        notes.append(f"wall {walls[k].id} is too short for its junctions: its body runs from axis end to end")
        ends[k] = [[0.0, 0.0], [length[k], length[k]]]
    return ends, notes


def create_walls(model: ifcopenshell.file, guids, shapes, walls: list[Wall],
                 openings_by_wall: dict[str, list[Opening]], storey_placement, storey_elevation: float,
                 wall_types: dict, external: np.ndarray, typed: dict[str, list],
                 shared_psets: SharedPropertySets, join_tolerance_m: float = 0.05) -> tuple[list[ifcopenshell.entity_instance], list[str]]:
    """IfcWall per wall of one storey, placed relative to the storey at its axis start (x along
    the axis, base at base_z), with an Axis (the centreline, start to end) and a Body (the plan
    outline from wall_body_ends: mitred at corners, ending on the through wall's face at
    T-junctions) representation, material layer set usage (centred on the axis),
    Pset_WallCommon (from `shared_psets`: one per type and IsExternal), Qto_WallBaseQuantities of
    that body, and path connections. Each wall is
    appended to typed[its type name] (for one IfcRelDefinesByType per type, engine.ifc.entities.assign_types).
    Returns (the IfcWalls in order, notes on junctions that could not be modelled cleanly)."""
    joins = find_joins(walls, join_tolerance_m)
    face_ends, notes = wall_body_ends(walls, joins)
    products = []
    for wall, is_external, wall_ends in zip(walls, external, face_ends):
        ifc_wall = new(model, "IfcWall", GlobalId=guids(f"IfcWall:{wall.id}"), Name=wall.id,
                       ObjectPlacement=shapes.placement(storey_placement,
                                                        (wall.start[0], wall.start[1], wall.base_z - storey_elevation),
                                                        wall.direction),
                       Representation=shapes.product_shape(
                           shapes.axis_representation(wall.length),
                           shapes.outline_representation(body_outline(wall, wall_ends), wall.height)),
                       PredefinedType="STANDARD")
        shared_psets.add(ifc_wall, "Pset_WallCommon", {
            "Reference": ("IfcIdentifier", wall_type_name(wall.thickness)),
            "IsExternal": ("IfcBoolean", bool(is_external)),
        })
        quantities = wall_quantities(wall, openings_by_wall.get(wall.id, []), storey_elevation, wall_ends)
        add_quantity_set(model, ifc_wall, "Qto_WallBaseQuantities",
                         {k: ("area" if "Area" in k else "volume" if "Volume" in k else "length", v)
                          for k, v in quantities.items()})
        products.append(ifc_wall)
    by_type: dict[str, list] = {}
    for wall, ifc_wall in zip(walls, products):
        by_type.setdefault(wall_type_name(wall.thickness), []).append(ifc_wall)
    for name, members in by_type.items():
        wall_type = wall_types[name]
        typed.setdefault(name, []).extend(members)
        # one usage per type and storey; the axis is the wall's centreline: the layer set starts
        # half a thickness to the right
        layer_set = wall_type.HasAssociations[0].RelatingMaterial
        usage = new(model, "IfcMaterialLayerSetUsage", ForLayerSet=layer_set, LayerSetDirection="AXIS2",
                    DirectionSense="POSITIVE", OffsetFromReferenceLine=-layer_set.MaterialLayers[0].LayerThickness / 2)
        relationship(model, guids, "IfcRelAssociatesMaterial", members, usage)
    for i, end_i, j, end_j in joins:
        new(model, "IfcRelConnectsPathElements", GlobalId=guids(f"join:{walls[i].id}:{walls[j].id}"),
            RelatingElement=products[i], RelatedElement=products[j], RelatingPriorities=[], RelatedPriorities=[],
            RelatingConnectionType=end_i, RelatedConnectionType=end_j)
    return products, notes
