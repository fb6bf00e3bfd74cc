"""E57 (ASTM E2807) through pye57's libe57 bindings: every scan, each with its pose applied.

Each scan is read in slices of `chunk_points` with a CompressedVectorReader, so a large scan is
never loaded whole. Coordinates are cartesian or, when a scan has only spherical fields, converted
from range/azimuth/elevation (x = r cos(el) cos(az), y = r cos(el) sin(az), z = r sin(el)).
ScaledInteger and Float coordinates are both converted to float64 by libe57. Points whose
cartesianInvalidState / sphericalInvalidState is not 0 are skipped and counted in the warnings.
The pose (rotation quaternion w, x, y, z and translation) maps scan coordinates to world ones.
Colour is scaled from the scan's colour limits to 0-255; colour and intensity are optional.
"""
from __future__ import annotations

import os
import uuid
from typing import Iterator, Sequence

import numpy as np
from scipy.spatial.transform import Rotation

from cloud2ifc.engine.errors import InputError
from cloud2ifc.engine.io._write import atomic_output
from cloud2ifc.engine.io._common import RawChunk, colours_to_uint8, file_size, one_line
from cloud2ifc.engine.model import PointCloud

_CARTESIAN = ("cartesianX", "cartesianY", "cartesianZ")
_SPHERICAL = ("sphericalRange", "sphericalAzimuth", "sphericalElevation")
_COLOURS = ("colorRed", "colorGreen", "colorBlue")


def looks_like_e57(head: bytes) -> bool:
    return head.startswith(b"ASTM-E57")


def _open(path):
    import pye57

    file_size(path)
    try:
        return pye57.E57(os.fspath(path))
    except Exception as err:  # libe57 raises E57Exception with a code name for corrupt files
        raise InputError(path, f"cannot open E57 file (truncated or corrupt?): {one_line(err)}") from None


def count_e57(path) -> int:
    e57 = _open(path)
    try:
        return int(sum(e57.get_header(i).point_count for i in range(e57.scan_count)))
    finally:
        e57.close()


def scan_count(path) -> int:
    e57 = _open(path)
    try:
        return int(e57.scan_count)
    finally:
        e57.close()


def _pose(node) -> tuple[np.ndarray, np.ndarray, bool]:
    """(3x3 rotation, translation, whether the pose gives a translation: the scanner's position) of a
    scan node; identity when it has no pose."""
    rotation, translation, placed = np.eye(3), np.zeros(3), False
    if node.isDefined("pose"):
        pose = node["pose"]
        if pose.isDefined("rotation"):
            q = pose["rotation"]
            w, x, y, z = (q[k].value() for k in ("w", "x", "y", "z"))
            if w * w + x * x + y * y + z * z > 0:
                rotation = Rotation.from_quat([x, y, z, w]).as_matrix()  # scipy wants scalar last
        if pose.isDefined("translation"):
            t = pose["translation"]
            translation = np.array([t[k].value() for k in ("x", "y", "z")], dtype=np.float64)
            placed = True
    return rotation, translation, placed


def _field_maximum(prototype, node, name: str) -> float:
    """Largest value a colour channel can take: the scan's colorLimits, else the prototype's bounds."""
    from pye57.utils import get_node

    limit = name + "Maximum"
    if node.isDefined("colorLimits") and node["colorLimits"].isDefined(limit):
        return float(node["colorLimits"][limit].value())
    field = get_node(prototype, name)
    maximum = getattr(field, "maximum", None)
    return float(maximum()) if maximum is not None else 255.0


def iter_e57(path, chunk_points: int, with_colour: bool) -> Iterator[RawChunk]:
    """Stream every scan of an E57 file in slices of `chunk_points`; RawChunk.scan is the scan number."""
    from pye57 import libe57
    from pye57.utils import get_fields

    e57 = _open(path)
    try:
        for scan in range(e57.scan_count):
            node = e57.data3d[scan]
            points = node["points"]
            if points.childCount() == 0:   # a station that recorded nothing: the other scans still count
                yield RawChunk(np.empty((0, 3)), scan=scan, warnings=[f"scan {scan} holds no points: skipped"])
                continue
            prototype = libe57.StructureNode(points.prototype())
            fields = set(get_fields(prototype))
            if set(_CARTESIAN) <= fields:
                coords, invalid_field = _CARTESIAN, "cartesianInvalidState"
            elif set(_SPHERICAL) <= fields:
                coords, invalid_field = _SPHERICAL, "sphericalInvalidState"
            else:
                raise InputError(path, f"scan {scan} has neither cartesian nor spherical coordinates "
                                       f"({sorted(fields)})")
            rotation, translation, placed = _pose(node)
            wanted = {c: np.float64 for c in coords}
            if invalid_field in fields:
                wanted[invalid_field] = np.int8
            if "intensity" in fields:
                wanted["intensity"] = np.float32
            colour = with_colour and set(_COLOURS) <= fields
            if colour:
                wanted.update({c: np.float64 for c in _COLOURS})
                colour_max = [_field_maximum(prototype, node, c) for c in _COLOURS]
            arrays = {name: np.empty(chunk_points, dtype=dt) for name, dt in wanted.items()}
            buffers = libe57.VectorSourceDestBuffer()
            for name, array in arrays.items():
                buffers.append(libe57.SourceDestBuffer(e57.image_file, name, array, chunk_points, True, True))
            reader = points.reader(buffers)
            try:
                while True:
                    m = reader.read()
                    if m == 0:
                        break
                    chunk = _slice(arrays, m, coords, invalid_field, rotation, translation,
                                   colour_max if colour else None, scan)
                    chunk.station = translation.copy() if placed else None   # the scan's own zero, in world
                    yield chunk
            finally:
                reader.close()
    except InputError:
        raise
    except Exception as err:
        raise InputError(path, f"cannot read E57 data (truncated or corrupt?): {one_line(err)}") from None
    finally:
        e57.close()


def _slice(arrays, m, coords, invalid_field, rotation, translation, colour_max, scan) -> RawChunk:
    a, b, c = (arrays[k][:m] for k in coords)
    if coords is _SPHERICAL:
        horizontal = a * np.cos(c)
        local = np.stack([horizontal * np.cos(b), horizontal * np.sin(b), a * np.sin(c)], axis=1)
    else:
        local = np.stack([a, b, c], axis=1)
    keep = None
    warnings = []
    if invalid_field in arrays:
        keep = arrays[invalid_field][:m] == 0
        skipped = int(m - np.count_nonzero(keep))
        if skipped:
            warnings.append(f"scan {scan}: skipped {skipped} points marked invalid ({invalid_field})")
        local = local[keep]
    xyz = local @ rotation.T + translation
    pick = (lambda v: v[:m][keep]) if keep is not None else (lambda v: v[:m].copy())
    intensity = pick(arrays["intensity"]) if "intensity" in arrays else None
    rgb = None
    if colour_max is not None:
        channels = np.stack([pick(arrays[k]) / mx * 255.0 for k, mx in zip(_COLOURS, colour_max)], axis=1)
        rgb = colours_to_uint8(channels, 255.0)
    return RawChunk(xyz, rgb, intensity, scan, warnings)


def _to_pose(pose) -> tuple[np.ndarray, np.ndarray]:
    """A 4x4 matrix or a (quaternion w x y z, translation) pair -> (3x3 rotation, translation)."""
    if isinstance(pose, np.ndarray) and pose.shape == (4, 4):
        return pose[:3, :3].astype(np.float64), pose[:3, 3].astype(np.float64)
    quaternion, translation = pose
    w, x, y, z = np.asarray(quaternion, dtype=np.float64)
    return Rotation.from_quat([x, y, z, w]).as_matrix(), np.asarray(translation, dtype=np.float64)


def write_e57(path, clouds_or_scans, poses: Sequence | None = None, *, storage: str = "scaled") -> None:
    """Write one E57 scan per station.

    clouds_or_scans: a PointCloud (split into scans by its scan_index, one scan when it has none) or a
    list of PointClouds, one per scan. poses: None, or one pose per scan mapping that scan's own
    coordinates (xyz + origin) to world: a 4x4 matrix or (quaternion w x y z, translation).
    Each scan stores the cloud's float32 local coordinates and a pose that includes the origin, so
    survey coordinates keep their precision; without `poses`, a scan whose station the cloud knows
    (PointCloud.stations) is stored about its station, the pose's translation placing the scanner,
    as a scanner writes it. storage: "scaled" (ScaledInteger, 0.1 mm steps; what
    scanners usually write), "float" (single precision of local coordinates) or "spherical"
    (range/azimuth/elevation about the local zero, doubles).
    """
    import pye57
    from pye57 import libe57

    if storage not in ("scaled", "float", "spherical"):
        raise ValueError(f"storage must be scaled, float or spherical, not {storage!r}")
    scans = _as_scans(clouds_or_scans)
    if poses is not None and len(poses) != len(scans):
        raise ValueError(f"{len(poses)} poses for {len(scans)} scans")
    with atomic_output(path) as tmp:
        e57 = pye57.E57(tmp, mode="w")
        try:
            for k, cloud in enumerate(scans):
                rotation, translation = _to_pose(poses[k]) if poses is not None else (np.eye(3), np.zeros(3))
                station = _station_of(cloud) if poses is None else None
                if station is not None:   # the scan about its scanner: the pose places the station
                    cloud = PointCloud(cloud.xyz.astype(np.float64) - station, cloud.origin + station, cloud.rgb,
                                       cloud.intensity)
                # world = R (xyz + origin) + t = R xyz + (R origin + t)
                _write_scan(e57.image_file, e57.data3d, cloud, rotation, rotation @ cloud.origin + translation,
                            f"scan {k}", storage, libe57)
        finally:
            e57.close()


def _station_of(scan) -> np.ndarray | None:
    """The local position of the station that recorded `scan` (a PointCloud of one scan), None when
    its cloud does not know it."""
    if scan.stations is None or scan.scan_index is None or not len(scan.scan_index):
        return None
    k = int(scan.scan_index[0])
    station = scan.stations[k] if k < len(scan.stations) else np.full(3, np.nan)
    return None if np.isnan(station).any() else station


def _as_scans(clouds_or_scans) -> list:
    if isinstance(clouds_or_scans, (list, tuple)):
        return list(clouds_or_scans)
    cloud = clouds_or_scans
    if cloud.scan_index is None:
        return [cloud]
    return [cloud.subset(cloud.scan_index == s) for s in np.unique(cloud.scan_index)]


def _write_scan(imf, data3d, cloud, rotation, translation, name, storage, libe57) -> None:
    n = len(cloud)
    node = libe57.StructureNode(imf)
    node.set("guid", libe57.StringNode(imf, "{%s}" % uuid.uuid4()))
    node.set("name", libe57.StringNode(imf, name))
    pose = libe57.StructureNode(imf)
    quat = Rotation.from_matrix(rotation).as_quat()  # x y z w
    rot_node = libe57.StructureNode(imf)
    for key, value in zip("wxyz", (quat[3], quat[0], quat[1], quat[2])):
        rot_node.set(key, libe57.FloatNode(imf, float(value)))
    trans_node = libe57.StructureNode(imf)
    for key, value in zip("xyz", translation):
        trans_node.set(key, libe57.FloatNode(imf, float(value)))
    pose.set("rotation", rot_node)
    pose.set("translation", trans_node)
    node.set("pose", pose)

    local = cloud.xyz.astype(np.float64)
    if storage == "spherical":
        rng = np.linalg.norm(local, axis=1)
        data = {"sphericalRange": rng,
                "sphericalAzimuth": np.arctan2(local[:, 1], local[:, 0]),
                "sphericalElevation": np.arcsin(np.divide(local[:, 2], rng, out=np.zeros(n), where=rng > 0))}
    else:
        data = dict(zip(_CARTESIAN, local.T))
    prototype = libe57.StructureNode(imf)
    for name_, values in data.items():
        lo, hi = (float(values.min()), float(values.max())) if n else (0.0, 0.0)
        if storage == "scaled":
            scale = 1e-4
            raw_lo, raw_hi = int(np.floor(lo / scale)) - 1, int(np.ceil(hi / scale)) + 1
            prototype.set(name_, libe57.ScaledIntegerNode(imf, raw_lo, raw_lo, raw_hi, scale, 0.0))
        else:
            precision = libe57.E57_SINGLE if storage == "float" else libe57.E57_DOUBLE
            prototype.set(name_, libe57.FloatNode(imf, lo, precision, lo, hi))
    if cloud.intensity is not None:
        data["intensity"] = cloud.intensity.astype(np.float32)
        lo, hi = (float(cloud.intensity.min()), float(cloud.intensity.max())) if n else (0.0, 1.0)
        prototype.set("intensity", libe57.FloatNode(imf, lo, libe57.E57_SINGLE, lo, hi))
        limits = libe57.StructureNode(imf)
        limits.set("intensityMinimum", libe57.FloatNode(imf, lo))
        limits.set("intensityMaximum", libe57.FloatNode(imf, hi))
        node.set("intensityLimits", limits)
    if cloud.rgb is not None:
        limits = libe57.StructureNode(imf)
        for k, channel in enumerate(_COLOURS):
            data[channel] = cloud.rgb[:, k].copy()
            prototype.set(channel, libe57.IntegerNode(imf, 0, 0, 255))
            limits.set(channel + "Minimum", libe57.IntegerNode(imf, 0))
            limits.set(channel + "Maximum", libe57.IntegerNode(imf, 255))
        node.set("colorLimits", limits)
    codecs = libe57.VectorNode(imf, True)
    points = libe57.CompressedVectorNode(imf, prototype, codecs)
    node.set("points", points)
    data3d.append(node)

    step = 1_000_000
    buffers = libe57.VectorSourceDestBuffer()
    staging = {}
    for name_, values in data.items():
        staging[name_] = np.empty(step, dtype=values.dtype)
        buffers.append(libe57.SourceDestBuffer(imf, name_, staging[name_], step, True, True))
    writer = points.writer(buffers)
    try:
        for start in range(0, n, step):
            m = min(step, n - start)
            for name_, values in data.items():
                staging[name_][:m] = values[start:start + m]
            writer.write(m)
    finally:
        writer.close()
