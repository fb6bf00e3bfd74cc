"""LAS 1.2-1.4 and LAZ through laspy (LAZ with the lazrs backend), read in chunks of points (seeking
to a point range when asked).

Colours: LAS stores 16-bit channels; the file's first 65 536 points decide the scale: any value
above 255 means 16-bit colour (divided by 257), otherwise the file holds 8-bit values in 16-bit
fields (kept).
Intensity is the raw uint16 value as float32.
"""
from __future__ import annotations

import os
from typing import Iterator

import laspy
import numpy as np

from cloud2ifc.engine.errors import InputError
from cloud2ifc.engine.io._write import atomic_output
from cloud2ifc.engine.io._common import RawChunk, colours_to_uint8, file_size, one_line


def looks_like_las(head: bytes) -> bool:
    return head.startswith(b"LASF")


def _open(path):
    file_size(path)
    try:
        return laspy.open(os.fspath(path))
    except Exception as err:  # laspy raises several types for bad headers
        raise InputError(path, f"cannot read LAS/LAZ header: {one_line(err)}") from None


def count_las(path) -> int:
    with _open(path) as reader:
        return int(reader.header.point_count)


def bounds_las(path) -> tuple[np.ndarray, np.ndarray]:
    """(min xyz, max xyz) in file units, as the header states them."""
    with _open(path) as reader:
        return np.asarray(reader.header.mins, float), np.asarray(reader.header.maxs, float)


def iter_las(path, chunk_points: int, with_colour: bool,
             point_range: tuple[int, int] | None = None) -> Iterator[RawChunk]:
    """Stream a LAS/LAZ file in chunks of `chunk_points` (never loads the whole file).

    point_range: (start, stop) reads only those points (a LAZ file seeks to the compressed chunk
    holding `start`), so that several processes can share one file."""
    size = file_size(path)
    with _open(path) as reader:
        header = reader.header
        n = int(header.point_count)
        compressed = header.point_format.id >= 128 or str(path).lower().endswith(".laz") or \
            getattr(header, "are_points_compressed", False)
        warnings = [] if compressed else _check_point_data(path, header, n, size)
        dims = set(header.point_format.dimension_names)
        has_colour = with_colour and {"red", "green", "blue"} <= dims
        scales, offsets = np.asarray(header.scales, np.float64), np.asarray(header.offsets, np.float64)
        if not (np.all(np.isfinite(scales)) and np.all(scales != 0) and np.all(np.isfinite(offsets))):
            raise InputError(path, f"LAS header scale {scales.tolist()} / offset {offsets.tolist()}: a scale of 0 "
                                   "or a NaN/inf value leaves the coordinates unknown")
        full_scale = _colour_full_scale(reader, n) if has_colour else None
        start, stop = point_range if point_range is not None else (0, n)
        stop = min(stop, n)
        if start < stop:
            reader.seek(start)
        read = 0
        while read < stop - start:
            points = reader.read_points(min(chunk_points, stop - start - read))
            m = len(points)
            if m == 0:
                break
            read += m
            xyz = np.empty((m, 3), dtype=np.float64)
            for k, name in enumerate("XYZ"):  # into the column: no temporaries
                np.multiply(points[name], scales[k], out=xyz[:, k])
                xyz[:, k] += offsets[k]
            rgb = None
            if has_colour:
                channels = np.stack([np.asarray(points.red), np.asarray(points.green), np.asarray(points.blue)], 1)
                rgb = colours_to_uint8(channels, full_scale)
            intensity = np.asarray(points.intensity, dtype=np.float32)
            yield RawChunk(xyz, rgb, intensity, 0, warnings if start == 0 and read == m else [])
        if read < stop - start:
            raise InputError(path, f"truncated: header says {n} points, {start + read} could be read")


def _check_point_data(path, header, n: int, size: int) -> list[str]:
    """For an uncompressed LAS: InputError when the file is shorter than the `n` points its header
    states; a warning when its point data holds more records than that (only `n` are read)."""
    record = header.point_format.size
    needed = header.offset_to_point_data + n * record
    if size < needed:
        raise InputError(path, f"truncated: header says {n} points ({needed} bytes), file has {size} bytes")
    data_end = size
    evlr_start = int(getattr(header, "start_of_first_evlr", 0) or 0)
    if getattr(header, "number_of_evlrs", 0) and evlr_start >= header.offset_to_point_data:
        data_end = evlr_start
    held = (data_end - header.offset_to_point_data) // record
    if held > n:
        return [f"the header says {n} points but the point data holds {held} records: read {n} "
                "(a damaged header? the rest is ignored)"]
    return []


def _colour_full_scale(reader, n: int, sample_points: int = 65536) -> float:
    """65535 when the file's first `sample_points` points hold a colour value above 255 (16-bit
    colour), else 255 (8-bit values in 16-bit fields). Judged on the file's start, so every chunk
    and every point range of one file is scaled alike."""
    if n == 0:
        return 255.0
    sample = reader.read_points(min(sample_points, n))
    top = max(int(np.max(np.asarray(sample[c]))) for c in ("red", "green", "blue"))
    return 65535.0 if top > 255 else 255.0


def write_las(path, cloud) -> None:
    """Write `cloud` as LAS 1.4 (.las) or LAZ (.laz, by extension): point format 7 with colour, else 6.

    Coordinates are stored as integers with scale 0.0001 m (0.001 m for clouds wider than 200 km) and
    offsets at the cloud's origin plus its whole-metre centre, so survey coordinates keep 0.1 mm.
    Intensity is written rounded and clipped to 0-65535; colour as 16-bit (8-bit value x 257).
    """
    n = len(cloud)
    lo = cloud.xyz.min(axis=0).astype(np.float64) if n else np.zeros(3)
    hi = cloud.xyz.max(axis=0).astype(np.float64) if n else np.zeros(3)
    centre = np.round((lo + hi) / 2)
    half_span = float(np.max(np.maximum(hi - centre, centre - lo)))
    scale = 0.0001 if half_span < 2**31 * 0.0001 * 0.99 else 0.001
    if half_span >= 2**31 * 0.001 * 0.99:
        raise InputError(path, f"cloud spans {2 * half_span:.0f} m: too wide for LAS integer coordinates at 1 mm")
    header = laspy.LasHeader(point_format=7 if cloud.rgb is not None else 6, version="1.4")
    header.scales = np.array([scale] * 3)
    header.offsets = cloud.origin + centre
    compress = str(path).lower().endswith(".laz")
    with atomic_output(path) as tmp:
        with laspy.open(tmp, mode="w", header=header, do_compress=compress) as writer:
            step = 2_000_000
            for start in range(0, max(n, 1), step):
                stop = min(start + step, n)
                record = laspy.ScaleAwarePointRecord.zeros(stop - start, header=header)
                local = cloud.xyz[start:stop].astype(np.float64) - centre
                record.X = np.rint(local[:, 0] / scale).astype(np.int32)
                record.Y = np.rint(local[:, 1] / scale).astype(np.int32)
                record.Z = np.rint(local[:, 2] / scale).astype(np.int32)
                if cloud.intensity is not None:
                    record.intensity = np.clip(np.rint(cloud.intensity[start:stop]), 0, 65535).astype(np.uint16)
                if cloud.rgb is not None:
                    rgb16 = cloud.rgb[start:stop].astype(np.uint16) * 257
                    record.red, record.green, record.blue = rgb16[:, 0], rgb16[:, 1], rgb16[:, 2]
                if cloud.scan_index is not None:
                    record.point_source_id = cloud.scan_index[start:stop]
                writer.write_points(record)
