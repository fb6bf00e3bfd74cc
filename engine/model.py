"""The data model shared by every stage, the GUI and the IFC writer.

All element coordinates are metres in the *local* frame of the scan: the survey origin
(`Building.origin`, float64) has been subtracted so that float32 point arrays keep millimetres.
z is up. `Storey.elevation` is the top of that storey's floor in the local frame.

Every element carries a stable `id`, a `confidence` in [0, 1], the number of points that
support it (`point_support`), a review `status` and the names of the values that were assumed
rather than measured (`assumed`), so that the GUI and the IFC can say why an element exists and
what to distrust.
"""
from __future__ import annotations

import dataclasses
import json
import os
import tempfile
from dataclasses import dataclass, field
from typing import Any, Iterator

import numpy as np

from cloud2ifc.engine import __version__
from cloud2ifc.engine.outputs import TEMPORARY_PREFIX, temporary_suffix

#: Review states of an element. Rejected elements are not exported.
STATUSES = ("proposed", "accepted", "rejected")


def merged_stations(tables: "list[np.ndarray | None]") -> np.ndarray | None:
    """One station table (S, 3) from several (None when none is given): row k from the first table
    that knows scan k (a chunk's table covers the scans read so far)."""
    tables = [t for t in tables if t is not None and len(t)]
    if not tables:
        return None
    out = np.full((max(len(t) for t in tables), 3), np.nan)
    for t in tables:
        fill = np.isnan(out[:len(t), 0]) & ~np.isnan(t[:, 0])
        out[:len(t)][fill] = t[fill]
    return out


@dataclass
class PointCloud:
    """A point cloud in a local frame.

    xyz: (N, 3) float32 metres relative to `origin`.
    origin: (3,) float64 survey coordinates of the local frame's zero.
    rgb: optional (N, 3) uint8; intensity: optional (N,) float32; scan_index: optional (N,) uint16
    (which station/scan each point came from).
    source: the file(s) it was read from; warnings: what the reader dropped or assumed.
    stations: optional (S, 3) float64 scanner positions in the local frame, row k for scan_index k
    (NaN rows for scans whose position the file does not give), as the file records them (E57 scan
    poses, a PCD VIEWPOINT, the simulator's stations).
    """

    xyz: np.ndarray
    origin: np.ndarray = field(default_factory=lambda: np.zeros(3, dtype=np.float64))
    rgb: np.ndarray | None = None
    intensity: np.ndarray | None = None
    scan_index: np.ndarray | None = None
    source: str = ""
    warnings: list[str] = field(default_factory=list)
    stations: np.ndarray | None = None

    def __post_init__(self) -> None:
        self.xyz = np.ascontiguousarray(self.xyz, dtype=np.float32).reshape(-1, 3)
        self.origin = np.asarray(self.origin, dtype=np.float64).reshape(3)
        if self.stations is not None:
            self.stations = np.asarray(self.stations, dtype=np.float64).reshape(-1, 3)
        n = len(self.xyz)
        for name in ("rgb", "intensity", "scan_index"):
            arr = getattr(self, name)
            if arr is not None and len(arr) != n:
                raise ValueError(f"PointCloud.{name} has {len(arr)} rows, xyz has {n}")

    def __len__(self) -> int:
        return len(self.xyz)

    def world_xyz(self) -> np.ndarray:
        """(N, 3) float64 survey coordinates."""
        return self.xyz.astype(np.float64) + self.origin

    @classmethod
    def concatenate(cls, parts: "list[PointCloud]") -> "PointCloud":
        """One cloud of the non-empty `parts` in order (all in the first part's origin and source);
        an attribute missing from any part is dropped."""
        parts = [p for p in parts if len(p)] or list(parts[:1])
        if len(parts) == 1:
            return parts[0]

        def join(name):
            values = [getattr(p, name) for p in parts]
            return None if any(v is None for v in values) else np.concatenate(values)
        return cls(join("xyz"), parts[0].origin, join("rgb"), join("intensity"), join("scan_index"), parts[0].source,
                   stations=merged_stations([p.stations for p in parts]))

    def subset(self, index: np.ndarray | slice) -> "PointCloud":
        """A new cloud with the selected rows (boolean mask, indices or slice)."""
        pick = lambda a: None if a is None else a[index]  # noqa: E731
        return PointCloud(self.xyz[index], self.origin.copy(), pick(self.rgb), pick(self.intensity),
                          pick(self.scan_index), self.source, list(self.warnings),
                          None if self.stations is None else self.stations.copy())

    def chunks(self, chunk_points: int = 2_000_000) -> "Iterator[np.ndarray]":
        """The points as (n, 3) float32 views of at most `chunk_points` rows, in order: every pass
        over the points is a sum over chunks, so a stage never needs them all at once."""
        for start in range(0, len(self), chunk_points):
            yield self.xyz[start:start + chunk_points]


@dataclass
class Element:
    """Fields common to every detected element."""

    id: str
    confidence: float = 1.0
    point_support: int = 0
    status: str = "proposed"
    assumed: list[str] = field(default_factory=list)


@dataclass
class Slab(Element):
    """A horizontal slab. kind: "floor" (lowest), "intermediate" (between storeys) or "roof".

    top_z: local z of the upper face (m); thickness: m (downwards from top_z);
    outline: closed polygon [[x, y], ...] in local metres, counter-clockwise, first vertex not repeated.
    storey_id: the storey whose floor this slab is (the roof has the top storey's id).
    voids: holes through the slab (stairwells, shafts), each a polygon like `outline`.
    """

    kind: str = "floor"
    top_z: float = 0.0
    thickness: float = 0.2
    outline: list[list[float]] = field(default_factory=list)
    storey_id: str = ""
    voids: list[list[list[float]]] = field(default_factory=list)

    @property
    def bottom_z(self) -> float:
        return self.top_z - self.thickness


@dataclass
class Storey(Element):
    """A storey. elevation: local z of the top of its floor (m); height: floor top to the underside
    of the slab above (m). wall_band_bottom_m / wall_band_top_m: the z band (absolute local z) whose
    points were used to find walls. left_out: why the engine left this level out of the model after
    the walls stage (no walls stand on it, its walls close no room; `status` is then "rejected"),
    "" when it is a storey; a re-run from the walls stage decides it again.
    """

    name: str = ""
    elevation: float = 0.0
    height: float = 3.0
    wall_band_bottom_m: float = 0.0
    wall_band_top_m: float = 0.0
    left_out: str = ""


@dataclass
class Wall(Element):
    """A straight wall. start/end: axis (centreline) end points [x, y] in local metres; thickness: m;
    base_z: local z of its bottom (normally its storey's elevation); height: m.
    is_external: True/False, or None when unknown.
    """

    storey_id: str = ""
    start: list[float] = field(default_factory=lambda: [0.0, 0.0])
    end: list[float] = field(default_factory=lambda: [1.0, 0.0])
    thickness: float = 0.2
    base_z: float = 0.0
    height: float = 3.0
    is_external: bool | None = None

    @property
    def length(self) -> float:
        return float(np.hypot(self.end[0] - self.start[0], self.end[1] - self.start[1]))

    @property
    def direction(self) -> np.ndarray:
        """Unit vector from start to end."""
        d = np.subtract(self.end, self.start, dtype=np.float64)
        return d / max(np.hypot(*d), 1e-12)

    @property
    def normal(self) -> np.ndarray:
        """Unit vector to the left of the direction."""
        d = self.direction
        return np.array([-d[1], d[0]])


@dataclass
class Opening(Element):
    """A door or window in a wall. kind: "door" or "window".

    u_start_m: distance along the host wall's axis from its start to the opening's near edge (m);
    width_m, height_m: clear size (m); sill_m: bottom of the opening above the storey elevation (m),
    0 for a door. The opening's absolute bottom is `storey.elevation + sill_m`.
    """

    wall_id: str = ""
    kind: str = "window"
    u_start_m: float = 0.0
    width_m: float = 1.0
    height_m: float = 1.0
    sill_m: float = 0.0

    @property
    def u_center_m(self) -> float:
        return self.u_start_m + self.width_m / 2


@dataclass
class Space(Element):
    """A room. outline: closed polygon [[x, y], ...] in local metres; area_m2: floor area;
    height_m: floor to ceiling."""

    storey_id: str = ""
    name: str = ""
    outline: list[list[float]] = field(default_factory=list)
    area_m2: float = 0.0
    height_m: float = 3.0


@dataclass
class Building:
    """Everything detected (or, for the simulator, the truth), in the local frame.

    origin: survey coordinates (float64) of the local zero, written to IFC as IfcMapConversion.
    params: the parameter values used (nested dict, see engine.params); warnings: stage-level notes
    such as "no ceiling found: storey height taken from wall tops".
    """

    name: str = "Building"
    origin: list[float] = field(default_factory=lambda: [0.0, 0.0, 0.0])
    storeys: list[Storey] = field(default_factory=list)
    slabs: list[Slab] = field(default_factory=list)
    walls: list[Wall] = field(default_factory=list)
    openings: list[Opening] = field(default_factory=list)
    spaces: list[Space] = field(default_factory=list)
    params: dict[str, Any] = field(default_factory=dict)
    warnings: list[str] = field(default_factory=list)
    software_version: str = __version__

    # -- look-ups --------------------------------------------------------------------------
    def storey(self, storey_id: str) -> Storey:
        return _by_id(self.storeys, storey_id)

    def wall(self, wall_id: str) -> Wall:
        return _by_id(self.walls, wall_id)

    def walls_of(self, storey_id: str) -> list[Wall]:
        return [w for w in self.walls if w.storey_id == storey_id]

    def openings_of(self, wall_id: str) -> list[Opening]:
        return [o for o in self.openings if o.wall_id == wall_id]

    def spaces_of(self, storey_id: str) -> list[Space]:
        return [s for s in self.spaces if s.storey_id == storey_id]

    def element(self, element_id: str) -> Element:
        for group in (self.storeys, self.slabs, self.walls, self.openings, self.spaces):
            for e in group:
                if e.id == element_id:
                    return e
        raise KeyError(element_id)

    def opening_bottom_z(self, opening: Opening) -> float:
        """Absolute local z of an opening's bottom edge."""
        wall = self.wall(opening.wall_id)
        return self.storey(wall.storey_id).elevation + opening.sill_m

    # -- serialisation ---------------------------------------------------------------------
    def to_dict(self) -> dict[str, Any]:
        return _to_jsonable(dataclasses.asdict(self))

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> "Building":
        kinds = {"storeys": Storey, "slabs": Slab, "walls": Wall, "openings": Opening, "spaces": Space}
        kwargs = {k: v for k, v in data.items() if k not in kinds}
        for key, kind in kinds.items():
            kwargs[key] = [kind(**item) for item in data.get(key, [])]
        return cls(**kwargs)

    def to_json(self, indent: int | None = 1) -> str:
        return json.dumps(self.to_dict(), indent=indent)

    @classmethod
    def from_json(cls, text: str) -> "Building":
        return cls.from_dict(json.loads(text))


def _by_id(items, element_id):
    for item in items:
        if item.id == element_id:
            return item
    raise KeyError(element_id)


def _to_jsonable(value: Any) -> Any:
    """Convert numpy scalars/arrays and tuples inside a dataclass dict to plain JSON types."""
    if isinstance(value, dict):
        return {k: _to_jsonable(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_to_jsonable(v) for v in value]
    if isinstance(value, np.ndarray):
        return _to_jsonable(value.tolist())
    if isinstance(value, np.bool_):
        return bool(value)
    if isinstance(value, np.integer):
        return int(value)
    if isinstance(value, np.floating):
        return float(value)
    return value


def write_atomically(path: str | os.PathLike, data: bytes | str) -> None:
    """Write `data` to `path` through a temporary file in the same folder and a rename, so a
    failure never leaves a half-written file behind. The file gets the mode a plain open() would
    give it (0666 less the user's umask: 0644 normally), also when it replaces one. A symbolic link
    keeps pointing at the new file (its target is replaced); the temporary name fits the file-name limit."""
    path = os.path.realpath(path)
    folder = os.path.dirname(path)
    fd, tmp = tempfile.mkstemp(prefix=TEMPORARY_PREFIX, suffix=temporary_suffix(path), dir=folder)
    try:
        os.fchmod(fd, 0o666 & ~_umask())  # mkstemp makes it 0600
        with os.fdopen(fd, "wb") as f:
            f.write(data.encode("utf-8") if isinstance(data, str) else data)
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise


def _umask() -> int:
    """The process's umask (os.umask can only read it by setting it: set it back at once)."""
    mask = os.umask(0o022)
    os.umask(mask)
    return mask
