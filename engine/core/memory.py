"""The run's memory budget: every large allocation is planned against it before it is made.

A raster's size follows the extent it covers and its cell, so a scan that is not what the user
thinks (an airborne tile of a square kilometre, a site with far points) could ask for more memory
than the machine has. A stage asks `fit_cell` for the finest cell (a whole multiple of its own,
up to the coarsest it may use) whose allocation fits in what the budget leaves; it then says in
the run's warnings which cell it used, or `fit_cell` stops the run with one line: what, the
extent, the cell, the memory needed and the budget.
"""
from __future__ import annotations

import os
import sys
from dataclasses import dataclass
from typing import Callable

from cloud2ifc.engine.errors import MemoryBudgetError

#: Share of the machine's RAM a run may use when io.memory_budget_gb is 0 (the GUI, the OS and
#: other programs need the rest).
DEFAULT_RAM_SHARE = 0.5

GB = float(2**30)


def machine_ram_bytes() -> int:
    """Physical memory of the machine (bytes)."""
    if sys.platform == "win32":
        import ctypes

        class Status(ctypes.Structure):
            _fields_ = [("length", ctypes.c_ulong), ("load", ctypes.c_ulong), ("total", ctypes.c_ulonglong),
                        ("available", ctypes.c_ulonglong), ("page_total", ctypes.c_ulonglong),
                        ("page_available", ctypes.c_ulonglong), ("virtual_total", ctypes.c_ulonglong),
                        ("virtual_available", ctypes.c_ulonglong), ("extended", ctypes.c_ulonglong)]
        status = Status()
        status.length = ctypes.sizeof(Status)
        ctypes.windll.kernel32.GlobalMemoryStatusEx(ctypes.byref(status))
        return int(status.total)
    return int(os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES"))


def peak_resident_bytes() -> int | None:
    """The most memory this process has held so far (peak resident set, bytes); None where the
    system does not say (Windows). On Linux from VmHWM, which starts afresh with the program:
    getrusage's ru_maxrss keeps the peak of the parent the process was forked from."""
    try:
        with open("/proc/self/status") as f:
            for line in f:
                if line.startswith("VmHWM:"):
                    return int(line.split()[1]) * 1024
    except OSError:
        pass
    try:
        import resource
    except ImportError:
        return None
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    return int(peak if sys.platform == "darwin" else peak * 1024)


def resident_bytes() -> int:
    """Memory this process holds now (resident set, bytes); its peak so far where the current
    value cannot be read (not Linux), 0 where neither can."""
    try:
        with open("/proc/self/statm") as f:
            return int(f.read().split()[1]) * os.sysconf("SC_PAGE_SIZE")
    except OSError:
        return peak_resident_bytes() or 0


@dataclass(frozen=True)
class MemoryBudget:
    """The most memory (bytes) a run may hold."""

    limit_bytes: int

    @classmethod
    def of(cls, memory_budget_gb: float) -> "MemoryBudget":
        """The budget io.memory_budget_gb sets: that many GB, or with 0 `DEFAULT_RAM_SHARE` of the RAM."""
        if memory_budget_gb > 0:
            return cls(int(memory_budget_gb * GB))
        return cls(int(DEFAULT_RAM_SHARE * machine_ram_bytes()))

    def available(self) -> int:
        """What the budget leaves for a new allocation: the limit less what the process holds now."""
        return self.limit_bytes - resident_bytes()

    def describe(self) -> str:
        return f"{self.limit_bytes / GB:.1f} GB"

    def require(self, what: str, need_bytes: int, source: str = "") -> None:
        """Stop the run (MemoryBudgetError naming `source`: exit 2, one line) when an allocation of
        need_bytes for `what` would not fit in what the budget leaves."""
        available = self.available()
        if need_bytes > available:
            raise MemoryBudgetError(source, f"{what} need {need_bytes / GB:.1f} GB, more than the memory budget "
                                            f"leaves ({available / GB:.1f} GB of {self.describe()}, io.memory_budget_gb)")


def fit_cell(budget: MemoryBudget, what: str, need_bytes: Callable[[float], int], cell_m: float,
             max_cell_m: float, extent_m: tuple[float, float], source: str = "",
             allowed: str = "") -> tuple[float, str | None]:
    """(the finest cell, among whole multiples of `cell_m` up to `max_cell_m`, whose allocation
    `need_bytes(cell)` fits in what `budget` leaves; a warning when that is not `cell_m` itself).

    what: the allocation, for the messages ("plan rasters"); extent_m: the (width, height) in metres
    it covers; allowed: the parameter that bounds the cell (named in the messages). Raises
    MemoryBudgetError (an InputError: exit 2, one line) when even the coarsest cell does not fit.
    """
    available = budget.available()
    factors = range(1, max(1, int(max_cell_m / cell_m + 1e-9)) + 1)
    for factor in factors:
        cell = cell_m * factor
        if need_bytes(cell) <= available:
            if factor == 1:
                return cell, None
            return cell, (f"{what}: {_extent(extent_m)} at {100 * cell_m:g} cm cells would need "
                          f"{need_bytes(cell_m) / GB:.1f} GB, more than the memory budget leaves "
                          f"({available / GB:.1f} GB of {budget.describe()}): cell raised to {100 * cell:g} cm")
    coarsest = cell_m * factors[-1]
    raise MemoryBudgetError(source, f"{what}: {_extent(extent_m)} at {100 * coarsest:g} cm cells"
                                    f"{f' (the coarsest {allowed} allows)' if allowed else ''} need "
                                    f"{need_bytes(coarsest) / GB:.1f} GB, more than the memory budget leaves "
                                    f"({available / GB:.1f} GB of {budget.describe()}, io.memory_budget_gb)")


#: Memory a point takes while a chunk of a large file is decoded and thinned (bytes, an upper
#: estimate): the file's record (up to 67 bytes), x, y, z in float64 and float32, its voxel key and
#: the keys' sort order.
DECODE_BYTES_PER_POINT = 160
#: Share of what the budget leaves that the chunks being decoded may take (the stages keep the rest).
CHUNK_SHARE = 0.25


def fit_chunk_points(budget: MemoryBudget, chunk_points: int, in_flight: int, source: str = "",
                     bytes_per_point: int = DECODE_BYTES_PER_POINT, share: float = CHUNK_SHARE,
                     min_points: int = 65_536) -> tuple[int, str | None]:
    """(points per chunk, a warning when fewer than chunk_points) for reading a file chunk by chunk
    with `in_flight` chunks decoded at once (one per worker process and the merging one): as many
    as fit in `share` of what `budget` leaves, at most chunk_points. Results do not depend on the
    chunk size, only time and memory do. MemoryBudgetError when not even min_points fit."""
    fits = int(share * budget.available() / (in_flight * bytes_per_point))
    if fits >= chunk_points:
        return chunk_points, None
    if fits < min_points:
        budget.require(f"reading {source or 'the scan'} in {in_flight} chunks of {min_points:,} points",
                       in_flight * min_points * bytes_per_point, source)
        fits = min_points   # beyond the chunks' share, yet within the budget: the smallest chunk
    return fits, (f"{in_flight} chunks of {chunk_points:,} points (io.chunk_points) would take "
                  f"{in_flight * chunk_points * bytes_per_point / GB:.1f} GB while read: chunks of {fits:,} points "
                  f"fit in the memory budget ({budget.describe()})")


def _extent(extent_m: tuple[float, float]) -> str:
    return f"{extent_m[0]:.0f} x {extent_m[1]:.0f} m"


def available_memory_bytes() -> int:
    """Memory the system can give this process now (Linux MemAvailable; elsewhere the free physical
    pages, or the physical memory when neither is known)."""
    try:
        with open("/proc/meminfo", encoding="ascii") as f:
            for line in f:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024
    except (OSError, ValueError, IndexError):
        pass
    for name in ("SC_AVPHYS_PAGES", "SC_PHYS_PAGES"):
        try:
            return os.sysconf(name) * os.sysconf("SC_PAGE_SIZE")
        except (ValueError, OSError, AttributeError):
            continue
    return 2**34   # unknown: 16 GB, a usual workstation
