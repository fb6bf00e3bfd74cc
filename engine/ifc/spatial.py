"""The file skeleton: header, units, contexts, owner history and the spatial structure
IfcProject > IfcSite > IfcBuilding > IfcBuildingStorey."""
from __future__ import annotations

import datetime
import getpass

import ifcopenshell
import ifcopenshell.api.context
import ifcopenshell.api.project
import ifcopenshell.api.unit

from cloud2ifc.engine import __version__
from cloud2ifc.engine.ifc.entities import new, relationship
from cloud2ifc.engine.ifc.properties import add_detection_properties, add_quantity_set
from cloud2ifc.engine.model import Building, Storey
from cloud2ifc.engine.params import ProjectParams

APPLICATION_NAME = "cloud2ifc"
VIEW_DEFINITION = "ViewDefinition [DesignTransferView]"


def create_model(file_name: str, project: ProjectParams, timestamp_s: int, guids):
    """A new IFC4 file with header, SI units (metre, m2, m3, radian) and the Model context with
    its Body and Axis subcontexts, and the IfcProject (named from params.project).
    Returns (model, ifc_project, body_context, axis_context, model_context)."""
    model = ifcopenshell.api.project.create_file(version="IFC4")
    stamp = datetime.datetime.fromtimestamp(timestamp_s, datetime.timezone.utc).strftime("%Y-%m-%dT%H:%M:%S")
    header = model.header
    header.file_description.description = (VIEW_DEFINITION,)
    header.file_name.name = file_name
    header.file_name.time_stamp = stamp
    author = author_name(project)
    header.file_name.author = (author,)
    header.file_name.organization = (project.organisation or author,)
    header.file_name.preprocessor_version = f"IfcOpenShell {ifcopenshell.version}"
    header.file_name.originating_system = f"{APPLICATION_NAME} {__version__}"
    header.file_name.authorization = author

    ifc_project = new(model, "IfcProject", GlobalId=guids("IfcProject"), Name=project.project_name,
                      LongName=project.long_name or None, Description=project.description or None,
                      Phase=project.phase or None)
    assign_si_units(model)
    model_context = ifcopenshell.api.context.add_context(model, context_type="Model")
    body = ifcopenshell.api.context.add_context(model, context_type="Model", context_identifier="Body",
                                                target_view="MODEL_VIEW", parent=model_context)
    axis = ifcopenshell.api.context.add_context(model, context_type="Model", context_identifier="Axis",
                                                target_view="GRAPH_VIEW", parent=model_context)
    return model, ifc_project, body, axis, model_context


def create_owner_history(model: ifcopenshell.file, project: ProjectParams, timestamp_s: int):
    """One IfcOwnerHistory naming the author (author_name), their organisation (params, else the
    author's name) and cloud2ifc with its version."""
    named = bool(project.author_given_name or project.author_family_name)
    person = model.create_entity("IfcPerson", GivenName=project.author_given_name or None,
                                 FamilyName=project.author_family_name or None,
                                 Identification=None if named else author_name(project))
    organisation = model.create_entity("IfcOrganization", Name=project.organisation or author_name(project))
    developer = model.create_entity("IfcOrganization", Name="cloud2ifc developers")
    application = model.create_entity("IfcApplication", ApplicationDeveloper=developer, Version=__version__,
                                      ApplicationFullName="cloud2ifc Scan-to-BIM",
                                      ApplicationIdentifier=APPLICATION_NAME)
    user = model.create_entity("IfcPersonAndOrganization", ThePerson=person, TheOrganization=organisation)
    return model.create_entity("IfcOwnerHistory", OwningUser=user, OwningApplication=application,
                               ChangeAction="ADDED", LastModifiedDate=int(timestamp_s), LastModifyingUser=user,
                               LastModifyingApplication=application, CreationDate=int(timestamp_s))


def assign_si_units(model: ifcopenshell.file) -> None:
    """Metre, square metre, cubic metre and radian as the project units."""
    units = [ifcopenshell.api.unit.add_si_unit(model, unit_type=kind)
             for kind in ("LENGTHUNIT", "AREAUNIT", "VOLUMEUNIT", "PLANEANGLEUNIT")]
    ifcopenshell.api.unit.assign_unit(model, units=units)
    for assignment in model.by_type("IfcUnitAssignment"):  # the helper collects them in a set: fix the order
        assignment.Units = sorted(assignment.Units, key=lambda u: u.id())


def compound_angle(degrees: float) -> list[int]:
    """IfcCompoundPlaneAngleMeasure of `degrees`: [deg, min, s, millionths of s], all one sign."""
    sign = -1 if degrees < 0 else 1
    micro = round(abs(degrees) * 3600e6)
    d, rest = divmod(micro, 3600 * 10**6)
    mi, rest = divmod(rest, 60 * 10**6)
    s, us = divmod(rest, 10**6)
    return [sign * int(v) for v in (d, mi, s, us)]


def create_spatial_structure(model: ifcopenshell.file, guids, shapes, ifc_project, building: Building,
                             project: ProjectParams, storeys: list[Storey]):
    """IfcSite (RefLatitude/RefLongitude/RefElevation only when the project gives a latitude or
    longitude: 0, 0 is "not given", never a site), IfcBuilding and one IfcBuildingStorey per storey
    (Elevation, placement relative to the building).
    Returns (site, ifc_building, {storey id: (IfcBuildingStorey, its IfcLocalPlacement)})."""
    located = project.site_latitude_deg != 0.0 or project.site_longitude_deg != 0.0
    site_placement = shapes.placement(None, (0.0, 0.0, 0.0))
    site = new(model, "IfcSite", GlobalId=guids("IfcSite"), Name="Site", ObjectPlacement=site_placement,
               CompositionType="ELEMENT",
               RefLatitude=compound_angle(project.site_latitude_deg) if located else None,
               RefLongitude=compound_angle(project.site_longitude_deg) if located else None,
               RefElevation=float(project.site_elevation_m) if located else None)
    building_placement = shapes.placement(site_placement, (0.0, 0.0, 0.0))
    ifc_building = new(model, "IfcBuilding", GlobalId=guids("IfcBuilding"), Name=project.building_name or building.name,
                       ObjectType=project.building_type or None, ObjectPlacement=building_placement,
                       CompositionType="ELEMENT")
    relationship(model, guids, "IfcRelAggregates", ifc_project, [site])
    relationship(model, guids, "IfcRelAggregates", site, [ifc_building])

    placements = {}
    ordered = sorted(storeys, key=lambda s: s.elevation)
    for index, storey in enumerate(ordered):
        placement = shapes.placement(building_placement, (0.0, 0.0, storey.elevation))
        ifc_storey = new(model, "IfcBuildingStorey", GlobalId=guids(f"IfcBuildingStorey:{storey.id}"),
                         Name=storey.name or f"Level {index}", ObjectPlacement=placement, CompositionType="ELEMENT",
                         Elevation=float(storey.elevation))
        placements[storey.id] = (ifc_storey, placement)
        add_detection_properties(model, ifc_storey, storey)
        heights = {"NetHeight": ("length", storey.height)}
        if index + 1 < len(ordered):
            heights["GrossHeight"] = ("length", ordered[index + 1].elevation - storey.elevation)
        add_quantity_set(model, ifc_storey, "Qto_BuildingStoreyBaseQuantities", heights)
    if placements:
        relationship(model, guids, "IfcRelAggregates", ifc_building, [s for s, _ in placements.values()])
    return site, ifc_building, placements


#: The author when neither the parameters nor the system name one.
UNKNOWN_AUTHOR = "unknown author"


def author_name(project: ProjectParams) -> str:
    """The author as the file names them, never empty: the given and family names of the project's
    parameters, else the system's user (system_user_name), else UNKNOWN_AUTHOR."""
    given = " ".join(p for p in (project.author_given_name, project.author_family_name) if p)
    return given or system_user_name() or UNKNOWN_AUTHOR


def system_user_name() -> str:
    """The logged-in user's full name from the system's account database, else their login name,
    else "" (no login name in the environment or the account database, as in some containers)."""
    try:
        login = getpass.getuser()
    except (KeyError, OSError, ImportError):  # no USER/LOGNAME and no account entry
        return ""
    try:
        import pwd  # not on Windows: the login name then
        full_name = pwd.getpwnam(login).pw_gecos.split(",")[0].strip()
    except (ImportError, KeyError):
        full_name = ""
    return full_name or login

