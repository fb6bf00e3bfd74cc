"""Walls: IfcWall with Axis and Body representations, an IfcWallType with an IfcMaterialLayerSet
per distinct thickness, IfcMaterialLayerSetUsage on each wall, IfcRelConnectsPathElements at
corners and T-junctions, Pset_WallCommon and Qto_WallBaseQuantities."""
from __future__ import annotations

import numpy as np
import ifcopenshell
import ifcopenshell.api.material
import ifcopenshell.api.type
import shapely

from engine.ifc.guids import guid_for
from engine.ifc.properties import add_property_set, add_quantity_set
from engine.ifc.quantities import wall_quantities
from engine.model import Opening, Wall


def wall_type_name(thickness_m: float) -> str:
    """Type name of walls of this thickness, rounded to 1 cm: 0.238 -> "Wall 240 mm"."""
    return f"Wall {round(thickness_m * 100) * 10} mm"


def create_wall_types(model: ifcopenshell.file, walls: list[Wall]) -> dict[str, ifcopenshell.entity_instance]:
    """One IfcWallType per distinct thickness (rounded to 1 cm), each with a one-layer
    IfcMaterialLayerSet of that thickness. Returns {type name: IfcWallType}."""
    types = {}
    material = None
    for name in sorted({wall_type_name(w.thickness) for w in walls}, key=lambda n: int(n.split()[1])):
        if material is None:
            material = ifcopenshell.api.material.add_material(model, name="Unidentified wall material",
                                                              category="not classified")
        thickness = int(name.split()[1]) / 1000
        wall_type = model.create_entity("IfcWallType", GlobalId=guid_for(f"IfcWallType:{name}"), Name=name,
                                        PredefinedType="STANDARD")
        layer_set = ifcopenshell.api.material.add_material_set(model, name=name, set_type="IfcMaterialLayerSet")
        layer = ifcopenshell.api.material.add_layer(model, layer_set=layer_set, material=material)
        ifcopenshell.api.material.edit_layer(model, layer=layer, attributes={"LayerThickness": thickness})
        ifcopenshell.api.material.assign_material(model, products=[wall_type], material=layer_set)
        types[name] = wall_type
    return types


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


def create_walls(model: ifcopenshell.file, shapes, walls: list[Wall], openings_by_wall: dict[str, list[Opening]],
                 storey_placement, storey_elevation: float, wall_types: dict, external: np.ndarray,
                 join_tolerance_m: float = 0.05) -> list[ifcopenshell.entity_instance]:
    """IfcWall per wall of one storey, placed relative to the storey at its axis start (x along
    the axis, base at base_z), with Axis + Body, material layer set usage (centred on the axis),
    Pset_WallCommon, Qto_WallBaseQuantities, and path connections. Returns the IfcWalls in order."""
    products = []
    for wall, is_external in zip(walls, external):
        length = wall.length
        ifc_wall = model.create_entity("IfcWall", GlobalId=guid_for(f"IfcWall:{wall.id}"), Name=wall.id,
                                       PredefinedType="STANDARD")
        ifc_wall.Representation = shapes.product_shape(
            shapes.axis_representation(length),
            shapes.box_representation(0.0, -wall.thickness / 2, length, wall.thickness, wall.height))
        ifc_wall.ObjectPlacement = shapes.placement(
            storey_placement, (wall.start[0], wall.start[1], wall.base_z - storey_elevation), wall.direction)
        add_property_set(model, ifc_wall, "Pset_WallCommon", {
            "Reference": ("IfcIdentifier", wall_type_name(wall.thickness)),
            "IsExternal": ("IfcBoolean", bool(is_external)),
        })
        quantities = wall_quantities(wall, openings_by_wall.get(wall.id, []), storey_elevation)
        add_quantity_set(model, ifc_wall, "Qto_WallBaseQuantities",
                         {k: ("area" if "Area" in k else "volume" if "Volume" in k else "length", v)
                          for k, v in quantities.items()})
        products.append(ifc_wall)
    by_type: dict[str, list] = {}
    for wall, ifc_wall in zip(walls, products):
        by_type.setdefault(wall_type_name(wall.thickness), []).append(ifc_wall)
    for name, members in by_type.items():
        ifcopenshell.api.type.assign_type(model, related_objects=members, relating_type=wall_types[name])
    for wall, ifc_wall in zip(walls, products):
        usage = ifc_wall.HasAssociations[0].RelatingMaterial if ifc_wall.HasAssociations else None
        if usage is None or not usage.is_a("IfcMaterialLayerSetUsage"):
            layer_set = wall_types[wall_type_name(wall.thickness)].HasAssociations[0].RelatingMaterial
            usage = ifcopenshell.api.material.assign_material(model, products=[ifc_wall],
                                                              type="IfcMaterialLayerSetUsage", material=layer_set)
            usage = ifc_wall.HasAssociations[0].RelatingMaterial
        # the axis is the wall's centreline: the layer set starts half a thickness to the right
        usage.OffsetFromReferenceLine = -wall_types[wall_type_name(wall.thickness)].HasAssociations[0] \
            .RelatingMaterial.MaterialLayers[0].LayerThickness / 2
    for i, end_i, j, end_j in find_joins(walls, join_tolerance_m):
        model.create_entity("IfcRelConnectsPathElements", GlobalId=guid_for(f"join:{walls[i].id}:{walls[j].id}"),
                            RelatingElement=products[i], RelatedElement=products[j],
                            RelatingPriorities=[], RelatedPriorities=[],
                            RelatingConnectionType=end_i, RelatedConnectionType=end_j)
    return products
