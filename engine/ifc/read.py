"""read_ifc: an IFC2X3/IFC4 file -> Building in the file's own (local) frame, so that engine.evaluate
can score IFC output. Reads cloud2ifc's files losslessly (ids, confidences, review states from the
Cloud2IFC_Detection property set) and other files' storeys, walls with an Axis, openings with their
doors/windows, slabs and spaces from their geometry."""
from __future__ import annotations

import os

import numpy as np
import ifcopenshell
import ifcopenshell.geom
import ifcopenshell.util.element
import ifcopenshell.util.placement
import ifcopenshell.util.unit
import shapely
from shapely.geometry.polygon import orient

from cloud2ifc.engine.errors import InputError
from cloud2ifc.engine.ifc.properties import DETECTION_PSET
from cloud2ifc.engine.model import Building, Element, Opening, Slab, Space, Storey, Wall


def read_ifc(path) -> Building:
    """The Building described by the IFC file at `path` (.ifc or .ifczip). Coordinates are metres in
    the file's project frame; Building.origin comes from IfcMapConversion (zeros when absent).
    Elements that cannot be read are listed in Building.warnings."""
    path = os.fspath(path)
    if not os.path.isfile(path):
        raise InputError(path, "IFC file not found")
    try:
        model = ifcopenshell.open(path)
    except Exception as exc:  # ifcopenshell raises several kinds for malformed files
        raise InputError(path, f"not a readable IFC file ({exc})") from None
    return _Reader(model, path).building()


class _Reader:
    def __init__(self, model: ifcopenshell.file, path: str):
        self.model = model
        self.path = path
        self.scale = ifcopenshell.util.unit.calculate_unit_scale(model)  # project length unit -> m
        self.settings = ifcopenshell.geom.settings()
        self.settings.set("use-world-coords", True)
        self.warnings: list[str] = []

    # -- whole building ------------------------------------------------------------------
    def building(self) -> Building:
        buildings = self.model.by_type("IfcBuilding")
        result = Building(name=(buildings[0].Name if buildings and buildings[0].Name else "Building"),
                          origin=self.origin())
        storey_of = {}
        for ifc_storey in self.model.by_type("IfcBuildingStorey"):
            storey = self.storey(ifc_storey)
            storey_of[ifc_storey.id()] = storey
            result.storeys.append(storey)
        result.storeys.sort(key=lambda s: s.elevation)
        for k, storey in enumerate(result.storeys):
            if "height" in storey.assumed and k + 1 < len(result.storeys):
                storey.height = result.storeys[k + 1].elevation - storey.elevation
                storey.assumed.remove("height")
        for ifc_wall in self.model.by_type("IfcWall"):
            storey = storey_of.get(getattr(ifcopenshell.util.element.get_container(ifc_wall), "id", lambda: None)())
            wall = self.wall(ifc_wall, storey)
            if wall is None:
                continue
            result.walls.append(wall)
            result.openings += self.openings(ifc_wall, wall, storey)
        for ifc_slab in self.model.by_type("IfcSlab"):
            slab = self.slab(ifc_slab, storey_of)
            if slab is not None:
                result.slabs.append(slab)
        floors = sorted((s for s in result.slabs if s.kind != "roof"), key=lambda s: s.top_z)
        for k, slab in enumerate(floors):
            slab.kind = "floor" if k == 0 else "intermediate"
        for ifc_space in self.model.by_type("IfcSpace"):
            space = self.space(ifc_space, storey_of)
            if space is not None:
                result.spaces.append(space)
        result.warnings = self.warnings
        return result

    def origin(self) -> list[float]:
        conversions = self.model.by_type("IfcMapConversion") if self.model.schema != "IFC2X3" else []
        if not conversions:
            return [0.0, 0.0, 0.0]
        c = conversions[0]
        return [float(c.Eastings) * self.scale, float(c.Northings) * self.scale,
                float(c.OrthogonalHeight) * self.scale]

    # -- elements ------------------------------------------------------------------------
    def storey(self, ifc_storey) -> Storey:
        if ifc_storey.Elevation is not None:
            elevation = float(ifc_storey.Elevation) * self.scale
        else:
            elevation = float(self.matrix(ifc_storey)[2, 3])
        height = self.quantity(ifc_storey, "Qto_BuildingStoreyBaseQuantities", "NetHeight")
        storey = Storey(id=ifc_storey.GlobalId, name=ifc_storey.Name or "", elevation=elevation,
                        height=3.0 if height is None else height)
        self.detection(ifc_storey, storey)
        if height is None:
            storey.assumed.append("height")
        return storey

    def wall(self, ifc_wall, storey: Storey | None) -> Wall | None:
        if storey is None:
            self.warnings.append(f"{self.path}: wall {ifc_wall.GlobalId} is in no storey: left out")
            return None
        ends = self.axis_ends(ifc_wall)
        if ends is None:
            self.warnings.append(f"{self.path}: wall {ifc_wall.GlobalId} has no Axis representation: left out")
            return None
        matrix = self.matrix(ifc_wall)
        start, end = (matrix @ np.array([x, y, 0.0, 1.0]) for x, y in ends)
        wall = Wall(id=ifc_wall.GlobalId, storey_id=storey.id, start=[float(start[0]), float(start[1])],
                    end=[float(end[0]), float(end[1])], base_z=float(start[2]))
        thickness = self.quantity(ifc_wall, "Qto_WallBaseQuantities", "Width")
        height = self.quantity(ifc_wall, "Qto_WallBaseQuantities", "Height")
        if thickness is None or height is None:
            local = self.in_wall_frame(ifc_wall, wall)
            if local is None:
                self.warnings.append(f"{self.path}: wall {ifc_wall.GlobalId} has no body: left out")
                return None
            thickness = float(np.ptp(local[:, 1])) if thickness is None else thickness
            wall.base_z = float(local[:, 2].min())
            height = float(np.ptp(local[:, 2])) if height is None else height
        wall.thickness, wall.height = thickness, height
        common = ifcopenshell.util.element.get_pset(ifc_wall, "Pset_WallCommon") or {}
        external = common.get("IsExternal")
        wall.is_external = external if isinstance(external, bool) else None
        self.detection(ifc_wall, wall)
        return wall

    def openings(self, ifc_wall, wall: Wall, storey: Storey) -> list[Opening]:
        result = []
        for rel in getattr(ifc_wall, "HasOpenings", ()):
            void = rel.RelatedOpeningElement
            local = self.in_wall_frame(void, wall)
            if local is None:
                self.warnings.append(f"{self.path}: opening {void.GlobalId} has no body: left out")
                continue
            fillings = [r.RelatedBuildingElement for r in getattr(void, "HasFillings", ())]
            filling = fillings[0] if fillings else None
            bottom = float(local[:, 2].min())
            opening = Opening(id=void.GlobalId, wall_id=wall.id, u_start_m=float(local[:, 0].min()),
                              width_m=float(np.ptp(local[:, 0])), height_m=float(np.ptp(local[:, 2])),
                              sill_m=bottom - storey.elevation)
            if filling is not None and filling.is_a("IfcDoor"):
                opening.kind = "door"
            elif filling is not None and filling.is_a("IfcWindow"):
                opening.kind = "window"
            else:
                opening.kind = "door" if opening.sill_m <= 0.1 else "window"
                opening.assumed.append("kind")
            self.detection(filling if filling is not None else void, opening)
            result.append(opening)
        return result

    def slab(self, ifc_slab, storey_of) -> Slab | None:
        container = ifcopenshell.util.element.get_container(ifc_slab)
        storey = storey_of.get(container.id()) if container is not None else None
        footprint = self.footprint(ifc_slab)
        if storey is None or footprint is None:
            self.warnings.append(f"{self.path}: slab {ifc_slab.GlobalId} has no storey or no body: left out")
            return None
        outline, z_min, z_max = footprint
        kind = "roof" if ifc_slab.PredefinedType == "ROOF" else "floor"
        slab = Slab(id=ifc_slab.GlobalId, kind=kind, top_z=z_max, thickness=z_max - z_min, outline=outline,
                    storey_id=storey.id)
        self.detection(ifc_slab, slab)
        return slab

    def space(self, ifc_space, storey_of) -> Space | None:
        parent = ifcopenshell.util.element.get_aggregate(ifc_space) or ifcopenshell.util.element.get_container(ifc_space)
        storey = storey_of.get(parent.id()) if parent is not None else None
        footprint = self.footprint(ifc_space)
        if storey is None or footprint is None:
            self.warnings.append(f"{self.path}: space {ifc_space.GlobalId} has no storey or no body: left out")
            return None
        outline, z_min, z_max = footprint
        area = self.quantity(ifc_space, "Qto_SpaceBaseQuantities", "NetFloorArea", "area")
        space = Space(id=ifc_space.GlobalId, storey_id=storey.id, name=ifc_space.LongName or "", outline=outline,
                      area_m2=shapely.Polygon(outline).area if area is None else area, height_m=z_max - z_min)
        self.detection(ifc_space, space)
        return space

    # -- helpers -------------------------------------------------------------------------
    def matrix(self, product) -> np.ndarray:
        """Absolute 4x4 placement with its translation in metres."""
        matrix = np.array(ifcopenshell.util.placement.get_local_placement(product.ObjectPlacement), float)
        matrix[:3, 3] *= self.scale
        return matrix

    def axis_ends(self, ifc_wall):
        """(start, end) of the wall's Axis curve in its object coordinates (m), or None."""
        if ifc_wall.Representation is None:
            return None
        for rep in ifc_wall.Representation.Representations:
            if rep.RepresentationIdentifier != "Axis":
                continue
            for item in rep.Items:
                points = None
                if item.is_a("IfcPolyline"):
                    points = [p.Coordinates for p in item.Points]
                elif item.is_a("IfcIndexedPolyCurve"):
                    points = list(item.Points.CoordList)
                elif item.is_a("IfcTrimmedCurve") and item.BasisCurve.is_a("IfcLine"):
                    trims = [next((t for t in trim if isinstance(t, ifcopenshell.entity_instance)), None)
                             for trim in (item.Trim1, item.Trim2)]
                    if all(t is not None and t.is_a("IfcCartesianPoint") for t in trims):
                        points = [t.Coordinates for t in trims]
                if points:
                    return [(float(p[0]) * self.scale, float(p[1]) * self.scale) for p in (points[0], points[-1])]
        return None

    def shape(self, product):
        """The product's triangulated body in world coordinates, or None."""
        if product.Representation is None:
            return None
        try:
            return ifcopenshell.geom.create_shape(self.settings, product)
        except RuntimeError:
            return None

    def vertices(self, product) -> np.ndarray | None:
        """(N, 3) world vertices (m) of the product's body, or None."""
        shape = self.shape(product)
        if shape is None:
            return None
        verts = np.asarray(shape.geometry.verts, float).reshape(-1, 3)
        return verts if len(verts) else None

    def in_wall_frame(self, product, wall: Wall) -> np.ndarray | None:
        """The product's vertices as (u along the wall's axis from its start, v across, z) in m."""
        verts = self.vertices(product)
        if verts is None:
            return None
        rel = verts[:, :2] - np.asarray(wall.start)
        d, n = wall.direction, wall.normal
        return np.column_stack([rel @ d, rel @ n, verts[:, 2]])

    def footprint(self, product):
        """(outline [[x, y], ...] counter-clockwise, z_min, z_max) of the product's body, or None."""
        shape = self.shape(product)
        if shape is None:
            return None
        verts = np.asarray(shape.geometry.verts, float).reshape(-1, 3)
        faces = np.asarray(shape.geometry.faces, int).reshape(-1, 3)
        if len(faces) == 0:
            return None
        tri = verts[faces][:, :, :2]
        area = (tri[:, 1, 0] - tri[:, 0, 0]) * (tri[:, 2, 1] - tri[:, 0, 1]) - \
               (tri[:, 2, 0] - tri[:, 0, 0]) * (tri[:, 1, 1] - tri[:, 0, 1])
        polygons = shapely.polygons(tri[np.abs(area) > 1e-12])
        union = shapely.union_all(polygons, grid_size=1e-7)
        if union.geom_type == "MultiPolygon":
            union = max(union.geoms, key=lambda g: g.area)
        if union.is_empty or union.geom_type != "Polygon":
            return None
        polygon = orient(shapely.Polygon(union.exterior).simplify(1e-6), 1.0)
        outline = [[float(x), float(y)] for x, y in polygon.exterior.coords[:-1]]
        return outline, float(verts[:, 2].min()), float(verts[:, 2].max())

    def quantity(self, product, qto_name: str, name: str, kind: str = "length") -> float | None:
        value = (ifcopenshell.util.element.get_pset(product, qto_name) or {}).get(name)
        if not isinstance(value, (int, float)):
            return None
        factor = {"length": self.scale, "area": self.scale ** 2}[kind]
        return float(value) * factor

    def detection(self, product, element: Element) -> None:
        """Copy id, confidence, point support, review status and assumed values from the
        Cloud2IFC_Detection property set when present."""
        props = ifcopenshell.util.element.get_pset(product, DETECTION_PSET) or {}
        if props.get("ElementId"):
            element.id = props["ElementId"]
        if isinstance(props.get("Confidence"), (int, float)):
            element.confidence = float(props["Confidence"])
        if isinstance(props.get("PointSupport"), (int, float)):
            element.point_support = int(props["PointSupport"])
        if props.get("ReviewStatus"):
            element.status = props["ReviewStatus"]
        if props.get("AssumedValues"):
            element.assumed = [a.strip() for a in props["AssumedValues"].split(",") if a.strip()]
