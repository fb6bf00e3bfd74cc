"""PLY (Stanford polygon format), ascii and binary little/big endian: the vertex element only.

Vertex properties x y z (any numeric type) are required; red/green/blue (or r/g/b, diffuse_red...;
uchar, ushort or float 0-1) and intensity (intensity, scalar_intensity, reflectance) are read when
present; other properties and other elements (faces) are ignored. Binary vertices are read through
np.memmap. A binary file whose vertex element comes after an element with list properties (faces
first) is refused, since finding the vertices would mean parsing every face.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Iterator

import numpy as np

from cloud2ifc.engine.errors import InputError
from cloud2ifc.engine.io._write import atomic_output
from cloud2ifc.engine.io._common import RawChunk, colour_full_scale, colours_to_uint8, file_size
from cloud2ifc.engine.io.text import parse_numeric_lines

_MAX_HEADER_BYTES = 65536
_TYPES = {"char": "i1", "int8": "i1", "uchar": "u1", "uint8": "u1", "short": "i2", "int16": "i2",
          "ushort": "u2", "uint16": "u2", "int": "i4", "int32": "i4", "uint": "u4", "uint32": "u4",
          "float": "f4", "float32": "f4", "double": "f8", "float64": "f8"}
_COLOUR_NAMES = (("red", "green", "blue"), ("r", "g", "b"), ("diffuse_red", "diffuse_green", "diffuse_blue"))
_INTENSITY_NAMES = ("intensity", "scalar_intensity", "reflectance", "scalar_reflectance")


@dataclass
class PlyElement:
    name: str
    count: int
    properties: list[tuple[str, str]] = field(default_factory=list)  # (name, numpy type) ; list -> "list"


@dataclass
class PlyHeader:
    format: str  # ascii, binary_little_endian, binary_big_endian
    elements: list[PlyElement]
    data_offset: int
    header_lines: int


def looks_like_ply(head: bytes) -> bool:
    return head.startswith((b"ply\n", b"ply\r\n"))


def read_header(path) -> PlyHeader:
    """Parse a PLY header -> PlyHeader; InputError when it is malformed or has no vertex element."""
    file_size(path)
    with open(path, "rb") as f:
        head = f.read(_MAX_HEADER_BYTES)
    end = head.find(b"end_header")
    if not looks_like_ply(head) or end < 0:
        raise InputError(path, "not a PLY file (no 'ply' signature or no end_header in the first 64 KiB)")
    line_end = head.find(b"\n", end)
    if line_end < 0:
        raise InputError(path, "truncated: PLY header ends without a newline")
    text = head[:line_end].decode("ascii", errors="replace").replace("\r", "")
    fmt, elements = None, []
    lines = text.split("\n")
    for number, line in enumerate(lines[1:], start=2):
        words = line.split()
        if not words or words[0] in ("comment", "obj_info", "end_header"):
            continue
        try:
            if words[0] == "format":
                fmt = words[1]
            elif words[0] == "element":
                elements.append(PlyElement(words[1], int(words[2])))
            elif words[0] == "property" and words[1] == "list":
                elements[-1].properties.append((words[4], "list"))
            elif words[0] == "property":
                elements[-1].properties.append((words[2], _TYPES[words[1]]))
            else:
                raise ValueError
        except (IndexError, ValueError, KeyError):
            raise InputError(path, f"PLY header line {number}: cannot read {line.strip()!r}") from None
    if fmt not in ("ascii", "binary_little_endian", "binary_big_endian"):
        raise InputError(path, f"PLY format {fmt!r} is not ascii, binary_little_endian or binary_big_endian")
    vertex = next((e for e in elements if e.name == "vertex"), None)
    if vertex is None:
        raise InputError(path, "PLY file has no vertex element")
    names = [p[0] for p in vertex.properties]
    repeated = sorted({n for n in names if names.count(n) > 1})
    if repeated:
        raise InputError(path, f"PLY vertex property {', '.join(repeated)} is declared twice: "
                               "which one holds the values is unknown")
    if not all(c in names for c in "xyz"):
        raise InputError(path, f"PLY vertex properties {names} lack x, y or z")
    if vertex.count < 0 or any(e.count < 0 for e in elements):
        raise InputError(path, "PLY element with a negative count")
    return PlyHeader(fmt, elements, line_end + 1, len(lines))


def count_ply(path) -> int:
    return next(e for e in read_header(path).elements if e.name == "vertex").count


def _columns(vertex: PlyElement, with_colour: bool):
    names = [p[0] for p in vertex.properties]
    colour = None
    if with_colour:
        colour = next((c for c in _COLOUR_NAMES if all(n in names for n in c)), None)
    lowered = {n.lower(): n for n in names}
    intensity = next((lowered[n] for n in _INTENSITY_NAMES if n in lowered), None)
    return colour, intensity


def _chunk(columns, colour, intensity, colour_scale, warnings) -> RawChunk:
    xyz = np.stack([np.asarray(columns[c], dtype=np.float64) for c in "xyz"], axis=1)
    rgb = None
    if colour is not None and colour_scale:
        rgb = colours_to_uint8(np.stack([np.asarray(columns[c]) for c in colour], axis=1), colour_scale)
    inten = None if intensity is None else np.asarray(columns[intensity], dtype=np.float32)
    return RawChunk(xyz, rgb, inten, 0, warnings)


def _colour_scale(dtype_char: str | None, sample: np.ndarray, warnings: list[str]) -> float:
    if dtype_char == "u1":
        return 255.0
    if dtype_char == "u2":
        return 65535.0
    scale = colour_full_scale(sample)
    if scale == 0:
        warnings.append("PLY colour properties are not colours (values outside 0-255/0-65535/0-1): ignored")
    return scale


def iter_ply(path, chunk_points: int, with_colour: bool) -> Iterator[RawChunk]:
    """Stream a PLY file's vertices in chunks of `chunk_points`."""
    header = read_header(path)
    size = file_size(path)
    vertex = next(e for e in header.elements if e.name == "vertex")
    if any(t == "list" for _, t in vertex.properties):
        raise InputError(path, "PLY vertex element with list properties is not supported")
    colour, intensity = _columns(vertex, with_colour)
    colour_type = dict(vertex.properties)[colour[0]] if colour else None
    warnings: list[str] = []
    if header.format == "ascii":
        yield from _iter_ascii(path, header, vertex, chunk_points, colour, intensity, colour_type)
        return
    order = "<" if header.format == "binary_little_endian" else ">"
    offset = header.data_offset
    for element in header.elements:
        if element is vertex:
            break
        if any(t == "list" for _, t in element.properties):
            raise InputError(path, f"binary PLY with element {element.name!r} (list properties) before the "
                                   "vertices is not supported")
        offset += element.count * sum(np.dtype(t).itemsize for _, t in element.properties)
    names = [n if n not in [m for m, _ in vertex.properties[:i]] else f"{n}_{i}"
             for i, (n, _) in enumerate(vertex.properties)]
    dtype = np.dtype([(n, order + t) for n, (_, t) in zip(names, vertex.properties)])
    needed = offset + vertex.count * dtype.itemsize
    if size < needed:
        raise InputError(path, f"truncated: header says {vertex.count} vertices ({needed} bytes), "
                               f"file has {size} bytes")
    if vertex.count == 0:
        return
    records = np.memmap(path, dtype=dtype, mode="r", offset=offset, shape=(vertex.count,))
    wanted = list("xyz") + list(colour or ()) + ([intensity] if intensity else [])
    colour_scale = None
    for start in range(0, vertex.count, chunk_points):
        part = records[start:start + chunk_points]
        columns = {name: part[name] for name in wanted}
        if colour and colour_scale is None:
            colour_scale = _colour_scale(colour_type, np.stack([columns[c] for c in colour], 1), warnings)
        yield _chunk(columns, colour, intensity, colour_scale, warnings)
        warnings = []


def _iter_ascii(path, header, vertex, chunk_points, colour, intensity, colour_type) -> Iterator[RawChunk]:
    names = [p[0] for p in vertex.properties]
    index = {n: names.index(n) for n in list("xyz") + list(colour or ()) + ([intensity] if intensity else [])}
    warnings: list[str] = []
    with open(path, "r", encoding="ascii", errors="replace", newline=None) as f:
        for _ in range(header.header_lines):
            f.readline()
        line_number = header.header_lines + 1
        for element in header.elements:
            if element is vertex:
                break
            for _ in range(element.count):  # elements before the vertices: one line each, skipped
                if f.readline() == "":
                    raise InputError(path, f"truncated: file ends inside element {element.name!r}")
            line_number += element.count
        done = 0
        colour_scale = None
        while done < vertex.count:
            lines = [f.readline() for _ in range(min(chunk_points, vertex.count - done))]
            lines = [ln for ln in lines if ln.strip()]
            if not lines:
                break
            values = parse_numeric_lines(lines, len(names), path, line_number)
            line_number += len(lines)
            done += len(values)
            columns = {n: values[:, i] for n, i in index.items()}
            if colour and colour_scale is None:
                colour_scale = _colour_scale(colour_type, np.stack([columns[c] for c in colour], 1), warnings)
            yield _chunk(columns, colour, intensity, colour_scale, warnings)
            warnings = []
    if done < vertex.count:
        raise InputError(path, f"truncated: header says {vertex.count} vertices, file has {done}")


def write_ply(path, cloud, binary: bool = True) -> None:
    """Write `cloud` as PLY (binary little endian or ascii) with one vertex element.

    x y z are float when the cloud's origin is zero, else double world coordinates (float would lose
    millimetres at survey coordinates); red green blue (uchar) and intensity (float) when present.
    """
    n = len(cloud)
    coord = "f8" if not np.all(cloud.origin == 0) else "f4"
    props = [("x", coord), ("y", coord), ("z", coord)]
    if cloud.rgb is not None:
        props += [("red", "u1"), ("green", "u1"), ("blue", "u1")]
    if cloud.intensity is not None:
        props.append(("intensity", "f4"))
    ply_type = {"f4": "float", "f8": "double", "u1": "uchar"}
    header = ["ply", f"format {'binary_little_endian' if binary else 'ascii'} 1.0", "comment written by cloud2ifc",
              f"element vertex {n}"] + [f"property {ply_type[t]} {name}" for name, t in props] + ["end_header", ""]
    with atomic_output(path) as tmp, open(tmp, "wb") as f:
        f.write("\n".join(header).encode("ascii"))
        step = 2_000_000
        for start in range(0, n, step):
            stop = min(start + step, n)
            records = np.empty(stop - start, dtype=[(name, "<" + t) for name, t in props])
            for axis, name in enumerate("xyz"):
                records[name] = cloud.xyz[start:stop, axis].astype(np.float64) + cloud.origin[axis]
            if cloud.rgb is not None:
                for k, name in enumerate(("red", "green", "blue")):
                    records[name] = cloud.rgb[start:stop, k]
            if cloud.intensity is not None:
                records["intensity"] = cloud.intensity[start:stop]
            if binary:
                f.write(records.tobytes())
            else:
                fmt = " ".join("%.4f" if name in "xyz" else "%d" if t == "u1" else "%.6g" for name, t in props)
                np.savetxt(f, np.column_stack([records[name].astype(np.float64) for name, _ in props]), fmt=fmt)
