"""Every tunable value of every stage, grouped per stage, with a default, a unit and a meaning.

Use `Params()` for the defaults, `Params.from_toml(path)` / `params.to_toml(path)` for files,
`params.slabs.z_bin_m` to read a value. Unknown keys and out-of-range values raise
`ParamsError` naming the key. Each group is a dataclass whose fields carry their unit,
one-line description and limits in `field(metadata=...)`; the GUI's Parameters dock is built
from that metadata.

To add a param: add one `_p(...)` line to its stage's group below. Nothing else needs to change.
"""
from __future__ import annotations

import dataclasses
import math
import tomllib
from dataclasses import dataclass, field
from typing import Any


class ParamsError(ValueError):
    """A params file or value is wrong; the message names the key."""


def _p(default: Any, unit: str, doc: str, lo: float | None = None, hi: float | None = None,
       choices: tuple | None = None):
    return field(default=default, metadata={"unit": unit, "doc": doc, "min": lo, "max": hi,
                                            "choices": choices})


@dataclass
class IoParams:
    chunk_points: int = _p(2_000_000, "points", "Points per chunk when streaming a file", 10_000, 100_000_000)
    thin_above_points: int = _p(5_000_000, "points",
                                "Clouds with more points than this are read chunk by chunk and thinned while read to "
                                "one point per thin_voxel_m voxel: such scans are denser than the detection needs, "
                                "and time and memory then follow the building's surfaces, not the scan's density",
                                1, 10_000_000_000)
    thin_voxel_m: float = _p(0.03, "m", "Voxel size of the one-point-per-voxel thinning of a cloud of more than "
                             "thin_above_points points (memory grows with surface area / voxel size^2)",
                             0.002, 0.2)
    jobs: int = _p(0, "processes", "Processes that decode and thin a LAS/LAZ cloud of more than thin_above_points "
                   "points; 0: one per CPU core, at most 4 (results are identical for any value; each process "
                   "needs its own memory for the points it decodes)", 0, 64)
    detect_millimetres: bool = _p(True, "", "Rescale (and say so) a cloud whose size shows it is in millimetres")
    unit_scale: float = _p(1.0, "m/unit", "Metres per file unit for every input (0.001 for a file in millimetres)",
                                1e-6, 1e6)
    memory_budget_gb: float = _p(0.0, "GB", "Most memory a run may use: every large raster is planned against it "
                                 "and coarsened (said in the warnings) or the run stops with a message; 0: half the "
                                 "machine's RAM", 0, 1e5)


@dataclass
class PreprocessParams:
    crop_enabled: bool = _p(False, "", "Keep only points inside the crop box below")
    crop_min_x: float = _p(-1e9, "m", "Crop box minimum x (local frame)")
    crop_min_y: float = _p(-1e9, "m", "Crop box minimum y (local frame)")
    crop_min_z: float = _p(-1e9, "m", "Crop box minimum z (local frame)")
    crop_max_x: float = _p(1e9, "m", "Crop box maximum x (local frame)")
    crop_max_y: float = _p(1e9, "m", "Crop box maximum y (local frame)")
    crop_max_z: float = _p(1e9, "m", "Crop box maximum z (local frame)")
    voxel_m: float = _p(0.0, "m", "Voxel size for thinning (one point kept per voxel); 0 keeps every point", 0, 1)
    far_points_removal: bool = _p(True, "", "Ignore (and report) far points: parts of the cloud apart from the "
                                  "scanned building, such as reflections, distant trees and glitch returns")
    far_points_gap_m: float = _p(10.0, "m", "A part of the cloud separated from the rest by more than this much empty "
                                 "space (in plan or in height) holds far points", 0.5, 1000)
    far_points_min_share: float = _p(0.05, "ratio", "A separate part holding at least this share of the largest part's "
                                     "points is kept (a second building, not stray points)", 0, 1)
    far_points_cell_m: float = _p(1.0, "m", "Cell of the occupancy raster that finds the cloud's connected parts",
                                  0.1, 10)
    min_scan_density_m2: float = _p(25.0, "points/m2", "A building scan is dense where the building is: a part of "
                                    "the cloud with no 1 m cell holding this many points per m2 of plan (spacing over "
                                    "20 cm, too sparse for walls) is no building", 0, 1e6)
    drop_duplicates: bool = _p(True, "", "Drop exact duplicate points (the same x, y, z twice: a scan or station read twice, overlapping exports; how many is always said in the warnings). Off: they are kept and weigh twice in every count (the point-count thresholds follow the measured spacing, which they halve)")
    outlier_removal: bool = _p(True, "", "Drop isolated points (few neighbours in their voxel neighbourhood)")
    outlier_voxel_m: float = _p(0.1, "m", "Voxel size used to count neighbours for outlier removal", 0.01, 1)
    outlier_min_neighbours: int = _p(3, "points",
                                     "A point is kept if its 3x3x3 voxel neighbourhood holds at least this many points (at 2.65 cm point spacing; a sparser scan lowers it with its density, to 2 at the least)",
                                     1, 1000)
    level_frame: bool = _p(True, "", "Level a tilted scan so that the floor is horizontal (from the floor normal)")
    direction_bin_deg: float = _p(0.5, "deg", "Angle bin of the dominant-direction histogram", 0.05, 5)
    normal_voxel_m: float = _p(0.25, "m", "Voxel size of the local plane fits behind levelling and wall directions",
                               0.02, 2)
    level_min_tilt_deg: float = _p(0.02, "deg", "Tilts smaller than this are left alone (no levelling rotation)",
                                   0, 10)
    level_max_floor_to_walls_deg: float = _p(1.0, "deg", "A level whose plane leans more than this from square to the "
                                             "walls (sloping terrain, a ramp) is not the floor that levels the scan",
                                             0.05, 15)


@dataclass
class SlabParams:
    z_bin_m: float = _p(0.01, "m", "Bin size of the z histogram", 0.001, 0.2)
    min_surface_fraction: float = _p(0.05, "ratio",
                                     "A horizontal surface's peak must reach this fraction of the largest peak",
                                     0.0, 1.0)
    min_surface_area_m2: float = _p(4.0, "m2", "Smallest horizontal surface counted as floor or ceiling", 0.1, 1e6)
    plan_cell_m: float = _p(0.1, "m", "Cell size of the occupancy raster used for surface areas and outlines",
                            0.01, 1.0)
    max_plan_cell_m: float = _p(0.5, "m", "Coarsest cell the surface rasters may get when the memory budget "
                                "(io.memory_budget_gb) is short at plan_cell_m", 0.01, 5.0)
    min_thickness_m: float = _p(0.08, "m", "Thinnest slab (ceiling below to floor above)", 0.01, 2.0)
    max_thickness_m: float = _p(0.8, "m", "Thickest slab (ceiling below to floor above)", 0.05, 3.0)
    default_thickness_m: float = _p(0.25, "m", "Thickness of a slab whose underside is not seen (flagged as assumed)",
                                    0.02, 2.0)
    outline_simplify_m: float = _p(0.10, "m", "Douglas-Peucker tolerance of slab outlines", 0.0, 2.0)
    surface_half_width_m: float = _p(0.03, "m", "Half the z band counted as one horizontal surface (noise, tilt)",
                                     0.002, 0.5)
    probe_m: float = _p(0.5, "m", "How far above and below a surface points are counted to tell floor from ceiling",
                        0.05, 3.0)
    outline_reach_m: float = _p(0.6, "m", "Wall points up to this far outside a scanned floor extend its slab outline to the walls' outer face", 0.0, 3.0)
    max_surface_half_width_m: float = _p(0.15, "m", "A horizontal surface spread in z (sag, scanner range error) is counted up to this far from its peak", 0.005, 1.0)
    void_min_width_m: float = _p(0.8, "m", "Narrowest hole through a floor (stairwell, shaft: neither the floor nor the "
                                 "ceiling below it seen, the ceiling above seen) that its slab gets as a void", 0.1, 20.0)
    void_min_area_m2: float = _p(1.5, "m2", "Smallest hole through a floor that its slab gets as a void", 0.01, 1e4)
    void_max_area_m2: float = _p(15.0, "m2", "Largest hole through a floor that its slab gets as a void (a larger "
                                 "unseen part of a floor is more likely rooms nobody scanned)", 0.01, 1e5)


@dataclass
class StoreyParams:
    min_height_m: float = _p(2.0, "m", "Lowest storey height (floor top to ceiling)", 1.0, 20)
    max_height_m: float = _p(8.0, "m", "Highest storey height", 1.5, 50)
    wall_band_bottom_m: float = _p(1.2, "m", "Bottom of the wall band above the floor (above most furniture)",
                                   0.0, 10)
    wall_band_below_ceiling_m: float = _p(0.3, "m", "Top of the wall band below the ceiling (clear of the ceiling)",
                                          0.0, 10)


@dataclass
class PlanParams:
    cell_m: float = _p(0.02, "m", "Pixel size of the plan density raster", 0.005, 0.5)
    close_px: int = _p(1, "px", "Morphological closing radius applied to the plan mask", 0, 50)
    n_slices: int = _p(6, "slices", "The wall band is cut into this many z slices to measure height coverage", 2, 8)
    min_full_height_share: float = _p(0.5, "ratio", "Sparse scans: the plan cell grows (whole multiples, up to max_cell_m) until this share of the wall band points lies in cells seen over the band's height", 0, 1)
    max_cell_m: float = _p(0.1, "m", "Largest plan cell a sparse scan may get (see min_full_height_share)", 0.005, 0.5)


@dataclass
class WallParams:
    min_length_m: float = _p(0.4, "m", "Shortest wall kept", 0.05, 100)
    min_face_length_m: float = _p(0.3, "m", "Shortest straight face segment kept", 0.05, 100)
    angle_tolerance_deg: float = _p(3.0, "deg", "Faces within this angle are parallel / collinear", 0.1, 20)
    merge_gap_m: float = _p(4.0, "m", "Collinear pieces closer than this (a door, a window, clutter) become one wall unless a crossing wall lies between; farther apart only where the wall runs on enclosed by other walls' faces", 0, 20)
    min_thickness_m: float = _p(0.06, "m", "Thinnest wall when pairing faces", 0.01, 2)
    max_thickness_m: float = _p(0.6, "m", "Thickest wall when pairing faces (up to max_solid_thickness_m when both faces look onto open space, nothing lies between and no thinner wall shows inside)", 0.05, 3)
    max_solid_thickness_m: float = _p(1.0, "m", "Thickest wall (old masonry, a wall with its lining) whose faces pair when nothing is seen between them and no thinner wall shows inside within 1 m", 0.05, 3)
    default_exterior_thickness_m: float = _p(0.30, "m",
                                             "Thickness of an exterior wall seen from one side only (assumed)",
                                             0.02, 2)
    default_interior_thickness_m: float = _p(0.12, "m",
                                             "Thickness of an interior wall seen from one side only (assumed)",
                                             0.02, 2)
    min_height_fraction: float = _p(0.6, "ratio",
                                    "A wall must be seen over this fraction of the wall band's height; "
                                    "furniture is lower", 0, 1)
    join_tolerance_m: float = _p(0.5, "m", "Wall ends closer than this to another wall are joined to it", 0, 5)
    doorway_reach_m: float = _p(1.6, "m", "A wall end this close to a crossing wall is carried to it when the "
                                "wall band shows points over the gap (the lintel of a door beside a junction)", 0, 5)
    min_top_fraction: float = _p(0.5, "ratio", "A wall face must be seen just below the ceiling over this fraction of its length (furniture does not reach it); gaps merged across need it too", 0, 1)
    min_unseen_side_length_m: float = _p(1.0, "m", "Shortest one-sided wall whose open side was never seen (no floor or ceiling beside either face)", 0, 100)
    top_below_ceiling_m: float = _p(0.15, "m", "The slice that shows walls reaching the ceiling starts this far below the ceiling (and ends 4 cm below it)", 0.06, 1)
    select_by_rooms: bool = _p(True, "", "Keep the candidate walls that bound the storey's rooms (cells of their arrangement labelled room or outside by a minimum cut on free-space evidence: floor and ceiling seen, the scanner stations and the rays from them), make duplicates one and close the rooms (off: every candidate wall judged on its own, as before)")
    room_free_fraction: float = _p(0.5, "ratio", "A cell of the walls' arrangement is room when floor or ceiling points were seen over this fraction of it", 0, 1)


@dataclass
class ElevationParams:
    cell_m: float = _p(0.02, "m", "Pixel size of the wall elevation rasters (u along the wall, z up)", 0.005, 0.5)
    max_cell_m: float = _p(0.04, "m", "Coarsest elevation pixel when the memory budget (io.memory_budget_gb) is "
                           "short at cell_m", 0.005, 0.5)
    face_margin_m: float = _p(0.08, "m", "Points up to this far outside a wall face count for that face", 0.0, 1)
    inside_margin_m: float = _p(0.02, "m", "Points closer than this to a face (inside the wall) count for the face, not the inside", 0.0, 0.5)
    front_depth_m: float = _p(0.8, "m", "Depth of the space in front of each face kept to see occluders (furniture) and points beyond openings", 0.0, 5)
    label_cell_m: float = _p(0.05, "m", "Pixel size of the plan label raster that assigns points to walls", 0.005, 0.5)


@dataclass
class OpeningParams:
    empty_fraction: float = _p(0.15, "ratio",
                               "A column is empty when its density is below this fraction of the wall's median",
                               0, 1)
    min_width_m: float = _p(0.4, "m", "Narrowest opening", 0.05, 10)
    max_width_m: float = _p(4.0, "m", "Widest opening", 0.1, 20)
    min_height_m: float = _p(0.3, "m", "Lowest opening", 0.05, 10)
    door_max_sill_m: float = _p(0.1, "m", "An opening whose bottom is at most this high is a door", 0, 2)
    door_min_height_m: float = _p(1.8, "m", "A door is at least this tall", 0.5, 5)
    min_edge_distance_m: float = _p(0.05, "m", "Openings closer than this to the wall's ends are rejected", 0, 2)
    reference_window_m: float = _p(1.0, "m", "Window over which a face's local solid density is measured", 0.1, 10)
    min_points_per_window: float = _p(6.0, "points", "Smoothing window holds about this many points on a solid face", 1, 1000)
    seen_min_fraction: float = _p(0.25, "ratio", "A face counts as scanned when this fraction of it holds points", 0, 1)
    occluder_margin_m: float = _p(0.1, "m", "On a one-sided wall, cells this close to something in front of the face are no opening evidence", 0, 2)
    occluder_max_fraction: float = _p(0.3, "ratio", "An empty region with something in front of this fraction of it is a shadow", 0, 1)
    min_reveal_points: float = _p(8.0, "points", "Points on a reveal/sill/head line needed to place an edge from it", 1, 10000)
    frame_max_width_m: float = _p(1.8, "m", "Widest door found from its frame alone (jambs and head inside the wall, faces empty between them)", 0.1, 10)
    frame_max_hidden_m: float = _p(0.8, "m", "A door frame whose lower part something hides (a desk before it) is still a door when that rises at most this high (below window sills), the jambs run down to it and no sill line crosses them", 0, 3)
    min_reveal_edges_one_sided: int = _p(1, "edges", "On a wall scanned from one side, an opening needs this many edges seen as reveal/sill/head (a shadow has none)", 0, 4)
    min_inside_points_per_m: float = _p(0.8, "points/m", "An opening with no edge seen as a reveal needs this many points inside the wall's thickness per metre of its outline (the scan looked into the wall there) when it rests on one face's emptiness: on a wall scanned from one side (then only a window, the face seen below it, qualifies this way) or when the other face is hidden by something before it", 0, 1000)
    min_outline_seen_fraction: float = _p(0.5, "ratio", "An opening resting on both faces' emptiness with no edge seen as a reveal and (almost) nothing inside the wall (fewer than half min_inside_points_per_m) needs each face seen around it: beside both sides, above it (and below a window) in at least this share of a 0.15 m ring. Two shadows that overlap leave one face empty past the overlap's edges; a hole shows its outline on both", 0, 1)
    max_inside_surface_fraction: float = _p(0.2, "ratio", "A window with no edge seen as a reveal whose inner part (clear of its edges) and a 0.3 m ring around it both hold points inside the wall's thickness in more than this share of their cells is no window: that is a surface (the wall's own face inside the thickness assumed for it), not the sparse returns of glass nor a leaf ending at its outline", 0, 1)
    reveal_max_depth_m: float = _p(1.0, "m", "Deepest reveal measured behind the seen face of a wall seen from one side (its thickness at most)", 0.1, 3)
    reveal_band_m: float = _p(0.03, "m", "Points this close to an opening's side, sill or head count for that reveal surface", 0.005, 0.3)
    reveal_min_surfaces: int = _p(2, "surfaces", "A one-sided wall's thickness is measured when this many reveal surfaces (jambs, sills, heads) agree", 1, 20)
    reveal_agreement_m: float = _p(0.03, "m", "Reveal depths this close to their median agree", 0.001, 0.5)


@dataclass
class SpaceParams:
    enabled: bool = _p(True, "", "Detect rooms (IfcSpace)")
    min_area_m2: float = _p(1.0, "m2", "Smallest room kept", 0.01, 1e5)
    axis_extension_m: float = _p(0.3, "m", "Wall axes are extended by half their thickness plus this to close gaps at junctions", 0, 5)
    max_gap_m: float = _p(1.2, "m", "A wall end with no wall near runs on along its axis to the next wall up to this much farther, closing its room across a doorway whose lintel was not found", 0, 5)


@dataclass
class ProjectParams:
    """What the IFC says about the project; edited in the GUI's Project properties."""

    project_name: str = _p("cloud2ifc project", "", "IfcProject Name")
    project_uid: str = _p("", "", "Stable identifier of the project (a UUID made once when the project is "
                          "created); IFC GlobalIds derive from it. Empty: the command line derives one from the "
                          "input files' content; elsewhere from the project name and the survey origin rounded to 1 m")
    long_name: str = _p("", "", "IfcProject LongName")
    description: str = _p("", "", "IfcProject Description")
    phase: str = _p("As-built survey", "", "IfcProject Phase")
    building_name: str = _p("Building", "", "IfcBuilding Name")
    building_type: str = _p("", "", "IfcBuilding ObjectType (e.g. Office)")
    author_given_name: str = _p("", "", "Author's given name (IfcPerson); with the family name empty too, the "
                                "author is the user logged in (their full name from the system, else their login)")
    author_family_name: str = _p("", "", "Author's family name (IfcPerson)")
    organisation: str = _p("", "", "Author's organisation (IfcOrganization); empty: the author's name")
    datum: str = _p("ground floor", "", "What becomes the model's +-0.00: the ground floor's top (the lowest "
                    "storey's floor) or the height datum_height_m", choices=("ground floor", "height"))
    datum_height_m: float = _p(0.0, "m", "The height that becomes +-0.00 when datum is \"height\", in the scan's "
                               "heights plus its survey origin (so an absolute height for a georeferenced scan, "
                               "e.g. 251.50), rounded to the millimetre", -1e5, 1e5)
    site_latitude_deg: float = _p(0.0, "deg", "IfcSite RefLatitude", -90, 90)
    site_longitude_deg: float = _p(0.0, "deg", "IfcSite RefLongitude", -180, 180)
    site_elevation_m: float = _p(0.0, "m", "IfcSite RefElevation")
    crs_name: str = _p("", "", "Projected CRS of the survey coordinates (e.g. EPSG:25832); empty for none")


GROUPS: dict[str, type] = {
    "io": IoParams,
    "preprocess": PreprocessParams,
    "slabs": SlabParams,
    "storeys": StoreyParams,
    "plan": PlanParams,
    "walls": WallParams,
    "elevation": ElevationParams,
    "openings": OpeningParams,
    "spaces": SpaceParams,
    "project": ProjectParams,
}


@dataclass
class Params:
    io: IoParams = field(default_factory=IoParams)
    preprocess: PreprocessParams = field(default_factory=PreprocessParams)
    slabs: SlabParams = field(default_factory=SlabParams)
    storeys: StoreyParams = field(default_factory=StoreyParams)
    plan: PlanParams = field(default_factory=PlanParams)
    walls: WallParams = field(default_factory=WallParams)
    elevation: ElevationParams = field(default_factory=ElevationParams)
    openings: OpeningParams = field(default_factory=OpeningParams)
    spaces: SpaceParams = field(default_factory=SpaceParams)
    project: ProjectParams = field(default_factory=ProjectParams)

    # -- dict / TOML ----------------------------------------------------------------------
    def to_dict(self) -> dict[str, dict[str, Any]]:
        return dataclasses.asdict(self)

    @classmethod
    def from_dict(cls, data: dict[str, Any], source: str = "params") -> "Params":
        """Build params from a nested dict; missing keys keep their defaults."""
        params = cls()
        for group_name, values in data.items():
            if group_name not in GROUPS:
                raise ParamsError(f"{source}: unknown params group [{group_name}] "
                                  f"(known: {', '.join(GROUPS)})")
            if not isinstance(values, dict):
                raise ParamsError(f"{source}: [{group_name}] must be a table of values")
            group = getattr(params, group_name)
            for key, value in values.items():
                set_value(group, group_name, key, value, source)
        return params

    @classmethod
    def from_toml(cls, path: str) -> "Params":
        """Read a params file; every problem (missing, a folder, not UTF-8 TOML, a bad key or value,
        values that contradict each other: `check_params`) raises one ParamsError naming the file.
        The GUI's Load parameters calls this."""
        try:
            with open(path, "rb") as f:
                data = tomllib.load(f)
        except FileNotFoundError:
            raise ParamsError(f"{path}: params file not found") from None
        except IsADirectoryError:
            raise ParamsError(f"{path}: is a folder, not a params file") from None
        except OSError as exc:
            raise ParamsError(f"{path}: cannot read the params file ({exc.strerror or exc})") from None
        except UnicodeDecodeError:
            raise ParamsError(f"{path}: not a params file (TOML must be UTF-8 text)") from None
        except (tomllib.TOMLDecodeError, RecursionError) as exc:
            raise ParamsError(f"{path}: not a valid TOML file ({exc})") from None
        params = cls.from_dict(data, source=path)
        check_params(params, path)
        return params

    def to_toml(self, path: str | None = None) -> str:
        """The params as TOML text, with each value's unit and meaning as a comment; written to
        `path` (atomically) when given."""
        lines = ["# cloud2ifc parameters. Units and meanings in the comments.", ""]
        for group_name in GROUPS:
            lines.append(f"[{group_name}]")
            group = getattr(self, group_name)
            for f in dataclasses.fields(group):
                unit = f.metadata["unit"]
                lines.append(f"# {f.metadata['doc']}" + (f" [{unit}]" if unit else ""))
                lines.append(f"{f.name} = {_toml_value(getattr(group, f.name))}")
            lines.append("")
        text = "\n".join(lines)
        if path is not None:
            from cloud2ifc.engine.model import write_atomically
            write_atomically(path, text)
        return text

    def copy(self) -> "Params":
        return Params.from_dict(self.to_dict())


def describe(group_name: str) -> list[dict[str, Any]]:
    """Each field of a group as a dict: name, default, type, unit, doc, min, max (for the GUI)."""
    out = []
    for f in dataclasses.fields(GROUPS[group_name]):
        out.append({"name": f.name, "default": f.default, "type": type(f.default), **f.metadata})
    return out


def set_value(group: Any, group_name: str, key: str, value: Any, source: str = "params") -> None:
    """Set one value after checking its key, type and range; raises ParamsError naming the key."""
    fields = {f.name: f for f in dataclasses.fields(group)}
    if key not in fields:
        raise ParamsError(f"{source}: unknown key {group_name}.{key}")
    f = fields[key]
    kind = type(f.default)
    if kind is bool:
        if not isinstance(value, bool):
            raise ParamsError(f"{source}: {group_name}.{key} must be true or false, got {value!r}")
    elif kind in (int, float):
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ParamsError(f"{source}: {group_name}.{key} must be a number, got {value!r}")
        if not math.isfinite(value):
            raise ParamsError(f"{source}: {group_name}.{key} = {value} is not a finite number")
        if kind is int and float(value) != int(value):
            raise ParamsError(f"{source}: {group_name}.{key} must be a whole number, got {value!r}")
        value = kind(value)
        lo, hi = f.metadata["min"], f.metadata["max"]
        if (lo is not None and value < lo) or (hi is not None and value > hi):
            raise ParamsError(f"{source}: {group_name}.{key} = {value} is out of range [{lo}, {hi}]")
    elif kind is str and not isinstance(value, str):
        raise ParamsError(f"{source}: {group_name}.{key} must be text, got {value!r}")
    choices = f.metadata["choices"]
    if choices and value not in choices:
        raise ParamsError(f"{source}: {group_name}.{key} must be one of {choices}, got {value!r}")
    setattr(group, key, value)


#: Pairs (group, smaller key, larger key) that must not cross: a lower limit above its upper limit
#: leaves nothing to find.
ORDERED_PAIRS = (
    ("storeys", "min_height_m", "max_height_m"),
    ("slabs", "min_thickness_m", "max_thickness_m"),
    ("walls", "min_thickness_m", "max_thickness_m"),
    ("walls", "max_thickness_m", "max_solid_thickness_m"),
    ("openings", "min_width_m", "max_width_m"),
    ("preprocess", "crop_min_x", "crop_max_x"),
    ("preprocess", "crop_min_y", "crop_max_y"),
    ("preprocess", "crop_min_z", "crop_max_z"),
)
#: Finest thinning voxel (m) other than 0 (keep every point): finer than any scanner's noise, so it
#: would thin nothing, while its voxel index overflows on clouds wider than a few metres.
MIN_THINNING_VOXEL_M = 0.001


def check_params(params: "Params", source: str = "params") -> None:
    """Rules between values, which `set_value` cannot check one at a time: ORDERED_PAIRS, and a
    preprocess.voxel_m of 0 or at least MIN_THINNING_VOXEL_M. Raises ParamsError naming the keys,
    the values and the reason. Call it before a run (the CLI does; the GUI before running and on
    Load parameters, through `Params.from_toml`)."""
    for group_name, low, high in ORDERED_PAIRS:
        group = getattr(params, group_name)
        if getattr(group, low) > getattr(group, high):
            raise ParamsError(f"{source}: {group_name}.{low} = {getattr(group, low)} is above "
                              f"{group_name}.{high} = {getattr(group, high)}: the lower limit must not "
                              "exceed the upper one")
    voxel = params.preprocess.voxel_m
    if 0 < voxel < MIN_THINNING_VOXEL_M:
        raise ParamsError(f"{source}: preprocess.voxel_m = {voxel} is below {MIN_THINNING_VOXEL_M} m: use 0 to "
                          "keep every point (a finer voxel thins nothing and its index overflows)")


#: Bytes per cell assumed for a raster (int64 counts or float64 values; several rasters of a kind
#: exist at once, so this is a lower bound of the real need).
_RASTER_CELL_BYTES = 8
#: The voxel grids of the preprocess stage index each axis with int32 and a cell with int64.
_MAX_VOXELS_PER_AXIS = 2**31 - 1


def check_params_for_extent(params: "Params", span_m, source: str = "params",
                            memory_bytes: int | None = None, rasters: bool = True) -> None:
    """Refuse, before the stages run, a cell or voxel too small for a cloud spanning `span_m`
    (x, y, z in metres): a plan or elevation raster larger than the memory available
    (`memory_bytes`, default: what the system has now; only when `rasters`: they are sized by the
    preprocessed cloud, without far points), or a voxel grid whose index overflows.
    ParamsError names the key, the value and the raster size it would need."""
    from cloud2ifc.engine.core.memory import available_memory_bytes
    memory = available_memory_bytes() if memory_bytes is None else memory_bytes
    sx, sy, sz = (max(float(v), 0.0) for v in span_m)
    diagonal = math.hypot(sx, sy)
    sized = (("slabs", "plan_cell_m", sx, sy), ("plan", "cell_m", sx, sy),
             ("elevation", "label_cell_m", sx, sy), ("elevation", "cell_m", diagonal, sz))
    for group_name, key, width, height in sized if rasters else ():
        cell = getattr(getattr(params, group_name), key)
        cells = (width / cell + 1) * (height / cell + 1)
        if cells * _RASTER_CELL_BYTES > memory:
            raise ParamsError(
                f"{source}: {group_name}.{key} = {cell} m is too small for a cloud spanning "
                f"{sx:.4g} x {sy:.4g} x {sz:.4g} m: one raster would need "
                f"{cells * _RASTER_CELL_BYTES / 1e9:.3g} GB, {memory / 1e9:.3g} GB are available "
                "(check io.unit_scale, or use a larger cell)")
    for key in ("voxel_m", "outlier_voxel_m", "normal_voxel_m"):
        voxel = getattr(params.preprocess, key)
        if voxel <= 0:
            continue
        per_axis = [span / voxel + 1 for span in (sx, sy, sz)]
        if max(per_axis) > _MAX_VOXELS_PER_AXIS or math.prod(per_axis) >= 2.0**63:
            raise ParamsError(f"{source}: preprocess.{key} = {voxel} m is too small for a cloud spanning "
                              f"{sx:.4g} x {sy:.4g} x {sz:.4g} m: more than 2**31 voxels along one axis "
                              "or 2**63 in all (check io.unit_scale, or use a larger voxel)")


def _toml_value(value: Any) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, str):
        return '"' + value.replace("\\", "\\\\").replace('"', '\\"') + '"'
    return repr(value)
