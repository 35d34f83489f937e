"""Validation for the whole core: its exceptions, the field checks, and the resource limits.

Field checks
------------
:func:`real`, :func:`positive`, :func:`nonnegative`, :func:`integer` and
:func:`choice` return the value in its plain Python type or raise
:class:`ParameterError`, whose message names the field and the value
(``"q_factor=-1.0: must be > 0"``), the style of python-control's
``statesp.py``. Every module validates through them; a CLI layer turns the
same exceptions into one line and exit status 2.

Limits
------
Arrays that a command holds in memory as a whole (not streamed: an input
table or recording, a sensitivity map, an analysed run) may take at most
:data:`MEMORY_FRACTION` of the memory available when the command starts
(``MemAvailable`` of ``/proc/meminfo``); the estimate is checked *before*
anything is allocated (:func:`check_memory`). Streamed runs (``gyro-sim
simulate``) are bounded by :data:`gyro_sim.runs.simulate.MAX_OUTPUT_SAMPLES` and
by the free disk space instead.
"""
from __future__ import annotations

import errno
import math
import os
from contextlib import contextmanager
from numbers import Integral, Real

__all__ = ["ParameterError", "PullInError", "UserError", "InputFileError", "ResourceLimitError",
           "MEMORY_FRACTION", "available_memory_bytes", "check_memory", "format_bytes", "one_line",
           "os_error_text", "os_error_message", "os_error_hint", "DISK_FULL_ERRNOS", "STDOUT_NAME", "naming_path",
           "real", "positive", "nonnegative", "integer", "choice"]

#: fraction of the available memory that one command's non-streamed arrays may take
MEMORY_FRACTION = 0.5


class ParameterError(ValueError):
    """A parameter is out of its valid range; the message names field and value."""

    def __init__(self, field: str, value, reason: str):
        self.field = field
        self.value = value
        self.reason = reason
        super().__init__(f"{field}={value!r}: {reason}")


def _bounds(field: str, value, v, lo, hi):
    if lo is not None and v < lo:
        raise ParameterError(field, value, f"must be >= {lo}")
    if hi is not None and v > hi:
        raise ParameterError(field, value, f"must be <= {hi}")


def real(field: str, value, *, lo: float | None = None, hi: float | None = None, finite: bool = True) -> float:
    """``value`` as a float, within ``[lo, hi]`` when given; a bool, a non-number or (with
    ``finite``) NaN/inf is refused."""
    if isinstance(value, bool) or not isinstance(value, Real):
        raise ParameterError(field, value, "must be a real number")
    v = float(value)
    if finite and not math.isfinite(v):
        raise ParameterError(field, value, "must be finite")
    _bounds(field, value, v, lo, hi)
    return v


def positive(field: str, value, *, hi: float | None = None) -> float:
    """A finite real ``> 0`` (and ``<= hi`` when given)."""
    v = real(field, value, hi=hi)
    if not v > 0:
        raise ParameterError(field, value, "must be > 0")
    return v


def nonnegative(field: str, value, *, hi: float | None = None) -> float:
    """A finite real ``>= 0`` (and ``<= hi`` when given)."""
    return real(field, value, lo=0, hi=hi)


def integer(field: str, value, minimum: int | None = None, maximum: int | None = None) -> int:
    """A whole number (an int, or a float with an integer value; not a bool) in ``[minimum, maximum]``."""
    if isinstance(value, bool) or not isinstance(value, Real) or \
            not (isinstance(value, Integral) or (math.isfinite(value) and float(value).is_integer())):
        raise ParameterError(field, value, "must be an integer")
    _bounds(field, value, value, minimum, maximum)
    return int(value)


def choice(field: str, value, choices) -> str:
    """One of ``choices``."""
    if value not in tuple(choices):
        raise ParameterError(field, value, "must be one of " + ", ".join(repr(c) for c in choices))
    return value


class PullInError(ParameterError):
    """The requested bias voltage is at or beyond pull-in: no stable equilibrium."""


class UserError(Exception):
    """An error meant to be shown to a CLI user as one line."""


class InputFileError(UserError, ValueError):
    """A file given by the user is missing, unreadable or malformed.

    The message names the file and, for a syntax error, its line and column.
    """


class ResourceLimitError(UserError):
    """A request would need more memory, disk or time than the documented limits allow."""


def available_memory_bytes() -> int | None:
    """Memory available to a new allocation without swapping (bytes), or None if unknown."""
    try:
        with open("/proc/meminfo") as fh:
            for line in fh:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024
    except (OSError, ValueError, IndexError):
        pass
    try:
        return int(os.sysconf("SC_AVPHYS_PAGES")) * int(os.sysconf("SC_PAGE_SIZE"))
    except (AttributeError, OSError, ValueError):
        return None


def format_bytes(n_bytes: float) -> str:
    """``1.5e9`` -> ``'1.4 GiB'``."""
    n = float(n_bytes)
    for unit in ("B", "KiB", "MiB", "GiB", "TiB", "PiB"):
        if abs(n) < 1024 or unit == "PiB":
            return f"{n:.3g} {unit}" if unit != "B" else f"{n:.0f} B"
        n /= 1024
    return f"{n:.3g} EiB"  # pragma: no cover


def check_memory(n_bytes: float, what: str, hint: str) -> None:
    """Refuse (:class:`ResourceLimitError`) an allocation of about ``n_bytes`` for ``what``.

    The limit is :data:`MEMORY_FRACTION` of :func:`available_memory_bytes`
    (no check when that is unknown). ``what`` names the request with its
    values (e.g. ``"--n-rate 100000 x --n-freq 100000 map"``), ``hint`` what
    to do instead.
    """
    avail = available_memory_bytes()
    if avail is None:
        return
    limit = MEMORY_FRACTION * avail
    if n_bytes > limit:
        raise ResourceLimitError(f"{what} needs about {format_bytes(n_bytes)} of memory, more than "
                                 f"{MEMORY_FRACTION:.0%} of the {format_bytes(avail)} available; {hint}")


def one_line(text: str) -> str:
    """The message on one line: line breaks become ``' | '``, runs of blank lines vanish."""
    parts = [p.strip() for p in str(text).splitlines() if p.strip()]
    return " | ".join(parts)


def os_error_text(exc: OSError) -> str:
    """``'<path>: <strerror>'`` (both paths for a rename), else the plain message."""
    what = exc.strerror or str(exc) or type(exc).__name__
    if exc.filename is not None and exc.filename2 is not None:
        return f"{exc.filename} -> {exc.filename2}: {what}"
    if exc.filename is not None:
        return f"{exc.filename}: {what}"
    return what


#: the errnos of a disk (or quota) that has no room left
DISK_FULL_ERRNOS = frozenset({errno.ENOSPC, errno.EDQUOT})

#: the name :func:`os_error_hint` gives a failed write to standard output
STDOUT_NAME = "<stdout>"


def os_error_hint(exc: OSError, option: str | None = None) -> str | None:
    """What to do about ``exc``, by its errno; None when the system's reason is all there is to say.

    ``option`` is the command's output option (``"--out"``) named in the disk-full hint; a failed
    write to standard output (``filename`` :data:`STDOUT_NAME`) asks for another redirection."""
    code = exc.errno
    if code in DISK_FULL_ERRNOS:
        if exc.filename == STDOUT_NAME:
            return "the disk is full: free space or redirect standard output elsewhere"
        return f"the disk is full: free space or choose another {option or 'output location'}"
    if code in (errno.EACCES, errno.EPERM):
        return "check the permissions"
    if code == errno.EROFS:
        return "the file system is read-only"
    if code == errno.ENOENT:
        return "the directory does not exist"
    return None


def os_error_message(exc: OSError, path=None, option: str | None = None) -> str:
    """One line for the user: ``'<path>: <strerror>; <hint>'`` (:func:`os_error_text`, :func:`os_error_hint`).

    ``path`` names the file when ``exc`` carries none (a failed ``write`` has no file name)."""
    if exc.filename is None and isinstance(path, (str, os.PathLike)):
        exc.filename = os.fspath(path)
    hint = os_error_hint(exc, option)
    return os_error_text(exc) + (f"; {hint}" if hint else "")


@contextmanager
def naming_path(path):
    """Give an ``OSError`` raised inside the block ``path`` as its ``filename`` when it has none.

    A write, flush or fsync that fails (ENOSPC, EIO) names no file; the writer of ``path`` wraps its
    writes in this so that the one-line error of the CLI can say which file it was."""
    try:
        yield
    except OSError as exc:
        if exc.filename is None and isinstance(path, (str, os.PathLike)):
            exc.filename = os.fspath(path)
        raise
