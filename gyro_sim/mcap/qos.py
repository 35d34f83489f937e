"""Offered QoS of a channel, as rosbag2 Jazzy (metadata version 8) serialises it.

Every channel of a gyro_sim MCAP carries an ``offered_qos_profiles`` metadata
entry: a YAML sequence of QoS profiles with the numeric rmw enums, block
style, no trailing newline, exactly the text
``rosbag2_storage::serialize_rclcpp_qos_vector`` dumps with yaml-cpp
(:func:`offered_qos_profiles_yaml`). ``/imu`` is offered like
``qos_profile_sensor_data`` (best effort, keep last 5), every other topic
with the ROS default (reliable, keep last 10), see :data:`TOPIC_QOS`.
"""
from __future__ import annotations

from typing import Mapping, Sequence

from gyro_sim.mcap.schemas import TOPIC_IMU, TOPIC_TYPES
from gyro_sim.validation import choice, integer

__all__ = ["qos_profile", "QOS_SENSOR_DATA", "QOS_DEFAULT", "TOPIC_QOS", "offered_qos_profiles_yaml"]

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

    Raises
    ------
    gyro_sim.validation.ParameterError
        An unknown policy name, or a depth that is not an int >= 0.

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
    values = {fname: table[choice(fname, value, sorted(table))] for fname, value, table in tables}
    depth = integer("depth", depth, minimum=0)
    return {
        "history": values["history"], "depth": depth,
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

