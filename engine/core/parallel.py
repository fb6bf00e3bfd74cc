"""Parallel helpers shared by the stages: threads in order, the number of jobs, small pages.

Results never depend on the number of threads: `in_order` yields in the order of its items, and the
work done on threads returns integer counts that are added in that order.
"""
from __future__ import annotations

import contextlib
import os
from typing import Callable, Iterable, Iterator

import numpy as np


def hugepage_faults_stall(sysfs: str = "/sys/kernel/mm/transparent_hugepage") -> bool:
    """True when the kernel serves transparent huge pages to memory marked MADV_HUGEPAGE (THP
    `enabled` is always or madvise) and compacts memory synchronously to do so (`defrag` is
    always, madvise or defer+madvise). numpy marks every large array so; on such a kernel the
    first touch of fresh memory then costs several ms per MB (4.8 ms/MB measured on a 2-core VM,
    0.3 ms/MB with small pages). False when the settings cannot be read (not Linux)."""
    try:
        with open(os.path.join(sysfs, "enabled")) as f:
            enabled = f.read()
        with open(os.path.join(sysfs, "defrag")) as f:
            defrag = f.read()
    except OSError:
        return False
    chosen = lambda text: text[text.index("[") + 1:text.index("]")] if "[" in text else ""   # noqa: E731
    return chosen(enabled) in ("always", "madvise") and chosen(defrag) in ("always", "madvise", "defer+madvise")


@contextlib.contextmanager
def small_pages() -> Iterator[None]:
    """Within the block, numpy's large arrays use ordinary pages when huge pages would stall each
    first touch (`hugepage_faults_stall`): a run allocates gigabytes of short-lived arrays, and
    their page faults then cost a fraction. The previous setting is restored after the block."""
    setter = getattr(getattr(getattr(np, "_core", None), "multiarray", None), "_set_madvise_hugepage", None)
    if setter is None or not hugepage_faults_stall():
        yield
        return
    previous = setter(False)
    try:
        yield
    finally:
        setter(previous)


def in_order(fn: Callable, items: Iterable, threads: int):
    """(item, fn(item)) for each item in order, fn running on `threads` threads with at most
    `threads` + 1 items in flight (numpy releases the GIL in most of the work)."""
    if threads <= 1:
        yield from ((item, fn(item)) for item in items)
        return
    from collections import deque
    from concurrent.futures import ThreadPoolExecutor
    with ThreadPoolExecutor(threads) as pool:
        pending: deque = deque()
        try:
            for item in items:
                pending.append((item, pool.submit(fn, item)))
                if len(pending) > threads:
                    item, future = pending.popleft()
                    yield item, future.result()
            while pending:
                item, future = pending.popleft()
                yield item, future.result()
        finally:   # stopped early (a cancel): drop what has not started
            for _, future in pending:
                future.cancel()


def default_jobs(max_jobs: int = 4) -> int:
    """One process per CPU core this process may use, at most `max_jobs` (LAZ decoding already
    keeps about 1.2 cores busy per process; more processes mostly cost memory)."""
    try:
        cores = len(os.sched_getaffinity(0))
    except AttributeError:  # not on Linux
        cores = os.cpu_count() or 1
    return max(1, min(max_jobs, cores))
