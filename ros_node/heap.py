"""The node process's C heap: two glibc ``malloc`` settings that keep a recording node's memory flat.

A recording node allocates on several threads (the pacer's per-tick arrays, the executor's raw
inputs, the writer's chunks and compression buffers, the middleware's own threads) and frees much of
it on another (the writer). glibc gives each thread that contends for the heap an arena of its own
(up to 8 per core) and raises its ``mmap`` threshold each time a large block is freed, so later
blocks of that size stay on the arenas' heaps. Freed space then scatters over several arenas whose
high-water marks only rise: the node's resident memory climbed in steps whenever the writer fell
behind, though its Python objects stayed flat.

:func:`tune_heap` (called by the node's ``main`` before any thread starts) sets

* ``M_ARENA_MAX = 2``: at most two arenas, so freed blocks are found again by the next allocation;
* ``M_MMAP_THRESHOLD = 128 kB``, fixed: blocks of 128 kB and more are mapped and unmapped on their
  own (glibc's default value, without its dynamic raise).

Measured with ``benchmarks/bench_soak.py --minutes 12 --cases record-split`` (400 Hz, 100 Hz
streamed commands, 60 s pieces), two soaks side by side, with and without: +2.78 +- 0.19 MB/h
against +8.68 +- 0.70 MB/h over the second half, and 2.3 MB less resident memory. The user's own
``MALLOC_ARENA_MAX`` / ``MALLOC_MMAP_THRESHOLD_`` environment variables win (the setting is left as
they made it). Other C libraries (musl): nothing is done.
"""
from __future__ import annotations

import ctypes
import ctypes.util
import os

__all__ = ["tune_heap"]

#: ``mallopt`` parameters (glibc ``malloc.h``)
M_MMAP_THRESHOLD = -3
M_ARENA_MAX = -8
#: the settings (module docstring): parameter, value, the environment variable that overrides it
SETTINGS = ((M_ARENA_MAX, 2, "MALLOC_ARENA_MAX"), (M_MMAP_THRESHOLD, 128 * 1024, "MALLOC_MMAP_THRESHOLD_"))


def tune_heap() -> dict:
    """Apply :data:`SETTINGS` through glibc's ``mallopt``; returns ``{environment name: applied}``
    (empty without glibc). Never raises."""
    try:
        libc = ctypes.CDLL(ctypes.util.find_library("c") or "libc.so.6")
        mallopt = libc.mallopt
    except (OSError, AttributeError):
        return {}
    mallopt.argtypes, mallopt.restype = [ctypes.c_int, ctypes.c_int], ctypes.c_int
    done = {}
    for param, value, env in SETTINGS:
        done[env] = False if env in os.environ else bool(mallopt(param, value))
    return done
