"""Text point clouds: .xyz, .pts, .txt, .csv, .asc.

Layout rules (decided once, on the first data line and the first chunk):
- separator: ';' if the first data line has one (then ',' inside numbers is a decimal comma), else
  a tab if there is one (again with decimal commas), else ',' if there is one, else whitespace;
- leading lines that are not all numbers, or hold a single number (the .pts point count), are a
  header and skipped; after the first data line every line must be data (a stray header line in the
  middle raises InputError with its line number);
- columns: 3 = x y z; 4 = x y z intensity; 5 = x y z intensity + 1 ignored; 6 = x y z r g b;
  7 = x y z intensity r g b; 8 or more = x y z, the rest ignored. Colour columns must look like
  colours (integers 0-255 or 0-65535, or floats 0-1); otherwise (normals, say) they are ignored.
  Every ignored column is named in the cloud's warnings.
"""
from __future__ import annotations

import os
from typing import Iterator

import numpy as np

from cloud2ifc.engine.errors import InputError
from cloud2ifc.engine.io._write import atomic_output
from cloud2ifc.engine.io._common import RawChunk, colour_full_scale, colours_to_uint8, file_size

TEXT_EXTENSIONS = (".xyz", ".pts", ".txt", ".csv", ".asc")
_MAX_HEADER_LINES = 100
_SNIFF_BYTES = 65536


def looks_like_text(head: bytes) -> bool:
    """True when the first bytes of a file can be text: no NUL byte and valid UTF-8 (bar a cut-off tail)."""
    if b"\x00" in head:
        return False
    try:
        head.decode("utf-8")
    except UnicodeDecodeError as err:
        return err.start >= len(head) - 4  # a multi-byte character cut by the sniff window
    return True


def _split_rule(line: str) -> tuple[str | None, bool]:
    """(delimiter for np.loadtxt or None for whitespace, decimal_comma) for a data line."""
    if ";" in line:
        return ";", "," in line
    if "\t" in line:
        return "\t", "," in line
    if "," in line:
        return ",", False
    return None, False


def _numbers(line: str, delimiter: str | None, decimal_comma: bool) -> list[float] | None:
    """The line's values, or None when it is not all numbers."""
    if decimal_comma:
        line = line.replace(",", ".")
    tokens = line.split(delimiter) if delimiter else line.split()
    try:
        return [float(t) for t in tokens if t.strip() != ""]
    except ValueError:
        return None


def parse_numeric_lines(lines: list[str], n_columns: int, path, first_line_number: int,
                        delimiter: str | None = None, decimal_comma: bool = False) -> np.ndarray:
    """Parse text lines of `n_columns` numbers each -> (len(lines), n_columns) float64.

    Blank lines are skipped. A line with another count of values or a non-number raises InputError
    naming `path` and the line number (`first_line_number` is the number of lines[0], 1-based).
    """
    if decimal_comma:
        lines = [ln.replace(",", ".") for ln in lines]
    try:
        values = np.loadtxt(lines, dtype=np.float64, delimiter=delimiter, comments=None, ndmin=2)
    except ValueError:
        values = None
    if values is not None and values.shape[1] == n_columns:
        return values
    if values is not None and values.size == 0:
        return np.empty((0, n_columns))
    # Slow path, only to name the offending line.
    for k, line in enumerate(lines):
        if not line.strip():
            continue
        nums = _numbers(line, delimiter, False)
        if nums is None:
            raise InputError(path, f"line {first_line_number + k}: not a row of numbers: {line.strip()[:60]!r}")
        if len(nums) != n_columns:
            raise InputError(path, f"line {first_line_number + k}: {len(nums)} values, expected {n_columns}: "
                                   f"{line.strip()[:60]!r}")
    raise InputError(path, f"lines {first_line_number}-{first_line_number + len(lines) - 1}: cannot parse numbers")


def _open_text(path):
    file_size(path)
    with open(path, "rb") as f:
        head = f.read(_SNIFF_BYTES)
    if not looks_like_text(head):
        raise InputError(path, "binary content, not a text point cloud (x y z per line)")
    return open(path, "r", encoding="utf-8-sig", errors="strict", newline=None)   # -sig: drops a BOM


def _header(f, path) -> tuple[int, str, str | None, bool, int]:
    """Skip header lines -> (lines skipped, first data line, delimiter, decimal_comma, n_columns)."""
    for number in range(1, _MAX_HEADER_LINES + 1):
        line = f.readline()
        if line == "":
            raise InputError(path, "contains no points (no line of 3 or more numbers)")
        if not line.strip():
            continue
        delimiter, decimal_comma = _split_rule(line)
        nums = _numbers(line, delimiter, decimal_comma)
        if nums is not None and len(nums) >= 3:
            return number - 1, line, delimiter, decimal_comma, len(nums)
    raise InputError(path, f"no line of 3 or more numbers in the first {_MAX_HEADER_LINES} lines: "
                           "not a text point cloud")


def _layout(values: np.ndarray, n_columns: int, with_colour: bool):
    """(intensity column or None, colour columns or None, colour full scale, warnings) per the module rule."""
    warnings: list[str] = []
    intensity_col = 3 if n_columns in (4, 5, 7) else None
    colour_cols = {6: (3, 4, 5), 7: (4, 5, 6)}.get(n_columns)
    full_scale = 255.0
    if n_columns == 5:
        warnings.append("column 5 of 5 ignored (layout x y z intensity ?)")
    if n_columns >= 8:
        warnings.append(f"columns 4-{n_columns} of {n_columns} ignored (only x y z read)")
    if colour_cols is not None:
        full_scale = colour_full_scale(values[:, list(colour_cols)])
        if full_scale == 0:
            first = colour_cols[0] + 1
            warnings.append(f"columns {first}-{first + 2} are not colours (values outside 0-255/0-65535/0-1): ignored")
            colour_cols = None
    if not with_colour:
        colour_cols = None
    return intensity_col, colour_cols, full_scale, warnings


def iter_text(path, chunk_points: int, with_colour: bool) -> Iterator[RawChunk]:
    """Stream a text cloud in chunks of about `chunk_points` lines."""
    with _open_text(path) as f:
        try:
            skipped, first_line, delimiter, decimal_comma, n_columns = _header(f, path)
        except UnicodeDecodeError:
            raise InputError(path, "binary content, not a text point cloud (x y z per line)") from None
        line_number = skipped + 1
        pending = [first_line]
        block_bytes = max(chunk_points * len(first_line), 1)
        layout = None
        while True:
            block, pending = pending, []
            try:
                while len(block) < chunk_points:
                    more = f.readlines(block_bytes)
                    if not more:
                        break
                    block += more
            except UnicodeDecodeError as err:
                raise InputError(path, f"after line {line_number + len(block)}: binary content in a text file "
                                       f"({err.reason})") from None
            if not block:
                return
            block, pending = block[:chunk_points], block[chunk_points:]
            values = parse_numeric_lines(block, n_columns, path, line_number, delimiter, decimal_comma)
            line_number += len(block)
            if layout is None:
                layout = _layout(values, n_columns, with_colour)
                chunk_warnings = list(layout[3])
            else:
                chunk_warnings = []
            intensity_col, colour_cols, full_scale, _ = layout
            rgb = None
            if colour_cols is not None:
                channels = values[:, list(colour_cols)]
                out_of_range = int(np.count_nonzero((channels < 0) | (channels > full_scale)))
                if out_of_range:
                    chunk_warnings.append(f"{out_of_range} colour values outside 0-{full_scale:g} clipped")
                rgb = colours_to_uint8(channels, full_scale)
            intensity = None if intensity_col is None else values[:, intensity_col].astype(np.float32)
            yield RawChunk(np.ascontiguousarray(values[:, :3]), rgb, intensity, 0, chunk_warnings)


def write_xyz(path, cloud, sep: str = " ") -> None:
    """Write `cloud` as text: one line per point, x y z [intensity] [r g b] in world metres, 0.1 mm
    resolution, `sep` between values. Written through a temporary file so a failure leaves nothing."""
    n = len(cloud)
    columns = ["%.4f", "%.4f", "%.4f"]
    if cloud.intensity is not None:
        columns.append("%.6g")
    if cloud.rgb is not None:
        columns += ["%d", "%d", "%d"]
    fmt = sep.join(columns)
    with atomic_output(path) as tmp, open(tmp, "w", encoding="ascii", newline="\n") as f:
        step = 1_000_000
        for start in range(0, n, step):
            stop = min(start + step, n)
            parts = [cloud.xyz[start:stop].astype(np.float64) + cloud.origin]
            if cloud.intensity is not None:
                parts.append(cloud.intensity[start:stop, None].astype(np.float64))
            if cloud.rgb is not None:
                parts.append(cloud.rgb[start:stop].astype(np.float64))
            np.savetxt(f, np.hstack(parts), fmt=fmt)


def is_text_extension(path) -> bool:
    return os.path.splitext(str(path))[1].lower() in TEXT_EXTENSIONS
