"""The process environment a ROS command needs before rclpy is imported (``gyro-sim demo``, ``gyro-sim replay``).

Its own module so that the commands (:mod:`ros_node.replay`, :mod:`ros_node.demo`) and their parser
(:mod:`ros_node.cli`) each import it one way, without importing each other.
"""
from __future__ import annotations

import os
import sys

__all__ = ["ensure_ros_env"]


def ensure_ros_env() -> None:
    """Loopback-only discovery and a per-run DDS domain, unless the caller set them.

    Must run before rclpy is imported/initialised in this process.
    """
    os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    os.environ.setdefault("ROS_DOMAIN_ID", str(os.getpid() % 90 + 5))
    os.environ.setdefault("RMW_IMPLEMENTATION", "rmw_fastrtps_cpp")
    # a venv with the Jazzy wheels is its own ament prefix
    marker = os.path.join(sys.prefix, "share", "ament_index", "resource_index", "packages")
    paths = [p for p in os.environ.get("AMENT_PREFIX_PATH", "").split(os.pathsep) if p]
    if os.path.isdir(marker) and sys.prefix not in paths:
        os.environ["AMENT_PREFIX_PATH"] = os.pathsep.join([*paths, sys.prefix])
