"""How much memory a single allocation may take: the bound for rasters sized by parameters and for
decompressed data whose size a file states."""
from __future__ import annotations

import os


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
