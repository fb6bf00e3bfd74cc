"""Point-cloud readers and writers: E57, LAS/LAZ, PLY, PCD and text (.xyz/.pts/.txt/.csv/.asc).

    read_cloud(path_or_paths)      -> PointCloud (whole file(s) in memory)
    iter_chunks(path_or_paths, n)  -> PointClouds of at most n points, the whole file never in memory
    count_points(path)             -> point count from the header, None when unknown (text)
    write_las / write_e57 / write_ply / write_pcd / write_xyz

The format is picked from the file's content (signature bytes) first and its extension second.

Origin: every cloud read from one call shares one float64 origin, taken from the first chunk's
median point (a glitch point at 0,0,0 first in a survey file does not decide it): per axis, 0 when
that coordinate is below 1 km in magnitude, else the coordinate rounded to a whole metre. xyz is
float32 relative to it, so survey coordinates (x = 512 345.678) keep millimetres.

Points with NaN/inf coordinates are dropped and counted in `cloud.warnings`. Every problem with the
input raises engine.errors.InputError whose message starts with the path.
"""
from __future__ import annotations

import os
from typing import Callable, Iterator, Sequence

import numpy as np

from cloud2ifc.engine.errors import InputError
from cloud2ifc.engine.io import e57 as _e57
from cloud2ifc.engine.io import las as _las
from cloud2ifc.engine.io import pcd as _pcd
from cloud2ifc.engine.io import ply as _ply
from cloud2ifc.engine.io import text as _text
from cloud2ifc.engine.io._common import RawChunk, file_size, one_line
from cloud2ifc.engine.io.e57 import write_e57
from cloud2ifc.engine.io.las import write_las
from cloud2ifc.engine.io.pcd import write_pcd
from cloud2ifc.engine.io.ply import write_ply
from cloud2ifc.engine.io.text import write_xyz
from cloud2ifc.engine.model import PointCloud, merged_stations

__all__ = ["read_cloud", "iter_chunks", "count_points", "detect_format", "distinct_files", "write_las", "write_e57",
           "write_ply", "write_pcd", "write_xyz", "header_bounds", "ORIGIN_THRESHOLD_M", "ORIGIN_SAMPLE_POINTS",
           "SEEKABLE_FORMATS"]

#: Formats that `iter_chunks` can read from a point range (start, stop).
SEEKABLE_FORMATS = ("las",)

#: Coordinates at or beyond this magnitude (m) move into the origin; below it they stay in xyz.
ORIGIN_THRESHOLD_M = 1000.0

_READERS: dict[str, Callable[..., Iterator[RawChunk]]] = {
    "las": _las.iter_las, "e57": _e57.iter_e57, "ply": _ply.iter_ply, "pcd": _pcd.iter_pcd, "text": _text.iter_text,
}
_EXTENSIONS = {".las": "las", ".laz": "las", ".e57": "e57", ".ply": "ply", ".pcd": "pcd"}
_SIGNATURES = (("las", _las.looks_like_las), ("e57", _e57.looks_like_e57), ("ply", _ply.looks_like_ply),
               ("pcd", _pcd.looks_like_pcd))


def detect_format(path) -> str:
    """"las", "e57", "ply", "pcd" or "text" for a point-cloud file, judged by its first bytes and
    then its extension; InputError for a missing/empty file or an unknown format."""
    file_size(path)
    with open(path, "rb") as f:
        head = f.read(65536)
    for name, matches in _SIGNATURES:
        if matches(head):
            return name
    ext = os.path.splitext(str(path))[1].lower()
    if ext in _EXTENSIONS:
        raise InputError(path, f"extension {ext} but the content is not {_EXTENSIONS[ext].upper()} "
                               "(no valid signature at the start)")
    if ext in _text.TEXT_EXTENSIONS:
        if not _text.looks_like_text(head):
            raise InputError(path, "binary content, not a text point cloud (x y z per line)")
        return "text"
    raise InputError(path, f"unknown point cloud format (extension {ext or 'none'!r}, no known signature); "
                           "supported: .e57 .las .laz .ply .pcd .xyz .pts .txt .csv .asc")


def count_points(path) -> int | None:
    """Number of points stated in the file's header (cheap; E57 counts every scan, invalid points
    included); None when the format has no count (text). A list of paths gives the sum (None if any is None)."""
    if isinstance(path, (list, tuple)):
        counts = [count_points(p) for p in path]
        return None if any(c is None for c in counts) else sum(counts)
    fmt = detect_format(path)
    counters = {"las": _las.count_las, "e57": _e57.count_e57, "ply": _ply.count_ply, "pcd": _pcd.count_pcd}
    return counters[fmt](path) if fmt in counters else None


def header_bounds(path) -> tuple[np.ndarray, np.ndarray] | None:
    """(min xyz, max xyz) in file units as the file's header states them (LAS/LAZ), over all files
    of a list; None when a file's format has no such header."""
    paths = _paths(path)
    if any(detect_format(p) != "las" for p in paths):
        return None
    bounds = [_las.bounds_las(p) for p in paths]
    return np.min([b[0] for b in bounds], axis=0), np.max([b[1] for b in bounds], axis=0)


#: The file's first this many points decide the origin (the median of the valid ones): a fixed
#: count, so the origin does not depend on the chunk size, and a parallel read takes the same one.
ORIGIN_SAMPLE_POINTS = 10_000


def _origin_for(xyz: np.ndarray) -> np.ndarray:
    """The origin for points `xyz` (N, 3): their median point, per axis rounded to a metre, or 0
    below ORIGIN_THRESHOLD_M."""
    middle = np.median(xyz, axis=0)
    return np.where(np.abs(middle) >= ORIGIN_THRESHOLD_M, np.round(middle), 0.0)


def _sampled_origin(path, fmt: str, unit_scale: float) -> np.ndarray | None:
    """The origin from the valid points among the first ORIGIN_SAMPLE_POINTS of `path`; None when
    that first piece holds none or cannot be read (the read proper then says why, or takes the
    origin from its first valid chunk)."""
    try:
        for raw in _READERS[fmt](path, ORIGIN_SAMPLE_POINTS, False):
            xyz = raw.xyz * unit_scale
            finite, n_bad = _valid_rows(xyz)
            valid = xyz[finite] if n_bad else xyz
            return _origin_for(valid) if len(valid) else None
    except Exception:   # noqa: BLE001 - the read proper reports a bad file with its name
        return None
    return None


def _paths(path_or_paths) -> list:
    if isinstance(path_or_paths, (list, tuple)):
        if not path_or_paths:
            raise InputError("", "no input files given")
        return list(path_or_paths)
    return [path_or_paths]


def _scans_in(path, fmt: str) -> int:
    return _e57.scan_count(path) if fmt == "e57" else 1


def _stream(path_or_paths, chunk_points: int, unit_scale: float, with_colour: bool,
            origin: np.ndarray | None = None, point_range: tuple[int, int] | None = None,
            scan_base: int = 0) -> Iterator[tuple[PointCloud, int]]:
    """Yield (chunk, NaN/inf points dropped from it). Chunks are never empty except for a final
    one carrying the count of dropped points."""
    if chunk_points < 1:
        raise ValueError(f"chunk_points must be at least 1, not {chunk_points}")
    paths = _paths(path_or_paths)
    if point_range is not None and (len(paths) != 1 or detect_format(paths[0]) not in SEEKABLE_FORMATS):
        raise ValueError("a point range needs one file of a seekable format "
                         f"({', '.join(SEEKABLE_FORMATS)}), not {paths}")
    origin = None if origin is None else np.asarray(origin, dtype=np.float64)
    if origin is None and point_range is None:
        origin = _sampled_origin(paths[0], detect_format(paths[0]), unit_scale)
    stations: dict[int, np.ndarray] = {}   # scan number -> world position (file unit) the file gives
    for path in paths:
        fmt = detect_format(path)
        source = os.fspath(path)
        kept = dropped_pending = total_dropped = 0
        warnings_pending: list[str] = []
        reader_args = (path, chunk_points, with_colour) + ((point_range,) if point_range is not None else ())
        try:
            for raw in _READERS[fmt](*reader_args):
                xyz = raw.xyz * unit_scale if unit_scale != 1.0 else raw.xyz
                finite, n_bad = _valid_rows(xyz)
                warnings_pending += raw.warnings
                if n_bad:
                    dropped_pending += n_bad
                    total_dropped += n_bad
                    xyz = xyz[finite]
                if len(xyz) == 0:
                    continue
                pick = (lambda a: a if a is None or not n_bad else a[finite])  # noqa: E731
                if origin is None:
                    origin = _origin_for(xyz)
                if raw.station is not None:
                    stations[scan_base + raw.scan] = raw.station * unit_scale
                if xyz.base is None and xyz.flags.writeable:  # the reader's own fresh array: no temporary
                    xyz -= origin
                    local = xyz.astype(np.float32)
                else:
                    local = (xyz - origin).astype(np.float32)
                cloud = PointCloud(
                    local, origin.copy(), pick(raw.rgb), pick(raw.intensity),
                    np.full(len(xyz), scan_base + raw.scan, dtype=np.uint16), source,
                    [f"{source}: {w}" for w in warnings_pending], _station_table(stations, origin))
                yield cloud, dropped_pending
                kept += len(xyz)
                dropped_pending, warnings_pending = 0, []
        except InputError:
            raise
        except (MemoryError, KeyboardInterrupt):
            raise
        except Exception as err:  # a library failed on bad content: name the file, not a traceback
            raise InputError(path, f"cannot read {fmt.upper()} data (truncated or corrupt?): "
                                   f"{one_line(err)}") from None
        if kept == 0 and point_range is None:  # a range of a file may hold only invalid points
            detail = f" (all {total_dropped} have NaN/inf coordinates or lie beyond 1e15 m)" if total_dropped else ""
            raise InputError(path, f"contains no points{detail}")
        if (dropped_pending or warnings_pending) and origin is not None:
            yield PointCloud(np.empty((0, 3), np.float32), origin.copy(), None, None,
                             np.empty(0, np.uint16), source, [f"{source}: {w}" for w in warnings_pending]), \
                dropped_pending
        scan_base += _scans_in(path, fmt)


def _station_table(stations: dict[int, np.ndarray], origin: np.ndarray) -> np.ndarray | None:
    """PointCloud.stations (local frame, NaN for a scan without one) of the scans read so far."""
    if not stations:
        return None
    table = np.full((max(stations) + 1, 3), np.nan)
    for k, position in stations.items():
        table[k] = position - origin
    return table


_ABSURD_COORDINATE_M = 1e15


def _valid_rows(xyz: np.ndarray) -> tuple[np.ndarray | None, int]:
    """(mask of the rows whose coordinates are finite and below 1e15 m, or None when all are; the
    number of other rows). Beyond 1e15 m a coordinate is garbage (and would overflow float32 after
    the origin). Two whole-array reductions settle the usual chunk (a NaN fails them too)."""
    if len(xyz) == 0 or (-_ABSURD_COORDINATE_M < xyz.min() and xyz.max() < _ABSURD_COORDINATE_M):
        return None, 0
    finite = np.abs(xyz[:, 0]) < _ABSURD_COORDINATE_M
    for k in (1, 2):   # column by column: a reduction along axis 1 of an (N, 3) array is slow
        finite &= np.abs(xyz[:, k]) < _ABSURD_COORDINATE_M
    return finite, int(len(xyz) - np.count_nonzero(finite))


def _nan_warning(source: str, dropped: int) -> str:
    return f"{source}: dropped {dropped} points with NaN/inf coordinates (or beyond 1e15 m)"


def iter_chunks(path, chunk_points: int = 2_000_000, *, unit_scale: float = 1.0,
                with_colour: bool = True, origin: Sequence[float] | None = None,
                point_range: tuple[int, int] | None = None, scan_base: int = 0) -> Iterator[PointCloud]:
    """Stream a point cloud file (or a list of files) as PointClouds of at most `chunk_points` points.

    All chunks share one origin: `origin` (survey metres) when given, else the one taken from the
    first valid points (see the module's docstring). LAS/LAZ, E57 (per slice of each scan), PLY and PCD binary (memmap) and text
    are read piece by piece; PCD binary_compressed is decoded whole, then sliced.
    unit_scale: metres per file unit (0.001 for a file in millimetres). point_range: (start, stop)
    reads only those points of one file of a format in SEEKABLE_FORMATS (several processes can then
    share a file). scan_base: added to every scan_index (the scans of earlier files). A chunk's
    warnings say what was dropped from it; a last, empty chunk may carry the count of dropped points
    at the file's end.
    """
    for cloud, dropped in _stream(path, chunk_points, unit_scale, with_colour, origin, point_range, scan_base):
        if dropped:
            cloud.warnings.append(_nan_warning(cloud.source, dropped))
        yield cloud


def read_cloud(path, *, unit_scale: float = 1.0, with_colour: bool = True,
               chunk_points: int = 2_000_000) -> PointCloud:
    """Read a point cloud file, or a list of files concatenated, into one PointCloud.

    unit_scale: metres per file unit (0.001 for a file in millimetres); with_colour: False skips colour.
    scan_index numbers the scans: E57 scans in file order, then one per further file.
    Memory: the result's arrays plus one chunk of `chunk_points` points in float64.
    Returns the cloud; its warnings list every dropped point count and ignored column.
    """
    paths = _paths(path)
    expected = count_points(paths) if all(detect_format(p) != "text" for p in paths) else None
    parts: list[PointCloud] = []
    dropped: dict[str, int] = {}
    warnings: list[str] = []
    filled = 0
    out = None
    for cloud, n_dropped in _stream(paths, chunk_points, unit_scale, with_colour):
        if n_dropped:
            dropped[cloud.source] = dropped.get(cloud.source, 0) + n_dropped
        warnings += cloud.warnings
        if expected is not None and filled + len(cloud) <= expected:
            out = out or _allocate(expected, cloud)
            _fill(out, filled, cloud)
            filled += len(cloud)
        else:
            parts.append(cloud)
    if out is not None:
        parts.insert(0, _truncate(out, filled))
    result = PointCloud.concatenate(parts)
    result.source = ";".join(os.fspath(p) for p in paths)
    result.warnings = warnings + [_nan_warning(s, n) for s, n in dropped.items()]
    return result


def distinct_files(paths: Sequence) -> tuple[list, list[str]]:
    """`paths` without the files given more than once: the same file under any name (hard link,
    symbolic link, another spelling) or a copy with the same bytes. Read twice, every point would
    count twice in the densities the stages measure. Returns (the first of each file, in order;
    a warning for each one left out). Only files of equal size are compared byte by byte.
    InputError for a missing, empty or special file."""
    kept: list = []
    warnings: list[str] = []
    seen: dict[tuple[int, int], object] = {}
    by_size: dict[int, list] = {}
    for path in paths:
        file_size(path)
        st = os.stat(path)
        same = seen.get((st.st_dev, st.st_ino))
        if same is None:
            same = next((other for other in by_size.get(st.st_size, []) if _same_bytes(path, other)), None)
        if same is not None:
            warnings.append(f"{os.fspath(path)}: the same data as {os.fspath(same)}: read once")
            continue
        seen[st.st_dev, st.st_ino] = path
        by_size.setdefault(st.st_size, []).append(path)
        kept.append(path)
    return kept, warnings


def _same_bytes(a, b, block: int = 1 << 22) -> bool:
    with open(a, "rb") as fa, open(b, "rb") as fb:
        while True:
            x, y = fa.read(block), fb.read(block)
            if x != y:
                return False
            if not x:
                return True


def _allocate(n: int, like: PointCloud) -> dict:
    """Arrays for n points. Colour/intensity are allocated when the first chunk has them."""
    return {"xyz": np.empty((n, 3), np.float32), "origin": like.origin,
            "rgb": np.empty((n, 3), np.uint8) if like.rgb is not None else None,
            "intensity": np.empty(n, np.float32) if like.intensity is not None else None,
            "scan_index": np.empty(n, np.uint16), "stations": None}


def _fill(out: dict, start: int, cloud: PointCloud) -> None:
    stop = start + len(cloud)
    out["xyz"][start:stop] = cloud.xyz
    out["scan_index"][start:stop] = cloud.scan_index
    out["stations"] = merged_stations([out["stations"], cloud.stations])
    for name in ("rgb", "intensity"):
        value = getattr(cloud, name)
        if out[name] is not None and value is not None:
            out[name][start:stop] = value
        elif out[name] is not None:  # a later file without this attribute: drop it for all
            out[name] = None


def _truncate(out: dict, n: int) -> PointCloud:
    cut = lambda a: None if a is None else (a[:n] if len(a) != n else a)  # noqa: E731
    return PointCloud(cut(out["xyz"]), out["origin"], cut(out["rgb"]), cut(out["intensity"]),
                      cut(out["scan_index"]), stations=out["stations"])
