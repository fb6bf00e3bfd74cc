"""write_ifc: Building -> IFC4 file (.ifc or .ifczip), atomic and deterministic."""
from __future__ import annotations

import dataclasses
import logging
import os
import zipfile
from pathlib import Path

import ifcopenshell
import shapely

from cloud2ifc.engine.errors import InputError
from cloud2ifc.engine.ifc.boundaries import create_space_boundaries
from cloud2ifc.engine.ifc.frame import ModelFrame, in_model_frame, model_frame
from cloud2ifc.engine.ifc.georef import UNKNOWN_CRS_NAME, add_map_conversion
from cloud2ifc.engine.ifc.entities import assign_types, relationship
from cloud2ifc.engine.ifc.guids import GuidSource, content_uid, project_identity
from cloud2ifc.engine.ifc.materials import SPACE_STYLE, assign_presentation_layers, create_materials, create_style
from cloud2ifc.engine.ifc.openings import create_filling_types, create_openings, type_sizes
from cloud2ifc.engine.ifc.properties import SharedPropertySets, add_detection_properties, add_property_set
from cloud2ifc.engine.ifc.shapes import ShapeBuilder
from cloud2ifc.engine.ifc.slabs import create_slab, create_slab_types, outline_on_wall_faces
from cloud2ifc.engine.ifc.spaces import create_space
from cloud2ifc.engine.ifc.spatial import author_name, create_model, create_owner_history, create_spatial_structure
from cloud2ifc.engine.ifc.walls import create_wall_types, create_walls, infer_external, modelled_thickness_m
from cloud2ifc.engine.model import Building, Storey, write_atomically
from cloud2ifc.engine.params import Params, ProjectParams, set_value

log = logging.getLogger(__name__)

#: File timestamp (seconds since 1970, UTC) when the caller gives none and SOURCE_DATE_EPOCH is
#: not set: fixed so that the same input gives the same bytes.
DEFAULT_TIMESTAMP_S = 0
#: Walls shorter than this cannot be modelled (m).
MIN_WALL_LENGTH_M = 0.001
#: Same-storey wall axis ends closer than this (plus half the wall thickness) are joined (m).
JOIN_TOLERANCE_M = 0.05


def exportable(building: Building) -> tuple[Building, list[str]]:
    """The part of `building` that goes into the IFC: without rejected elements, elements of
    rejected or missing storeys/walls, and degenerate geometry. Returns (building, notes) where the
    notes say what was left out or assumed (for the export report and the IfcProject)."""
    notes = []
    keep = lambda e: e.status != "rejected"  # noqa: E731
    storeys = [s for s in building.storeys if keep(s)]
    storey_ids = {s.id for s in storeys}
    walls = []
    left_out = {s.id: s.left_out for s in building.storeys if s.left_out}
    for wall in building.walls:
        if keep(wall) and wall.storey_id in left_out:
            notes.append(f"wall {wall.id} left out with its openings: its level {wall.storey_id} was left out "
                         f"({left_out[wall.storey_id]})")
        if not keep(wall) or wall.storey_id not in storey_ids:
            continue
        if wall.length < MIN_WALL_LENGTH_M or wall.thickness <= 0 or wall.height <= 0:
            notes.append(f"wall {wall.id} left out: degenerate (length {wall.length:.4f} m, "
                         f"thickness {wall.thickness} m, height {wall.height} m)")
            continue
        walls.append(wall)
    wall_ids = {w.id for w in walls}
    openings = []
    for opening in building.openings:
        if not keep(opening) or opening.wall_id not in wall_ids:
            continue
        if opening.width_m <= 0 or opening.height_m <= 0 or opening.kind not in ("door", "window"):
            notes.append(f"opening {opening.id} left out: kind {opening.kind!r}, "
                         f"size {opening.width_m} x {opening.height_m} m")
            continue
        openings.append(opening)
    slabs, spaces = [], []
    below = storey_below_left_out(building.storeys)
    for group, target, what in ((building.slabs, slabs, "slab"), (building.spaces, spaces, "space")):
        for item in group:
            if what == "slab" and keep(item) and item.storey_id in below:
                notes.append(f"slab {item.id} written on storey {below[item.storey_id].name or below[item.storey_id].id}: "
                             f"its level {item.storey_id} was left out ({left_out[item.storey_id]})")
                item = dataclasses.replace(item, storey_id=below[item.storey_id].id)
            if not keep(item) or item.storey_id not in storey_ids:
                continue
            if len(item.outline) < 3 or not shapely.Polygon(item.outline).area > 0:
                notes.append(f"{what} {item.id} left out: its outline has no area")
                continue
            target.append(item)
    if not storeys:
        notes.append("no storey: the IFC has only the project, site and building")
    result = Building(name=building.name, origin=list(building.origin), storeys=storeys, slabs=slabs,
                      walls=walls, openings=openings, spaces=spaces, params=building.params,
                      warnings=list(building.warnings), software_version=building.software_version)
    return result, notes


def storey_below_left_out(storeys: list[Storey]) -> dict[str, Storey]:
    """{id of a level the engine left out (`Storey.left_out`): the storey kept below it (or, for the
    lowest, above it)}, which takes its slabs: a roof terrace's floor is the roof of the storey under it."""
    ordered = sorted(storeys, key=lambda s: s.elevation)
    kept = [s for s in ordered if s.status != "rejected"]
    out = {}
    for storey in ordered:
        if storey.left_out and kept:
            lower = [s for s in kept if s.elevation < storey.elevation]
            out[storey.id] = lower[-1] if lower else kept[0]
    return out


def export_notes(building: Building, params: Params | None = None) -> list[str]:
    """What an export of `building` leaves out or assumes (rejected elements are not listed:
    leaving them out is what the user asked for)."""
    params = params or Params()
    notes = exportable(building)[1]
    if any(v != 0.0 for v in building.origin) and not params.project.crs_name.strip():
        notes.append(f"no CRS given (params.project.crs_name): IfcProjectedCRS named {UNKNOWN_CRS_NAME!r}")
    if not params.project.project_uid.strip():
        notes.append("no project identifier (params.project.project_uid): GlobalIds derived from the project "
                     "name and the survey origin rounded to 1 m")
    if not (params.project.author_given_name or params.project.author_family_name):
        notes.append(f"no author given (params.project.author_given_name, author_family_name): "
                     f"{author_name(params.project)!r} from the system's user")
    unknown = [w.id for w in building.walls if w.is_external is None and w.status != "rejected"]
    if unknown:
        notes.append(f"{len(unknown)} walls of unknown IsExternal: inferred from the storey footprint")
    return notes


def as_modelled(building: Building, datum_height_m: float | None = None
                ) -> tuple[Building, ModelFrame, dict[str, dict[str, float]], list[str]]:
    """`building` (already exportable) as the IFC models it: in its model frame (engine.ifc.frame:
    walls square to x/y, the ground floor or `datum_height_m` at +-0.00), wall and slab thicknesses rounded to their
    types' (modelled_thickness_m), doors and windows at their type's size (type_sizes; centred
    where they were measured, on the same sill), slab outlines on the outer faces of their storey's
    walls where those enclose it (outline_on_wall_faces). Returns (the modelled copy, its frame,
    {element id: {"MeasuredThickness" | "MeasuredWidth" | "MeasuredHeight": measured m}} for every
    size that was rounded, notes on the slabs that kept their traced outline)."""
    frame = model_frame(building, datum_height_m)
    out = in_model_frame(building, frame)
    measured: dict[str, dict[str, float]] = {}
    for element in out.walls + out.slabs:
        thickness = modelled_thickness_m(element.thickness)
        if abs(thickness - element.thickness) > 1e-9:
            measured[element.id] = {"MeasuredThickness": element.thickness}
            element.thickness = thickness
    sizes = type_sizes(out.openings)
    for opening in out.openings:
        width, height = sizes[opening.id]
        rounded = {name: value for name, value, new in (("MeasuredWidth", opening.width_m, width),
                                                        ("MeasuredHeight", opening.height_m, height))
                   if abs(new - value) > 1e-9}
        if rounded:
            measured[opening.id] = rounded
        opening.u_start_m += (opening.width_m - width) / 2
        opening.width_m, opening.height_m = width, height
    notes = []
    for slab in out.slabs:
        voids = [void for void in slab.voids if len(void) >= 3 and shapely.Polygon(void).area > 0]
        if len(voids) < len(slab.voids):
            notes.append(f"slab {slab.id}: {len(slab.voids) - len(voids)} of its voids have no area: left out")
        slab.voids = voids
        on_faces = outline_on_wall_faces(out.walls_of(slab.storey_id), slab.outline, JOIN_TOLERANCE_M)
        if on_faces is not None:
            slab.outline = on_faces
        else:
            notes.append(f"slab {slab.id}: its storey's walls do not enclose it: outline as traced from the scan")
    return out, frame, measured, notes


def storey_slabs(building: Building) -> dict[str, tuple]:
    """{storey id: ((slab below, boundary side), (slab above, boundary side))} with a None slab
    where there is none: below, the storey's own floor slab (the base slab on the earth); above, the
    next storey's floor slab, else a roof slab of this storey."""
    ordered = sorted(building.storeys, key=lambda s: s.elevation)
    floors = {s.storey_id: s for s in building.slabs if s.kind != "roof"}
    roofs = {s.storey_id: s for s in building.slabs if s.kind == "roof"}
    result = {}
    for k, storey in enumerate(ordered):
        below = floors.get(storey.id)
        above = floors.get(ordered[k + 1].id) if k + 1 < len(ordered) else None
        above = above or roofs.get(storey.id)
        result[storey.id] = (
            (below, "EXTERNAL_EARTH" if below is not None and below.kind == "floor" else "INTERNAL"),
            (above, "EXTERNAL" if above is not None and above.kind == "roof" else "INTERNAL"))
    return result


def datum_height_m(project: ProjectParams) -> float | None:
    """The height (survey frame) the user chose as +-0.00, or None for the ground floor."""
    return project.datum_height_m if project.datum == "height" else None


def newest_mtime_s(paths) -> int:
    """Modification time (whole seconds since 1970) of the newest of `paths`: the date of an
    export from these inputs, the same on every re-run."""
    return max(int(os.stat(p).st_mtime) for p in paths)


def file_timestamp_s(timestamp_s: int | None) -> int:
    """The timestamp written to the header and the owner history: SOURCE_DATE_EPOCH when set (the
    reproducible-builds convention: it overrides), else `timestamp_s`, else DEFAULT_TIMESTAMP_S.
    InputError for a SOURCE_DATE_EPOCH that is not a whole number of seconds."""
    override = os.environ.get("SOURCE_DATE_EPOCH", "").strip()
    if override:
        try:
            return int(override)
        except ValueError:
            raise InputError("SOURCE_DATE_EPOCH", f"not a whole number of seconds: {override!r}") from None
    return DEFAULT_TIMESTAMP_S if timestamp_s is None else int(timestamp_s)


def project_guids(building: Building, params: Params) -> GuidSource:
    """The GlobalId source of this project: from params.project.project_uid, else from the project
    name and building.origin (see engine.ifc.guids.project_identity)."""
    project = params.project
    return GuidSource(project_identity(project.project_uid, project.project_name, building.origin))


def build_model(building: Building, params: Params | None = None, file_name: str = "model.ifc",
                timestamp_s: int | None = None) -> ifcopenshell.file:
    """The IFC4 model of `building` in memory (see write_ifc)."""
    return _build(building, params or Params(), file_name, file_timestamp_s(timestamp_s))[0]


def _build(building: Building, params: Params, file_name: str, timestamp_s: int) -> tuple[ifcopenshell.file, list[str]]:
    """(the IFC4 model, every note on what was left out, assumed or not modelled cleanly)."""
    project = params.project
    notes = export_notes(building, params)
    guids = project_guids(building, params)
    building, frame, measured, slab_notes = as_modelled(exportable(building)[0], datum_height_m(project))
    notes += slab_notes
    model, ifc_project, body, axis, model_context = create_model(file_name, project, timestamp_s, guids)
    shapes = ShapeBuilder(model, body, axis)
    site, ifc_building, storeys = create_spatial_structure(model, guids, shapes, ifc_project, building, project,
                                                           building.storeys)
    add_map_conversion(model, model_context, frame, project.crs_name)

    materials = create_materials(model, body)
    space_style = create_style(model, *SPACE_STYLE)
    wall_types = create_wall_types(model, guids, building.walls, materials["wall"][0])
    slab_types = create_slab_types(model, guids, building.slabs, materials["slab"][0])
    filling_types, filling_bodies = create_filling_types(
        model, guids, shapes, building.openings, {w.id: w.thickness for w in building.walls}, materials)
    openings_by_wall: dict[str, list] = {}
    for opening in building.openings:
        openings_by_wall.setdefault(opening.wall_id, []).append(opening)

    shared_psets = SharedPropertySets(model, guids)
    typed_walls: dict[str, list] = {}
    typed_fillings: dict[str, list] = {}
    storey_walls, ifc_slabs, ifc_spaces = {}, {}, []
    for storey in sorted(building.storeys, key=lambda s: s.elevation):
        ifc_storey, placement = storeys[storey.id]
        contained = []
        walls = building.walls_of(storey.id)
        external = infer_external(walls)
        for k, wall in enumerate(walls):
            if wall.is_external is not None:
                external[k] = wall.is_external
        ifc_walls, wall_notes = create_walls(model, guids, shapes, walls, openings_by_wall, placement,
                                             storey.elevation, wall_types, external, typed_walls,
                                             shared_psets, JOIN_TOLERANCE_M)
        notes += wall_notes
        storey_walls[storey.id] = (walls, ifc_walls, external)
        for wall, ifc_wall, is_external in zip(walls, ifc_walls, external):
            add_detection_properties(model, ifc_wall, wall, ["is_external"] if wall.is_external is None else None,
                                     measured.get(wall.id))
            contained.append(ifc_wall)
            create_openings(model, guids, shapes, wall, ifc_wall, openings_by_wall.get(wall.id, []),
                            storey.elevation, (filling_types, filling_bodies), bool(is_external), measured,
                            contained, typed_fillings, shared_psets)
        for slab in building.slabs:
            if slab.storey_id == storey.id:
                ifc_slabs[slab.id] = create_slab(model, guids, shapes, slab, placement, storey.elevation, slab_types,
                                                 shared_psets, measured.get(slab.id))
                contained.append(ifc_slabs[slab.id])
        if contained:  # created directly: the api helper re-computes every placement (3 s for 500 walls)
            relationship(model, guids, "IfcRelContainedInSpatialStructure", contained, ifc_storey)
        storey_spaces = [(space, create_space(model, guids, shapes, space, ifc_storey, index, space_style))
                         for index, space in enumerate(building.spaces_of(storey.id))]
        if storey_spaces:
            relationship(model, guids, "IfcRelAggregates", ifc_storey, [s for _, s in storey_spaces])
        ifc_spaces += storey_spaces
    assign_types(model, guids, wall_types, typed_walls)
    shared_psets.relate_all()
    assign_types(model, guids, filling_types, typed_fillings)
    below_above = storey_slabs(building)
    fillings = {f.Name: f for f in model.by_type("IfcDoor") + model.by_type("IfcWindow")}
    for space, ifc_space in ifc_spaces:
        floor, ceiling = (None if slab is None else (ifc_slabs[slab.id], side)
                          for slab, side in below_above[space.storey_id])
        create_space_boundaries(model, guids, shapes, space, ifc_space, *storey_walls[space.storey_id], floor, ceiling,
                                openings_by_wall, fillings)

    add_property_set(model, ifc_project, "Cloud2IFC_Export", {
        "SoftwareVersion": ("IfcLabel", building.software_version),
        "Warnings": ("IfcText", "; ".join(building.warnings + notes) or None),
        # how the model frame lies in the scan's frame: rotate the model by this about the scan's
        # local zero and lift it by the datum to lay it over the scan (also without a map conversion)
        "ScanFrameRotation": ("IfcPlaneAngleMeasure", frame.rotation_rad),
        "ScanFrameDatum": ("IfcLengthMeasure", frame.datum_z_m),
    })
    assign_presentation_layers(model)
    owner_history = create_owner_history(model, project, timestamp_s)
    for root in model.by_type("IfcRoot"):
        root.set_attribute_value_py(1, owner_history)  # IfcRoot.OwnerHistory, set directly (engine.ifc.entities)
    return model, notes


def write_ifc(building: Building, path, params: Params | None = None,
              timestamp_s: int | None = None) -> ifcopenshell.file:
    """Write `building` as IFC4 to `path` (.ifc, or .ifczip: a zip holding the .ifc), through a
    temporary file and a rename so a failure never leaves a half-written file. The same input
    gives the same bytes: GlobalIds come from the project's identity (project_guids) and the
    element ids, the file's timestamps from file_timestamp_s(timestamp_s) (seconds since 1970 UTC;
    SOURCE_DATE_EPOCH overrides; default fixed). Returns the ifcopenshell file."""
    path = Path(path)
    suffix = path.suffix.lower()
    if suffix not in (".ifc", ".ifczip"):
        raise InputError(path, f"cannot write IFC: unknown extension {path.suffix!r} (use .ifc or .ifczip)")
    if not path.parent.is_dir():
        raise InputError(path, "cannot write IFC: the folder does not exist")
    inner_name = path.with_suffix(".ifc").name
    model, notes = _build(building, params or Params(), inner_name, file_timestamp_s(timestamp_s))
    text = model.to_string()
    if suffix == ".ifczip":
        write_atomically(path, _zip_bytes(inner_name, text))
    else:
        write_atomically(path, text)
    for note in notes:
        log.info("%s: %s", path, note)
    return model


def write_ifc_of_inputs(building: Building, path, params: Params, input_paths, project_uid: str = "") -> ifcopenshell.file:
    """write_ifc for a building detected in `input_paths` (the command line): the project's
    identifier is `project_uid` when given, else params.project.project_uid, else one derived from
    the inputs' content (content_uid), so re-runs on the same scan keep every GlobalId and another
    scan shares none; the file's date is the newest input's modification time (SOURCE_DATE_EPOCH
    overrides it). Sets params.project.project_uid."""
    if project_uid or not params.project.project_uid.strip():
        set_value(params.project, "project", "project_uid", project_uid or content_uid(input_paths),
                  source="--project-uid" if project_uid else "the input files' content")
    return write_ifc(building, path, params, timestamp_s=newest_mtime_s(input_paths))


def _zip_bytes(inner_name: str, text: str) -> bytes:
    """A deterministic zip (fixed member date) holding one file."""
    import io
    buffer = io.BytesIO()
    with zipfile.ZipFile(buffer, "w", compression=zipfile.ZIP_DEFLATED) as archive:
        info = zipfile.ZipInfo(inner_name, date_time=(1980, 1, 1, 0, 0, 0))
        info.compress_type = zipfile.ZIP_DEFLATED
        archive.writestr(info, text.encode("utf-8"))
    return buffer.getvalue()
