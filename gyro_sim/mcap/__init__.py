"""MCAP recording of gyro_sim runs in the ROS 2 profile, without ROS.

Files follow what ``ros2 bag record -s mcap`` writes on ROS 2 Jazzy, so
``ros2 bag``, Foxglove, the ``mcap`` CLI and :mod:`rosbags` read them; nothing
here imports rclpy. One concept per module:

* :mod:`~gyro_sim.mcap.schemas`: topics, types, the ``.msg`` texts (package
  data, ``msg/*.msg``) and rosbag2's concatenated definitions;
* :mod:`~gyro_sim.mcap.qos`: the ``offered_qos_profiles`` channel metadata;
* :mod:`~gyro_sim.mcap.metadata`: the run description, one layout for every writer;
* :mod:`~gyro_sim.mcap.cdr`: vectorised CDR payloads of Imu and Vector3Stamped;
* :mod:`~gyro_sim.mcap.chunked`: the chunked record writer (same bytes as mcap's ``Writer``);
* :mod:`~gyro_sim.mcap.writer`: :class:`McapRecorder` (crash-safe chunking) and
  :func:`write_run`, the one function that writes a run;
* :mod:`~gyro_sim.mcap.reader`: the one tolerant streaming reader;
* :mod:`~gyro_sim.mcap.arrays`: whole topics decoded into numpy arrays.

Callers use the names re-exported here (``from gyro_sim import mcap as rec``).
"""
from gyro_sim.mcap.arrays import read_imu_arrays, read_vector3_arrays
from gyro_sim.mcap.metadata import (
                                    METADATA_NAME,
                                    METADATA_VERSION,
                                    RUN_KEYS,
                                    SOURCE_NODE,
                                    SOURCE_SIMULATE,
                                    SOURCE_SYNTH,
                                    VERSION_KEY,
                                    flatten_metadata,
                                    nest_dotted,
                                    run_metadata,
                                    unflatten_metadata,
)
from gyro_sim.mcap.qos import QOS_DEFAULT, QOS_SENSOR_DATA, TOPIC_QOS, offered_qos_profiles_yaml, qos_profile
from gyro_sim.mcap.reader import (
                                    ReadReport,
                                    SerializedMessage,
                                    list_topics,
                                    read_messages,
                                    read_metadata,
                                    read_serialized,
)
from gyro_sim.mcap.schemas import (
                                    DIAGNOSTIC_ARRAY_TYPE,
                                    IMU_TYPE,
                                    MESSAGE_DEFINITIONS,
                                    MSG_TEXTS,
                                    TOPIC_ANGULAR_RATE_CMD,
                                    TOPIC_DIAGNOSTICS,
                                    TOPIC_DRIVE_AMPLITUDE,
                                    TOPIC_IMU,
                                    TOPIC_LINEAR_ACCELERATION,
                                    TOPIC_QUADRATURE,
                                    TOPIC_RATE_I,
                                    TOPIC_TEMPERATURE,
                                    TOPIC_TRUE_RATE,
                                    TOPIC_TYPES,
                                    VECTOR3_STAMPED_TYPE,
                                    full_message_definition,
)
from gyro_sim.mcap.writer import LIBRARY, Diagnostics, ImuSeries, McapRecorder, Vector3Series, write_run

__all__ = [
    "TOPIC_ANGULAR_RATE_CMD", "TOPIC_IMU", "TOPIC_TRUE_RATE", "TOPIC_RATE_I",
    "TOPIC_QUADRATURE", "TOPIC_DRIVE_AMPLITUDE", "TOPIC_DIAGNOSTICS", "TOPIC_TYPES",
    "TOPIC_TEMPERATURE", "TOPIC_LINEAR_ACCELERATION",
    "IMU_TYPE", "VECTOR3_STAMPED_TYPE", "DIAGNOSTIC_ARRAY_TYPE", "MSG_TEXTS",
    "MESSAGE_DEFINITIONS", "full_message_definition",
    "QOS_SENSOR_DATA", "QOS_DEFAULT", "TOPIC_QOS", "qos_profile", "offered_qos_profiles_yaml",
    "METADATA_NAME", "METADATA_VERSION", "VERSION_KEY", "RUN_KEYS", "SOURCE_SIMULATE",
    "SOURCE_SYNTH", "SOURCE_NODE", "flatten_metadata", "unflatten_metadata", "nest_dotted",
    "run_metadata",
    "LIBRARY", "McapRecorder", "ImuSeries", "Vector3Series", "Diagnostics", "write_run",
    "ReadReport", "SerializedMessage", "read_serialized", "read_messages", "read_imu_arrays",
    "read_vector3_arrays", "read_metadata", "list_topics",
]
