"""Shared pieces of the readers: the raw chunk every format yields, colour scaling, safe file access."""
from __future__ import annotations

import os
import stat
from dataclasses import dataclass, field

import numpy as np

from cloud2ifc.engine.errors import InputError


@dataclass
class RawChunk:
    """What a format reader yields before the origin is subtracted.

    xyz: (N, 3) float64 world coordinates in the file's unit; rgb: (N, 3) uint8 or None;
    intensity: (N,) float32 or None; scan: scan number inside the file (E57 station) for every
    point of the chunk; warnings: notes about this chunk (skipped invalid points, ignored columns);
    station: (3,) float64 world position (file unit) of the scanner that recorded the scan, when the
    file gives it (an E57 scan pose's translation, a PCD VIEWPOINT), else None.
    """

    xyz: np.ndarray
    rgb: np.ndarray | None = None
    intensity: np.ndarray | None = None
    scan: int = 0
    warnings: list[str] = field(default_factory=list)
    station: np.ndarray | None = None


def file_size(path) -> int:
    """Size in bytes of an existing, readable, non-empty regular file, else InputError."""
    try:
        st = os.stat(path)
    except FileNotFoundError:
        raise InputError(path, "file not found") from None
    except OSError as err:
        raise InputError(path, f"cannot read: {err.strerror or err}") from None
    if stat.S_ISDIR(st.st_mode):
        raise InputError(path, "is a folder, not a point cloud file")
    if not stat.S_ISREG(st.st_mode):
        raise InputError(path, "is not a regular file (a FIFO, device or socket): give a point cloud file")
    size = st.st_size
    if size == 0:
        raise InputError(path, "file is empty (0 bytes)")
    return size


def colours_to_uint8(channels: np.ndarray, full_scale: float) -> np.ndarray:
    """(N, 3) colour values with `full_scale` as the brightest value -> (N, 3) uint8 (0-255)."""
    if np.issubdtype(channels.dtype, np.unsignedinteger):  # fast integer paths (LAS, PLY uchar/ushort)
        if channels.dtype == np.uint8 and full_scale == 255:
            return channels
        if channels.dtype == np.uint16 and full_scale == 65535:
            return (channels >> 8).astype(np.uint8)  # exact inverse of the usual v * 257
        if full_scale == 255:
            return np.minimum(channels, 255).astype(np.uint8)
    if full_scale == 255:
        return np.clip(channels, 0, 255).astype(np.uint8)
    scaled = np.asarray(channels, dtype=np.float64) * (255.0 / full_scale)
    return np.clip(np.rint(scaled), 0, 255).astype(np.uint8)


def colour_full_scale(sample: np.ndarray) -> float:
    """Brightest possible value of a colour sample: 1 (floats 0-1), 255 (8 bit) or 65535 (16 bit).

    Integral values up to 255 are taken as 8 bit; integral values above 255 as 16 bit; values
    within [0, 1] that are not all 0/1 as normalised floats. Returns 0 when the sample cannot be
    a colour (negative, above 65535 or fractional above 1).
    """
    if sample.size == 0:
        return 255.0
    lo, hi = float(np.min(sample)), float(np.max(sample))
    if lo < 0 or hi > 65535:
        return 0.0
    integral = bool(np.all(np.mod(sample, 1) == 0))
    if integral:
        return 255.0 if hi <= 255 else 65535.0
    return 1.0 if hi <= 1.0 else 0.0


def one_line(err: BaseException) -> str:
    """A library exception as one line: its type and the first line of its message (libe57 appends
    multi-line debug dumps)."""
    text = str(err).strip().splitlines()
    return f"{type(err).__name__}: {text[0] if text else ''}".rstrip(": ")


def check_fits_in_memory(path, n_bytes: int, what: str, share: float = 0.5,
                         memory_bytes: int | None = None) -> None:
    """InputError when `n_bytes` (what a header says `what` expands to) exceed `share` of the memory
    available (`memory_bytes`, default: what the system has now): a decompression bomb, or a file
    too large to decode whole, is refused before any memory is taken."""
    from cloud2ifc.engine.core.memory import available_memory_bytes
    memory = available_memory_bytes() if memory_bytes is None else memory_bytes
    if n_bytes > share * memory:
        raise InputError(path, f"{what} would take {n_bytes / 1e9:.3g} GB once decompressed, more than "
                               f"{share:.0%} of the {memory / 1e9:.3g} GB of memory available")
