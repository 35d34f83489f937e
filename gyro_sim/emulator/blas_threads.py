"""One BLAS thread while the emulator runs: its matrix products are small, threads only wait.

The emulator's products have tens of rows (a period map, a 1024-period batch against a few
hundred stacked coefficients). OpenBLAS splits such products over every core's thread; on a
2-core machine with a simulator on the other core those threads wait on each other, and a batch
ran 4-15x slower than with one thread (measured: 3-axis 400 Hz sine batch 6.3 us/period with
one thread, 94 us/period with the default two, load average 8). So :meth:`GyroEmulator.run`
runs inside :func:`single_blas_thread`, which sets every loaded BLAS library to one thread and
restores the caller's setting on exit: the node, the CLI and a user's own script all get the
fast path without setting ``OPENBLAS_NUM_THREADS``, and the user's other numpy work keeps its
threads.

The libraries are found once with ``threadpoolctl`` (it knows where numpy's and scipy's
OpenBLAS, MKL or BLIS live and what their symbols are called; writing that by hand is the kind
of code a library clearly does better); OpenBLAS's own C setters are then called directly
(~2 us per call for two libraries, against ~6 us through the controller). A library already at
one thread (the node sets ``OPENBLAS_NUM_THREADS=1`` for its process) costs one query per call.
"""
from __future__ import annotations

from contextlib import contextmanager

__all__ = ["single_blas_thread"]

_LIBS = None


def _accessors(lib):
    """``(get, set)`` of one BLAS library: OpenBLAS's own C functions (pthreads pool) found by the
    symbol names threadpoolctl checks, else the controller's methods."""
    if getattr(lib, "internal_api", "") == "openblas" and getattr(lib, "threading_layer", "") != "openmp":
        for name in getattr(lib, "check_symbols", ()):
            get = getattr(lib.dynlib, name, None)
            put = getattr(lib.dynlib, name.replace("get_num_threads", "set_num_threads"), None)
            if get is not None and put is not None:
                return get, put
    return lib.get_num_threads, lib.set_num_threads


def _blas_libs() -> list:
    global _LIBS
    if _LIBS is None:
        try:
            from threadpoolctl import ThreadpoolController

            _LIBS = [_accessors(lib) for lib in ThreadpoolController().lib_controllers if lib.user_api == "blas"]
        except Exception:  # noqa: BLE001 - no threadpoolctl or an unknown BLAS: run as configured
            _LIBS = []
    return _LIBS


@contextmanager
def single_blas_thread():
    """Every loaded BLAS at one thread inside the block; the previous counts restored after."""
    changed = []
    for get, put in _LIBS if _LIBS is not None else _blas_libs():
        n = get()
        if n is not None and n != 1:
            put(1)
            changed.append((put, n))
    try:
        yield
    finally:
        for put, n in changed:
            put(n)
