"""`gyro-sim analyze` on damaged and foreign files: truncated, corrupted, missing topics, rosbag2 recordings."""
from __future__ import annotations

import os

import numpy as np
import pytest

from gyro_sim.analysis import MissingTopicError
from gyro_sim.analysis.report import analyze
from gyro_sim.cli.app import main
from gyro_sim.runs import profiles, synth

FS = 400.0


@pytest.fixture(scope="module")
def full_run(tmp_path_factory):
    """22 s synthetic run: 10 s rest, then a +-20/+-100 deg/s table on each axis (1 s each); S = 1.01."""
    prof = profiles.step_table(FS, np.radians([20, 100]), 1.0, rest_s=10.0)
    t = np.arange(len(prof)) / FS
    y = prof * 1.01 + 1e-3 * np.random.default_rng(0).standard_normal(prof.shape)
    path = tmp_path_factory.mktemp("runs") / "full.mcap"
    synth.write_run_mcap(path, t, y, prof)
    return path, len(prof)


def test_complete_file(full_run):
    path, n = full_run
    res = analyze(path, make_plots=False)
    assert res["complete"] and res["samples"] == n
    for f in res["scale_factor"].values():
        assert f["scale_factor"] == pytest.approx(1.01, rel=1e-3)


def test_truncated_file_analysed_as_far_as_readable(full_run, tmp_path, capsys, caplog):
    path, n = full_run
    data = path.read_bytes()
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(data[:int(len(data) * 0.6)])  # a killed recorder: no summary, last chunk partial
    res = analyze(cut, make_plots=False)
    assert not res["complete"]
    assert 0.4 * n < res["samples"] < 0.7 * n
    note = next(x for x in res["notes"] if x.startswith("INCOMPLETE FILE"))
    assert f"{res['samples']} /imu samples" in note and "bytes unread" in note
    assert res["scale_factor"]["x"]["scale_factor"] == pytest.approx(1.01, rel=1e-3)  # x table is in the first 60 %
    # the CLI succeeds, writes the report, and warns on stderr
    caplog.clear()
    rc = main(["analyze", str(cut), "--out", str(tmp_path / "rep"), "--no-plots", "--quiet"])
    err = capsys.readouterr().err
    assert rc == 0 and "INCOMPLETE" in err
    # said once (the command's warning), not again by each read of the file (logged to stderr outside pytest)
    assert err.count("INCOMPLETE") == 1, err
    assert not [r.getMessage() for r in caplog.records if "INCOMPLETE" in r.getMessage()], caplog.records
    md = (tmp_path / "rep" / "report.md").read_text()
    assert "file complete: **NO**" in md and "INCOMPLETE FILE" in md


def test_corrupted_chunks_are_skipped_and_reported(full_run, tmp_path):
    from mcap.reader import make_reader

    path, n = full_run
    data = bytearray(path.read_bytes())
    with open(path, "rb") as fh:
        chunks = make_reader(fh).get_summary().chunk_indexes
    k = len(chunks) // 2
    for c in chunks[k:k + 3]:  # zero 32 bytes in the middle of three consecutive chunks
        off = c.chunk_start_offset + c.chunk_length // 2
        data[off:off + 32] = bytes(32)
    bad = tmp_path / "bad.mcap"
    bad.write_bytes(bytes(data))
    res = analyze(bad, make_plots=False)
    assert not res["complete"]
    assert res["read_report"]["chunks_skipped"] == 3
    assert res["read_report"]["messages_lost"] > 0
    note = next(x for x in res["notes"] if x.startswith("INCOMPLETE FILE"))
    assert "3 corrupt chunk(s) skipped" in note
    assert res["samples"] < n
    if res["gaps"]:
        assert any("gap" in x for x in res["notes"])
    fits = [f for f in res["scale_factor"].values() if f]
    assert fits and all(f["scale_factor"] == pytest.approx(1.01, rel=2e-3) for f in fits)


def test_missing_imu_topic_exits_nonzero_with_one_line(tmp_path, capsys):
    from gyro_sim.mcap import McapRecorder

    p = tmp_path / "noimu.mcap"
    with McapRecorder(p) as r:
        r.write_vector3_stamped_batch("/gyro_sim/true_rate", np.arange(10) * 2_500_000, np.zeros((10, 3)))
        r.write_vector3_stamped_batch("/angular_rate_cmd", np.arange(10) * 2_500_000, np.zeros((10, 3)))
    with pytest.raises(MissingTopicError):
        analyze(p)
    rc = main(["analyze", str(p), "--out", str(tmp_path / "o")])
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 2 and len(err) == 1
    assert "no sensor_msgs/msg/Imu topic" in err[0]
    assert "/gyro_sim/true_rate (geometry_msgs/msg/Vector3Stamped)" in err[0] and "/angular_rate_cmd" in err[0]
    # an explicitly requested topic that is absent, and a requested reference that is absent
    rc = main(["analyze", str(p), "--imu-topic", "/imu/data"])
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 2 and len(err) == 1 and "no topic /imu/data" in err[0]


def test_missing_reference_topic_requested(full_run, capsys):
    path, _ = full_run
    rc = main(["analyze", str(path), "--cmd-topic", "/angular_rate_cmd", "--no-plots", "--quiet"])
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 2 and len(err) == 1 and "reference topic /angular_rate_cmd is absent" in err[0] and "/imu" in err[0]


def test_not_an_mcap(tmp_path, capsys):
    p = tmp_path / "junk.mcap"
    p.write_bytes(b"not an mcap file at all" * 10)
    rc = main(["analyze", str(p)])
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 2 and len(err) == 1


def test_foreign_rosbag2_mcap_with_commanded_rate(tmp_path):
    """A rosbag2 (rosbags writer, MCAP storage) with /imu/data and /angular_rate_cmd at 10 Hz, not per sample."""
    from rosbags.rosbag2 import StoragePlugin, Writer
    from rosbags.typesys import Stores, get_typestore

    ts = get_typestore(Stores.ROS2_HUMBLE)
    Imu = ts.types["sensor_msgs/msg/Imu"]
    V3S = ts.types["geometry_msgs/msg/Vector3Stamped"]
    Header = ts.types["std_msgs/msg/Header"]
    Time = ts.types["builtin_interfaces/msg/Time"]
    Q = ts.types["geometry_msgs/msg/Quaternion"]
    V3 = ts.types["geometry_msgs/msg/Vector3"]
    fs = 200.0
    n = int(12 * fs)
    t = np.arange(n) / fs
    levels = np.radians([0, 30, -30, 60, -60, 0])
    cmd_t = np.arange(len(levels)) * 2.0  # a new command every 2 s
    cmd = levels[np.searchsorted(cmd_t, t, side="right") - 1]
    rng = np.random.default_rng(3)
    meas = 0.995 * cmd + 2e-3 + 1e-3 * rng.standard_normal(n)
    bag = tmp_path / "bag"
    t0 = 1_700_000_000 * 10**9

    def hdr(ns):
        return Header(stamp=Time(sec=int(ns // 10**9), nanosec=int(ns % 10**9)), frame_id="imu")

    with Writer(bag, version=8, storage_plugin=StoragePlugin.MCAP) as w:
        ci = w.add_connection("/imu/data", Imu.__msgtype__, typestore=ts)
        cc = w.add_connection("/angular_rate_cmd", V3S.__msgtype__, typestore=ts)
        j = 0
        for k in range(n):
            ns = t0 + int(round(t[k] * 1e9))
            while j < len(cmd_t) and t0 + int(cmd_t[j] * 1e9) <= ns:
                cns = t0 + int(cmd_t[j] * 1e9)
                w.write(cc, cns, ts.serialize_cdr(V3S(header=hdr(cns), vector=V3(x=levels[j], y=0.0, z=0.0)),
                                                   V3S.__msgtype__))
                j += 1
            msg = Imu(header=hdr(ns), orientation=Q(x=0.0, y=0.0, z=0.0, w=1.0),
                      orientation_covariance=np.array([-1.0] + [0.0] * 8),
                      angular_velocity=V3(x=meas[k], y=1e-3 * rng.standard_normal(), z=1e-3 * rng.standard_normal()),
                      angular_velocity_covariance=np.zeros(9), linear_acceleration=V3(x=0.0, y=0.0, z=9.81),
                      linear_acceleration_covariance=np.zeros(9))
            w.write(ci, ns, ts.serialize_cdr(msg, Imu.__msgtype__))
    files = [f for f in os.listdir(bag) if f.endswith(".mcap")]
    assert files
    res = analyze(bag / files[0], out_dir=tmp_path / "rep", make_plots=False)
    assert res["imu_topic"] == "/imu/data" and res["reference_topic"] == "/angular_rate_cmd"
    assert any("only sensor_msgs/msg/Imu topic" in x for x in res["notes"])
    f = res["scale_factor"]["x"]
    assert f["scale_factor"] == pytest.approx(0.995, rel=1e-3)
    assert f["bias_rad_s"] == pytest.approx(2e-3, abs=2e-4)
    assert res["sample_rate_hz"] == pytest.approx(fs)
