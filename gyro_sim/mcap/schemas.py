"""Topics, message types and their ``ros2msg`` schemas, as ``ros2 bag record`` stores them.

Topics (SI units)
-----------------
* :data:`TOPIC_ANGULAR_RATE_CMD` ``/angular_rate_cmd``,
  ``geometry_msgs/msg/Vector3Stamped``: commanded body rate x, y, z (rad/s).
* :data:`TOPIC_IMU` ``/imu``, ``sensor_msgs/msg/Imu``: the published rate
  estimate (rad/s) and its covariance ((rad/s)^2); no orientation
  (covariance[0] = -1, REP-145), and no acceleration unless the node's
  accelerometer channel is on (``accel_model``; then the measured specific
  force, m/s^2, and its covariance).
* :data:`TOPIC_TRUE_RATE` ``/gyro_sim/true_rate``: true body rate (rad/s).
* :data:`TOPIC_RATE_I` ``/gyro_sim/rate_i``: in-phase (rate) channel, the
  demodulated rate *before* the error model (rad/s).
* :data:`TOPIC_QUADRATURE` ``/gyro_sim/quadrature``: quadrature channel (rad/s).
* :data:`TOPIC_DRIVE_AMPLITUDE` ``/gyro_sim/drive_amplitude``: drive amplitude (m).
* :data:`TOPIC_DIAGNOSTICS` ``/diagnostics``, ``diagnostic_msgs/msg/DiagnosticArray``.

The four ``/gyro_sim/*`` topics are ``geometry_msgs/msg/Vector3Stamped`` with
x, y, z = the three gyro axes.

Schemas
-------
The ``.msg`` texts of the types used are the ROS 2 Jazzy files, verbatim, kept
as package data in ``gyro_sim/mcap/msg/<pkg>__<Type>.msg`` (rosidl's
``pkg__Type`` spelling: one flat directory) and loaded into :data:`MSG_TEXTS`
(keys ``pkg/Type``). A schema record (encoding ``ros2msg``, name
``pkg/msg/Type``) holds the *full concatenated* definition exactly as rosbag2's
``LocalMessageDefinitionSource`` builds it: the top-level text, then for each
dependency, depth first in sorted order, ``"\\n"``, a line of 80 ``=``,
``MSG: pkg/Type`` and that type's text (:func:`full_message_definition`).
"""
from __future__ import annotations

import re
from importlib import resources
from typing import Mapping

__all__ = [
    "TOPIC_ANGULAR_RATE_CMD", "TOPIC_IMU", "TOPIC_TRUE_RATE", "TOPIC_RATE_I",
    "TOPIC_QUADRATURE", "TOPIC_DRIVE_AMPLITUDE", "TOPIC_DIAGNOSTICS", "TOPIC_TYPES",
    "TOPIC_TEMPERATURE", "TOPIC_LINEAR_ACCELERATION",
    "IMU_TYPE", "VECTOR3_STAMPED_TYPE", "DIAGNOSTIC_ARRAY_TYPE", "MSG_TEXTS",
    "MESSAGE_DEFINITIONS", "full_message_definition", "normalize_msgtype", "load_msg_texts",
]

#: commanded body rate, x y z (rad/s)
TOPIC_ANGULAR_RATE_CMD = "/angular_rate_cmd"
#: the product: rate estimate (rad/s) + covariance ((rad/s)^2)
TOPIC_IMU = "/imu"
#: true body rate per axis (rad/s)
TOPIC_TRUE_RATE = "/gyro_sim/true_rate"
#: in-phase (rate) channel per axis, before the error model (rad/s)
TOPIC_RATE_I = "/gyro_sim/rate_i"
#: quadrature channel per axis, in rate units (rad/s)
TOPIC_QUADRATURE = "/gyro_sim/quadrature"
#: drive-mode amplitude per axis (m)
TOPIC_DRIVE_AMPLITUDE = "/gyro_sim/drive_amplitude"
#: emulator status
TOPIC_DIAGNOSTICS = "/diagnostics"
#: environment of a run, recorded when it has one (not in :data:`TOPIC_TYPES`, the standard set):
#: the device and ambient temperature (K) as ``x`` and ``y`` of a ``Vector3Stamped`` (``z`` = 0)
TOPIC_TEMPERATURE = "/gyro_sim/temperature"
#: the body-frame specific force the device felt (m/s^2), ``Vector3Stamped``
TOPIC_LINEAR_ACCELERATION = "/gyro_sim/linear_acceleration"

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

#: package-data directory of the ``.msg`` files (inside the ``gyro_sim.mcap`` package)
MSG_DIR = "msg"


def load_msg_texts() -> dict[str, str]:
    """The ``.msg`` texts shipped in ``gyro_sim/mcap/msg``, keyed ``pkg/Type``.

    Read as bytes and decoded as UTF-8 (no newline translation: the schema
    records must hold the files byte for byte).

    Raises
    ------
    FileNotFoundError
        The package data is missing (an install that dropped ``mcap/msg/*.msg``).
    """
    folder = resources.files(__package__) / MSG_DIR
    out = {}
    for entry in sorted(folder.iterdir(), key=lambda e: e.name):
        name = entry.name
        if not name.endswith(".msg") or "__" not in name:
            continue
        pkg, _, typ = name[:-len(".msg")].partition("__")
        out[f"{pkg}/{typ}"] = entry.read_bytes().decode("utf-8")
    if not out:
        raise FileNotFoundError(f"no .msg files in {folder}: the gyro_sim package data is missing")
    return out


#: verbatim ``.msg`` texts of every type used (ROS 2 Jazzy), keyed ``pkg/Type``
MSG_TEXTS: dict[str, str] = load_msg_texts()

_DELIMITER = "=" * 80 + "\n"
# rosbag2's regex for field types in .msg text ("foo_msgs/Bar" in "foo_msgs/Bar[] bar")
_MSG_FIELD_TYPE_RE = re.compile(r"(?:^|\n)\s*([a-zA-Z0-9_/]+)(?:\[[^\]]*\])?\s+")
_PRIMITIVE_TYPES = frozenset({
    "bool", "byte", "char", "float32", "float64", "int8", "uint8", "int16", "uint16",
    "int32", "uint32", "int64", "uint64", "string", "wstring",
})
_MSGTYPE_RE = re.compile(r"^([A-Za-z][A-Za-z0-9_]*)/(?:msg/)?([A-Za-z][A-Za-z0-9_]*)$")


def normalize_msgtype(msgtype: str) -> str:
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
    root = normalize_msgtype(msgtype)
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


def definition_sections(schema_name: str, text: str) -> dict[str, tuple[str, ...]]:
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


#: normalised field lines per section of each standard definition (the fast readers' check)
SECTIONS = {t: definition_sections(t, d) for t, d in MESSAGE_DEFINITIONS.items()}

