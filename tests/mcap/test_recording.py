"""gyro_sim.mcap: MCAP in the ROS 2 profile, crash safety, robust and fast reading.

Files are checked with three independent readers (mcap + mcap_ros2, rosbags with
the Jazzy typestore, and the module's own fast path), against the installed
Jazzy .msg files, and byte for byte against mcap's own Writer.
"""
from __future__ import annotations

import json
import os
import re
import signal
import subprocess
import sys
import textwrap
import threading
import time
from pathlib import Path

import numpy as np
import pytest
import yaml
from mcap.data_stream import ReadDataStream
from mcap.reader import NonSeekingReader, SeekingReader, make_reader
from mcap.records import Chunk, Message
from mcap.stream_reader import breakup_chunk
from mcap.writer import CompressionType
from mcap.writer import Writer as McapWriter
from mcap_ros2._dynamic import serialize_dynamic
from mcap_ros2.decoder import DecoderFactory

from gyro_sim import __version__
from gyro_sim import mcap as R
from gyro_sim.mcap import cdr as C
from gyro_sim.validation import ParameterError

NS = 1_000_000_000
DT = NS // 400  # 400 Hz
REPO = Path(__file__).resolve().parents[2]
SHARE = Path(sys.prefix) / "share"
if not (SHARE / "sensor_msgs" / "msg" / "Imu.msg").exists():  # run from another interpreter
    SHARE = REPO / ".venv" / "share"
PRIMITIVES = {"bool", "byte", "char", "float32", "float64", "int8", "uint8", "int16", "uint16",
              "int32", "uint32", "int64", "uint64", "string", "wstring"}
VEC3_TOPICS = (R.TOPIC_ANGULAR_RATE_CMD, R.TOPIC_TRUE_RATE, R.TOPIC_RATE_I, R.TOPIC_QUADRATURE,
               R.TOPIC_DRIVE_AMPLITUDE)


# ----------------------------------------------------------------------------- helpers
def msg_file(short: str) -> Path:
    pkg, name = short.split("/")
    return SHARE / pkg / "msg" / f"{name}.msg"


def fields(text: str) -> list[str]:
    """Field and constant lines of one .msg text: comments and blank lines dropped."""
    out = []
    for line in text.splitlines():
        line = line.split("#", 1)[0].strip()
        if line:
            out.append(" ".join(line.split()))
    return out


def rosbag2_concatenation(root: str) -> str:
    """Independent rendition of rosbag2's LocalMessageDefinitionSource on the installed files."""
    regex = re.compile(r"(?:^|\n)\s*([a-zA-Z0-9_/]+)(?:\[[^\]]*\])?\s+")
    prims = {"bool", "byte", "char", "float32", "float64", "int8", "uint8", "int16", "uint16",
             "int32", "uint32", "int64", "uint64", "string", "wstring"}
    seen = set()

    def rec(short: str) -> str:
        text = msg_file(short).read_text()
        pkg = short.split("/")[0]
        deps = sorted({(t if "/" in t else f"{pkg}/{t}") for t in regex.findall(text)
                       if t not in prims})
        for dep in deps:
            if dep not in seen:
                seen.add(dep)
                text += "\n" + "=" * 80 + "\n" + f"MSG: {dep}\n" + rec(dep)
        return text

    pkg, _, name = root.split("/")
    return rec(f"{pkg}/{name}")


def cdr_decoder(msgtype: str):
    from mcap.records import Schema

    schema = Schema(id=1, name=msgtype, encoding="ros2msg",
                    data=R.MESSAGE_DEFINITIONS[msgtype].encode())
    return DecoderFactory().decoder_for("cdr", schema)


def imu_dict(sec, nsec, frame, av, cov):
    return {"header": {"stamp": {"sec": sec, "nanosec": nsec}, "frame_id": frame},
            "orientation": {"x": 0.0, "y": 0.0, "z": 0.0, "w": 1.0},
            "orientation_covariance": [-1.0] + [0.0] * 8,
            "angular_velocity": {"x": av[0], "y": av[1], "z": av[2]},
            "angular_velocity_covariance": list(cov),
            "linear_acceleration": {"x": 0.0, "y": 0.0, "z": 0.0},
            "linear_acceleration_covariance": [-1.0] + [0.0] * 8}


def imu_cdr(stamp, av, cov, frame="imu_link") -> bytes:
    """One Imu payload from the vectorised encoder (the writer's)."""
    _, sec, nsec = C.split_stamps([stamp])
    return C.imu_payloads(sec, nsec, np.reshape(av, (1, 3)), np.reshape(cov, (1, 9)),
                          frame)[0].tobytes()


def v3_cdr(stamp, xyz, frame="imu_link") -> bytes:
    _, sec, nsec = C.split_stamps([stamp])
    return C.vector3_stamped_payloads(sec, nsec, np.reshape(xyz, (1, 3)), frame)[0].tobytes()


def bits(a) -> np.ndarray:
    """float64 bit patterns, so that -0.0 != 0.0 and NaN payloads count."""
    return np.ascontiguousarray(np.asarray(a, dtype=np.float64)).view(np.int64)


def chunk_table(path: Path) -> list[tuple[int, int, int]]:
    """(chunk start offset, end of its message indexes, number of messages) per chunk."""
    out = []
    with open(path, "rb") as f:
        summary = SeekingReader(f).get_summary()
        for ci in summary.chunk_indexes:
            f.seek(ci.chunk_start_offset + 9)
            chunk = Chunk.read(ReadDataStream(f))
            n = sum(isinstance(r, Message) for r in breakup_chunk(chunk, validate_crc=True))
            out.append((ci.chunk_start_offset,
                        ci.chunk_start_offset + ci.chunk_length + ci.message_index_length, n))
    return out


META = {
    "seed": 1234,
    "seeds": {"noise": [1, 2, 3], "drive": 7},
    "parameters": {"rate_hz": 400.0, "q_drive": 1.2e4, "record": True, "name": "demo",
                   "numeric_string": "400", "empty": {}, "none": None,
                   "nested": {"deeper": {"v_bias_v": 2.5}}},
    "figures": {"rate_variance_rad2_s2": np.array([1e-6, 2e-6, 3e-6]),
                "scale": np.float64(0.5), "n": np.int64(3), "tuple": (1, 2),
                "error_model.white_rad2_s2": 1e-8, "back\\slash": "x"},
}
META_DECODED = {
    "seed": 1234,
    "seeds": {"noise": [1, 2, 3], "drive": 7},
    "parameters": {"rate_hz": 400.0, "q_drive": 1.2e4, "record": True, "name": "demo",
                   "numeric_string": "400", "empty": {}, "none": None,
                   "nested": {"deeper": {"v_bias_v": 2.5}}},
    "figures": {"rate_variance_rad2_s2": [1e-6, 2e-6, 3e-6], "scale": 0.5, "n": 3,
                "tuple": [1, 2], "error_model.white_rad2_s2": 1e-8, "back\\slash": "x"},
    "gyro_sim_version": __version__,
}


class Run:
    """What a recording fixture wrote (per topic, in order)."""

    def __init__(self):
        self.imu = []  # (stamp, av(3), cov(9), frame, log)
        self.vec = {t: [] for t in VEC3_TOPICS}  # (stamp, xyz, frame, log)
        self.diag = []  # (stamp, statuses, log)
        self._order = []  # (topic, log time) in write order

    def total(self) -> int:
        return len(self.imu) + sum(map(len, self.vec.values())) + len(self.diag)

    def order(self):
        """(topic, log_time) of every message in write order."""
        return self._order


def write_run(path: Path, seconds: float = 2.0, flush_period_s: float | None = 0.25,
              seed: int = 0, compression: str = "zstd", t0: int = 1_700_000_000 * NS) -> Run:
    rng = np.random.default_rng(seed)
    run = Run()
    order = run._order
    n = int(seconds * 400)
    with R.McapRecorder(path, META, flush_period_s=flush_period_s,
                        compression=compression) as rec:
        for i in range(n):
            stamp = t0 + i * DT
            log = stamp + 123_456  # receive time after the stamp
            cmd = rng.normal(size=3).tolist()
            rec.write_vector3_stamped(R.TOPIC_ANGULAR_RATE_CMD, stamp, cmd, "base_link", log)
            run.vec[R.TOPIC_ANGULAR_RATE_CMD].append((stamp, cmd, "base_link", log))
            order.append((R.TOPIC_ANGULAR_RATE_CMD, log))
            av = rng.normal(scale=0.3, size=3).tolist()
            cov = (np.diag(rng.uniform(1e-7, 1e-5, size=3)).ravel()).tolist()
            rec.write_imu(stamp, av, cov, "imu_link", log)
            run.imu.append((stamp, av, cov, "imu_link", log))
            order.append((R.TOPIC_IMU, log))
            for topic in VEC3_TOPICS[1:]:
                xyz = rng.normal(size=3).tolist()
                rec.write_vector3_stamped(topic, stamp, xyz, "imu_link", log)
                run.vec[topic].append((stamp, xyz, "imu_link", log))
                order.append((topic, log))
            if i % 200 == 0:
                statuses = [{"name": "gyro_sim: emulator", "level": "OK" if i < 400 else 1,
                             "message": f"step {i}", "hardware_id": "gyro0",
                             "values": {"f_drive_hz": 1234.5 + i, "locked": True, "mode": "pll"}},
                            {"name": "gyro_sim: real time", "level": 0, "message": "",
                             "hardware_id": "", "values": {}}]
                rec.write_diagnostics(stamp, statuses, log_time_ns=log)
                run.diag.append((stamp, statuses, log))
                order.append((R.TOPIC_DIAGNOSTICS, log))
    return run


@pytest.fixture(scope="module")
def recorded(tmp_path_factory):
    path = tmp_path_factory.mktemp("rec") / "run.mcap"
    run = write_run(path)
    return path, run


# ----------------------------------------------------------------------------- definitions
@pytest.mark.parametrize("short", sorted(R.MSG_TEXTS))
def test_embedded_msg_text_matches_installed_jazzy_file(short):
    installed = msg_file(short)
    assert installed.exists(), f"{installed} missing: Jazzy interface wheels not installed"
    text = installed.read_text()
    assert fields(R.MSG_TEXTS[short]) == fields(text), f"field list of {short} differs"
    assert R.MSG_TEXTS[short] == text, f"text of {short} differs from {installed}"


@pytest.mark.parametrize("msgtype", [R.IMU_TYPE, R.VECTOR3_STAMPED_TYPE, R.DIAGNOSTIC_ARRAY_TYPE])
def test_full_definition_is_rosbag2_concatenation(msgtype):
    full = R.MESSAGE_DEFINITIONS[msgtype]
    assert full == rosbag2_concatenation(msgtype)
    assert full == R.full_message_definition(msgtype.replace("/msg/", "/"))
    deps = re.findall(r"^={80}\nMSG: (\S+)$", full, flags=re.MULTILINE)
    expected = {
        R.IMU_TYPE: ["geometry_msgs/Quaternion", "geometry_msgs/Vector3", "std_msgs/Header",
                     "builtin_interfaces/Time"],
        R.VECTOR3_STAMPED_TYPE: ["geometry_msgs/Vector3", "std_msgs/Header",
                                 "builtin_interfaces/Time"],
        R.DIAGNOSTIC_ARRAY_TYPE: ["diagnostic_msgs/DiagnosticStatus", "diagnostic_msgs/KeyValue",
                                  "std_msgs/Header", "builtin_interfaces/Time"],
    }[msgtype]
    assert deps == expected
    # every section, comments aside, is the installed file's field list
    sections = re.split(r"^={80}\n", full, flags=re.MULTILINE)
    root = msgtype.replace("/msg/", "/")
    assert fields(sections[0]) == fields(msg_file(root).read_text())
    for dep, sec in zip(deps, sections[1:], strict=False):
        head, body = sec.split("\n", 1)
        assert head == f"MSG: {dep}"
        assert fields(body) == fields(msg_file(dep).read_text())


def test_definitions_agree_with_rosbags_jazzy_typestore():
    from rosbags.typesys import Stores, get_typestore

    ts = get_typestore(Stores.ROS2_JAZZY)
    for msgtype, full in R.MESSAGE_DEFINITIONS.items():
        theirs, _ = ts.generate_msgdef(msgtype, ros_version=2)

        def sections(text):
            out = {}
            for i, part in enumerate(re.split(r"^={80}\n", text, flags=re.MULTILINE)):
                lines = fields(part)
                name = msgtype.replace("/msg/", "/") if i == 0 else lines.pop(0)[5:]
                # type (package-qualified) and name of each field (rosbags drops default
                # values and qualifies every type), constants as they are
                pkg = name.split("/")[0]
                norm = []
                for ln in lines:
                    if "=" in ln:
                        norm.append(ln.replace(" = ", "="))
                        continue
                    typ, fname = ln.split()[:2]
                    base = typ.split("[")[0]
                    if "/" not in base and base not in PRIMITIVES:
                        typ = f"{pkg}/{typ}"
                    norm.append(f"{typ} {fname}")
                out[name] = norm
            return out

        assert sections(full) == sections(theirs), msgtype


def test_core_does_not_import_rclpy():
    code = "import sys, gyro_sim.mcap; print('rclpy' in sys.modules)"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         cwd=REPO, env={**os.environ, "PYTHONPATH": str(REPO)}, check=True)
    assert out.stdout.strip() == "False"


# ----------------------------------------------------------------------------- CDR
@pytest.mark.parametrize("frame", ["", "a", "ab", "abc", "imu", "imu_lin", "imu_link",
                                   "imu_link_", "abcdefghijklmno", "Gyro/ü-frame"])
def test_encoders_byte_identical_to_mcap_ros2(frame):
    """Every row of the vectorised payloads is mcap_ros2's serialisation of that message."""
    rng = np.random.default_rng(len(frame))
    enc_imu = serialize_dynamic(R.IMU_TYPE, R.MESSAGE_DEFINITIONS[R.IMU_TYPE])[R.IMU_TYPE]
    v3 = R.VECTOR3_STAMPED_TYPE
    enc_v3 = serialize_dynamic(v3, R.MESSAGE_DEFINITIONS[v3])[v3]
    stamps = [0, 1, NS - 1, 1_700_000_000 * NS + 123, -1, -NS - 7, (2**31 - 1) * NS]
    _, sec, nsec = C.split_stamps(stamps)
    av = rng.normal(size=(len(stamps), 3))
    cov = rng.normal(size=(len(stamps), 9))
    xyz = np.tile([-0.0, 5e-324, -1.7976931348623157e308], (len(stamps), 1))
    imu_rows = C.imu_payloads(sec, nsec, av, cov, frame)
    v3_rows = C.vector3_stamped_payloads(sec, nsec, xyz, frame)
    for k, stamp in enumerate(stamps):
        s_, ns_ = divmod(stamp, NS)
        assert (int(sec[k]), int(nsec[k])) == (s_, ns_)
        assert imu_rows[k].tobytes() == enc_imu(
            imu_dict(s_, ns_, frame, av[k].tolist(), cov[k].tolist())), (stamp, frame)
        assert imu_cdr(stamp, av[k], cov[k], frame) == imu_rows[k].tobytes()
        x = xyz[k].tolist()
        assert v3_rows[k].tobytes() == enc_v3(
            {"header": {"stamp": {"sec": s_, "nanosec": ns_}, "frame_id": frame},
             "vector": {"x": x[0], "y": x[1], "z": x[2]}}), (stamp, frame)


def test_imu_payload_follows_rep145():
    dec = cdr_decoder(R.IMU_TYPE)
    m = dec(imu_cdr(5 * NS + 6, [1.0, 2.0, 3.0], [0.1] * 9, "imu_link"))
    assert (m.header.stamp.sec, m.header.stamp.nanosec, m.header.frame_id) == (5, 6, "imu_link")
    assert m.orientation_covariance[0] == -1.0 and m.linear_acceleration_covariance[0] == -1.0
    assert (m.orientation.x, m.orientation.y, m.orientation.z, m.orientation.w) == (0, 0, 0, 1)
    assert (m.angular_velocity.x, m.angular_velocity.y, m.angular_velocity.z) == (1.0, 2.0, 3.0)
    assert m.angular_velocity_covariance == [0.1] * 9


# ----------------------------------------------------------------------------- file format
def test_mcap_profile_encodings_qos_and_values(recorded):
    path, run = recorded
    with open(path, "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        header = reader.get_header()
        assert header.profile == "ros2"
        assert header.library.startswith(f"gyro_sim/{__version__}")
        summary = reader.get_summary()
        schemas = {s.name: s for s in summary.schemas.values()}
        assert set(schemas) == {R.IMU_TYPE, R.VECTOR3_STAMPED_TYPE, R.DIAGNOSTIC_ARRAY_TYPE}
        for name, s in schemas.items():
            assert s.encoding == "ros2msg"
            assert s.data.decode() == R.MESSAGE_DEFINITIONS[name] == rosbag2_concatenation(name)
        chans = {c.topic: c for c in summary.channels.values()}
        assert set(chans) == set(R.TOPIC_TYPES)
        for topic, c in chans.items():
            assert c.message_encoding == "cdr"
            assert summary.schemas[c.schema_id].name == R.TOPIC_TYPES[topic]
            profiles = yaml.safe_load(c.metadata["offered_qos_profiles"])
            assert isinstance(profiles, list) and len(profiles) == 1
            p = profiles[0]
            policy = (p["reliability"], p["history"], p["depth"], p["durability"])
            if topic == R.TOPIC_IMU:  # best effort, keep last 5, volatile
                assert policy == (2, 1, 5, 2)
            else:  # reliable, keep last 10, volatile
                assert policy == (1, 1, 10, 2)
            assert p["deadline"] == p["lifespan"] == p["liveliness_lease_duration"] == \
                {"sec": 9223372036, "nsec": 854775807}
            assert p["liveliness"] == 1 and p["avoid_ros_namespace_conventions"] is False
        got = {t: [] for t in R.TOPIC_TYPES}
        order = []
        for schema, channel, message, m in reader.iter_decoded_messages(log_time_order=False):
            got[channel.topic].append((message.log_time, m))
            order.append((channel.topic, message.log_time))
    assert order == run.order()
    assert len(got[R.TOPIC_IMU]) == len(run.imu) == 800
    for (log, m), (stamp, av, cov, frame, wlog) in zip(got[R.TOPIC_IMU], run.imu, strict=False):
        assert log == wlog
        assert m.header.stamp.sec * NS + m.header.stamp.nanosec == stamp
        assert m.header.frame_id == frame
        assert [m.angular_velocity.x, m.angular_velocity.y, m.angular_velocity.z] == av
        assert list(m.angular_velocity_covariance) == cov
        assert m.orientation_covariance[0] == -1 and m.linear_acceleration_covariance[0] == -1
    for topic in VEC3_TOPICS:
        assert len(got[topic]) == len(run.vec[topic])
        for (log, m), (stamp, xyz, frame, wlog) in zip(got[topic], run.vec[topic], strict=False):
            assert log == wlog and m.header.frame_id == frame
            assert m.header.stamp.sec * NS + m.header.stamp.nanosec == stamp
            assert [m.vector.x, m.vector.y, m.vector.z] == xyz
    assert len(got[R.TOPIC_DIAGNOSTICS]) == len(run.diag) == 4
    for (log, m), (stamp, statuses, wlog) in zip(got[R.TOPIC_DIAGNOSTICS], run.diag, strict=False):
        assert log == wlog
        assert [s.name for s in m.status] == [s["name"] for s in statuses]
        for s, w in zip(m.status, statuses, strict=False):
            level = {"OK": 0}.get(w["level"], w["level"])
            assert s.level == level and s.message == w["message"]
            assert s.hardware_id == w["hardware_id"]
            assert {kv.key: kv.value for kv in s.values} == {k: str(v) for k, v in
                                                              w["values"].items()}


def test_rosbags_reads_same_values(recorded):
    from rosbags.highlevel import AnyReader
    from rosbags.interfaces import QosDurability, QosHistory, QosReliability
    from rosbags.typesys import Stores, get_typestore

    path, run = recorded
    jazzy = get_typestore(Stores.ROS2_JAZZY)
    got = {t: [] for t in R.TOPIC_TYPES}
    with AnyReader([path], default_typestore=jazzy) as reader:
        conns = {c.topic: c for c in reader.connections}
        assert {t: c.msgtype for t, c in conns.items()} == R.TOPIC_TYPES
        qos = conns[R.TOPIC_IMU].ext.offered_qos_profiles[0]
        assert qos.reliability == QosReliability.BEST_EFFORT
        assert qos.history == QosHistory.KEEP_LAST and qos.depth == 5
        assert qos.durability == QosDurability.VOLATILE
        qos = conns[R.TOPIC_TRUE_RATE].ext.offered_qos_profiles[0]
        assert qos.reliability == QosReliability.RELIABLE and qos.depth == 10
        assert reader.message_count == run.total()
        for conn, log, raw in reader.messages():
            # both with the bag's embedded definitions and with rosbags' own Jazzy types
            m = reader.deserialize(raw, conn.msgtype)
            m2 = jazzy.deserialize_cdr(raw, conn.msgtype)
            got[conn.topic].append((log, m, m2))
    for (log, m, m2), (stamp, av, cov, frame, wlog) in zip(got[R.TOPIC_IMU], run.imu, strict=True):
        for msg in (m, m2):
            assert log == wlog and msg.header.frame_id == frame
            assert msg.header.stamp.sec * NS + msg.header.stamp.nanosec == stamp
            assert [msg.angular_velocity.x, msg.angular_velocity.y, msg.angular_velocity.z] == av
            assert msg.angular_velocity_covariance.tolist() == cov
            assert msg.orientation_covariance[0] == -1.0
            assert msg.linear_acceleration_covariance[0] == -1.0
    for topic in VEC3_TOPICS:
        for (log, m, m2), (stamp, xyz, frame, wlog) in zip(got[topic], run.vec[topic], strict=True):
            for msg in (m, m2):
                assert log == wlog and msg.header.frame_id == frame
                assert [msg.vector.x, msg.vector.y, msg.vector.z] == xyz
    for (log, m, m2), (stamp, statuses, wlog) in zip(got[R.TOPIC_DIAGNOSTICS], run.diag,
                                                      strict=True):
        assert [s.name for s in m2.status] == [s["name"] for s in statuses]
        assert [s.values[0].value for s in m2.status if s.values] == \
            [str(s["values"]["f_drive_hz"]) for s in statuses if s["values"]]


def test_summary_statistics_and_indexes_on_close(recorded):
    path, run = recorded
    with open(path, "rb") as f:
        summary = SeekingReader(f).get_summary()
    assert summary is not None and summary.statistics is not None
    st = summary.statistics
    assert st.message_count == run.total()
    assert st.channel_count == 7 and st.schema_count == 3 and st.metadata_count == 1
    counts = {summary.channels[c].topic: n for c, n in st.channel_message_counts.items()}
    assert counts[R.TOPIC_IMU] == 800 and counts[R.TOPIC_DIAGNOSTICS] == 4
    assert st.message_start_time == run.order()[0][1]
    assert st.message_end_time == run.order()[-1][1]
    assert st.chunk_count == len(summary.chunk_indexes) >= 7  # 2 s in 0.25 s chunks
    assert all(ci.message_index_offsets for ci in summary.chunk_indexes)
    assert [m.name for m in summary.metadata_indexes] == ["gyro_sim"]
    # data section and chunk CRCs validate
    with open(path, "rb") as f:
        n = sum(1 for _ in NonSeekingReader(f, validate_crcs=True).iter_messages(
            log_time_order=False))
    assert n == run.total()
    rep = R.ReadReport()
    for _ in R.read_messages(path, topics=["/none"], report=rep):
        pass
    assert rep.complete and rep.footer_present and rep.summary_present and rep.error is None
    assert rep.messages_recovered == rep.messages_expected == run.total()
    assert rep.topic_counts[R.TOPIC_IMU] == 800 and rep.finished
    assert rep.bytes_lost == 0 and rep.messages_lost == 0


def test_flush_period_bounds_chunk_span(tmp_path):
    path = tmp_path / "f.mcap"
    with R.McapRecorder(path, flush_period_s=0.5) as rec:
        for i in range(400 * 6):
            rec.write_imu(i * DT, [0.0, 0.0, 0.0], [0.0] * 9)
    with open(path, "rb") as f:
        chunks = SeekingReader(f).get_summary().chunk_indexes
    spans = [c.message_end_time - c.message_start_time for c in chunks]
    assert len(chunks) >= 12  # 6 s in <= 0.5 s chunks
    assert max(spans) <= NS // 2, spans  # flush as soon as a chunk spans 0.5 s
    # without the time-based flush the whole run is one chunk
    with R.McapRecorder(tmp_path / "g.mcap", flush_period_s=None) as rec:
        for i in range(400 * 6):
            rec.write_imu(i * DT, [0.0, 0.0, 0.0], [0.0] * 9)
    with open(tmp_path / "g.mcap", "rb") as f:
        assert len(SeekingReader(f).get_summary().chunk_indexes) == 1


@pytest.mark.parametrize("compression,ctype", [("zstd", CompressionType.ZSTD),
                                               ("lz4", CompressionType.LZ4),
                                               ("none", CompressionType.NONE)])
def test_output_byte_identical_to_mcap_writer(tmp_path, compression, ctype):
    """Same calls through McapRecorder and through mcap's own Writer give the same bytes."""
    rng = np.random.default_rng(3)
    steps = []
    for i in range(700):
        stamp = 10 * NS + i * DT
        steps.append((R.TOPIC_IMU, R.IMU_TYPE, stamp + 5,
                      imu_cdr(stamp, rng.normal(size=3), rng.normal(size=9))))
        if i % 3 == 0:
            steps.append((R.TOPIC_TRUE_RATE, R.VECTOR3_STAMPED_TYPE, stamp + 7,
                          v3_cdr(stamp, rng.normal(size=3), "imu_link")))
    ours = tmp_path / "ours.mcap"
    with R.McapRecorder(ours, {"a": 1}, flush_period_s=None, chunk_size=20000,
                        compression=compression) as rec:
        for topic, msgtype, log, data in steps:
            rec.write_serialized(topic, msgtype, data, log)
    theirs = tmp_path / "theirs.mcap"
    with open(theirs, "wb") as f:
        w = McapWriter(f, chunk_size=20000, compression=ctype)
        w.start("ros2", R.LIBRARY)
        w.add_metadata("gyro_sim", R.flatten_metadata({"a": 1, "gyro_sim_version": __version__}))
        sids, cids, seq = {}, {}, {}
        for topic, msgtype, log, data in steps:
            if msgtype not in sids:
                sids[msgtype] = w.register_schema(msgtype, "ros2msg",
                                                  R.MESSAGE_DEFINITIONS[msgtype].encode())
            if topic not in cids:
                cids[topic] = w.register_channel(topic, "cdr", sids[msgtype], {
                    "offered_qos_profiles": R.offered_qos_profiles_yaml([R.TOPIC_QOS[topic]])})
                seq[topic] = 0
            w.add_message(cids[topic], log, data, log, seq[topic])
            seq[topic] += 1
        w.finish()
    a, b = ours.read_bytes(), theirs.read_bytes()
    with open(theirs, "rb") as f:
        assert len(SeekingReader(f).get_summary().chunk_indexes) > 3
    assert len(a) == len(b) and a == b


def test_qos_yaml_is_rosbag2_jazzy_text():
    expected = ("- history: 1\n  depth: 5\n  reliability: 2\n  durability: 2\n"
                "  deadline:\n    sec: 9223372036\n    nsec: 854775807\n"
                "  lifespan:\n    sec: 9223372036\n    nsec: 854775807\n"
                "  liveliness: 1\n"
                "  liveliness_lease_duration:\n    sec: 9223372036\n    nsec: 854775807\n"
                "  avoid_ros_namespace_conventions: false")
    assert R.offered_qos_profiles_yaml([R.QOS_SENSOR_DATA]) == expected
    two = R.offered_qos_profiles_yaml([R.QOS_DEFAULT, R.qos_profile("best_effort", 1)])
    assert yaml.safe_load(two) == [R.QOS_DEFAULT, R.qos_profile("best_effort", 1)]
    from rosbags.rosbag2.metadata import dump_qos_v8, parse_qos

    parsed = parse_qos(expected)
    assert parsed[0].depth == 5 and parsed[0].reliability.value == 2
    assert yaml.safe_load(dump_qos_v8(parsed)) == yaml.safe_load(expected)
    with pytest.raises(ValueError, match="reliability='sometimes'"):
        R.qos_profile(reliability="sometimes")
    with pytest.raises(ValueError, match="depth=-1"):
        R.qos_profile(depth=-1)


# ----------------------------------------------------------------------------- metadata
def test_metadata_round_trip(recorded):
    path, _ = recorded
    assert R.read_metadata(path) == META_DECODED
    with open(path, "rb") as f:
        records = list(SeekingReader(f).iter_metadata())
    assert [m.name for m in records] == ["gyro_sim"]
    flat = records[0].metadata
    assert all(isinstance(k, str) and isinstance(v, str) for k, v in flat.items())
    assert flat["parameters.nested.deeper.v_bias_v"] == "2.5"
    assert flat["parameters.numeric_string"] == '"400"'  # strings are JSON too: exact types back
    assert flat["gyro_sim_version"] == json.dumps(__version__)
    assert flat["figures.error_model\\.white_rad2_s2"] == "1e-08"  # dots in keys escaped
    assert flat["figures.back\\\\slash"] == '"x"'
    assert R.unflatten_metadata(R.flatten_metadata(META)) == {
        k: v for k, v in META_DECODED.items() if k != "gyro_sim_version"}


def test_metadata_errors_name_the_key(tmp_path):
    with pytest.raises(ValueError, match=r"metadata key 1 \(under 'a'\): keys must be str"):
        R.McapRecorder(tmp_path / "x.mcap", {"a": {1: 2}})
    with pytest.raises(TypeError, match=r"metadata\['p.f'\]"):
        R.McapRecorder(tmp_path / "y.mcap", {"p": {"f": object()}})
    assert not (tmp_path / "x.mcap").exists() and not (tmp_path / "y.mcap").exists()
    with pytest.raises(ValueError, match="keys must be str"):
        R.flatten_metadata({1: 2})
    with pytest.raises(ValueError, match="not JSON"):
        R.unflatten_metadata({"a": "{oops"})
    # the version given by the caller wins
    with R.McapRecorder(tmp_path / "z.mcap", {"gyro_sim_version": "x"}):
        pass
    assert R.read_metadata(tmp_path / "z.mcap") == {"gyro_sim_version": "x"}
    with pytest.raises(LookupError, match="no metadata record named 'other'"):
        R.read_metadata(tmp_path / "z.mcap", name="other")


# ----------------------------------------------------------------------------- fast reading
def test_read_arrays_equal_written_and_mcap_ros2(recorded):
    path, run = recorded
    rep = R.ReadReport()
    a = R.read_imu_arrays(path, report=rep)
    assert rep.complete
    assert a["t_ns"].dtype == np.int64 and a["angular_velocity"].shape == (800, 3)
    np.testing.assert_array_equal(a["t_ns"], [r[0] for r in run.imu])
    np.testing.assert_array_equal(a["log_time_ns"], [r[4] for r in run.imu])
    np.testing.assert_array_equal(a["publish_time_ns"], [r[4] for r in run.imu])
    assert (bits(a["angular_velocity"]) == bits([r[1] for r in run.imu])).all()
    assert (bits(a["covariance"]) == bits([r[2] for r in run.imu])).all()
    assert list(a["frame_id"]) == ["imu_link"] * 800
    for topic in VEC3_TOPICS:
        v = R.read_vector3_arrays(path, topic)
        assert (bits(v["xyz"]) == bits([r[1] for r in run.vec[topic]])).all(), topic
        np.testing.assert_array_equal(v["t_ns"], [r[0] for r in run.vec[topic]])
        assert set(v["frame_id"]) == {run.vec[topic][0][2]}
    assert R.list_topics(path) == R.TOPIC_TYPES
    with pytest.raises(ValueError, match="carries 'geometry_msgs/msg/Vector3Stamped'"):
        R.read_imu_arrays(path, R.TOPIC_TRUE_RATE)
    with pytest.raises(LookupError, match="'/nope' not found"):
        R.read_vector3_arrays(path, "/nope")


def _be_imu(stamp, av, cov, frame):
    """Big-endian CDR Imu (valid CDR, not what ROS writes): exercises the slow path."""
    import struct

    sec, nsec = divmod(stamp, NS)
    raw = frame.encode() + b"\0"
    body = struct.pack(">iII", sec, nsec, len(raw)) + raw
    body += b"\0" * ((-len(body)) % 8)
    body += struct.pack(">4d9d3d9d3d9d", 0, 0, 0, 1, -1, *[0] * 8, *av, *cov, 0, 0, 0, -1,
                        *[0] * 8)
    return b"\x00\x00\x00\x00" + body


def test_fast_decoder_equals_mcap_ros2_on_varied_messages(tmp_path):
    """Frame ids of every padding, signed zeros, subnormals, huge values, negative stamps,
    big-endian payloads, trailing padding, a second channel with a non-standard schema."""
    rng = np.random.default_rng(11)
    path = tmp_path / "varied.mcap"
    special = [0.0, -0.0, 5e-324, -5e-324, 1.7976931348623157e308, -2.2250738585072014e-308]
    odd_schema = R.MESSAGE_DEFINITIONS[R.IMU_TYPE].replace(
        "float64[9] linear_acceleration_covariance", "float64[9] linear_acceleration_covariance\n"
        "uint8 extra", 1)
    with R.McapRecorder(path, flush_period_s=0.05) as rec:
        for i in range(3000):
            frame = "f" * (i % 13) if i % 7 else "ü" * (i % 5)
            stamp = int(rng.integers(-2**31, 2**31 - 1)) * NS + int(rng.integers(0, NS))
            av = (rng.choice(special, size=3) if i % 11 == 0 else rng.normal(size=3)).tolist()
            cov = rng.normal(scale=1e-3, size=9).tolist()
            log = i * 1_000_000
            if i % 17 == 0:
                rec.write_serialized(R.TOPIC_IMU, R.IMU_TYPE, _be_imu(stamp, av, cov, frame), log)
            elif i % 19 == 0:  # trailing padding, as some rmw add
                rec.write_serialized(R.TOPIC_IMU, R.IMU_TYPE,
                                     imu_cdr(stamp, av, cov, frame) + b"\0\0\0\0", log)
            else:
                rec.write_imu(stamp, av, cov, frame, log_time_ns=log)
            if i % 5 == 0:
                rec.write_vector3_stamped(R.TOPIC_TRUE_RATE, stamp, rng.normal(size=3), frame, log)
        for i in range(50):  # same type name, other definition: must not use the fast path
            msg = imu_dict(i, i, "x", [i, -i, 0.5], [i] * 9)
            msg["extra"] = 7
            rec.write("/imu_odd", R.IMU_TYPE, msg, 10**12 + i, schema_text=odd_schema)
    for topic in (R.TOPIC_IMU, "/imu_odd"):
        a = R.read_imu_arrays(path, topic)
        ref = [(t, m) for tp, _, t, m in R.read_messages(path, topic)]
        assert len(ref) == len(a["t_ns"]) > 0
        assert [m.header.stamp.sec * NS + m.header.stamp.nanosec for _, m in ref] == \
            a["t_ns"].tolist()
        assert [t for t, _ in ref] == a["log_time_ns"].tolist()
        assert [m.header.frame_id for _, m in ref] == list(a["frame_id"])
        assert (bits([[m.angular_velocity.x, m.angular_velocity.y, m.angular_velocity.z]
                      for _, m in ref]) == bits(a["angular_velocity"])).all()
        assert (bits([m.angular_velocity_covariance for _, m in ref]) ==
                bits(a["covariance"])).all()
    v = R.read_vector3_arrays(path, R.TOPIC_TRUE_RATE)
    ref = [m for *_, m in R.read_messages(path, R.TOPIC_TRUE_RATE)]
    assert (bits([[m.vector.x, m.vector.y, m.vector.z] for m in ref]) == bits(v["xyz"])).all()
    assert [m.header.frame_id for m in ref] == list(v["frame_id"])


def test_read_from_non_seekable_stream(recorded):
    path, run = recorded
    r, w = os.pipe()

    def feed():
        with open(w, "wb") as out:
            out.write(path.read_bytes())

    t = threading.Thread(target=feed)
    t.start()
    rep = R.ReadReport()
    with open(r, "rb") as pipe:
        assert not pipe.seekable()
        a = R.read_imu_arrays(pipe, report=rep)
    t.join()
    assert rep.complete and rep.file_size is None
    np.testing.assert_array_equal(a["t_ns"], [x[0] for x in run.imu])


# ----------------------------------------------------------------------------- crash safety
CHILD = textwrap.dedent("""
    import os, signal, sys, time
    from gyro_sim import mcap as R
    mode, path = sys.argv[1], sys.argv[2]
    flush = None if sys.argv[3] == "none" else float(sys.argv[3])
    rec = R.McapRecorder(path, {"seed": 5}, flush_period_s=flush)
    cov = [1e-6, 0, 0, 0, 1e-6, 0, 0, 0, 1e-6]
    if mode == "log":  # simulated time, written as fast as possible, then SIGKILL
        n = int(sys.argv[4])
        for i in range(n):
            stamp = 1_000 * 10**9 + i * 2_500_000
            rec.write_imu(stamp, [float(i), 0.0, 0.0], cov)
            rec.write_vector3_stamped(R.TOPIC_TRUE_RATE, stamp, [float(i), 1.0, 2.0])
        print("written", n, flush=True)
        os.kill(os.getpid(), signal.SIGKILL)
    else:  # real time at 400 Hz; log times barely advance, so only the wall clock flushes
        t_next = time.monotonic()
        i = 0
        while True:
            t = time.time_ns()
            rec.write_imu(t, [float(i), 0.0, 0.0], cov, log_time_ns=10**9 + i)
            print(i, t, flush=True)
            i += 1
            t_next += 0.0025
            time.sleep(max(0.0, t_next - time.monotonic()))
""")


def _child(tmp_path, *args):
    script = tmp_path / "child.py"
    script.write_text(CHILD)
    env = {**os.environ, "PYTHONPATH": str(REPO) + os.pathsep + os.environ.get("PYTHONPATH", "")}
    return subprocess.Popen([sys.executable, str(script), *map(str, args)], env=env,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


@pytest.mark.parametrize("flush", ["0.5", "none"])
def test_sigkilled_writer_log_clock(tmp_path, flush):
    path = tmp_path / "killed.mcap"
    n = 4 * 400  # 4 s of simulated time
    proc = _child(tmp_path, "log", path, flush, n)
    out, err = proc.communicate(timeout=60)
    assert proc.returncode == -signal.SIGKILL, err
    assert out.split() == ["written", str(n)]
    rep = R.ReadReport()
    a = R.read_imu_arrays(path, report=rep)  # no LookupError: the file is incomplete
    assert not rep.complete and rep.error is not None and not rep.footer_present
    assert rep.messages_expected is None and rep.bytes_lost is not None
    assert R.read_metadata(path) == {"seed": 5, "gyro_sim_version": __version__}
    got = a["angular_velocity"][:, 0]
    np.testing.assert_array_equal(got, np.arange(len(got)))  # a clean prefix
    stamps_written = 1_000 * NS + np.arange(n) * DT
    must = stamps_written <= stamps_written[-1] - NS  # older than 1 s before the kill
    if flush == "none":  # control: without the time-based flush everything is lost
        assert len(got) == 0 and "without a footer" in rep.error
        return
    assert len(got) >= must.sum(), f"recovered {len(got)} of {must.sum()} required"
    assert len(got) >= n - 0.5 * 400 - 2  # in fact at most one 0.5 s chunk is lost
    np.testing.assert_array_equal(a["t_ns"], stamps_written[:len(got)])
    v = R.read_vector3_arrays(path, R.TOPIC_TRUE_RATE)
    assert abs(len(v["t_ns"]) - len(got)) <= 1


def test_sigkilled_writer_wall_clock(tmp_path):
    path = tmp_path / "killed_rt.mcap"
    proc = _child(tmp_path, "wall", path, "0.5")
    written: dict[int, int] = {}
    try:
        while True:
            line = proc.stdout.readline()
            assert line, proc.stderr.read()
            i, t = map(int, line.split())
            written[i] = t
            if i >= 2 * 400:  # about 2 s of real time
                break
        t_kill = time.time_ns()
        proc.send_signal(signal.SIGKILL)
        rest, _ = proc.communicate(timeout=30)
    finally:
        if proc.poll() is None:
            proc.kill()
    for line in rest.splitlines():
        i, t = map(int, line.split())
        written[i] = t
    rep = R.ReadReport()
    a = R.read_imu_arrays(path, report=rep)
    assert not rep.complete
    got = a["angular_velocity"][:, 0]
    np.testing.assert_array_equal(got, np.arange(len(got)))
    np.testing.assert_array_equal(a["t_ns"], [written[i] for i in range(len(got))])
    old = [i for i, t in written.items() if t < t_kill - NS]
    assert len(old) > 300
    lost_at = written.get(len(got), t_kill)
    assert len(got) > max(old), \
        f"lost message {len(got)}, written {(t_kill - lost_at) / NS:.2f} s before the kill"


@pytest.fixture(scope="module")
def closed_file(tmp_path_factory):
    path = tmp_path_factory.mktemp("cut") / "full.mcap"
    run = write_run(path, seconds=2.0, flush_period_s=0.2, seed=4)
    return path, run, chunk_table(path)


def _cuts(size, chunks):
    cuts = {0, 4, 8, 12, 30, 60, 200, size // 4, size // 2, 3 * size // 4, size - 30, size - 9,
            size - 1}
    for start, end, _ in chunks:
        cuts |= {start, start + 20, start + 9 + 100, end - 1, end, end + 5}
    return sorted(c for c in cuts if 0 <= c < size)


def test_truncated_at_many_points(closed_file, tmp_path):
    path, run, chunks = closed_file
    data = path.read_bytes()
    imu_stamps = [r[0] for r in run.imu]
    imu_av = [r[1] for r in run.imu]
    assert len(chunks) >= 9
    with open(path, "rb") as f:
        mi = SeekingReader(f).get_summary().metadata_indexes[0]
    meta_end = mi.offset + mi.length
    for cut in _cuts(len(data), chunks) + [meta_end - 1, meta_end]:
        p = tmp_path / f"cut_{cut}.mcap"
        p.write_bytes(data[:cut])
        rep = R.ReadReport()
        msgs = list(R.read_messages(p, report=rep))
        assert not rep.complete and rep.error, cut
        assert rep.messages_recovered == len(msgs)
        # whole chunks before the cut are all recovered, nothing more than was written
        full = sum(n for _, end, n in chunks if end <= cut)
        assert len(msgs) >= full, (cut, len(msgs), full)
        assert [(t, lt) for t, _, lt, _ in msgs] == run.order()[:len(msgs)], cut
        rep2 = R.ReadReport()
        a = R.read_imu_arrays(p, report=rep2)
        k = len(a["t_ns"])
        assert a["t_ns"].tolist() == imu_stamps[:k]
        assert a["angular_velocity"].tolist() == imu_av[:k]
        assert rep2.messages_recovered == rep.messages_recovered
        if cut < meta_end:  # not even the metadata record is complete
            with pytest.raises(LookupError, match="no metadata record"):
                R.read_metadata(p)
        else:
            assert R.read_metadata(p) == META_DECODED
    # a file cut right after the last chunk's indexes has every message
    end_last = chunks[-1][1]
    (tmp_path / "end.mcap").write_bytes(data[:end_last])
    rep = R.ReadReport()
    assert sum(1 for _ in R.read_messages(tmp_path / "end.mcap", report=rep)) == run.total()
    assert "without a footer" in rep.error and rep.bytes_recovered == end_last


def test_corrupted_chunk_in_the_middle(closed_file, tmp_path):
    path, run, chunks = closed_file
    data = bytearray(path.read_bytes())
    k = len(chunks) // 2
    start, end, n_k = chunks[k]
    mid = start + 9 + 40 + len("zstd") + 50
    data[mid:mid + 16] = bytes(b ^ 0xFF for b in data[mid:mid + 16])
    p = tmp_path / "corrupt.mcap"
    p.write_bytes(bytes(data))
    before = sum(n for _, _, n in chunks[:k])
    rep = R.ReadReport()
    msgs = list(R.read_messages(p, report=rep))
    assert len(msgs) == before
    assert not rep.complete and rep.error_offset == start and "chunk" in rep.error
    assert rep.messages_expected == run.total()  # the intact footer still tells the loss
    assert rep.messages_lost == run.total() - before
    assert [(t, lt) for t, _, lt, _ in msgs] == run.order()[:before]
    # skip_bad_chunks: everything but the damaged chunk
    rep = R.ReadReport()
    msgs = list(R.read_messages(p, report=rep, skip_bad_chunks=True))
    assert len(msgs) == run.total() - n_k and rep.chunks_skipped == 1
    assert rep.skipped[0][0] == start and not rep.complete
    assert rep.messages_lost == n_k
    a = R.read_imu_arrays(p, skip_bad_chunks=True)
    assert len(a["t_ns"]) == 800 - sum(1 for t, _ in run.order()[before:before + n_k]
                                       if t == R.TOPIC_IMU)


@pytest.mark.parametrize("compression", ["none", "lz4"])
def test_corrupted_payload_caught_by_chunk_crc(tmp_path, compression):
    """Uncompressed (or lz4) chunks decode whatever the bytes: only the CRC sees a flip."""
    path = tmp_path / "c.mcap"
    run = write_run(path, seconds=1.0, flush_period_s=0.2, compression=compression)
    chunks = chunk_table(path)
    data = bytearray(path.read_bytes())
    start, end, _ = chunks[2]
    data[(start + end) // 2] ^= 0x01  # one bit of a float in the middle of chunk 2
    p = tmp_path / "flip.mcap"
    p.write_bytes(bytes(data))
    rep = R.ReadReport()
    msgs = list(R.read_messages(p, report=rep))
    assert len(msgs) == chunks[0][2] + chunks[1][2]
    assert rep.error_offset == start and ("CRC mismatch" in rep.error or "lz4" in rep.error)
    assert rep.messages_lost == run.total() - len(msgs)


def test_corrupted_record_length(closed_file, tmp_path):
    path, run, chunks = closed_file
    data = bytearray(path.read_bytes())
    start = chunks[3][0]
    data[start + 1:start + 9] = (2**40).to_bytes(8, "little")
    p = tmp_path / "badlen.mcap"
    p.write_bytes(bytes(data))
    rep = R.ReadReport()
    n = sum(1 for _ in R.read_messages(p, report=rep))
    assert n == sum(c[2] for c in chunks[:3])
    assert rep.error_offset == start and "declares" in rep.error
    # garbage instead of an opcode+length
    data = bytearray(path.read_bytes())
    data[start:start + 9] = b"\x06" + b"\xff" * 8
    p.write_bytes(bytes(data))
    rep = R.ReadReport()
    assert sum(1 for _ in R.read_messages(p, report=rep)) == n and rep.error_offset == start


def test_damaged_message_index_falls_back_to_scanning(closed_file, tmp_path):
    """The fast reader uses the MessageIndex records after a chunk only if they account
    for every message; a missing or wrong index must not lose or misplace messages."""
    import struct

    path, run, chunks = closed_file
    data = path.read_bytes()
    with open(path, "rb") as f:
        summary = SeekingReader(f).get_summary()
    imu_cid = next(c.id for c in summary.channels.values() if c.topic == R.TOPIC_IMU)
    ci = summary.chunk_indexes[2]
    a, b = ci.chunk_start_offset + ci.chunk_length, ci.chunk_start_offset + ci.chunk_length + \
        ci.message_index_length
    records, off = [], a
    while off < b:
        op, ln = struct.unpack_from("<BQ", data, off)
        assert op == 7
        records.append((off, off + 9 + ln, struct.unpack_from("<H", data, off + 9)[0]))
        off += 9 + ln
    start, end, _ = next(r for r in records if r[2] == imu_cid)
    dropped = data[:start] + data[end:]  # the /imu index of chunk 2 is gone
    first = start + 15  # (log time, offset) pairs of the /imu index of chunk 2
    entries = list(struct.unpack_from(f"<{(end - first) // 8}Q", data, first))
    variants = {"dropped": dropped}
    for name, change in (("shifted", lambda e: e.__setitem__(3, e[3] + 31)),  # into a payload
                         ("duplicate", lambda e: e.__setitem__(3, e[1])),  # one message twice
                         ("swapped", lambda e: e.__setitem__(slice(1, 4, 2), [e[3], e[1]]))):
        e = entries.copy()
        change(e)
        blob = bytearray(data)
        struct.pack_into(f"<{len(e)}Q", blob, first, *e)
        variants[name] = bytes(blob)
    for name, blob in variants.items():
        p = tmp_path / f"{name}.mcap"
        p.write_bytes(blob)
        rep = R.ReadReport()
        arr = R.read_imu_arrays(p, report=rep)
        assert arr["t_ns"].tolist() == [r[0] for r in run.imu], name
        assert arr["angular_velocity"].tolist() == [r[1] for r in run.imu], name
        assert rep.messages_recovered == run.total(), name
        assert [(t, lt) for t, _, lt, _ in R.read_messages(p)] == run.order(), name


def test_undecodable_payload_stops_with_a_report(tmp_path):
    path = tmp_path / "bad_payload.mcap"
    with R.McapRecorder(path) as rec:
        rec.write_imu(1, [1.0, 2.0, 3.0], [0.0] * 9)
        rec.write_serialized(R.TOPIC_IMU, R.IMU_TYPE, b"\x00\x01\x00\x00\x05", 2)
        rec.write_imu(3, [4.0, 5.0, 6.0], [0.0] * 9)
    rep = R.ReadReport()
    got = [m.angular_velocity.x for *_, m in R.read_messages(path, report=rep)]
    assert got == [1.0]
    assert "does not decode" in rep.error and rep.error_offset is None
    assert not rep.complete and rep.finished
    assert "INCOMPLETE" in rep.describe() and "does not decode" in rep.describe()
    with pytest.raises(ValueError, match="does not decode"):
        R.read_imu_arrays(path)


def test_not_an_mcap_file(tmp_path):
    p = tmp_path / "x.mcap"
    p.write_bytes(b"hello world, not mcap")
    with pytest.raises(ValueError, match="not an MCAP file"):
        list(R.read_messages(p))


# ----------------------------------------------------------------------------- API
def test_generic_write_and_read(tmp_path):
    path = tmp_path / "g.mcap"
    string_def = (SHARE / "std_msgs" / "msg" / "String.msg").read_text()
    with R.McapRecorder(path) as rec:
        rec.write("/chatter", "std_msgs/String", {"data": "hi"}, 5, schema_text=string_def,
                  qos=R.qos_profile("reliable", 1, "transient_local"))
        rec.write("/chatter", "std_msgs/msg/String", {"data": "there"}, 6, 4)
        rec.write("/imu2", R.IMU_TYPE, imu_dict(1, 2, "f", [1.0, 2.0, 3.0], [0.5] * 9), 7)
        with pytest.raises(ValueError, match="already carries 'std_msgs/msg/String'"):
            rec.write_imu(1, [0, 0, 0], [0] * 9, topic="/chatter")
        with pytest.raises(ValueError, match="no embedded definition"):
            rec.write("/x", "foo_msgs/msg/Bar", {}, 1)
        assert rec.message_counts == {"/chatter": 2, "/imu2": 1}
    got = [(t, ty, lt, m) for t, ty, lt, m in R.read_messages(path)]
    assert [(t, ty, lt) for t, ty, lt, _ in got] == [
        ("/chatter", "std_msgs/msg/String", 5), ("/chatter", "std_msgs/msg/String", 6),
        ("/imu2", R.IMU_TYPE, 7)]
    assert [got[0][3].data, got[1][3].data] == ["hi", "there"]
    a = R.read_imu_arrays(path, "/imu2")
    assert a["angular_velocity"].tolist() == [[1.0, 2.0, 3.0]] and a["t_ns"].tolist() == [NS + 2]
    with open(path, "rb") as f:
        summary = SeekingReader(f).get_summary()
    chans = {c.topic: c for c in summary.channels.values()}
    q = yaml.safe_load(chans["/chatter"].metadata["offered_qos_profiles"])[0]
    assert (q["reliability"], q["depth"], q["durability"]) == (1, 1, 1)
    msgs = list(make_reader(open(path, "rb"), decoder_factories=[DecoderFactory()])
                .iter_decoded_messages(topics=["/chatter"]))
    assert [m.message.publish_time for m in msgs] == [5, 4]
    assert R.list_topics(path) == {"/chatter": "std_msgs/msg/String", "/imu2": R.IMU_TYPE}


def test_batch_writers_give_same_bytes(tmp_path):
    rng = np.random.default_rng(8)
    n = 1000
    stamps = 3 * NS + np.arange(n, dtype=np.int64) * DT
    av, xyz = rng.normal(size=(n, 3)), rng.normal(size=(n, 3))
    cov = rng.normal(size=(n, 9))
    logs = stamps + 17
    with R.McapRecorder(tmp_path / "a.mcap", flush_period_s=None) as rec:
        for i in range(n):
            rec.write_imu(int(stamps[i]), av[i], cov[i], "imu_link", int(logs[i]))
        for i in range(n):
            rec.write_vector3_stamped(R.TOPIC_RATE_I, int(stamps[i]), xyz[i], "ab", int(logs[i]))
    with R.McapRecorder(tmp_path / "b.mcap", flush_period_s=None) as rec:
        rec.write_imu_batch(stamps, av, cov, "imu_link", logs)
        rec.write_vector3_stamped_batch(R.TOPIC_RATE_I, stamps, xyz, "ab", logs)
    assert (tmp_path / "a.mcap").read_bytes() == (tmp_path / "b.mcap").read_bytes()
    with R.McapRecorder(tmp_path / "c.mcap") as rec:
        rec.write_imu_batch(stamps, av, np.eye(3) * 1e-6)  # one covariance for all
        with pytest.raises(ValueError, match=r"angular_velocity\[2, 1\]=nan"):
            bad = av.copy()
            bad[2, 1] = np.nan
            rec.write_imu_batch(stamps, bad, cov)
        with pytest.raises(ValueError, match=r"covariance: expected shape \(1000, 9\)"):
            rec.write_imu_batch(stamps, av, np.zeros(8))
        with pytest.raises(TypeError, match="stamps_ns: expected a 1-D integer array"):
            rec.write_imu_batch(stamps.astype(float), av, cov)
    a = R.read_imu_arrays(tmp_path / "c.mcap")
    assert (a["covariance"] == np.eye(3).ravel() * 1e-6).all() and len(a["t_ns"]) == n


def test_write_errors_name_the_bad_value(tmp_path):
    rec = R.McapRecorder(tmp_path / "e.mcap")
    cov = [0.0] * 9
    with pytest.raises(ValueError, match=r"angular_velocity_xyz\[1\]=nan: must be finite"):
        rec.write_imu(0, [0.0, float("nan"), 0.0], cov)
    with pytest.raises(ValueError, match=r"angular_velocity_covariance\[8\]=inf"):
        rec.write_imu(0, [0.0] * 3, [0.0] * 8 + [float("inf")])
    with pytest.raises(ValueError, match="angular_velocity_covariance: expected 9 values, got 3"):
        rec.write_imu(0, [0.0] * 3, [0.0] * 3)
    with pytest.raises(ParameterError, match=r"angular_velocity_xyz\[0\]='a': must be a real"):
        rec.write_imu(0, ["a", 0.0, 0.0], cov)
    with pytest.raises(ParameterError, match=r"stamp_ns=1\.5: must be an integer"):
        rec.write_imu(1.5, [0.0] * 3, cov)
    with pytest.raises(ValueError, match="outside the int32 range"):
        rec.write_imu(2**31 * NS, [0.0] * 3, cov)
    with pytest.raises(ValueError, match="log_time_ns=-1"):
        rec.write_imu(5, [0.0] * 3, cov, log_time_ns=-1)
    with pytest.raises(ValueError, match="frame_id='a\\\\x00b'"):
        rec.write_vector3_stamped("/v", 0, [0, 0, 0], "a\0b")
    with pytest.raises(ValueError, match=r"statuses\[0\]\.level=7"):
        rec.write_diagnostics(0, [{"name": "x", "level": 7}])
    with pytest.raises(ValueError, match="msgtype='Imu'"):
        rec.write("/x", "Imu", {}, 0)
    rec.write_imu(0, np.zeros(3), np.zeros((3, 3)))  # numpy inputs, 3x3 covariance
    assert rec.message_counts == {"/imu": 1}
    rec.close()
    rec.close()  # idempotent
    assert rec.closed
    with pytest.raises(RuntimeError, match="is closed"):
        rec.write_imu(0, [0.0] * 3, cov)
    for bad in (0, -1.0, float("nan"), "1"):
        with pytest.raises(ValueError, match="flush_period_s"):
            R.McapRecorder(tmp_path / "f.mcap", flush_period_s=bad)
    with pytest.raises(ValueError, match="compression='bz2'"):
        R.McapRecorder(tmp_path / "f.mcap", compression="bz2")


def test_maybe_flush_writes_an_idle_chunk(tmp_path):
    path = tmp_path / "idle.mcap"
    rec = R.McapRecorder(path, flush_period_s=0.5)
    rec.write_imu(5, [1.0, 2.0, 3.0], [0.0] * 9)
    assert not rec.maybe_flush()  # not due yet: nothing but header and metadata on disk
    assert R.list_topics(path) == {} and len(R.read_imu_arrays(path)["t_ns"]) == 0
    time.sleep(0.55)
    assert rec.maybe_flush()
    assert not rec.maybe_flush()  # nothing left to flush
    a = R.read_imu_arrays(path)  # readable while the recorder is still open
    assert a["angular_velocity"].tolist() == [[1.0, 2.0, 3.0]]
    rec.close()


# ----------------------------------------------------------------------------- speed
def _best_rate(fn, n, repeats=3):
    """Best of `repeats` (messages per CPU second, per wall second).

    CPU time of this process, so that other processes sharing the machine's
    cores (concurrent test runs) do not make the measurement fail.
    """
    best_cpu = best_wall = 0.0
    for _ in range(repeats):
        c, w = time.process_time(), time.perf_counter()
        fn()
        best_cpu = max(best_cpu, n / max(time.process_time() - c, 1e-9))
        best_wall = max(best_wall, n / (time.perf_counter() - w))
    return best_cpu, best_wall


def test_throughput(tmp_path):
    """The two write paths in use (the node's pre-serialised messages, simulate's batches) and
    the analysis read path."""
    n = 40_000
    path = tmp_path / "speed.mcap"
    rng = np.random.default_rng(1)
    w = rng.normal(size=(n, 3))
    cov = [1e-6, 0.0, 0.0, 0.0, 1e-6, 0.0, 0.0, 0.0, 1e-6]
    stamps = np.arange(n, dtype=np.int64) * DT
    payloads = [row.tobytes() for row in C.imu_payloads(*C.split_stamps(stamps)[1:], w,
                                                         np.tile(cov, (n, 1)))]

    def write_serialized():  # the node: rclpy's CDR bytes, one message at a time
        with R.McapRecorder(path) as rec:
            for i in range(n):
                rec.write_serialized(R.TOPIC_IMU, R.IMU_TYPE, payloads[i], i * DT)

    cpu, wall = _best_rate(write_serialized, n)
    print(f"\nwrite_serialized: {cpu:,.0f} msg/s per CPU second ({wall:,.0f} wall)")
    assert cpu >= 50_000, f"write_serialized: {cpu:.0f} msg/s < 50k"

    def write_batch():  # gyro-sim simulate: one second (400 messages) per call
        with R.McapRecorder(path, flush_period_s=None) as rec:
            for k in range(0, n, 400):
                rec.write_imu_batch(stamps[k:k + 400], w[k:k + 400], cov)

    cpu, wall = _best_rate(write_batch, n)
    print(f"write_imu_batch: {cpu:,.0f} msg/s per CPU second ({wall:,.0f} wall)")
    assert cpu >= 200_000, f"write_imu_batch: {cpu:.0f} msg/s < 200k"
    cpu, wall = _best_rate(lambda: R.read_imu_arrays(path), n)
    print(f"read_imu_arrays: {cpu:,.0f} msg/s per CPU second ({wall:,.0f} wall)")
    assert cpu >= 200_000, f"read_imu_arrays: {cpu:.0f} msg/s"


@pytest.mark.parametrize("chunk_size, period_s", [(4096, None), (1 << 20, 0.05), (3000, 0.02)])
def test_batch_writer_keeps_the_chunk_boundaries_of_single_writes(tmp_path, monkeypatch, chunk_size, period_s):
    """The batched Message records split into chunks exactly where one-by-one writes do
    (size criterion, and the log-time span of ``flush_period_s``). The wall-clock criterion is held
    still (a loaded machine took > 50 ms over the one-by-one writes once and flushed there)."""
    from gyro_sim.mcap import writer as W

    monkeypatch.setattr(W.time, "monotonic", lambda: 1000.0)
    rng = np.random.default_rng(3)
    n = 900
    stamps = 5 * NS + np.arange(n, dtype=np.int64) * DT
    av, cov = rng.normal(size=(n, 3)), rng.normal(size=(n, 9))
    kw = dict(chunk_size=chunk_size, flush_period_s=period_s)
    with R.McapRecorder(tmp_path / "a.mcap", **kw) as rec:
        for i in range(n):
            rec.write_imu(int(stamps[i]), av[i], cov[i], "imu_link")
    with R.McapRecorder(tmp_path / "b.mcap", **kw) as rec:
        for s0 in range(0, n, 250):  # several calls, each spanning chunk boundaries
            rec.write_imu_batch(stamps[s0:s0 + 250], av[s0:s0 + 250], cov[s0:s0 + 250], "imu_link")
    a, b = (tmp_path / "a.mcap").read_bytes(), (tmp_path / "b.mcap").read_bytes()
    assert a == b
    from mcap.reader import make_reader

    with open(tmp_path / "b.mcap", "rb") as f:
        n_chunks = len(make_reader(f).get_summary().chunk_indexes)
    assert n_chunks > 1  # the boundaries were exercised


def test_flatten_metadata_leaves_no_reference_cycles():
    """A node writes the metadata of every piece of a split recording: flattening it must leave nothing for the
    cyclic garbage collector (a recursive closure did: four objects a piece)."""
    import gc

    from gyro_sim.mcap.metadata import flatten_metadata

    gc.collect()
    gc.set_debug(gc.DEBUG_SAVEALL)
    try:
        for _ in range(3):
            flatten_metadata({"run": {"piece": {"index": 1, "base": "b"}, "topics": {"imu": "/imu"}}, "seed": 1})
        gc.collect()
        left = list(gc.garbage)
    finally:
        gc.set_debug(0)
        gc.garbage.clear()
    assert left == []
