"""MCAP recording of gyro_sim runs in the ROS 2 profile, without ROS.

Files written here follow what ``ros2 bag record -s mcap`` writes on ROS 2
Jazzy (profile, schemas, encodings, QoS metadata), so ``ros2 bag``, Foxglove,
the ``mcap`` CLI and :mod:`rosbags` read them; nothing here imports rclpy.

Format
------
* Header profile ``ros2``; schemas of encoding ``ros2msg`` named
  ``pkg/msg/Type`` holding the *full concatenated* ``.msg`` text exactly as
  rosbag2's ``LocalMessageDefinitionSource`` builds it (the top-level text,
  then for each dependency, depth first in sorted order, ``"\\n"``, a line of
  80 ``=``, ``MSG: pkg/Type`` and that type's text). The ``.msg`` texts of
  the types used are embedded in :data:`MSG_TEXTS` (ROS 2 Jazzy).
* Message encoding ``cdr`` (little-endian plain CDR, as rmw_fastrtps writes).
* Every channel carries ``offered_qos_profiles`` metadata: a YAML list of QoS
  profiles in rosbag2 Jazzy's (metadata version 8) serialisation, numeric
  rmw enums (see :func:`offered_qos_profiles_yaml`).
* Chunked (zstd by default), with message indexes, chunk indexes, statistics
  and summary written by :meth:`McapRecorder.close`.
* One Metadata record named :data:`METADATA_NAME` (``"gyro_sim"``), written
  when the file is opened, holds the run description (parameters, seeds,
  package version), see :func:`flatten_metadata`.

Topics (module constants, SI units)
-----------------------------------
* :data:`TOPIC_ANGULAR_RATE_CMD` ``/angular_rate_cmd``,
  ``geometry_msgs/msg/Vector3Stamped``: commanded body rate x, y, z (rad/s).
* :data:`TOPIC_IMU` ``/imu``, ``sensor_msgs/msg/Imu``: the published rate
  estimate (rad/s) and its covariance ((rad/s)^2); no orientation and no
  acceleration (their covariance[0] = -1, REP-145).
* :data:`TOPIC_TRUE_RATE` ``/gyro_sim/true_rate``: true body rate (rad/s).
* :data:`TOPIC_RATE_I` ``/gyro_sim/rate_i``: in-phase (rate) channel (rad/s).
* :data:`TOPIC_QUADRATURE` ``/gyro_sim/quadrature``: quadrature channel (rad/s).
* :data:`TOPIC_DRIVE_AMPLITUDE` ``/gyro_sim/drive_amplitude``: drive amplitude (m).
* :data:`TOPIC_DIAGNOSTICS` ``/diagnostics``, ``diagnostic_msgs/msg/DiagnosticArray``.

The four ``/gyro_sim/*`` topics are ``geometry_msgs/msg/Vector3Stamped`` with
x, y, z = the three gyro axes.

Writing speed
-------------
Messages go through :class:`_ChunkedMcapWriter`, which writes the same bytes
as mcap's ``Writer`` (tested byte for byte) but serialises a message record
with one ``struct.pack`` instead of mcap's per-record objects, and Imu /
Vector3Stamped are CDR-encoded by specialised ``struct`` encoders (tested
byte for byte against mcap_ros2's serializer): ~100k ``write_imu`` calls per
CPU second here, ~200k/s with :meth:`McapRecorder.write_imu_batch`.

Crash safety
------------
An MCAP writer that closes a chunk only when it reaches ``chunk_size`` bytes
(mcap's ``Writer``) makes a killed process lose everything since the last
full chunk, and the summary is only written on close.
:class:`McapRecorder` therefore closes the open chunk (and flushes the file)
as soon as *either*

* the log times of the messages in it span ``flush_period_s`` or more
  (log-time clock: bounds the loss of an offline simulation, which writes
  faster than real time, to ``flush_period_s`` of simulated time), or
* its oldest message has waited ``flush_period_s`` or more of wall-clock time
  (``time.monotonic``; bounds the loss of a live node whatever its stamps).

The check runs on every write; a writer that may go idle should call
:meth:`McapRecorder.maybe_flush` from a timer. With the default 0.5 s a
SIGKILL loses at most ~0.5 s (+ one message period) of data. The data are
handed to the OS (``flush``), which survives a killed process; pass
``fsync=True`` to survive power loss as well.

Reading
-------
The readers never seek through the data: they stream the file record by
record (the footer is only peeked at, for the expected message count), so a
truncated file (killed recorder) or one with corrupted bytes is read up to
its first unreadable record; a :class:`ReadReport` says whether the file was
complete and, if not, what was recovered and what went wrong.
:func:`read_imu_arrays` and :func:`read_vector3_arrays` decode
``sensor_msgs/msg/Imu`` and ``geometry_msgs/msg/Vector3Stamped`` chunk by chunk
with numpy (~400k messages per CPU second here, using the MessageIndex
records after each chunk when they account for every message);
:func:`read_messages` decodes anything with mcap_ros2's dynamic decoder.
"""
from __future__ import annotations

import json
import logging
import math
import operator
import os
import re
import struct
import threading
import time
import zlib
from dataclasses import dataclass, field
from io import BytesIO
from typing import IO, Any, Iterator, Mapping, Sequence

import numpy as np
from mcap.data_stream import ReadDataStream, RecordBuilder
from mcap.opcode import Opcode
from mcap.records import (Channel, Chunk, ChunkIndex, DataEnd, Footer, Header, Metadata,
                          MetadataIndex, Schema, Statistics, SummaryOffset)
from mcap.writer import LIBRARY_IDENTIFIER as _MCAP_LIBRARY
from mcap_ros2._dynamic import serialize_dynamic
from mcap_ros2.decoder import DecoderFactory as _Ros2DecoderFactory

from gyro_sim import __version__

try:  # optional chunk codecs (both are dependencies of mcap)
    import zstandard as _zstd
except ImportError:  # pragma: no cover
    _zstd = None
try:
    import lz4.frame as _lz4
except ImportError:  # pragma: no cover
    _lz4 = None

_log = logging.getLogger(__name__)

__all__ = [
    "TOPIC_ANGULAR_RATE_CMD", "TOPIC_IMU", "TOPIC_TRUE_RATE", "TOPIC_RATE_I",
    "TOPIC_QUADRATURE", "TOPIC_DRIVE_AMPLITUDE", "TOPIC_DIAGNOSTICS", "TOPIC_TYPES",
    "IMU_TYPE", "VECTOR3_STAMPED_TYPE", "DIAGNOSTIC_ARRAY_TYPE", "MSG_TEXTS",
    "MESSAGE_DEFINITIONS", "full_message_definition", "METADATA_NAME",
    "QOS_SENSOR_DATA", "QOS_DEFAULT", "TOPIC_QOS", "qos_profile",
    "offered_qos_profiles_yaml", "flatten_metadata", "unflatten_metadata",
    "encode_imu_cdr", "encode_vector3_stamped_cdr", "McapRecorder", "ReadReport",
    "read_messages", "read_imu_arrays", "read_vector3_arrays", "read_metadata",
    "list_topics",
]

# ---------------------------------------------------------------------------
# topics and types
# ---------------------------------------------------------------------------

#: commanded body rate, x y z (rad/s)
TOPIC_ANGULAR_RATE_CMD = "/angular_rate_cmd"
#: the product: rate estimate (rad/s) + covariance ((rad/s)^2)
TOPIC_IMU = "/imu"
#: true body rate per axis (rad/s)
TOPIC_TRUE_RATE = "/gyro_sim/true_rate"
#: in-phase (rate) channel per axis (rad/s)
TOPIC_RATE_I = "/gyro_sim/rate_i"
#: quadrature channel per axis, in rate units (rad/s)
TOPIC_QUADRATURE = "/gyro_sim/quadrature"
#: drive-mode amplitude per axis (m)
TOPIC_DRIVE_AMPLITUDE = "/gyro_sim/drive_amplitude"
#: emulator status
TOPIC_DIAGNOSTICS = "/diagnostics"

IMU_TYPE = "sensor_msgs/msg/Imu"
VECTOR3_STAMPED_TYPE = "geometry_msgs/msg/Vector3Stamped"
DIAGNOSTIC_ARRAY_TYPE = "diagnostic_msgs/msg/DiagnosticArray"

#: message type of every standard topic
TOPIC_TYPES: dict[str, str] = {
    TOPIC_ANGULAR_RATE_CMD: VECTOR3_STAMPED_TYPE,
    TOPIC_IMU: IMU_TYPE,
    TOPIC_TRUE_RATE: VECTOR3_STAMPED_TYPE,
    TOPIC_RATE_I: VECTOR3_STAMPED_TYPE,
    TOPIC_QUADRATURE: VECTOR3_STAMPED_TYPE,
    TOPIC_DRIVE_AMPLITUDE: VECTOR3_STAMPED_TYPE,
    TOPIC_DIAGNOSTICS: DIAGNOSTIC_ARRAY_TYPE,
}

# ---------------------------------------------------------------------------
# message definitions (ROS 2 Jazzy .msg files, verbatim; keys "pkg/Type")
# ---------------------------------------------------------------------------

#: verbatim ``.msg`` texts of every type used (ROS 2 Jazzy), keyed ``pkg/Type``
MSG_TEXTS: dict[str, str] = {
    "builtin_interfaces/Time": (
        '# This message communicates ROS Time defined here:\n'
        '# https://design.ros2.org/articles/clock_and_time.html\n'
        '\n'
        '# The seconds component, valid over all int32 values.\n'
        'int32 sec\n'
        '\n'
        '# The nanoseconds component, valid in the range [0, 1e9), to be added to the seconds component. \n'  # noqa: E501
        '# e.g.\n'
        '# The time -1.7 seconds is represented as {sec: -2, nanosec: 3e8}\n'
        '# The time 1.7 seconds is represented as {sec: 1, nanosec: 7e8}\n'
        'uint32 nanosec\n'
    ),
    "std_msgs/Header": (
        '# Standard metadata for higher-level stamped data types.\n'
        '# This is generally used to communicate timestamped data\n'
        '# in a particular coordinate frame.\n'
        '\n'
        '# Two-integer timestamp that is expressed as seconds and nanoseconds.\n'
        'builtin_interfaces/Time stamp\n'
        '\n'
        '# Transform frame with which this data is associated.\n'
        'string frame_id\n'
    ),
    "geometry_msgs/Quaternion": (
        '# This represents an orientation in free space in quaternion form.\n'
        '\n'
        'float64 x 0\n'
        'float64 y 0\n'
        'float64 z 0\n'
        'float64 w 1\n'
    ),
    "geometry_msgs/Vector3": (
        '# This represents a vector in free space.\n'
        '\n'
        '# This is semantically different than a point.\n'
        '# A vector is always anchored at the origin.\n'
        '# When a transform is applied to a vector, only the rotational component is applied.\n'
        '\n'
        'float64 x\n'
        'float64 y\n'
        'float64 z\n'
    ),
    "geometry_msgs/Vector3Stamped": (
        '# This represents a Vector3 with reference coordinate frame and timestamp\n'
        '\n'
        '# Note that this follows vector semantics with it always anchored at the origin,\n'
        '# so the rotational elements of a transform are the only parts applied when transforming.\n'  # noqa: E501
        '\n'
        'std_msgs/Header header\n'
        'Vector3 vector\n'
    ),
    "sensor_msgs/Imu": (
        '# This is a message to hold data from an IMU (Inertial Measurement Unit)\n'
        '#\n'
        "# Accelerations should be in m/s^2 (not in g's), and rotational velocity should be in rad/sec\n"  # noqa: E501
        '#\n'
        '# If the covariance of the measurement is known, it should be filled in (if all you know is the\n'  # noqa: E501
        '# variance of each measurement, e.g. from the datasheet, just put those along the diagonal)\n'  # noqa: E501
        '# A covariance matrix of all zeros will be interpreted as "covariance unknown", and to use the\n'  # noqa: E501
        '# data a covariance will have to be assumed or gotten from some other source\n'
        '#\n'
        "# If you have no estimate for one of the data elements (e.g. your IMU doesn't produce an\n"
        '# orientation estimate), please set element 0 of the associated covariance matrix to -1\n'
        '# If you are interpreting this message, please check for a value of -1 in the first element of each\n'  # noqa: E501
        '# covariance matrix, and disregard the associated estimate.\n'
        '\n'
        'std_msgs/Header header\n'
        '\n'
        'geometry_msgs/Quaternion orientation\n'
        'float64[9] orientation_covariance # Row major about x, y, z axes\n'
        '\n'
        'geometry_msgs/Vector3 angular_velocity\n'
        'float64[9] angular_velocity_covariance # Row major about x, y, z axes\n'
        '\n'
        'geometry_msgs/Vector3 linear_acceleration\n'
        'float64[9] linear_acceleration_covariance # Row major x, y z\n'
    ),
    "diagnostic_msgs/KeyValue": (
        '# What to label this value when viewing.\n'
        'string key\n'
        '# A value to track over time.\n'
        'string value\n'
    ),
    "diagnostic_msgs/DiagnosticStatus": (
        '# This message holds the status of an individual component of the robot.\n'
        '\n'
        '# Possible levels of operations.\n'
        'byte OK=0\n'
        'byte WARN=1\n'
        'byte ERROR=2\n'
        'byte STALE=3\n'
        '\n'
        '# Level of operation enumerated above.\n'
        'byte level\n'
        '# A description of the test/component reporting.\n'
        'string name\n'
        '# A description of the status.\n'
        'string message\n'
        '# A hardware unique string.\n'
        'string hardware_id\n'
        '# An array of values associated with the status.\n'
        'KeyValue[] values\n'
        '\n'
    ),
    "diagnostic_msgs/DiagnosticArray": (
        '# This message is used to send diagnostic information about the state of the robot.\n'
        'std_msgs/Header header # for timestamp\n'
        'DiagnosticStatus[] status # an array of components being reported on\n'
    ),
}

_DELIMITER = "=" * 80 + "\n"
# rosbag2's regex for field types in .msg text ("foo_msgs/Bar" in "foo_msgs/Bar[] bar")
_MSG_FIELD_TYPE_RE = re.compile(r"(?:^|\n)\s*([a-zA-Z0-9_/]+)(?:\[[^\]]*\])?\s+")
_PRIMITIVE_TYPES = frozenset({
    "bool", "byte", "char", "float32", "float64", "int8", "uint8", "int16", "uint16",
    "int32", "uint32", "int64", "uint64", "string", "wstring",
})
_MSGTYPE_RE = re.compile(r"^([A-Za-z][A-Za-z0-9_]*)/(?:msg/)?([A-Za-z][A-Za-z0-9_]*)$")


def _normalize_msgtype(msgtype: str) -> str:
    """``pkg/Type`` or ``pkg/msg/Type`` -> ``pkg/msg/Type``; ValueError otherwise."""
    match = _MSGTYPE_RE.match(msgtype) if isinstance(msgtype, str) else None
    if match is None:
        raise ValueError(f"msgtype={msgtype!r}: expected 'pkg/msg/Type' or 'pkg/Type'")
    return f"{match.group(1)}/msg/{match.group(2)}"


def _msg_dependencies(text: str, package: str) -> list[str]:
    deps = set()
    for match in _MSG_FIELD_TYPE_RE.finditer(text):
        name = match.group(1)
        if name in _PRIMITIVE_TYPES:
            continue
        deps.add(name if "/" in name else f"{package}/{name}")
    return sorted(deps)  # rosbag2 keeps them in a std::set


def full_message_definition(msgtype: str, texts: Mapping[str, str] = MSG_TEXTS) -> str:
    """Concatenated ``ros2msg`` definition of `msgtype`, byte-identical to rosbag2's.

    Parameters
    ----------
    msgtype : str
        ``pkg/msg/Type`` (or ``pkg/Type``).
    texts : mapping of str to str, optional
        ``.msg`` texts keyed ``pkg/Type``; default :data:`MSG_TEXTS`.

    Returns
    -------
    str
        The root text followed, for each not yet seen dependency (sorted, depth
        first), by ``"\\n"``, 80 ``=``, ``MSG: pkg/Type`` and its text.

    Raises
    ------
    KeyError
        A type (root or dependency) has no text in `texts`.
    """
    root = _normalize_msgtype(msgtype)
    pkg, _, name = root.split("/")
    seen: set[str] = set()

    def append(short: str, depth: int) -> str:
        if depth <= 0:
            raise RecursionError(f"message definition of {msgtype!r} nests too deeply")
        try:
            text = texts[short]
        except KeyError:
            raise KeyError(f"no .msg text for {short!r} (needed by {msgtype!r})") from None
        out = text
        for dep in _msg_dependencies(text, short.split("/")[0]):
            if dep not in seen:
                seen.add(dep)
                out += "\n" + _DELIMITER + f"MSG: {dep}\n" + append(dep, depth - 1)
        return out

    return append(f"{pkg}/{name}", 50)


#: full concatenated definitions of the standard types, keyed ``pkg/msg/Type``
MESSAGE_DEFINITIONS: dict[str, str] = {
    t: full_message_definition(t) for t in (IMU_TYPE, VECTOR3_STAMPED_TYPE, DIAGNOSTIC_ARRAY_TYPE)
}


def _definition_sections(schema_name: str, text: str) -> dict[str, tuple[str, ...]]:
    """``{pkg/Type: normalised field/constant lines}`` of a concatenated definition."""
    sections: dict[str, tuple[str, ...]] = {}
    for i, part in enumerate(re.split(r"^={3,}\s*$", text, flags=re.MULTILINE)):
        lines = [ln.split("#", 1)[0].strip() for ln in part.splitlines()]
        lines = [" ".join(ln.split()) for ln in lines if ln]
        if i == 0:
            name = schema_name
        elif lines and lines[0].startswith("MSG:"):
            name, lines = lines[0][4:].strip(), lines[1:]
        else:
            continue
        sections[name.replace("/msg/", "/")] = tuple(lines)
    return sections


_SECTIONS = {t: _definition_sections(t, d) for t, d in MESSAGE_DEFINITIONS.items()}

# ---------------------------------------------------------------------------
# QoS, as rosbag2 Jazzy serialises it (YAML, numeric rmw enums)
# ---------------------------------------------------------------------------

_HISTORY = {"system_default": 0, "keep_last": 1, "keep_all": 2, "unknown": 3}
_RELIABILITY = {"system_default": 0, "reliable": 1, "best_effort": 2, "unknown": 3,
                "best_available": 4}
_DURABILITY = {"system_default": 0, "transient_local": 1, "volatile": 2, "unknown": 3,
               "best_available": 4}
_LIVELINESS = {"system_default": 0, "automatic": 1, "manual_by_topic": 3, "unknown": 4,
               "best_available": 5}
#: RMW_DURATION_INFINITE as rmw reports it (sec, nsec)
_INFINITE = {"sec": 9223372036, "nsec": 854775807}
_QOS_KEYS = ("history", "depth", "reliability", "durability", "deadline", "lifespan",
             "liveliness", "liveliness_lease_duration", "avoid_ros_namespace_conventions")


def qos_profile(reliability: str = "reliable", depth: int = 10, durability: str = "volatile",
                history: str = "keep_last", liveliness: str = "automatic") -> dict:
    """A QoS profile dict in rosbag2's (Jazzy, metadata v8) representation.

    Parameters
    ----------
    reliability, durability, history, liveliness : str
        Policy names as in ``rmw/qos_string_conversions`` (``"reliable"``,
        ``"best_effort"``, ``"volatile"``, ``"transient_local"``, ``"keep_last"``,
        ``"keep_all"``, ``"automatic"``...), stored as their numeric rmw enums.
    depth : int
        History depth (messages), >= 0.

    Returns
    -------
    dict
        Keys ``history, depth, reliability, durability, deadline, lifespan,
        liveliness, liveliness_lease_duration, avoid_ros_namespace_conventions``;
        the durations are ``{"sec", "nsec"}`` and infinite (unset), as the rmw
        reports them for an rclpy publisher that sets none.
    """
    tables = (("reliability", reliability, _RELIABILITY), ("durability", durability, _DURABILITY),
              ("history", history, _HISTORY), ("liveliness", liveliness, _LIVELINESS))
    values = {}
    for fname, value, table in tables:
        if value not in table:
            raise ValueError(f"{fname}={value!r}: expected one of {sorted(table)}")
        values[fname] = table[value]
    if isinstance(depth, bool) or not isinstance(depth, (int, np.integer)) or depth < 0:
        raise ValueError(f"depth={depth!r}: expected an int >= 0")
    return {
        "history": values["history"], "depth": int(depth),
        "reliability": values["reliability"], "durability": values["durability"],
        "deadline": dict(_INFINITE), "lifespan": dict(_INFINITE),
        "liveliness": values["liveliness"], "liveliness_lease_duration": dict(_INFINITE),
        "avoid_ros_namespace_conventions": False,
    }


#: rclcpp/rclpy ``qos_profile_sensor_data``: best effort, keep last 5, volatile
QOS_SENSOR_DATA = qos_profile(reliability="best_effort", depth=5)
#: the ROS default: reliable, keep last 10, volatile
QOS_DEFAULT = qos_profile()
#: offered QoS per standard topic (others get :data:`QOS_DEFAULT`)
TOPIC_QOS: dict[str, dict] = {t: (QOS_SENSOR_DATA if t == TOPIC_IMU else QOS_DEFAULT)
                              for t in TOPIC_TYPES}


def offered_qos_profiles_yaml(profiles: Sequence[Mapping]) -> str:
    """The ``offered_qos_profiles`` channel metadata string, as rosbag2 Jazzy writes it.

    rosbag2 (``rosbag2_storage::serialize_rclcpp_qos_vector``) dumps a YAML
    sequence of maps with yaml-cpp, block style, integer enums, no trailing
    newline; this reproduces that text.

    Parameters
    ----------
    profiles : sequence of mapping
        Profiles as returned by :func:`qos_profile`.

    Returns
    -------
    str
        The YAML text, e.g. ``"- history: 1\\n  depth: 5\\n  reliability: 2\\n..."``.
    """
    lines: list[str] = []
    for profile in profiles:
        missing = [k for k in _QOS_KEYS if k not in profile]
        if missing:
            raise ValueError(f"QoS profile {profile!r}: missing keys {missing}")
        for i, key in enumerate(_QOS_KEYS):
            value = profile[key]
            lead = "- " if i == 0 else "  "
            if isinstance(value, Mapping):
                lines.append(f"{lead}{key}:")
                lines.append(f"    sec: {int(value['sec'])}")
                lines.append(f"    nsec: {int(value['nsec'])}")
            elif isinstance(value, bool):
                lines.append(f"{lead}{key}: {'true' if value else 'false'}")
            else:
                lines.append(f"{lead}{key}: {int(value)}")
    return "\n".join(lines)


# ---------------------------------------------------------------------------
# metadata record
# ---------------------------------------------------------------------------

#: name of the file's Metadata record
METADATA_NAME = "gyro_sim"
#: key added to the metadata when the caller gives none
VERSION_KEY = "gyro_sim_version"


def _json_default(obj: Any) -> Any:
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    if isinstance(obj, np.generic):
        return obj.item()
    raise TypeError(f"metadata value {obj!r} of type {type(obj).__name__} is not JSON-encodable")


def _escape_key(key: str) -> str:
    return key.replace("\\", "\\\\").replace(".", "\\.")


def _split_key(flat_key: str) -> list[str]:
    """Split a flattened key on unescaped dots and unescape the parts."""
    parts, cur, i = [], [], 0
    while i < len(flat_key):
        c = flat_key[i]
        if c == "\\" and i + 1 < len(flat_key):
            cur.append(flat_key[i + 1])
            i += 2
            continue
        if c == ".":
            parts.append("".join(cur))
            cur = []
        else:
            cur.append(c)
        i += 1
    parts.append("".join(cur))
    return parts


def flatten_metadata(metadata: Mapping[str, Any]) -> dict[str, str]:
    """Flatten a nested dict to the ``str -> str`` map an MCAP Metadata record holds.

    Nested mappings become dotted keys (``{"a": {"b": 1}}`` -> ``{"a.b": "1"}``;
    a ``.`` or ``\\`` inside a key is escaped with ``\\``, so
    ``{"m": {"x.y": 1}}`` -> ``{"m.x\\.y": "1"}``); every leaf value, *strings
    included*, is JSON-encoded, so that :func:`unflatten_metadata` gives back
    exactly what was given (``"1"`` stays a string, ``1`` an int). numpy
    scalars/arrays become numbers/lists, tuples become lists, an empty mapping
    is stored as the leaf ``{}``; non-finite floats are written
    ``NaN``/``Infinity`` (Python's JSON).

    Parameters
    ----------
    metadata : mapping
        Keys must be str.

    Returns
    -------
    dict of str to str

    Raises
    ------
    ValueError, TypeError
        A key is not a str; a value is not JSON-encodable. The message names
        the key.
    """
    out: dict[str, str] = {}

    def walk(prefix: str, node: Mapping) -> None:
        for key, value in node.items():
            if not isinstance(key, str):
                where = f" (under {prefix[:-1]!r})" if prefix else ""
                raise ValueError(f"metadata key {key!r}{where}: keys must be str")
            full = prefix + _escape_key(key)
            if isinstance(value, Mapping) and value:
                walk(full + ".", value)
            else:
                try:
                    out[full] = json.dumps(dict(value) if isinstance(value, Mapping) else value,
                                           default=_json_default, sort_keys=True)
                except (TypeError, ValueError) as exc:
                    raise TypeError(f"metadata[{full!r}]={value!r}: {exc}") from None

    walk("", metadata)
    return out


def unflatten_metadata(flat: Mapping[str, str]) -> dict[str, Any]:
    """Inverse of :func:`flatten_metadata` (JSON-decodes every value).

    Raises
    ------
    ValueError
        A value is not JSON, or two keys conflict; the message names the key.
    """
    out: dict[str, Any] = {}
    for key in sorted(flat):
        try:
            value = json.loads(flat[key])
        except ValueError:
            raise ValueError(f"metadata[{key!r}]={flat[key]!r}: not JSON") from None
        node = out
        parts = _split_key(key)
        for part in parts[:-1]:
            node = node.setdefault(part, {})
            if not isinstance(node, dict):
                raise ValueError(f"metadata key {key!r} conflicts with a value at {part!r}")
        if parts[-1] in node:
            raise ValueError(f"metadata key {key!r} conflicts with a nested key")
        node[parts[-1]] = value
    return out


# ---------------------------------------------------------------------------
# CDR encoding of Imu and Vector3Stamped (plain little-endian CDR, ROS 2)
# ---------------------------------------------------------------------------

_ENCAP_LE = b"\x00\x01\x00\x00"
_NS = 1_000_000_000
_INT32_MIN, _INT32_MAX = -(2**31), 2**31 - 1
_U64_MAX = 2**64 - 1
# orientation (identity, ignored) + orientation_covariance[0] = -1 (REP-145: no estimate)
_IMU_ORIENTATION = struct.pack("<4d9d", 0.0, 0.0, 0.0, 1.0, -1.0, *([0.0] * 8))
# linear_acceleration (0) + linear_acceleration_covariance[0] = -1 (no estimate)
_IMU_LINEAR_ACC = struct.pack("<3d9d", 0.0, 0.0, 0.0, -1.0, *([0.0] * 8))


def _frame_block(frame_id: str) -> bytes:
    """Length-prefixed NUL-terminated frame_id, padded so the next field is 8-aligned."""
    if not isinstance(frame_id, str):
        raise TypeError(f"frame_id={frame_id!r}: expected str")
    if "\0" in frame_id:
        raise ValueError(f"frame_id={frame_id!r}: must not contain NUL")
    raw = frame_id.encode("utf-8") + b"\0"
    # body offsets: stamp 0..8, string length 8..12, characters 12..12+len
    return struct.pack("<I", len(raw)) + raw + b"\0" * ((-(12 + len(raw))) % 8)


_IMU_STRUCTS: dict[str, struct.Struct] = {}
_IMU_CONST: dict[str, tuple[bytes, bytes]] = {}
_V3_STRUCTS: dict[str, tuple[struct.Struct, bytes]] = {}


def _imu_struct(frame_id: str) -> tuple[struct.Struct, bytes, bytes]:
    st = _IMU_STRUCTS.get(frame_id)
    if st is None:
        mid = _frame_block(frame_id) + _IMU_ORIENTATION
        st = struct.Struct(f"<4siI{len(mid)}s12d{len(_IMU_LINEAR_ACC)}s")
        _IMU_STRUCTS[frame_id] = st
        _IMU_CONST[frame_id] = (mid, _IMU_LINEAR_ACC)
    mid, tail = _IMU_CONST[frame_id]
    return st, mid, tail


def _v3_struct(frame_id: str) -> tuple[struct.Struct, bytes]:
    entry = _V3_STRUCTS.get(frame_id)
    if entry is None:
        mid = _frame_block(frame_id)
        entry = (struct.Struct(f"<4siI{len(mid)}s3d"), mid)
        _V3_STRUCTS[frame_id] = entry
    return entry


def _split_stamp(stamp_ns: Any, name: str = "stamp_ns") -> tuple[int, int]:
    try:
        t = operator.index(stamp_ns)
    except TypeError:
        raise TypeError(f"{name}={stamp_ns!r}: expected an int (ns)") from None
    sec, nsec = divmod(t, _NS)
    if not _INT32_MIN <= sec <= _INT32_MAX:
        raise ValueError(f"{name}={t}: seconds {sec} outside the int32 range of "
                         "builtin_interfaces/Time")
    return sec, nsec


def _check_time(value: Any, name: str) -> int:
    try:
        t = operator.index(value)
    except TypeError:
        raise TypeError(f"{name}={value!r}: expected an int (ns)") from None
    if not 0 <= t <= _U64_MAX:
        raise ValueError(f"{name}={t}: MCAP times are uint64 ns, must be in [0, 2**64)")
    return t


def _floats(values: Any, n: int, name: str) -> Sequence[float]:
    """`values` as a flat sequence of `n` finite floats; errors name the bad element."""
    kind = type(values)
    if kind is np.ndarray:
        values = values.ravel().tolist()
    elif kind is not list and kind is not tuple:
        try:
            values = list(np.asarray(values, dtype=float).ravel()) \
                if hasattr(values, "__array__") else list(values)
        except TypeError:
            raise TypeError(f"{name}={values!r}: expected a sequence of {n} floats") from None
    if len(values) != n:
        raise ValueError(f"{name}: expected {n} values, got {len(values)}")
    try:
        total = sum(values)
        if total - total == 0.0:  # finite (inf - inf and nan - nan are nan)
            return values
    except TypeError:
        pass
    # slow path, only to name the culprit (or a sum that overflowed: all finite)
    for i, v in enumerate(values):
        if isinstance(v, bool) or not isinstance(v, (int, float, np.integer, np.floating)):
            raise TypeError(f"{name}[{i}]={v!r}: expected a float")
        if not math.isfinite(v):
            raise ValueError(f"{name}[{i}]={v!r}: must be finite")
    return values


def encode_imu_cdr(stamp_ns: int, angular_velocity_xyz: Sequence[float],
                   angular_velocity_covariance: Sequence[float],
                   frame_id: str = "imu_link") -> bytes:
    """Serialise a ``sensor_msgs/msg/Imu`` (CDR, little endian) holding a rate only.

    Byte-identical to mcap_ros2's dynamic serializer for the same message.

    Parameters
    ----------
    stamp_ns : int
        ``header.stamp`` (ns since the epoch of the run's clock).
    angular_velocity_xyz : sequence of 3 float
        Body rate (rad/s).
    angular_velocity_covariance : sequence of 9 float
        Row-major 3x3 covariance of the rate ((rad/s)^2).
    frame_id : str
        ``header.frame_id``.

    Returns
    -------
    bytes
        The CDR payload; orientation is the identity with
        ``orientation_covariance[0] = -1`` and linear acceleration zero with
        ``linear_acceleration_covariance[0] = -1`` (REP-145: not provided).
    """
    sec, nsec = _split_stamp(stamp_ns)
    av = _floats(angular_velocity_xyz, 3, "angular_velocity_xyz")
    cov = _floats(angular_velocity_covariance, 9, "angular_velocity_covariance")
    st, mid, tail = _imu_struct(frame_id)
    return st.pack(_ENCAP_LE, sec, nsec, mid, *av, *cov, tail)


def encode_vector3_stamped_cdr(stamp_ns: int, xyz: Sequence[float], frame_id: str) -> bytes:
    """Serialise a ``geometry_msgs/msg/Vector3Stamped`` (CDR, little endian).

    Parameters
    ----------
    stamp_ns : int
        ``header.stamp`` (ns).
    xyz : sequence of 3 float
        The vector, in the unit of its topic.
    frame_id : str
        ``header.frame_id``.
    """
    sec, nsec = _split_stamp(stamp_ns)
    v = _floats(xyz, 3, "xyz")
    st, mid = _v3_struct(frame_id)
    return st.pack(_ENCAP_LE, sec, nsec, mid, *v)


def _batch_stamps(stamps_ns: Any) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    t = np.asarray(stamps_ns)
    if t.ndim != 1 or not (np.issubdtype(t.dtype, np.integer) or t.size == 0):
        raise TypeError(f"stamps_ns: expected a 1-D integer array (ns), got dtype {t.dtype} "
                        f"shape {t.shape}")
    t = t.astype(np.int64)
    sec, nsec = np.divmod(t, _NS)
    bad = (sec < _INT32_MIN) | (sec > _INT32_MAX)
    if bad.any():
        i = int(np.argmax(bad))
        raise ValueError(f"stamps_ns[{i}]={int(t[i])}: seconds outside the int32 range")
    return t, sec.astype("<i4"), nsec.astype("<u4")


def _batch_floats(values: Any, n: int, width: int, name: str) -> np.ndarray:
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


# ---------------------------------------------------------------------------
# writer
# ---------------------------------------------------------------------------

_COMPRESSIONS = ("zstd", "lz4", "none")
_DIAG_LEVELS = {"OK": 0, "WARN": 1, "ERROR": 2, "STALE": 3}
_MAGIC = b"\x89MCAP0\r\n"
_MSG_HDR = struct.Struct("<BQHIQQ").pack  # opcode, length, channel, sequence, log, publish
_MSG_INDEX_HDR = struct.Struct("<BQHI").pack


class _ChunkedMcapWriter:
    """MCAP writer with a fast message path; output byte-identical to mcap's ``Writer``.

    Same layout as ``mcap.writer.Writer`` with its defaults (chunked, all
    indexes, repeated schemas and channels, statistics, summary offsets,
    CRCs of chunks and summary, no data-section CRC): a test writes the same
    sequence through both and compares the bytes. mcap's ``add_message``
    costs ~8 us (a Message object, six BytesIO writes, a MessageIndex tuple)
    which alone would cap a recorder near 50k msg/s; here a message is one
    ``struct.pack`` and a ``bytearray`` append. Schemas, channels, chunks and
    the summary are serialised with mcap's own record classes.
    """

    def __init__(self, stream: IO[bytes], compression: str, library: str, profile: str = "ros2"):
        if compression == "zstd" and _zstd is None:  # pragma: no cover
            raise ValueError("compression='zstd' needs the zstandard package")
        if compression == "lz4" and _lz4 is None:  # pragma: no cover
            raise ValueError("compression='lz4' needs the lz4 package")
        self._stream = stream
        self._compression = compression
        self._rb = RecordBuilder()
        self._chunk = bytearray()
        self._chunk_n = 0
        self._chunk_t0 = 0
        self._chunk_t1 = 0
        self._mi: dict[int, list[int]] = {}
        self._schemas: dict[int, Schema] = {}
        self._channels: dict[int, Channel] = {}
        # ChunkIndex records of the closed chunks, already serialised (the bytes the summary
        # will hold): a long recording keeps one per chunk (2-3 per second for a live node),
        # and a ChunkIndex object with its offsets dict costs ~6x its ~150 serialised bytes
        self._chunk_index_records = bytearray()
        self._metadata_indexes: list[MetadataIndex] = []
        self._counts: dict[int, int] = {}
        self.message_count = 0
        self._t0 = 0
        self._t1 = 0
        self.chunk_count = 0
        stream.write(_MAGIC)
        Header(profile, library).write(self._rb)
        self._flush_rb()

    def _flush_rb(self) -> None:
        self._stream.write(self._rb.end())

    def _into_chunk(self, record: Any) -> None:
        rb = RecordBuilder()
        record.write(rb)
        self._chunk += rb.end()

    @property
    def chunk_bytes(self) -> int:
        """Bytes of records in the open chunk."""
        return len(self._chunk)

    def add_metadata(self, name: str, data: dict[str, str]) -> None:
        self._flush_rb()
        offset = self._stream.tell()
        Metadata(name=name, metadata=data).write(self._rb)
        self._metadata_indexes.append(MetadataIndex(offset=offset, length=self._rb.count,
                                                    name=name))
        self._flush_rb()

    def register_schema(self, name: str, encoding: str, data: bytes) -> int:
        sid = len(self._schemas) + 1
        schema = Schema(id=sid, data=data, encoding=encoding, name=name)
        self._schemas[sid] = schema
        self._into_chunk(schema)
        return sid

    def register_channel(self, topic: str, message_encoding: str, schema_id: int,
                         metadata: dict[str, str]) -> int:
        cid = len(self._channels) + 1
        channel = Channel(id=cid, topic=topic, message_encoding=message_encoding,
                          schema_id=schema_id, metadata=metadata)
        self._channels[cid] = channel
        self._into_chunk(channel)
        return cid

    def add_message(self, cid: int, log_time: int, data: bytes, publish_time: int,
                    sequence: int) -> None:
        chunk = self._chunk
        offset = len(chunk)
        chunk += _MSG_HDR(5, 22 + len(data), cid, sequence, log_time, publish_time)
        chunk += data
        index = self._mi.get(cid)
        if index is None:
            index = self._mi[cid] = []
        index.append(log_time)
        index.append(offset)
        if self._chunk_n:
            if log_time < self._chunk_t0:
                self._chunk_t0 = log_time
            if log_time > self._chunk_t1:
                self._chunk_t1 = log_time
        else:
            self._chunk_t0 = log_time
            self._chunk_t1 = max(log_time, 0)
        self._chunk_n += 1
        if self.message_count:
            if log_time < self._t0:
                self._t0 = log_time
            if log_time > self._t1:
                self._t1 = log_time
        else:
            self._t0 = log_time
            self._t1 = max(self._t1, log_time)
        self.message_count += 1
        self._counts[cid] = self._counts.get(cid, 0) + 1

    def add_messages(self, cid: int, log_times: np.ndarray, payload: np.ndarray, seq0: int) -> None:
        """Append ``n`` fixed-size messages at once: the same bytes as ``n`` :meth:`add_message` calls.

        ``log_times (n,)`` uint64 (also the publish times), ``payload (n,)`` a structured array of
        the CDR bytes, ``seq0`` the first sequence number (then +1 mod 2^32). The Message records
        are laid out as one structured array and appended in one copy.
        """
        n = len(log_times)
        if n == 0:
            return
        size = payload.dtype.itemsize
        rec = np.dtype({"names": ["op", "len", "cid", "seq", "log", "pub", "data"],
                        "formats": ["u1", "<u8", "<u2", "<u4", "<u8", "<u8", f"V{size}"],
                        "offsets": [0, 1, 9, 11, 15, 23, 31], "itemsize": 31 + size})
        block = np.empty(n, dtype=rec)
        block["op"] = 5
        block["len"] = 22 + size
        block["cid"] = cid
        block["seq"] = (seq0 + np.arange(n, dtype=np.uint64)) & 0xFFFFFFFF
        block["log"] = log_times
        block["pub"] = log_times
        block["data"] = payload.view(f"V{size}")
        chunk = self._chunk
        offsets = len(chunk) + (31 + size) * np.arange(n, dtype=np.uint64)
        chunk += block.tobytes()
        index = self._mi.get(cid)
        if index is None:
            index = self._mi[cid] = []
        index.extend(np.column_stack([log_times.astype(np.uint64), offsets]).ravel().tolist())
        lo, hi = int(log_times.min()), int(log_times.max())
        if self._chunk_n:
            self._chunk_t0 = min(self._chunk_t0, lo)
            self._chunk_t1 = max(self._chunk_t1, hi)
        else:
            self._chunk_t0, self._chunk_t1 = lo, max(hi, 0)
        self._chunk_n += n
        if self.message_count:
            self._t0 = min(self._t0, lo)
            self._t1 = max(self._t1, hi)
        else:
            self._t0, self._t1 = lo, max(self._t1, hi)
        self.message_count += n
        self._counts[cid] = self._counts.get(cid, 0) + n

    def finalize_chunk(self) -> None:
        """Close the open chunk (if it has messages): Chunk + MessageIndex records."""
        if not self._chunk_n:
            return
        self.chunk_count += 1
        chunk_data = bytes(self._chunk)
        if self._compression == "zstd":
            compressed = _zstd.compress(chunk_data)
            name = "zstd"
        elif self._compression == "lz4":
            compressed = _lz4.compress(chunk_data)
            name = "lz4"
        else:
            compressed, name = chunk_data, ""
        chunk = Chunk(compression=name, data=compressed, message_start_time=self._chunk_t0,
                      message_end_time=self._chunk_t1, uncompressed_crc=zlib.crc32(chunk_data),
                      uncompressed_size=len(chunk_data))
        self._flush_rb()
        start = self._stream.tell()
        chunk.write(self._rb)
        index = ChunkIndex(message_start_time=chunk.message_start_time,
                           message_end_time=chunk.message_end_time, chunk_start_offset=start,
                           chunk_length=self._rb.count, message_index_offsets={},
                           message_index_length=0, compression=name,
                           compressed_size=len(compressed), uncompressed_size=len(chunk_data))
        self._flush_rb()
        mi_start = self._stream.tell()
        parts = []
        pos = mi_start
        for cid, entries in self._mi.items():
            index.message_index_offsets[cid] = pos
            body = struct.pack(f"<{len(entries)}Q", *entries)
            parts.append(_MSG_INDEX_HDR(7, 6 + len(body), cid, len(body)))
            parts.append(body)
            pos += 15 + len(body)
        index.message_index_length = pos - mi_start
        self._stream.write(b"".join(parts))
        rb = RecordBuilder()
        index.write(rb)
        self._chunk_index_records += rb.end()
        self._chunk = bytearray()
        self._chunk_n = 0
        self._chunk_t0 = self._chunk_t1 = 0
        self._mi = {}

    def flush(self) -> None:
        self.finalize_chunk()
        self._flush_rb()
        self._stream.flush()

    def finish(self) -> None:
        """Close the chunk, write DataEnd, the summary section, the footer and magic."""
        self.finalize_chunk()
        DataEnd(0).write(self._rb)
        self._flush_rb()
        summary_start = self._stream.tell()
        sb = RecordBuilder()
        offsets: list[SummaryOffset] = []

        def group(opcode: Opcode, records: Sequence[Any]) -> None:
            g0 = sb.count
            for record in records:
                record.write(sb)
            offsets.append(SummaryOffset(group_opcode=opcode, group_start=summary_start + g0,
                                         group_length=sb.count - g0))

        stats = Statistics(attachment_count=0, channel_count=len(self._channels),
                           channel_message_counts=dict(self._counts),
                           chunk_count=self.chunk_count, message_count=self.message_count,
                           message_start_time=self._t0, message_end_time=self._t1,
                           metadata_count=len(self._metadata_indexes),
                           schema_count=len(self._schemas))
        group(Opcode.SCHEMA, list(self._schemas.values()))
        group(Opcode.CHANNEL, list(self._channels.values()))
        group(Opcode.STATISTICS, [stats])
        g0 = sb.count  # the chunk indexes, serialised as they were closed
        sb.write(self._chunk_index_records)
        offsets.append(SummaryOffset(group_opcode=Opcode.CHUNK_INDEX, group_start=summary_start + g0,
                                     group_length=sb.count - g0))
        group(Opcode.ATTACHMENT_INDEX, [])
        group(Opcode.METADATA_INDEX, self._metadata_indexes)
        summary_offset_start = summary_start + sb.count
        for offset in offsets:
            offset.write(sb)
        summary = sb.end()
        crc = zlib.crc32(summary)
        crc = zlib.crc32(struct.pack("<BQQQ", Opcode.FOOTER, 20,
                                     summary_start if summary else 0, summary_offset_start), crc)
        self._stream.write(summary)
        Footer(summary_start=summary_start if summary else 0,
               summary_offset_start=summary_offset_start, summary_crc=crc).write(self._rb)
        self._flush_rb()
        self._stream.write(_MAGIC)


#: the Header record's library string
LIBRARY = f"gyro_sim/{__version__}; {_MCAP_LIBRARY}"


class McapRecorder:
    """Write a gyro_sim run as an MCAP file in the ROS 2 profile (see module doc).

    Parameters
    ----------
    path : str or os.PathLike
        Output file (created or truncated).
    metadata : mapping, optional
        Run description: every parameter, the seeds, ...; nested mappings
        allowed. Stored flattened (:func:`flatten_metadata`) in the Metadata
        record ``"gyro_sim"`` when the file is opened, with
        ``gyro_sim_version`` (package version) added unless given.
    flush_period_s : float or None
        Close the open chunk once its messages span this much log time, or its
        oldest message is this old in wall-clock time (s). ``None`` closes
        chunks by size only (a killed process then loses up to a chunk).
    chunk_size : int
        Close the open chunk once its records reach this size (bytes).
    compression : {"zstd", "lz4", "none"}
        Chunk compression.
    fsync : bool
        ``os.fsync`` after every chunk (survives power loss, costs latency).

    Notes
    -----
    Messages are stored in call order; log times default to the header
    stamp (set ``log_time_ns`` to the receive time for a live node). One
    channel per topic, registered on first write, with the offered QoS of
    :data:`TOPIC_QOS` (or ``qos=`` of :meth:`write`). Thread safe. Use as a
    context manager, or call :meth:`close`, to get the summary, indexes and
    statistics; without them the file is still readable by the readers here.
    """

    def __init__(self, path: str | os.PathLike, metadata: Mapping[str, Any] | None = None,
                 flush_period_s: float | None = 0.5, *, chunk_size: int = 1 << 20,
                 compression: str = "zstd", fsync: bool = False):
        if flush_period_s is not None:
            if (isinstance(flush_period_s, bool) or not isinstance(flush_period_s, (int, float))
                    or not math.isfinite(flush_period_s) or flush_period_s <= 0):
                raise ValueError(f"flush_period_s={flush_period_s!r}: expected a finite "
                                 "float > 0 (s) or None")
        if isinstance(chunk_size, bool) or not isinstance(chunk_size, int) or chunk_size < 1:
            raise ValueError(f"chunk_size={chunk_size!r}: expected an int >= 1 (bytes)")
        if compression not in _COMPRESSIONS:
            raise ValueError(f"compression={compression!r}: expected one of {list(_COMPRESSIONS)}")
        if not isinstance(metadata, (Mapping, type(None))):
            raise TypeError(f"metadata={metadata!r}: expected a mapping")
        meta = dict(metadata or {})
        meta.setdefault(VERSION_KEY, __version__)
        flat = flatten_metadata(meta)  # validate before creating the file

        self.path = os.fspath(path)
        self._flush_period_s = None if flush_period_s is None else float(flush_period_s)
        self._flush_period_ns = (None if flush_period_s is None
                                 else int(round(float(flush_period_s) * _NS)))
        self._chunk_size = chunk_size
        self._fsync = bool(fsync)
        self._lock = threading.Lock()
        self._closed = False
        self._file = open(self.path, "wb")
        try:
            self._writer = _ChunkedMcapWriter(self._file, compression, library=LIBRARY)
            self._writer.add_metadata(METADATA_NAME, flat)
            self._file.flush()
        except BaseException:
            self._file.close()
            raise
        self._schemas: dict[str, int] = {}
        self._schema_texts: dict[str, str] = {}
        self._channels: dict[str, tuple[int, str]] = {}
        self._encoders: dict[str, Any] = {}
        self._sequence: dict[int, int] = {}
        self._counts: dict[str, int] = {}
        self._pending_n = 0
        self._pending_log0 = 0
        self._pending_wall0 = 0.0
        self._imu_cid: dict[str, int] = {}

    # -- context manager ---------------------------------------------------
    def __enter__(self) -> McapRecorder:
        return self

    def __exit__(self, *exc: Any) -> None:
        self.close()

    @property
    def closed(self) -> bool:
        """True once :meth:`close` ran."""
        return self._closed

    @property
    def message_counts(self) -> dict[str, int]:
        """Messages written so far, per topic."""
        with self._lock:
            return dict(self._counts)

    # -- channels ----------------------------------------------------------
    def _channel(self, topic: str, msgtype: str, schema_text: str | None = None,
                 qos: Mapping | Sequence[Mapping] | None = None) -> int:
        entry = self._channels.get(topic)
        if entry is not None:
            if entry[1] != msgtype:
                raise ValueError(f"topic {topic!r} already carries {entry[1]!r}, "
                                 f"cannot write {msgtype!r}")
            return entry[0]
        if not isinstance(topic, str) or not topic:
            raise ValueError(f"topic={topic!r}: expected a non-empty str")
        schema_id = self._schemas.get(msgtype)
        if schema_id is None:
            text = schema_text if schema_text is not None else MESSAGE_DEFINITIONS.get(msgtype)
            if text is None:
                try:
                    text = full_message_definition(msgtype)
                except KeyError:
                    raise ValueError(f"msgtype {msgtype!r} has no embedded definition: pass "
                                     "schema_text= (the full concatenated .msg text)") from None
            schema_id = self._writer.register_schema(msgtype, "ros2msg", text.encode("utf-8"))
            self._schemas[msgtype] = schema_id
            self._schema_texts[msgtype] = text
            if self._writer.chunk_bytes > self._chunk_size:
                self._flush_locked()
        if qos is None:
            profiles: Sequence[Mapping] = [TOPIC_QOS.get(topic, QOS_DEFAULT)]
        elif isinstance(qos, Mapping):
            profiles = [qos]
        else:
            profiles = list(qos)
        cid = self._writer.register_channel(
            topic=topic, message_encoding="cdr", schema_id=schema_id,
            metadata={"offered_qos_profiles": offered_qos_profiles_yaml(profiles)})
        self._channels[topic] = (cid, msgtype)
        self._sequence[cid] = 0
        self._counts[topic] = 0
        if self._writer.chunk_bytes > self._chunk_size:  # as mcap's Writer does
            self._flush_locked()
        return cid

    # -- core write ----------------------------------------------------------
    def _add(self, topic: str, cid: int, log_time: int, publish_time: int, data: bytes) -> None:
        # caller holds the lock
        seq = self._sequence[cid]
        self._sequence[cid] = (seq + 1) & 0xFFFFFFFF
        w = self._writer
        w.add_message(cid, log_time, data, publish_time, seq)
        self._counts[topic] += 1
        if self._pending_n == 0:
            self._pending_log0 = log_time
            self._pending_wall0 = time.monotonic()
        self._pending_n += 1
        if len(w._chunk) > self._chunk_size:
            self._flush_locked()
        elif self._flush_period_ns is not None and (
                abs(log_time - self._pending_log0) >= self._flush_period_ns
                or time.monotonic() - self._pending_wall0 >= self._flush_period_s):
            self._flush_locked()

    def _flush_locked(self) -> None:
        self._writer.flush()  # closes the chunk, writes it and flushes the file
        self._pending_n = 0
        if self._fsync:
            os.fsync(self._file.fileno())

    def _check_open(self) -> None:
        if self._closed:
            raise RuntimeError(f"McapRecorder({self.path!r}) is closed")

    def flush(self) -> None:
        """Close the open chunk (if any) and hand the file's data to the OS."""
        with self._lock:
            self._check_open()
            self._flush_locked()

    def maybe_flush(self) -> bool:
        """Close the open chunk if its oldest message waited ``flush_period_s`` (wall).

        For a writer that may go idle: call it from a timer (e.g. every 0.1 s).

        Returns
        -------
        bool
            True if a chunk was closed.
        """
        with self._lock:
            if self._closed or not self._pending_n or self._flush_period_s is None:
                return False
            if time.monotonic() - self._pending_wall0 < self._flush_period_s:
                return False
            self._flush_locked()
            return True

    # -- typed writers ---------------------------------------------------------
    def write_imu(self, stamp_ns: int, angular_velocity_xyz: Sequence[float],
                  angular_velocity_covariance: Sequence[float], frame_id: str = "imu_link",
                  log_time_ns: int | None = None, *, publish_time_ns: int | None = None,
                  topic: str = TOPIC_IMU) -> None:
        """Write one ``sensor_msgs/msg/Imu`` carrying a rate only (REP-145).

        Parameters
        ----------
        stamp_ns : int
            ``header.stamp`` (ns; int32 seconds).
        angular_velocity_xyz : sequence of 3 float
            Measured body rate (rad/s), finite.
        angular_velocity_covariance : sequence of 9 float
            Row-major covariance of the rate ((rad/s)^2), finite.
        frame_id : str
            ``header.frame_id``.
        log_time_ns : int, optional
            MCAP log (receive) time (ns, >= 0); default `stamp_ns`.
        publish_time_ns : int, optional
            MCAP publish time (ns); default the log time.
        topic : str
            Default ``/imu``.
        """
        data = encode_imu_cdr(stamp_ns, angular_velocity_xyz, angular_velocity_covariance,
                              frame_id)
        log_time = _check_time(stamp_ns if log_time_ns is None else log_time_ns, "log_time_ns")
        publish = log_time if publish_time_ns is None else _check_time(publish_time_ns,
                                                                       "publish_time_ns")
        with self._lock:
            self._check_open()
            cid = self._imu_cid.get(topic)
            if cid is None:
                cid = self._imu_cid[topic] = self._channel(topic, IMU_TYPE)
            self._add(topic, cid, log_time, publish, data)

    def write_vector3_stamped(self, topic: str, stamp_ns: int, xyz: Sequence[float],
                              frame_id: str = "imu_link", log_time_ns: int | None = None, *,
                              publish_time_ns: int | None = None) -> None:
        """Write one ``geometry_msgs/msg/Vector3Stamped``.

        Parameters
        ----------
        topic : str
            E.g. :data:`TOPIC_TRUE_RATE` (rad/s) or :data:`TOPIC_DRIVE_AMPLITUDE` (m).
        stamp_ns : int
            ``header.stamp`` (ns).
        xyz : sequence of 3 float
            One value per axis, in the topic's unit, finite.
        frame_id : str
            ``header.frame_id``.
        log_time_ns, publish_time_ns : int, optional
            As for :meth:`write_imu`.
        """
        data = encode_vector3_stamped_cdr(stamp_ns, xyz, frame_id)
        log_time = _check_time(stamp_ns if log_time_ns is None else log_time_ns, "log_time_ns")
        publish = log_time if publish_time_ns is None else _check_time(publish_time_ns,
                                                                       "publish_time_ns")
        with self._lock:
            self._check_open()
            cid = self._channel(topic, VECTOR3_STAMPED_TYPE)
            self._add(topic, cid, log_time, publish, data)

    def _write_batch(self, topic: str, msgtype: str, payload: np.ndarray,
                     log_times: np.ndarray) -> None:
        with self._lock:
            self._check_open()
            cid = self._channel(topic, msgtype)
            self._add_fixed(topic, cid, np.ascontiguousarray(log_times, dtype=np.uint64), payload)

    def _add_fixed(self, topic: str, cid: int, logs: np.ndarray, payload: np.ndarray) -> None:
        """Many :meth:`_add` calls at once, with the same chunk boundaries (caller holds the lock).

        The size and log-time flush criteria are evaluated exactly where :meth:`_add` would (the
        records have a fixed size); the wall-clock one once per run of messages.
        """
        w = self._writer
        rec_size = 31 + payload.dtype.itemsize
        i, n = 0, len(logs)
        while i < n:
            if self._pending_n == 0:
                self._pending_log0 = int(logs[i])
                self._pending_wall0 = time.monotonic()
            k = n - i
            room = self._chunk_size - len(w._chunk)
            k_size = max(room // rec_size + 1, 1)  # the message after which the chunk exceeds the size
            k = min(k, k_size)
            flush = k == k_size
            if self._flush_period_ns is not None:
                late = np.nonzero(np.abs(logs[i:i + k].astype(np.int64) - self._pending_log0)
                                  >= self._flush_period_ns)[0]
                if len(late):
                    k, flush = int(late[0]) + 1, True
                if time.monotonic() - self._pending_wall0 >= self._flush_period_s:
                    k, flush = 1, True
            seq = self._sequence[cid]
            w.add_messages(cid, logs[i:i + k], payload[i:i + k], seq)
            self._sequence[cid] = (seq + k) & 0xFFFFFFFF
            self._counts[topic] += k
            self._pending_n += k
            i += k
            if flush:
                self._flush_locked()

    def _batch_log_times(self, stamps: np.ndarray, log_times_ns: Any) -> np.ndarray:
        logs = stamps if log_times_ns is None else np.asarray(log_times_ns)
        if logs.shape != stamps.shape or not (np.issubdtype(logs.dtype, np.integer)
                                              or logs.size == 0):
            raise ValueError(f"log_times_ns: expected {stamps.shape[0]} integer ns, got dtype "
                             f"{logs.dtype} shape {logs.shape}")
        if logs.size and int(logs.min()) < 0:
            i = int(np.argmin(logs))
            raise ValueError(f"log_times_ns[{i}]={int(logs[i])}: must be >= 0")
        return logs.astype(np.uint64)

    def write_imu_batch(self, stamps_ns: Any, angular_velocity: Any, covariance: Any,
                        frame_id: str = "imu_link", log_times_ns: Any = None, *,
                        topic: str = TOPIC_IMU) -> None:
        """Write n Imu messages at once (vectorised encoding; same bytes as :meth:`write_imu`).

        Parameters
        ----------
        stamps_ns : (n,) int array
            Header stamps (ns).
        angular_velocity : (n, 3) float array
            Rates (rad/s).
        covariance : (9,), (3, 3), (n, 9) or (n, 3, 3) float array
            Row-major rate covariance ((rad/s)^2), one for all or one per message.
        frame_id : str
        log_times_ns : (n,) int array, optional
            Default the stamps.
        topic : str

        Notes
        -----
        Messages are stored in array order; to keep several topics interleaved
        in time, write them in blocks (e.g. one per output period or per second).
        """
        stamps, sec, nsec = _batch_stamps(stamps_ns)
        n = stamps.shape[0]
        av = _batch_floats(angular_velocity, n, 3, "angular_velocity")
        if av.shape != (n, 3) or np.ndim(angular_velocity) != 2:
            raise ValueError(f"angular_velocity: expected shape ({n}, 3), "
                             f"got {np.shape(angular_velocity)}")
        cov = _batch_floats(covariance, n, 9, "covariance")
        logs = self._batch_log_times(stamps, log_times_ns)
        _, mid, tail = _imu_struct(frame_id)
        dt = np.dtype({"names": ["enc", "sec", "nsec", "mid", "v", "tail"],
                       "formats": ["V4", "<i4", "<u4", f"V{len(mid)}", ("<f8", (12,)),
                                   f"V{len(tail)}"],
                       "offsets": [0, 4, 8, 12, 12 + len(mid), 12 + len(mid) + 96],
                       "itemsize": 12 + len(mid) + 96 + len(tail)})
        payload = np.empty(n, dtype=dt)
        payload["enc"] = np.void(_ENCAP_LE)
        payload["sec"], payload["nsec"] = sec, nsec
        payload["mid"] = np.void(mid)
        payload["v"][:, :3], payload["v"][:, 3:] = av, cov
        payload["tail"] = np.void(tail)
        self._write_batch(topic, IMU_TYPE, payload, logs)

    def write_vector3_stamped_batch(self, topic: str, stamps_ns: Any, xyz: Any,
                                    frame_id: str = "imu_link", log_times_ns: Any = None) -> None:
        """Write n Vector3Stamped messages at once (same bytes as :meth:`write_vector3_stamped`).

        Parameters
        ----------
        topic : str
        stamps_ns : (n,) int array
            Header stamps (ns).
        xyz : (n, 3) float array
            One row per message, x y z = the three axes, in the topic's unit.
        frame_id : str
        log_times_ns : (n,) int array, optional
            Default the stamps.
        """
        stamps, sec, nsec = _batch_stamps(stamps_ns)
        n = stamps.shape[0]
        if np.ndim(xyz) != 2:
            raise ValueError(f"xyz: expected shape ({n}, 3), got {np.shape(xyz)}")
        v = _batch_floats(xyz, n, 3, "xyz")
        logs = self._batch_log_times(stamps, log_times_ns)
        _, mid = _v3_struct(frame_id)
        dt = np.dtype({"names": ["enc", "sec", "nsec", "mid", "v"],
                       "formats": ["V4", "<i4", "<u4", f"V{len(mid)}", ("<f8", (3,))],
                       "offsets": [0, 4, 8, 12, 12 + len(mid)],
                       "itemsize": 12 + len(mid) + 24})
        payload = np.empty(n, dtype=dt)
        payload["enc"] = np.void(_ENCAP_LE)
        payload["sec"], payload["nsec"] = sec, nsec
        payload["mid"] = np.void(mid)
        payload["v"] = v
        self._write_batch(topic, VECTOR3_STAMPED_TYPE, payload, logs)

    def write_diagnostics(self, stamp_ns: int, statuses: Sequence[Mapping[str, Any]],
                          frame_id: str = "", log_time_ns: int | None = None, *,
                          topic: str = TOPIC_DIAGNOSTICS) -> None:
        """Write one ``diagnostic_msgs/msg/DiagnosticArray``.

        Parameters
        ----------
        stamp_ns : int
            ``header.stamp`` (ns).
        statuses : sequence of mapping
            Each with ``name`` (str), ``level`` (0..3 or ``"OK"``, ``"WARN"``,
            ``"ERROR"``, ``"STALE"``), optional ``message``, ``hardware_id``
            (str) and ``values`` (mapping; keys str, values str or anything,
            stored with ``str()``; put units in the key, e.g. ``"q_drive"``,
            ``"f_drive_hz"``).
        frame_id : str
        log_time_ns : int, optional
            Default `stamp_ns`.
        topic : str
        """
        sec, nsec = _split_stamp(stamp_ns)
        status_list = []
        for i, st in enumerate(statuses):
            if not isinstance(st, Mapping):
                raise TypeError(f"statuses[{i}]={st!r}: expected a mapping")
            unknown = set(st) - {"name", "level", "message", "hardware_id", "values"}
            if unknown:
                raise ValueError(f"statuses[{i}]: unknown keys {sorted(unknown)}")
            level = st.get("level", 0)
            if isinstance(level, str) and level.upper() in _DIAG_LEVELS:
                level = _DIAG_LEVELS[level.upper()]
            elif isinstance(level, bytes) and len(level) == 1:
                level = level[0]
            if isinstance(level, bool) or not isinstance(level, (int, np.integer)) \
                    or not 0 <= level <= 3:
                raise ValueError(f"statuses[{i}].level={level!r}: expected 0..3 or "
                                 "OK/WARN/ERROR/STALE")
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
            status_list.append({"level": int(level), "name": st.get("name", ""),
                                "message": st.get("message", ""),
                                "hardware_id": st.get("hardware_id", ""), "values": kvs})
        msg = {"header": {"stamp": {"sec": sec, "nanosec": nsec}, "frame_id": frame_id},
               "status": status_list}
        if not isinstance(frame_id, str):
            raise TypeError(f"frame_id={frame_id!r}: expected str")
        self.write(topic, DIAGNOSTIC_ARRAY_TYPE, msg,
                   stamp_ns if log_time_ns is None else log_time_ns)

    # -- generic writers -------------------------------------------------------
    def write(self, topic: str, msgtype: str, msg: Any, log_time_ns: int,
              publish_time_ns: int | None = None, *, schema_text: str | None = None,
              qos: Mapping | Sequence[Mapping] | None = None) -> None:
        """Write any ROS 2 message given as a dict (or attribute object).

        Parameters
        ----------
        topic : str
        msgtype : str
            ``pkg/msg/Type``.
        msg : mapping or object
            Field values by name (nested mappings for nested messages, missing
            fields take their defaults), encoded with mcap_ros2's serializer.
        log_time_ns : int
            MCAP log time (ns, >= 0).
        publish_time_ns : int, optional
            Default `log_time_ns`.
        schema_text : str, optional
            Full concatenated ``ros2msg`` definition; needed the first time a
            type without an embedded definition is written.
        qos : mapping or sequence of mapping, optional
            Offered QoS profile(s) (:func:`qos_profile`) for a new topic.
        """
        msgtype = _normalize_msgtype(msgtype)
        log_time = _check_time(log_time_ns, "log_time_ns")
        publish = log_time if publish_time_ns is None else _check_time(publish_time_ns,
                                                                       "publish_time_ns")
        with self._lock:
            self._check_open()
            cid = self._channel(topic, msgtype, schema_text, qos)
            encoder = self._encoders.get(msgtype)
            if encoder is None:
                text = self._schema_texts[msgtype]
                try:
                    encoders = serialize_dynamic(msgtype, text)
                    encoder = encoders[msgtype]
                except Exception as exc:
                    raise ValueError(f"definition of {msgtype!r} does not parse: {exc}") from exc
                self._encoders[msgtype] = encoder
            try:
                data = encoder(msg)
            except Exception as exc:
                raise ValueError(f"cannot encode {msgtype!r} message {msg!r} for topic "
                                 f"{topic!r}: {exc}") from exc
            self._add(topic, cid, log_time, publish, data)

    def write_serialized(self, topic: str, msgtype: str, data: bytes, log_time_ns: int,
                         publish_time_ns: int | None = None, *, schema_text: str | None = None,
                         qos: Mapping | Sequence[Mapping] | None = None) -> None:
        """Write an already CDR-serialised message (e.g. replayed from another bag).

        Parameters are those of :meth:`write`, with `data` the CDR payload
        (including its 4-byte encapsulation header).
        """
        msgtype = _normalize_msgtype(msgtype)
        if not isinstance(data, (bytes, bytearray, memoryview)) or len(data) < 4:
            raise ValueError(f"data: expected CDR bytes (>= 4), got {type(data).__name__}")
        log_time = _check_time(log_time_ns, "log_time_ns")
        publish = log_time if publish_time_ns is None else _check_time(publish_time_ns,
                                                                       "publish_time_ns")
        with self._lock:
            self._check_open()
            cid = self._channel(topic, msgtype, schema_text, qos)
            self._add(topic, cid, log_time, publish, bytes(data))

    def close(self) -> None:
        """Close the chunk, write summary, indexes and statistics, close the file.

        Idempotent.
        """
        with self._lock:
            if self._closed:
                return
            self._closed = True
            try:
                self._writer.finish()
                self._file.flush()
                if self._fsync:
                    os.fsync(self._file.fileno())
            finally:
                self._file.close()


# ---------------------------------------------------------------------------
# reader
# ---------------------------------------------------------------------------

_REC_HDR = struct.Struct("<BQ")
_U64 = struct.Struct("<Q").unpack_from
_CHUNK_HDR = struct.Struct("<QQQII")
_OPNAMES = {int(op): op.name.lower() for op in Opcode}
_MAX_RECORD = 1 << 36  # 64 GiB: larger lengths are corruption


class _BadRecord(Exception):
    """A record whose framing is intact but whose content is unreadable."""


class _IndexIncomplete(Exception):
    """A chunk's message indexes do not cover all its messages."""


@dataclass
class ReadReport:
    """What a streaming read of an MCAP file found.

    Attributes
    ----------
    path : str
    complete : bool
        Footer and statistics read, no error, no skipped chunk, and the
        message count equals the statistics' (a cleanly closed file).
    footer_present, summary_present : bool
    error : str or None
        Why reading stopped early (truncation, corruption), else None.
    error_offset : int or None
        Byte offset of the first unreadable record (None when reading stopped
        at a message whose payload does not decode).
    file_size : int or None
        Bytes in the file (None for a non-seekable stream).
    bytes_recovered : int
        End of the last record read successfully (bytes).
    messages_recovered : int
        Message records read successfully, all topics.
    messages_expected : int or None
        Message count in the file's statistics, when readable (a file with a
        corrupted middle still has it; a truncated one does not).
    chunks_recovered, chunks_skipped : int
    skipped : list of (int, str)
        (offset, reason) of each chunk skipped with ``skip_bad_chunks``.
    first_log_time_ns, last_log_time_ns : int or None
        Log-time range of the recovered messages (ns).
    topic_counts : dict of str to int
        Recovered messages per topic.
    finished : bool
        The read ran to its end (False while a generator is being consumed).
    """

    path: str = ""
    complete: bool = False
    footer_present: bool = False
    summary_present: bool = False
    error: str | None = None
    error_offset: int | None = None
    file_size: int | None = None
    bytes_recovered: int = 0
    messages_recovered: int = 0
    messages_expected: int | None = None
    chunks_recovered: int = 0
    chunks_skipped: int = 0
    skipped: list = field(default_factory=list)
    first_log_time_ns: int | None = None
    last_log_time_ns: int | None = None
    topic_counts: dict = field(default_factory=dict)
    finished: bool = False

    @property
    def messages_lost(self) -> int | None:
        """Messages in the statistics but not recovered (None when unknown)."""
        if self.messages_expected is None:
            return None
        return max(self.messages_expected - self.messages_recovered, 0)

    @property
    def bytes_lost(self) -> int | None:
        """File bytes after the last readable record (None when unknown)."""
        if self.file_size is None:
            return None
        return max(self.file_size - self.bytes_recovered, 0)

    def describe(self) -> str:
        """One line for a human."""
        if self.complete:
            return f"{self.path}: complete, {self.messages_recovered} messages"
        lost = self.messages_lost
        span = ""
        if self.first_log_time_ns is not None:
            span = (f", log time {self.first_log_time_ns * 1e-9:.3f}.."
                    f"{self.last_log_time_ns * 1e-9:.3f} s")
        return (f"{self.path}: INCOMPLETE, recovered {self.messages_recovered} messages"
                f"{span} in {self.bytes_recovered} bytes"
                + (f" of {self.file_size}" if self.file_size is not None else "")
                + (f", {lost} messages lost" if lost is not None else ", loss unknown")
                + (f", {self.chunks_skipped} chunks skipped" if self.chunks_skipped else "")
                + f": {self.error}")


_MSG_REC_DT = np.dtype({"names": ["op", "len", "cid", "seq", "log", "pub"],
                        "formats": ["u1", "<u8", "<u2", "<u4", "<u8", "<u8"],
                        "offsets": [0, 1, 9, 11, 15, 23], "itemsize": 31})


class _Block:
    """Message records of one chunk (or one loose message record), as arrays."""

    __slots__ = ("buf", "u8", "offs", "cids", "log_times", "publish_times", "data_off",
                 "data_len")

    def __init__(self, buf: bytes, offs: Any, rec: np.ndarray | None = None):
        self.buf = buf
        self.u8 = np.frombuffer(buf, dtype=np.uint8)
        o = np.asarray(offs, dtype=np.int64)
        self.offs = o
        if rec is None:
            rec = _gather(self.u8, o, 31, np.uint8).view(_MSG_REC_DT)[:, 0]
        self.cids = rec["cid"]
        self.log_times = rec["log"]
        self.publish_times = rec["pub"]
        self.data_off = o + 31
        self.data_len = rec["len"].astype(np.int64) - 22


def _gather(u8: np.ndarray, offs: np.ndarray, nbytes: int, dtype: Any) -> np.ndarray:
    """(n, nbytes/itemsize) array of `dtype` read at byte offsets `offs` of `u8`.

    Evenly spaced offsets (the usual case: a message pattern repeating in a
    chunk) give a zero-copy strided view; others a fancy-indexed copy.
    """
    n = offs.shape[0]
    if n >= 2:
        stride = int(offs[1] - offs[0])
        if stride > 0 and int(offs[-1]) - int(offs[0]) == stride * (n - 1) and \
                (n == 2 or bool((np.diff(offs) == stride).all())):
            view = np.lib.stride_tricks.as_strided(u8[int(offs[0]):], shape=(n, nbytes),
                                                   strides=(stride, 1), writeable=False)
            return view.view(dtype)
    idx = offs[:, None] + np.arange(nbytes, dtype=np.int64)
    return u8[idx].view(dtype)


def _parse(cls: Any, body: bytes, what: str) -> Any:
    try:
        return cls.read(ReadDataStream(BytesIO(body)))
    except Exception as exc:
        raise _BadRecord(f"unreadable {what} record ({type(exc).__name__}: {exc})") from None


class _Scanner:
    """Stream an MCAP file record by record, never seeking through the data."""

    def __init__(self, source: Any, report: ReadReport, *, decompress: bool = True,
                 skip_bad_chunks: bool = False, stop_at_metadata: str | None = None,
                 quiet: bool = False):
        self.report = report
        self.decompress = decompress
        self.skip_bad_chunks = skip_bad_chunks
        self.stop_at_metadata = stop_at_metadata
        self.quiet = quiet
        self.schemas: dict[int, Schema] = {}
        self.channels: dict[int, Channel] = {}
        self.metadata: list[Metadata] = []
        self.statistics: Statistics | None = None
        self._cid_counts: dict[int, int] = {}
        self._source = source
        self._stopped_early = False

    def _open(self) -> tuple[IO[bytes], bool]:
        src = self._source
        if isinstance(src, (str, os.PathLike)):
            self.report.path = os.fspath(src)
            return open(src, "rb"), True
        self.report.path = str(getattr(src, "name", "<stream>"))
        return src, False

    def _probe_summary(self, f: IO[bytes], want_channels: bool = False) -> bool:
        """Peek at the summary of a seekable file: expected message count (and channels).

        Returns True if a summary section was read. Never raises; the stream
        position is restored.
        """
        try:
            if not f.seekable():
                return False
            start = f.tell()
        except (AttributeError, OSError, ValueError):
            return False
        try:
            size = f.seek(0, os.SEEK_END)
            self.report.file_size = size - start
            if size - start < 8 + 9 + 20 + 8 + 8:
                return False
            f.seek(size - 8 - 29)
            tail = f.read(37)  # footer record + closing magic
            if tail[-8:] != _MAGIC or tail[0] != Opcode.FOOTER:
                return False
            summary_start = _U64(tail, 9)[0]  # relative to the start of the MCAP data
            if not 0 < summary_start < size - start - 37:
                return False
            f.seek(start + summary_start)
            body = f.read(size - start - 37 - summary_start)
            crc = struct.unpack_from("<I", tail, 25)[0]
            if crc and zlib.crc32(tail[:25], zlib.crc32(body)) != crc:
                return False  # a damaged summary: do not trust it
            off = 0
            schemas, channels = {}, {}
            while off + 9 <= len(body):
                op, ln = _REC_HDR.unpack_from(body, off)
                if off + 9 + ln > len(body):
                    return False
                rec = body[off + 9:off + 9 + ln]
                if op == Opcode.STATISTICS:
                    self.report.messages_expected = Statistics.read(
                        ReadDataStream(BytesIO(rec))).message_count
                elif op == Opcode.SCHEMA and want_channels:
                    sch = Schema.read(ReadDataStream(BytesIO(rec)))
                    schemas[sch.id] = sch
                elif op == Opcode.CHANNEL and want_channels:
                    chan = Channel.read(ReadDataStream(BytesIO(rec)))
                    channels[chan.id] = chan
                off += 9 + ln
            if want_channels:
                self.schemas.update(schemas)
                self.channels.update(channels)
            return True
        except Exception:  # a damaged tail: nothing to learn from it
            return False
        finally:
            try:
                f.seek(start)
            except Exception:
                pass

    def probe_channels(self) -> bool:
        """Fill schemas/channels from the summary of a complete file; True if found."""
        f, owned = self._open()
        try:
            return self._probe_summary(f, want_channels=True) and bool(self.channels)
        finally:
            if owned:
                f.close()

    def _fail(self, pos: int, msg: str) -> None:
        self.report.error = msg
        self.report.error_offset = pos

    def blocks(self) -> Iterator[_Block]:
        """Yield the message records block by block; fill the report as it goes."""
        f, owned = self._open()
        done = False
        try:
            yield from self._blocks(f)
            done = True
        finally:
            if owned:
                f.close()
            self._finish(done)

    def _blocks(self, f: IO[bytes]) -> Iterator[_Block]:
        rep = self.report
        self._probe_summary(f)
        size = rep.file_size
        magic = f.read(8)
        if magic != _MAGIC:
            if len(magic) < 8 and _MAGIC.startswith(magic):
                self._fail(0, f"file ends after {len(magic)} bytes, inside the magic "
                              "(recorder killed at start)")
                return
            raise ValueError(f"{rep.path}: not an MCAP file (starts with {magic!r})")
        pos = 8
        rep.bytes_recovered = pos
        # a chunk is turned into a block once the MessageIndex records after it are read
        pending: tuple[bytes, int, int, list[bytes]] | None = None
        while True:
            hdr = f.read(9)
            if not hdr:
                self._fail(pos, f"file ends at byte {pos} without a footer "
                                "(recorder killed or file truncated)")
                break
            if len(hdr) < 9:
                self._fail(pos, f"truncated record header at byte {pos}")
                break
            op, ln = _REC_HDR.unpack(hdr)
            what = _OPNAMES.get(op, f"opcode 0x{op:02x}")
            remain = None if size is None else size - pos - 9
            if ln > _MAX_RECORD or (remain is not None and ln > remain):
                self._fail(pos, f"{what} record at byte {pos} declares {ln} bytes but "
                                + (f"only {remain} remain (truncated)" if remain is not None
                                   and ln <= _MAX_RECORD else "that is implausible (corrupt)"))
                break
            if op == Opcode.CHUNK and not self.decompress:
                self._skip(f, ln)
                pos += 9 + ln
                rep.bytes_recovered = pos
                continue
            body = f.read(ln)
            if len(body) < ln:
                self._fail(pos, f"{what} record at byte {pos} declares {ln} bytes but only "
                                f"{len(body)} remain (truncated)")
                break
            if op == Opcode.MESSAGE_INDEX and pending is not None:
                pending[3].append(body)
                pos += 9 + ln
                rep.bytes_recovered = pos
                continue
            if pending is not None:
                block = self._settle(pending)
                pending = None
                if block is not None:
                    yield block
                if rep.error is not None:
                    break
            block = None
            try:
                if op == Opcode.CHUNK:
                    pending = (self._decompress(body), pos, ln, [])
                elif op == Opcode.MESSAGE:
                    if ln < 22:
                        raise _BadRecord(f"message record of {ln} bytes (< 22)")
                    block = _Block(hdr + body, [0])
                else:
                    self._record(op, body)
            except _BadRecord as exc:
                if op == Opcode.CHUNK and self.skip_bad_chunks:
                    self._skip_chunk(pos, exc)
                    pos += 9 + ln
                    rep.bytes_recovered = pos
                    continue
                self._fail(pos, f"{what} record at byte {pos}: {exc}")
                break
            pos += 9 + ln
            rep.bytes_recovered = pos
            if block is not None:
                self._count(block)
                yield block
            if (op == Opcode.METADATA and self.stop_at_metadata is not None
                    and self.metadata[-1].name == self.stop_at_metadata):
                self._stopped_early = True
                break
            if op == Opcode.FOOTER:
                tail = f.read(8)
                if tail != _MAGIC:
                    self._fail(pos, f"footer at byte {pos - 9 - ln} not followed by the "
                                    "closing magic")
                    break
                rep.footer_present = True
                rep.bytes_recovered = pos + 8
                break
        if pending is not None:
            error = rep.error, rep.error_offset
            rep.error = rep.error_offset = None
            block = self._settle(pending)
            if rep.error is None:  # keep the error that stopped the loop
                rep.error, rep.error_offset = error
            if block is not None:
                yield block

    def _skip_chunk(self, pos: int, exc: Exception) -> None:
        self.report.chunks_skipped += 1
        self.report.skipped.append((pos, str(exc)))
        _log.warning("%s: skipping chunk at byte %d: %s", self.report.path, pos, exc)

    def _settle(self, pending: tuple[bytes, int, int, list[bytes]]) -> _Block | None:
        """Block of a decompressed chunk (via its message indexes, else by scanning)."""
        out, pos, ln, indexes = pending
        try:
            block = self._indexed_block(out, indexes) if indexes else None
            if block is None:
                block = self._scan_block(out)
        except _BadRecord as exc:
            if self.skip_bad_chunks:
                self._skip_chunk(pos, exc)
                return None
            self._fail(pos, f"chunk record at byte {pos}: {exc}")
            self.report.bytes_recovered = pos
            return None
        self.report.chunks_recovered += 1
        if block is not None:
            self._count(block)
        return block

    @staticmethod
    def _skip(f: IO[bytes], n: int) -> None:
        try:
            if f.seekable():
                f.seek(n, os.SEEK_CUR)
                return
        except (AttributeError, OSError):
            pass
        while n > 0:
            got = len(f.read(min(n, 1 << 20)))
            if not got:
                return
            n -= got

    def _record(self, op: int, body: bytes) -> None:
        if op == Opcode.SCHEMA:
            s = _parse(Schema, body, "schema")
            self.schemas[s.id] = s
        elif op == Opcode.CHANNEL:
            c = _parse(Channel, body, "channel")
            if c.schema_id != 0 and c.schema_id not in self.schemas:
                raise _BadRecord(f"channel {c.id} ({c.topic!r}) refers to unknown schema "
                                 f"{c.schema_id}")
            self.channels[c.id] = c
        elif op == Opcode.METADATA:
            self.metadata.append(_parse(Metadata, body, "metadata"))
        elif op == Opcode.STATISTICS:
            self.statistics = _parse(Statistics, body, "statistics")
            self.report.summary_present = True
        elif op == Opcode.FOOTER:
            _parse(Footer, body, "footer")

    @staticmethod
    def _decompress(body: bytes) -> bytes:
        """Records of a chunk record's body, decompressed and CRC-checked."""
        if len(body) < 40:
            raise _BadRecord(f"chunk record of {len(body)} bytes (< 40)")
        _start, _end, usize, crc, clen = _CHUNK_HDR.unpack_from(body, 0)
        if 40 + clen > len(body):
            raise _BadRecord(f"compression name length {clen} runs past the record")
        try:
            comp = body[32:32 + clen].decode("utf-8")
        except UnicodeDecodeError:
            raise _BadRecord("compression name is not UTF-8") from None
        dlen = _U64(body, 32 + clen)[0]
        d0 = 40 + clen
        if d0 + dlen != len(body):
            raise _BadRecord(f"chunk data length {dlen} does not match the record")
        data = body[d0:]
        try:
            if comp == "":
                out = data
            elif comp == "zstd" and _zstd is not None:
                out = _zstd.ZstdDecompressor().decompress(data, max_output_size=usize)
            elif comp == "lz4" and _lz4 is not None:
                out = _lz4.decompress(data)
            else:
                raise _BadRecord(f"unsupported chunk compression {comp!r}")
        except _BadRecord:
            raise
        except Exception as exc:
            raise _BadRecord(f"{comp} decompression failed ({exc})") from None
        if len(out) != usize:
            raise _BadRecord(f"chunk decompresses to {len(out)} bytes, header says {usize}")
        if crc and zlib.crc32(out) != crc:
            raise _BadRecord(f"chunk CRC mismatch (stored 0x{crc:08x}, "
                             f"computed 0x{zlib.crc32(out):08x})")
        return out

    def _scan_records(self, out: bytes, off: int, stop: int, messages: list[int] | None) -> None:
        """Walk the records of out[off:stop]; register schemas/channels; collect message offsets.

        With ``messages=None`` a message record raises ``_IndexIncomplete``.
        """
        append = messages.append if messages is not None else None
        try:
            while off < stop:
                op = out[off]
                ln = _U64(out, off + 1)[0]
                end = off + 9 + ln
                if end > stop:
                    raise _BadRecord(f"record at chunk byte {off} runs past the chunk end")
                if op == 5:  # Opcode.MESSAGE
                    if append is None:
                        raise _IndexIncomplete
                    if ln < 22:
                        raise _BadRecord(f"message record of {ln} bytes (< 22)")
                    append(off)
                elif op == 3 or op == 4:
                    self._record(op, out[off + 9:end])
                off = end
        except struct.error:
            raise _BadRecord(f"record header at chunk byte {off} runs past the chunk end") from None

    def _scan_block(self, out: bytes) -> _Block | None:
        offs: list[int] = []
        self._scan_records(out, 0, len(out), offs)
        return _Block(out, offs) if offs else None

    def _indexed_block(self, out: bytes, indexes: list[bytes]) -> _Block | None:
        """Block from the chunk's MessageIndex records, vectorised.

        Checked: each entry points at a message record of its channel, the
        messages do not overlap, and the bytes between them hold only
        schema/channel records (so no message is missing). None if any check
        fails (the caller then scans the chunk).
        """
        n = len(out)
        parts, chans = [], []
        for body in indexes:
            if len(body) < 6:
                return None
            cid, rlen = struct.unpack_from("<HI", body, 0)
            if rlen % 16 or 6 + rlen > len(body):
                return None
            entries = np.frombuffer(body, dtype="<u8", count=rlen // 8, offset=6)
            parts.append(entries[1::2])
            chans.append(np.full(rlen // 16, cid, dtype=np.uint16))
        if not parts:
            return None
        offs_u = np.concatenate(parts)
        if not offs_u.size or int(offs_u.max()) > n - 31:
            return None
        offs = offs_u.astype(np.int64)
        if len(parts) > 1:
            order = np.argsort(offs, kind="stable")
            offs = offs[order]
            chan = np.concatenate(chans)[order]
        else:
            chan = chans[0]
            if offs.size > 1 and (offs[1:] <= offs[:-1]).any():
                return None
        u8 = np.frombuffer(out, dtype=np.uint8)
        rec = _gather(u8, offs, 31, np.uint8).view(_MSG_REC_DT)[:, 0]
        if (rec["op"] != 5).any() or (rec["cid"] != chan).any():
            return None
        lens = rec["len"]
        if int(lens.max()) > n or int(lens.min()) < 22:
            return None
        ends = offs + 9 + lens.astype(np.int64)
        if ends[-1] > n or (offs[1:] < ends[:-1]).any():
            return None
        prev = np.concatenate(([0], ends))
        nxt = np.concatenate((offs, [n]))
        gaps = np.flatnonzero(nxt > prev)
        try:
            for a, b in zip(prev[gaps].tolist(), nxt[gaps].tolist()):
                self._scan_records(out, a, b, None)
        except (_IndexIncomplete, _BadRecord):
            return None
        return _Block(out, offs, rec)

    def _count(self, block: _Block) -> None:
        rep = self.report
        n = len(block.offs)
        if not n:
            return
        rep.messages_recovered += n
        lo, hi = int(block.log_times.min()), int(block.log_times.max())
        if rep.first_log_time_ns is not None:
            lo, hi = min(lo, rep.first_log_time_ns), max(hi, rep.last_log_time_ns)
        rep.first_log_time_ns, rep.last_log_time_ns = lo, hi
        counts = np.bincount(block.cids)
        for cid in np.flatnonzero(counts).tolist():
            self._cid_counts[cid] = self._cid_counts.get(cid, 0) + int(counts[cid])

    def _finish(self, done: bool = True) -> None:
        rep = self.report
        topic_counts: dict[str, int] = {}
        for cid, count in self._cid_counts.items():
            ch = self.channels.get(cid)
            name = ch.topic if ch is not None else f"<unknown channel {cid}>"
            topic_counts[name] = topic_counts.get(name, 0) + count
        rep.topic_counts = topic_counts
        if self.statistics is not None:
            rep.messages_expected = self.statistics.message_count
        rep.complete = (rep.error is None and rep.footer_present and rep.summary_present
                        and rep.chunks_skipped == 0
                        and rep.messages_expected == rep.messages_recovered)
        if rep.error is None and rep.footer_present and not rep.complete:
            rep.error = (f"file closed but recovered {rep.messages_recovered} messages of "
                         f"{rep.messages_expected} in its statistics" if rep.summary_present
                         else "file has a footer but no statistics")
        rep.finished = done
        if done and not rep.complete and not self.quiet and not self._stopped_early:
            _log.warning("%s", rep.describe())


def _topic_channels(scanner: _Scanner, topics: set[str] | None) -> dict[int, Channel]:
    return {cid: ch for cid, ch in scanner.channels.items()
            if topics is None or ch.topic in topics}


def read_messages(path: Any, topics: str | Sequence[str] | None = None, *,
                  report: ReadReport | None = None,
                  skip_bad_chunks: bool = False) -> Iterator[tuple[str, str, int, Any]]:
    """Stream the messages of an MCAP file, decoded, robust to truncation and corruption.

    Parameters
    ----------
    path : str, os.PathLike or binary file object
        The file (a non-seekable stream works too).
    topics : str or sequence of str, optional
        Only these topics (default all).
    report : ReadReport, optional
        Filled in while reading; complete once the generator is exhausted.
    skip_bad_chunks : bool
        Skip a chunk whose framing is intact but whose content is corrupt
        (CRC, decompression) and go on, instead of stopping there.

    Yields
    ------
    topic : str
    msgtype : str
        ``pkg/msg/Type``.
    log_time_ns : int
        MCAP log time (ns).
    msg : object
        mcap_ros2's decoded message (attributes by field name), or the raw
        bytes for a channel that is not ROS 2 CDR.

    Notes
    -----
    Messages come in file order (for files written here, write order).
    Reading stops at the first unreadable record (or undecodable message);
    the report says why and what was recovered, and a warning is logged.
    """
    rep = report if report is not None else ReadReport()
    wanted = {topics} if isinstance(topics, str) else (None if topics is None else set(topics))
    scanner = _Scanner(path, rep, skip_bad_chunks=skip_bad_chunks)
    factory = _Ros2DecoderFactory()
    decoders: dict[int, Any] = {}
    blocks = scanner.blocks()
    for block in blocks:
        chans = _topic_channels(scanner, wanted)
        buf = block.buf
        for i, cid in enumerate(block.cids.tolist()):
            ch = chans.get(cid)
            if ch is None:
                continue
            schema = scanner.schemas.get(ch.schema_id)
            dec = decoders.get(cid)
            if dec is None:
                try:
                    dec = factory.decoder_for(ch.message_encoding, schema)
                except Exception as exc:
                    _stop_reading(rep, blocks, f"schema {schema.name!r} of {ch.topic!r} does "
                                               f"not parse: {type(exc).__name__}: {exc}")
                    return
                dec = dec if dec is not None else bytes
                decoders[cid] = dec
            d0 = int(block.data_off[i])
            data = buf[d0:d0 + int(block.data_len[i])]
            try:
                msg = dec(data)
            except Exception as exc:
                _stop_reading(rep, blocks, f"message on {ch.topic!r} (log time "
                                           f"{int(block.log_times[i])} ns) does not decode: "
                                           f"{type(exc).__name__}: {exc}")
                return
            msgtype = schema.name if schema is not None else ""
            yield ch.topic, msgtype, int(block.log_times[i]), msg


def _stop_reading(rep: ReadReport, blocks: Any, error: str) -> None:
    """End a read at an undecodable message (its framing was fine: no byte offset)."""
    blocks.close()
    rep.error, rep.error_offset = error, None
    rep.complete, rep.finished = False, True
    _log.warning("%s", rep.describe())


def _frames(rows: np.ndarray, slen: np.ndarray) -> np.ndarray:
    """Object array of the frame_id strings of CDR `rows` (chars at 16, length incl. NUL)."""
    out = np.empty(rows.shape[0], dtype=object)
    for length in np.unique(slen).tolist():
        sel = np.flatnonzero(slen == length) if out.size > 1 else np.zeros(1, dtype=np.int64)
        if length <= 1:
            out[sel] = ""
            continue
        raw = rows[sel, 16:15 + length]
        if (raw == raw[0]).all():
            out[sel] = raw[0].tobytes().decode("utf-8", "replace")
            continue
        strs = np.ascontiguousarray(raw).view(f"S{length - 1}")[:, 0]
        uniq, inv = np.unique(strs, return_inverse=True)
        # np.unique on bytes drops trailing NULs; the CDR string has none (length incl. NUL)
        names = np.array([u.decode("utf-8", "replace") for u in uniq], dtype=object)
        out[sel] = names[inv]
    return out


def _fast_ok(scanner: _Scanner, ch: Channel, msgtype: str) -> bool:
    schema = scanner.schemas.get(ch.schema_id)
    if schema is None or ch.message_encoding != "cdr" or schema.encoding != "ros2msg":
        return False
    try:
        theirs = _definition_sections(schema.name, schema.data.decode("utf-8"))
    except UnicodeDecodeError:
        return False
    return all(theirs.get(k) == v for k, v in _SECTIONS[msgtype].items())


class _ArrayBuilder:
    """Collects message payloads of one topic, decodes them in vectorised batches."""

    BATCH = 1 << 16

    def __init__(self, msgtype: str, path: str):
        self.imu = msgtype == IMU_TYPE
        self.width = 12 if self.imu else 3
        self.body = 296 if self.imu else 24  # bytes from the first double to the end
        self.path = path
        self.n = 0
        self._pending: dict[int, list[tuple[np.ndarray, np.ndarray]]] = {}  # len -> rows, idx
        self._pending_n = 0
        self._slow: list[tuple[int, bytes, Any]] = []
        self.idx: list[np.ndarray] = []
        self.head: list[np.ndarray] = []
        self.vals: list[np.ndarray] = []
        self.frames: list[np.ndarray] = []
        self.log: list[np.ndarray] = []
        self.pub: list[np.ndarray] = []

    def add(self, block: _Block, sel: np.ndarray, decoders: dict[int, Any] | None) -> None:
        """Queue messages `sel` of `block`; `decoders` (cid -> decoder) forces the slow path."""
        m = sel.size
        gidx = np.arange(self.n, self.n + m, dtype=np.int64)
        self.n += m
        self.log.append(block.log_times[sel].astype(np.int64))
        self.pub.append(block.publish_times[sel].astype(np.int64))
        d0, dl = block.data_off[sel], block.data_len[sel]
        if decoders is not None:
            cids = block.cids[sel].tolist()
            for j in range(m):
                a = int(d0[j])
                self._slow.append((int(gidx[j]), block.buf[a:a + int(dl[j])], decoders[cids[j]]))
            return
        lengths = np.unique(dl).tolist() if m > 1 else [int(dl[0])]
        for length in lengths:
            rows_sel = np.flatnonzero(dl == length) if len(lengths) > 1 else slice(None)
            starts = d0[rows_sel]
            rows = _gather(block.u8, starts, length, np.uint8) if length else \
                np.zeros((starts.size, 0), dtype=np.uint8)
            self._pending.setdefault(length, []).append((rows, gidx[rows_sel]))
            self._pending_n += starts.size
        if self._pending_n >= self.BATCH:
            self._decode_pending()

    def _decode_pending(self) -> None:
        for length, parts in self._pending.items():
            rows = np.concatenate([p[0] for p in parts]) if len(parts) > 1 else parts[0][0]
            gidx = np.concatenate([p[1] for p in parts]) if len(parts) > 1 else parts[0][1]
            self._decode_rows(length, rows, gidx)
        self._pending.clear()
        self._pending_n = 0

    def _decode_rows(self, length: int, rows: np.ndarray, gidx: np.ndarray) -> None:
        n = rows.shape[0]
        ok = np.zeros(n, dtype=bool)
        if length >= 16:
            ok = (rows[:, 0] == 0) & (rows[:, 1] == 1)  # plain CDR, little endian
        head = rows[:, 4:16] if length >= 16 else np.zeros((n, 12), dtype=np.uint8)
        h = np.ascontiguousarray(head).view("<u4")
        sec = h[:, 0].view("<i4").astype(np.int64)
        nsec = h[:, 1].astype(np.int64)
        slen = h[:, 2].astype(np.int64)
        dstart = 4 + ((12 + slen + 7) // 8) * 8
        ok &= (dstart + self.body <= length) & (16 + slen <= length)
        bad = np.flatnonzero(~ok)
        if bad.size:
            for j in bad.tolist():
                self._slow.append((int(gidx[j]), rows[j].tobytes(), None))
            keep = np.flatnonzero(ok)
            rows, gidx, sec, nsec, slen, dstart = (a[keep] for a in
                                                  (rows, gidx, sec, nsec, slen, dstart))
        if not rows.shape[0]:
            return
        first = 104 if self.imu else 0
        vals = np.empty((rows.shape[0], self.width), dtype=np.float64)
        for d in np.unique(dstart).tolist():
            sel = dstart == d
            block = rows[sel, d + first:d + first + 8 * self.width] if not sel.all() else \
                rows[:, d + first:d + first + 8 * self.width]
            vals[sel] = np.ascontiguousarray(block).view("<f8")
        self.idx.append(gidx)
        self.head.append(sec * _NS + nsec)
        self.vals.append(vals)
        self.frames.append(_frames(rows, slen))

    def finish(self, default_decoder: Any) -> dict[str, np.ndarray]:
        self._decode_pending()
        n = self.n
        t = np.zeros(n, dtype=np.int64)
        vals = np.zeros((n, self.width), dtype=np.float64)
        frames = np.empty(n, dtype=object)
        for gidx, head, v, fr in zip(self.idx, self.head, self.vals, self.frames):
            t[gidx], vals[gidx], frames[gidx] = head, v, fr
        for j, data, dec in self._slow:  # mcap_ros2's dynamic decoder
            try:
                msg = (dec or default_decoder)(data)
            except Exception as exc:
                raise ValueError(f"{self.path}: message #{j} of the topic does not decode: "
                                 f"{type(exc).__name__}: {exc}") from exc
            t[j] = msg.header.stamp.sec * _NS + msg.header.stamp.nanosec
            frames[j] = msg.header.frame_id
            if self.imu:
                w = msg.angular_velocity
                vals[j] = [w.x, w.y, w.z, *msg.angular_velocity_covariance]
            else:
                v = msg.vector
                vals[j] = [v.x, v.y, v.z]
        out = {"t_ns": t,
               "log_time_ns": np.concatenate(self.log) if self.log else np.zeros(0, np.int64),
               "publish_time_ns": (np.concatenate(self.pub) if self.pub
                                   else np.zeros(0, np.int64)),
               "frame_id": frames}
        if self.imu:
            out["angular_velocity"] = np.ascontiguousarray(vals[:, :3])
            out["covariance"] = np.ascontiguousarray(vals[:, 3:])
        else:
            out["xyz"] = vals
        return out


def _read_arrays(path: Any, topic: str, msgtype: str, report: ReadReport | None,
                 skip_bad_chunks: bool) -> dict[str, np.ndarray]:
    rep = report if report is not None else ReadReport()
    scanner = _Scanner(path, rep, skip_bad_chunks=skip_bad_chunks)
    builder = _ArrayBuilder(msgtype, rep.path)
    factory = _Ros2DecoderFactory()
    default_decoder = None
    known: dict[int, Any] = {}  # cid -> None (fast path) or a decoder (slow path)
    seen_topic = False
    target = np.zeros(0, dtype=np.uint16)
    for block in scanner.blocks():
        if len(known) != sum(1 for ch in scanner.channels.values() if ch.topic == topic):
            for cid, ch in scanner.channels.items():
                if ch.topic != topic or cid in known:
                    continue
                schema = scanner.schemas.get(ch.schema_id)
                name = schema.name if schema is not None else "<no schema>"
                if name.replace("/msg/", "/") != msgtype.replace("/msg/", "/"):
                    raise ValueError(f"topic {topic!r} in {rep.path} carries {name!r}, "
                                     f"not {msgtype!r}")
                dec = factory.decoder_for(ch.message_encoding, schema)
                if dec is None:
                    raise ValueError(f"topic {topic!r} in {rep.path} is not ROS 2 CDR "
                                     f"(message encoding {ch.message_encoding!r}, schema "
                                     f"encoding {schema.encoding!r})")
                default_decoder = default_decoder or dec
                known[cid] = None if _fast_ok(scanner, ch, msgtype) else dec
            target = np.fromiter(known, dtype=np.uint16)
            seen_topic = True
        if not target.size:
            continue
        cids = block.cids
        if target.size == 1:
            sel = np.flatnonzero(cids == target[0])
        else:
            sel = np.flatnonzero(np.isin(cids, target))
        if not sel.size:
            continue
        slow = {c: d for c, d in known.items() if d is not None}
        if not slow:
            builder.add(block, sel, None)
        else:
            is_slow = np.isin(cids[sel], np.fromiter(slow, dtype=np.uint16))
            # keep file order: split the block into runs of one kind
            edges = np.flatnonzero(np.diff(is_slow.astype(np.int8))) + 1
            for run in np.split(sel, edges):
                if not run.size:
                    continue
                builder.add(block, run, slow if cids[run[0]] in slow else None)
    if not seen_topic and rep.complete:
        present = sorted({ch.topic for ch in scanner.channels.values()})
        raise LookupError(f"topic {topic!r} not found in {rep.path} (topics: {present})")
    return builder.finish(default_decoder)


def read_imu_arrays(path: Any, topic: str = TOPIC_IMU, *, report: ReadReport | None = None,
                    skip_bad_chunks: bool = False) -> dict[str, np.ndarray]:
    """Decode every ``sensor_msgs/msg/Imu`` of `topic` into numpy arrays (fast path).

    Parameters
    ----------
    path : str, os.PathLike or binary file object
    topic : str
    report : ReadReport, optional
        Filled in (see :func:`read_messages`).
    skip_bad_chunks : bool
        See :func:`read_messages`.

    Returns
    -------
    dict
        ``t_ns`` (n,) int64 header stamps (ns); ``log_time_ns``,
        ``publish_time_ns`` (n,) int64 (ns); ``angular_velocity`` (n, 3)
        float64 (rad/s); ``covariance`` (n, 9) float64 row-major
        ((rad/s)^2); ``frame_id`` (n,) object array of str. File order.

    Raises
    ------
    LookupError
        A complete file has no channel of that topic (an incomplete one gives
        empty arrays: the topic may have been in the lost part).
    ValueError
        The topic carries another type, or a message does not decode.
    """
    return _read_arrays(path, topic, IMU_TYPE, report, skip_bad_chunks)


def read_vector3_arrays(path: Any, topic: str, *, report: ReadReport | None = None,
                        skip_bad_chunks: bool = False) -> dict[str, np.ndarray]:
    """Decode every ``geometry_msgs/msg/Vector3Stamped`` of `topic` into numpy arrays.

    Returns
    -------
    dict
        ``t_ns``, ``log_time_ns``, ``publish_time_ns`` (n,) int64 (ns);
        ``xyz`` (n, 3) float64 in the topic's unit; ``frame_id`` (n,) object.

    Raises
    ------
    LookupError, ValueError
        As :func:`read_imu_arrays`.
    """
    return _read_arrays(path, topic, VECTOR3_STAMPED_TYPE, report, skip_bad_chunks)


def read_metadata(path: Any, name: str = METADATA_NAME) -> dict[str, Any]:
    """The run description stored by :class:`McapRecorder`, decoded.

    Streams the top-level records (chunks are skipped, not decompressed) up
    to the first Metadata record named `name`; works on truncated files.

    Returns
    -------
    dict
        As given to the recorder (nested), plus ``gyro_sim_version``.

    Raises
    ------
    LookupError
        The file has no such record (or lost it).
    """
    rep = ReadReport()
    scanner = _Scanner(path, rep, decompress=False, stop_at_metadata=name, quiet=True)
    for _ in scanner.blocks():
        pass
    for record in scanner.metadata:
        if record.name == name:
            return unflatten_metadata(record.metadata)
    raise LookupError(f"no metadata record named {name!r} in {rep.path}"
                      + ("" if rep.error is None else f" ({rep.error})"))


def list_topics(path: Any) -> dict[str, str]:
    """``{topic: msgtype}`` of every channel in the file.

    Uses the summary of a complete file; otherwise streams the file (works on
    truncated files: the channels of the recovered chunks).
    """
    rep = ReadReport()
    scanner = _Scanner(path, rep, quiet=True)
    if not scanner.probe_channels():
        for _ in scanner.blocks():
            pass
    out = {}
    for ch in scanner.channels.values():
        schema = scanner.schemas.get(ch.schema_id)
        out[ch.topic] = schema.name if schema is not None else ""
    return out
