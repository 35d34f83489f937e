"""CDR payloads (ROS 2 plain CDR, little endian) of the standard messages, vectorised.

``sensor_msgs/msg/Imu`` and ``geometry_msgs/msg/Vector3Stamped`` are
fixed-size once the ``frame_id`` is fixed, so n messages are laid out as one
numpy structured array (one row = one payload, :func:`imu_payloads`,
:func:`vector3_stamped_payloads`) instead of n serialiser calls; the bytes of
each row are exactly mcap_ros2's serialiser output (tested byte for byte, all
frame-id paddings, negative and extreme stamps). Anything else (e.g.
``/diagnostics``, built by :func:`diagnostic_array`) is encoded with
mcap_ros2's dynamic serialiser by the writer.

Layout of a payload (byte offsets)
----------------------------------
``0..4`` encapsulation ``00 01 00 00`` (CDR_LE); ``4..8`` ``header.stamp.sec``
(int32); ``8..12`` ``nanosec`` (uint32); ``12..16`` frame-id length incl. its
NUL; the characters; zero padding to the next multiple of 8 of the body (the
body starts at byte 4); then the float64 fields. An Imu carries a rate only
(REP-145): orientation the identity with ``orientation_covariance[0] = -1``,
linear acceleration zero with ``linear_acceleration_covariance[0] = -1``.
"""
from __future__ import annotations

import struct
from typing import Any, Mapping, Sequence

import numpy as np

from gyro_sim.validation import ParameterError, integer

__all__ = ["imu_payloads", "vector3_stamped_payloads", "diagnostic_array", "split_stamp",
           "split_stamps", "check_time", "finite_rows", "DIAG_LEVELS"]

ENCAP_LE = b"\x00\x01\x00\x00"
NS = 1_000_000_000
_INT32_MIN, _INT32_MAX = -(2**31), 2**31 - 1
_U64_MAX = 2**64 - 1
# orientation (identity, ignored) + orientation_covariance[0] = -1 (REP-145: no estimate)
_IMU_ORIENTATION = struct.pack("<4d9d", 0.0, 0.0, 0.0, 1.0, -1.0, *([0.0] * 8))
# linear_acceleration (0) + linear_acceleration_covariance[0] = -1 (no estimate)
_IMU_LINEAR_ACC = struct.pack("<3d9d", 0.0, 0.0, 0.0, -1.0, *([0.0] * 8))
#: ``diagnostic_msgs/msg/DiagnosticStatus`` levels by name
DIAG_LEVELS = {"OK": 0, "WARN": 1, "ERROR": 2, "STALE": 3}

_DTYPES: dict[tuple[str, str], tuple[np.dtype, bytes]] = {}


def _frame_block(frame_id: str) -> bytes:
    """Length-prefixed NUL-terminated frame_id, padded so the next field is 8-aligned."""
    if not isinstance(frame_id, str):
        raise TypeError(f"frame_id={frame_id!r}: expected str")
    if "\0" in frame_id:
        raise ValueError(f"frame_id={frame_id!r}: must not contain NUL")
    raw = frame_id.encode("utf-8") + b"\0"
    # body offsets: stamp 0..8, string length 8..12, characters 12..12+len
    return struct.pack("<I", len(raw)) + raw + b"\0" * ((-(12 + len(raw))) % 8)


def _payload_dtype(kind: str, frame_id: str) -> tuple[np.dtype, bytes]:
    """(structured dtype of one payload, its constant frame block), cached per frame id."""
    entry = _DTYPES.get((kind, frame_id))
    if entry is None:
        mid = _frame_block(frame_id)
        if kind == "imu":
            mid += _IMU_ORIENTATION
            tail = len(_IMU_LINEAR_ACC)
            dt = np.dtype({"names": ["enc", "sec", "nsec", "mid", "v", "tail"],
                           "formats": ["V4", "<i4", "<u4", f"V{len(mid)}", ("<f8", (12,)),
                                       f"V{tail}"],
                           "offsets": [0, 4, 8, 12, 12 + len(mid), 12 + len(mid) + 96],
                           "itemsize": 12 + len(mid) + 96 + tail})
        else:
            dt = np.dtype({"names": ["enc", "sec", "nsec", "mid", "v"],
                           "formats": ["V4", "<i4", "<u4", f"V{len(mid)}", ("<f8", (3,))],
                           "offsets": [0, 4, 8, 12, 12 + len(mid)],
                           "itemsize": 12 + len(mid) + 24})
        entry = _DTYPES[(kind, frame_id)] = (dt, mid)
    return entry


def split_stamp(stamp_ns: Any, name: str = "stamp_ns") -> tuple[int, int]:
    """``builtin_interfaces/Time`` (sec, nanosec) of a stamp (ns, int32 seconds)."""
    t = integer(name, stamp_ns)
    sec, nsec = divmod(t, NS)
    if not _INT32_MIN <= sec <= _INT32_MAX:
        raise ParameterError(name, t, f"seconds {sec} outside the int32 range of "
                                      "builtin_interfaces/Time")
    return sec, nsec


def check_time(value: Any, name: str) -> int:
    """An MCAP log/publish time: an int in [0, 2**64) (ns)."""
    t = integer(name, value)
    if not 0 <= t <= _U64_MAX:
        raise ParameterError(name, t, "MCAP times are uint64 ns, must be in [0, 2**64)")
    return t


def split_stamps(stamps_ns: Any) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(stamps int64, sec <i4, nanosec <u4) of a 1-D integer array of stamps (ns)."""
    t = np.asarray(stamps_ns)
    if t.ndim != 1 or not (np.issubdtype(t.dtype, np.integer) or t.size == 0):
        raise TypeError(f"stamps_ns: expected a 1-D integer array (ns), got dtype {t.dtype} "
                        f"shape {t.shape}")
    t = t.astype(np.int64)
    sec, nsec = np.divmod(t, NS)
    bad = (sec < _INT32_MIN) | (sec > _INT32_MAX)
    if bad.any():
        i = int(np.argmax(bad))
        raise ValueError(f"stamps_ns[{i}]={int(t[i])}: seconds outside the int32 range")
    return t, sec.astype("<i4"), nsec.astype("<u4")


def finite_rows(values: Any, n: int, width: int, name: str) -> np.ndarray:
    """`values` as an (n, width) float64 array of finite values.

    ``(width,)`` (and ``(3, 3)`` for width 9) is broadcast to every row,
    ``(n, 3, 3)`` flattened; errors name the first bad element.
    """
    a = np.asarray(values, dtype=np.float64)
    if a.shape == (width,) or (width == 9 and a.shape == (3, 3)):
        a = np.broadcast_to(a.reshape(width), (n, width))
    elif a.shape == (n, 3, 3) and width == 9:
        a = a.reshape(n, 9)
    if a.shape != (n, width):
        raise ValueError(f"{name}: expected shape ({n}, {width}) or ({width},), got {a.shape}")
    finite = np.isfinite(a)
    if not finite.all():
        i, j = map(int, np.argwhere(~finite)[0])
        raise ValueError(f"{name}[{i}, {j}]={float(a[i, j])!r}: must be finite")
    return a


def imu_payloads(sec: np.ndarray, nsec: np.ndarray, angular_velocity: np.ndarray,
                 covariance: np.ndarray, frame_id: str = "imu_link") -> np.ndarray:
    """n ``sensor_msgs/msg/Imu`` payloads carrying a rate only, one structured row each.

    Parameters
    ----------
    sec, nsec : (n,) int arrays
        ``header.stamp`` (from :func:`split_stamps`).
    angular_velocity : (n, 3) float array
        Body rate (rad/s), finite.
    covariance : (n, 9) float array
        Row-major rate covariance ((rad/s)^2), finite.
    frame_id : str

    Returns
    -------
    numpy.ndarray
        (n,) structured array; ``row.tobytes()`` is the CDR payload.
    """
    dt, mid = _payload_dtype("imu", frame_id)
    payload = np.empty(len(sec), dtype=dt)
    payload["enc"] = np.void(ENCAP_LE)
    payload["sec"], payload["nsec"] = sec, nsec
    payload["mid"] = np.void(mid)
    payload["v"][:, :3], payload["v"][:, 3:] = angular_velocity, covariance
    payload["tail"] = np.void(_IMU_LINEAR_ACC)
    return payload


def vector3_stamped_payloads(sec: np.ndarray, nsec: np.ndarray, xyz: np.ndarray,
                             frame_id: str = "imu_link") -> np.ndarray:
    """n ``geometry_msgs/msg/Vector3Stamped`` payloads (``xyz`` (n, 3), finite), as :func:`imu_payloads`."""
    dt, mid = _payload_dtype("v3", frame_id)
    payload = np.empty(len(sec), dtype=dt)
    payload["enc"] = np.void(ENCAP_LE)
    payload["sec"], payload["nsec"] = sec, nsec
    payload["mid"] = np.void(mid)
    payload["v"] = xyz
    return payload


def _diag_level(i: int, level: Any) -> int:
    if isinstance(level, str) and level.upper() in DIAG_LEVELS:
        level = DIAG_LEVELS[level.upper()]
    elif isinstance(level, bytes) and len(level) == 1:
        level = level[0]
    if isinstance(level, bool) or not isinstance(level, (int, np.integer)) or not 0 <= level <= 3:
        raise ValueError(f"statuses[{i}].level={level!r}: expected 0..3 or OK/WARN/ERROR/STALE")
    return int(level)


def diagnostic_array(stamp_ns: int, statuses: Sequence[Mapping[str, Any]],
                     frame_id: str = "") -> dict:
    """A ``diagnostic_msgs/msg/DiagnosticArray`` as the dict mcap_ros2's serialiser takes.

    Parameters
    ----------
    stamp_ns : int
        ``header.stamp`` (ns).
    statuses : sequence of mapping
        Each with ``name`` (str), ``level`` (0..3 or ``"OK"``, ``"WARN"``,
        ``"ERROR"``, ``"STALE"``), optional ``message``, ``hardware_id`` (str)
        and ``values`` (mapping; keys str, values stored with ``str()``).
    frame_id : str

    Raises
    ------
    TypeError, ValueError
        A malformed status; the message names it (``statuses[0].level=7``).
    """
    sec, nsec = split_stamp(stamp_ns)
    status_list = []
    for i, st in enumerate(statuses):
        if not isinstance(st, Mapping):
            raise TypeError(f"statuses[{i}]={st!r}: expected a mapping")
        unknown = set(st) - {"name", "level", "message", "hardware_id", "values"}
        if unknown:
            raise ValueError(f"statuses[{i}]: unknown keys {sorted(unknown)}")
        level = _diag_level(i, st.get("level", 0))
        for key in ("name", "message", "hardware_id"):
            if not isinstance(st.get(key, ""), str):
                raise TypeError(f"statuses[{i}].{key}={st.get(key)!r}: expected str")
        values = st.get("values", {}) or {}
        if not isinstance(values, Mapping):
            raise TypeError(f"statuses[{i}].values={values!r}: expected a mapping")
        kvs = []
        for k, v in values.items():
            if not isinstance(k, str):
                raise TypeError(f"statuses[{i}].values key {k!r}: expected str")
            kvs.append({"key": k, "value": v if isinstance(v, str) else str(v)})
        status_list.append({"level": level, "name": st.get("name", ""),
                            "message": st.get("message", ""),
                            "hardware_id": st.get("hardware_id", ""), "values": kvs})
    if not isinstance(frame_id, str):
        raise TypeError(f"frame_id={frame_id!r}: expected str")
    return {"header": {"stamp": {"sec": sec, "nanosec": nsec}, "frame_id": frame_id},
            "status": status_list}
