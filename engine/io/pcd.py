"""PCD (Point Cloud Library) v0.5-0.7: DATA ascii, binary and binary_compressed (LZF).

Fields x y z are required; rgb / rgba (packed 0x00RRGGBB in 4 bytes, F or U) and intensity are read
when present; every other field is ignored. Binary data is read through np.memmap, chunk by chunk.
binary_compressed stores each field's values contiguously in one LZF block, which is decoded whole.
"""
from __future__ import annotations

import struct
from dataclasses import dataclass
from typing import Iterator

import numpy as np

from cloud2ifc.engine.errors import InputError
from cloud2ifc.engine.io._write import atomic_output
from cloud2ifc.engine.io._common import RawChunk, check_fits_in_memory, file_size
from cloud2ifc.engine.io.lzf import LzfError, lzf_compress_literal, lzf_decompress
from cloud2ifc.engine.io.text import parse_numeric_lines

_MAX_HEADER_BYTES = 65536
_TYPES = {("F", 4): "f4", ("F", 8): "f8", ("I", 1): "i1", ("I", 2): "i2", ("I", 4): "i4", ("I", 8): "i8",
          ("U", 1): "u1", ("U", 2): "u2", ("U", 4): "u4", ("U", 8): "u8"}


def looks_like_pcd(head: bytes) -> bool:
    """True when the file starts like a PCD header (comment lines, then VERSION or FIELDS)."""
    for line in head[:4096].split(b"\n")[:12]:
        line = line.strip()
        if not line or line.startswith(b"#"):
            continue
        return line.startswith((b"VERSION", b"FIELDS"))
    return False


@dataclass
class PcdHeader:
    fields: list[str]
    dtypes: list[str]
    counts: list[int]
    points: int
    data: str
    data_offset: int
    viewpoint: list[float]

    def record_dtype(self) -> np.dtype:
        """Structured little-endian dtype of one point (padding fields named '_' get unique names)."""
        names = [f if f != "_" else f"_pad{i}" for i, f in enumerate(self.fields)]
        return np.dtype([(n, "<" + t, (c,)) if c > 1 else (n, "<" + t)
                         for n, t, c in zip(names, self.dtypes, self.counts)])


def read_header(path) -> PcdHeader:
    """Parse the header of a PCD file -> PcdHeader; InputError when it is malformed."""
    file_size(path)
    with open(path, "rb") as f:
        head = f.read(_MAX_HEADER_BYTES)
    entries: dict[str, list[str]] = {}
    offset = 0
    for raw in head.split(b"\n"):
        offset += len(raw) + 1
        if offset > len(head) + 1:
            break
        line = raw.decode("ascii", errors="replace").strip()
        if not line or line.startswith("#"):
            continue
        key, *values = line.split()
        entries[key.upper()] = values
        if key.upper() == "DATA":
            break
    else:
        raise InputError(path, "PCD header has no DATA line")
    if "DATA" not in entries:
        raise InputError(path, f"PCD header has no DATA line in its first {_MAX_HEADER_BYTES} bytes")
    fields = entries.get("FIELDS", [])
    n = len(fields)
    sizes = entries.get("SIZE", ["4"] * n)
    types = entries.get("TYPE", ["F"] * n)
    counts = entries.get("COUNT", ["1"] * n)
    if not all(name in fields for name in "xyz"):
        raise InputError(path, f"PCD fields {fields} lack x, y or z")
    if not (len(sizes) == len(types) == len(counts) == n):
        raise InputError(path, "PCD header: FIELDS, SIZE, TYPE and COUNT have different lengths")
    try:
        dtypes = [_TYPES[(t.upper(), int(s))] for t, s in zip(types, sizes)]
        counts_i = [int(c) for c in counts]
        organised = int(entries["WIDTH"][0]) * int(entries.get("HEIGHT", ["1"])[0]) if "WIDTH" in entries else None
        points = int(entries["POINTS"][0]) if "POINTS" in entries else organised
        viewpoint = [float(v) for v in entries.get("VIEWPOINT", "0 0 0 1 0 0 0".split())]
    except (KeyError, ValueError, IndexError):
        raise InputError(path, "PCD header: unreadable SIZE/TYPE/COUNT/POINTS/VIEWPOINT values") from None
    if points is None:
        raise InputError(path, "PCD header has neither POINTS nor WIDTH")
    if points < 0 or min(counts_i) < 1:
        raise InputError(path, "PCD header: negative POINTS or COUNT below 1")
    if organised is not None and organised != points:
        raise InputError(path, f"PCD header: WIDTH x HEIGHT = {organised} but POINTS = {points} "
                               "(damaged header: the point count is unknown)")
    data = entries["DATA"][0].lower() if entries["DATA"] else ""
    if data not in ("ascii", "binary", "binary_compressed"):
        raise InputError(path, f"PCD DATA {data!r} is not ascii, binary or binary_compressed")
    return PcdHeader(fields, dtypes, counts_i, points, data, offset, viewpoint)


def count_pcd(path) -> int:
    return read_header(path).points


def _chunk(header: PcdHeader, columns: dict[str, np.ndarray], with_colour: bool,
           warnings: list[str]) -> RawChunk:
    xyz = np.stack([np.asarray(columns[c], dtype=np.float64) for c in "xyz"], axis=1)
    rgb = None
    colour_field = "rgb" if "rgb" in columns else "rgba" if "rgba" in columns else None
    if with_colour and colour_field is not None:
        packed = np.ascontiguousarray(columns[colour_field])
        if packed.dtype.itemsize != 4:
            warnings.append(f"field {colour_field} is not 4 bytes: ignored")
        else:
            packed = packed.view(np.uint32)
            rgb = np.stack([(packed >> 16) & 255, (packed >> 8) & 255, packed & 255], axis=1).astype(np.uint8)
    intensity = None if "intensity" not in columns else np.asarray(columns["intensity"], dtype=np.float32)
    return RawChunk(xyz, rgb, intensity, 0, warnings, _station(header))


def _station(header: PcdHeader) -> np.ndarray | None:
    """The sensor position the VIEWPOINT gives (its translation), None for the default viewpoint:
    a writer that leaves it at 0 0 0 1 0 0 0 records no position."""
    if np.allclose(header.viewpoint, [0, 0, 0, 1, 0, 0, 0]):
        return None
    return np.array(header.viewpoint[:3], dtype=np.float64)


def _first_warnings(header: PcdHeader) -> list[str]:
    if np.allclose(header.viewpoint, [0, 0, 0, 1, 0, 0, 0]):
        return []
    return [f"PCD VIEWPOINT {header.viewpoint} not applied to the points (taken as stored); its translation "
            "is taken as the scanner's position"]


def iter_pcd(path, chunk_points: int, with_colour: bool) -> Iterator[RawChunk]:
    """Stream a PCD file in chunks of `chunk_points`."""
    header = read_header(path)
    size = file_size(path)
    wanted = [f for f in ("x", "y", "z", "rgb", "rgba", "intensity") if f in header.fields]
    warnings = _first_warnings(header)
    if header.data == "binary":
        dtype = header.record_dtype()
        needed = header.data_offset + header.points * dtype.itemsize
        if size < needed:
            raise InputError(path, f"truncated: header says {header.points} points ({needed} bytes), "
                                   f"file has {size} bytes")
        if header.points == 0:
            return
        records = np.memmap(path, dtype=dtype, mode="r", offset=header.data_offset, shape=(header.points,))
        for start in range(0, header.points, chunk_points):
            part = records[start:start + chunk_points]
            yield _chunk(header, {f: part[f] for f in wanted}, with_colour, warnings)
            warnings = []
    elif header.data == "binary_compressed":
        columns = _decompress_columns(path, header, size)
        for start in range(0, header.points, chunk_points):
            part = {f: columns[f][start:start + chunk_points] for f in wanted}
            yield _chunk(header, part, with_colour, warnings)
            warnings = []
    else:
        yield from _iter_ascii(path, header, chunk_points, with_colour, wanted, warnings)


def _decompress_columns(path, header: PcdHeader, size: int) -> dict[str, np.ndarray]:
    with open(path, "rb") as f:
        f.seek(header.data_offset)
        sizes = f.read(8)
        if len(sizes) < 8:
            raise InputError(path, "truncated: binary_compressed data has no size words")
        compressed_size, raw_size = struct.unpack("<II", sizes)
        dtype = header.record_dtype()
        if raw_size != header.points * dtype.itemsize:
            raise InputError(path, f"binary_compressed block expands to {raw_size} bytes, "
                                   f"{header.points} points need {header.points * dtype.itemsize}")
        check_fits_in_memory(path, raw_size, "the binary_compressed block")
        if raw_size > 88 * compressed_size + 8:  # one 3-byte LZF token expands to at most 264 bytes
            raise InputError(path, f"corrupt binary_compressed data: {compressed_size} bytes cannot expand "
                                   f"to {raw_size}")
        if header.data_offset + 8 + compressed_size > size:
            raise InputError(path, f"truncated: compressed block of {compressed_size} bytes, "
                                   f"{size - header.data_offset - 8} present")
        block = f.read(compressed_size)
    try:
        raw = lzf_decompress(block, raw_size)
    except LzfError as err:
        raise InputError(path, f"corrupt binary_compressed (LZF) data: {err}") from None
    columns = {}
    offset = 0
    for name in dtype.names:
        field_dtype = dtype.fields[name][0]
        n_bytes = field_dtype.itemsize * header.points
        base = field_dtype.base if field_dtype.subdtype else field_dtype
        values = np.frombuffer(raw, dtype=base, count=n_bytes // base.itemsize, offset=offset)
        columns[name] = values if not field_dtype.subdtype else values.reshape(header.points, -1)
        offset += n_bytes
    return columns


def _iter_ascii(path, header: PcdHeader, chunk_points: int, with_colour: bool, wanted: list[str],
                warnings: list[str]) -> Iterator[RawChunk]:
    # Column of each field's first value in a row.
    starts = np.cumsum([0] + header.counts[:-1])
    n_columns = int(sum(header.counts))
    with open(path, "r", encoding="ascii", errors="replace", newline=None) as f:
        f.seek(header.data_offset)
        line_number = 0
        with open(path, "rb") as fb:
            line_number = fb.read(header.data_offset).count(b"\n") + 1
        done = 0
        while done < header.points:
            lines = [f.readline() for _ in range(min(chunk_points, header.points - done))]
            lines = [ln for ln in lines if ln != ""]
            if not lines:
                break
            values = parse_numeric_lines(lines, n_columns, path, line_number)
            line_number += len(lines)
            done += len(values)
            columns = {}
            for name in wanted:
                column = values[:, starts[header.fields.index(name)]]
                if name in ("rgb", "rgba"):
                    field_type = header.dtypes[header.fields.index(name)]
                    column = column.astype(field_type)  # packed bits as written (float or integer)
                columns[name] = column
            yield _chunk(header, columns, with_colour, warnings)
            warnings = []
        if done < header.points:
            raise InputError(path, f"truncated: header says {header.points} points, file has {done}")


def write_pcd(path, cloud, data: str = "binary") -> None:
    """Write `cloud` as PCD v0.7 with DATA `data` ("ascii", "binary" or "binary_compressed").

    x y z are float32 when the cloud's origin is zero, else float64 world coordinates (float32 would
    lose millimetres at survey coordinates); rgb (packed U 4) and intensity (F 4) when present.
    binary_compressed is written with LZF literal runs only: valid for every PCD reader, not smaller.
    """
    if data not in ("ascii", "binary", "binary_compressed"):
        raise ValueError(f"data must be ascii, binary or binary_compressed, not {data!r}")
    n = len(cloud)
    world = not np.all(cloud.origin == 0)
    coord = "f8" if world else "f4"
    names, types = ["x", "y", "z"], [coord] * 3
    if cloud.rgb is not None:
        names.append("rgb")
        types.append("u4")
    if cloud.intensity is not None:
        names.append("intensity")
        types.append("f4")
    records = np.empty(n, dtype=[(nm, "<" + t) for nm, t in zip(names, types)])
    for axis, name in enumerate("xyz"):
        records[name] = cloud.xyz[:, axis].astype(np.float64) + cloud.origin[axis]
    if cloud.rgb is not None:
        rgb = cloud.rgb.astype(np.uint32)
        records["rgb"] = (rgb[:, 0] << 16) | (rgb[:, 1] << 8) | rgb[:, 2]
    if cloud.intensity is not None:
        records["intensity"] = cloud.intensity
    header = "\n".join([
        "# .PCD v0.7 - Point Cloud Data file format (cloud2ifc)",
        "VERSION 0.7",
        "FIELDS " + " ".join(names),
        "SIZE " + " ".join(t[1] for t in types),
        "TYPE " + " ".join({"f": "F", "u": "U"}[t[0]] for t in types),
        "COUNT " + " ".join("1" for _ in names),
        f"WIDTH {n}", "HEIGHT 1", "VIEWPOINT 0 0 0 1 0 0 0", f"POINTS {n}", f"DATA {data}", ""])
    with atomic_output(path) as tmp, open(tmp, "wb") as f:
        f.write(header.encode("ascii"))
        if data == "binary":
            f.write(records.tobytes())
        elif data == "binary_compressed":
            raw = b"".join(np.ascontiguousarray(records[name]).tobytes() for name in names)
            block = lzf_compress_literal(raw)
            f.write(struct.pack("<II", len(block), len(raw)))
            f.write(block)
        else:
            fmt = " ".join("%.4f" if t.startswith("f") and nm in "xyz" else "%d" if t.startswith("u") else "%.6g"
                           for nm, t in zip(names, types))
            table = np.column_stack([records[name].astype(np.float64) for name in names])
            np.savetxt(f, table, fmt=fmt)
