"""Three IMUs on one robot network: three node processes in three namespaces, different seeds.

Each publishes only on its own ``/robotN/imu`` at rate, with its own noise (uncorrelated between
nodes), its own recording (own file, own node name and seed in the metadata) and its own
/diagnostics identity (status name and hardware_id).
"""
from __future__ import annotations

import numpy as np
import pytest
from conftest import diag_values

from gyro_sim import mcap as rec

pytestmark = pytest.mark.ros

RATE_HZ = 200.0
SPIN_S = 6.0  # >= 5 s recorded per node: 1000 samples for the correlations below
ROBOTS = (1, 2, 3)


def test_three_namespaced_imus(ros, tmp_path):
    nodes = {}
    for n in ROBOTS:
        nodes[n] = ros.start_node({"rate_hz": RATE_HZ, "seed": n, "record": True,
                                   "record_dir": str(tmp_path / f"rec{n}")},
                                  extra_args=["-r", f"__ns:=/robot{n}"], name=f"robot{n}")
    from geometry_msgs.msg import Vector3Stamped

    imu = {n: ros.subscribe_imu(f"/robot{n}/imu", depth=10000) for n in ROBOTS}
    cmd = {n: ros.node.create_publisher(Vector3Stamped, f"/robot{n}/angular_rate_cmd", 10) for n in ROBOTS}

    def send():  # a zero rate to each node's own input (no step: the noise alone is compared)
        for pub in cmd.values():
            m = Vector3Stamped()
            m.header.stamp = ros.node.get_clock().now().to_msg()
            pub.publish(m)

    ros.node.create_timer(0.05, send)
    root = ros.subscribe_imu("/imu")
    diags = ros.subscribe_diagnostics()
    ros.spin_until(lambda: all(len(imu[n]) >= 20 for n in ROBOTS), 45.0, "/robotN/imu from every node")
    start = {n: len(imu[n]) for n in ROBOTS}
    ros.spin_for(SPIN_S)
    for n in ROBOTS:
        assert nodes[n].alive(), nodes[n].log()
        got = len(imu[n]) - start[n]
        assert got >= 0.9 * SPIN_S * RATE_HZ, (n, got)
    assert not root, "nothing is published on the root /imu"
    # /diagnostics is global: each node tells itself apart by status name and hardware_id
    seen = {}
    for arr in diags:
        for st in arr.status:
            if st.name.endswith(": real time"):
                seen[st.name] = st.hardware_id
    for n in ROBOTS:
        assert seen.get(f"robot{n}/gyro_sim: real time") == f"gyro_sim//robot{n}/gyro_sim", seen
    last = diag_values(next(a for a in reversed(diags) if a.status[0].hardware_id.endswith("/robot2/gyro_sim")))
    assert "robot2/gyro_sim: gyroscope" in last
    for n in ROBOTS:
        assert nodes[n].stop() == 0, nodes[n].log_path.read_text()

    # three files, each its node's own run
    rates = {}
    for n in ROBOTS:
        files = sorted((tmp_path / f"rec{n}").glob("*.mcap"))
        assert len(files) == 1, files
        meta = rec.read_metadata(files[0])
        assert meta["seed"] == n and meta["run"]["node"] == f"/robot{n}/gyro_sim"
        assert meta["run"]["input_topic"] == f"/robot{n}/angular_rate_cmd"
        topics = rec.list_topics(files[0])  # fully resolved names, as rosbag2 records them
        assert f"/robot{n}/imu" in topics and f"/robot{n}/angular_rate_cmd" in topics, topics
        assert f"/robot{n}/gyro_sim/true_rate" in topics and rec.TOPIC_IMU not in topics, topics
        assert meta["run"]["topics"]["namespace"] == f"/robot{n}"
        rates[n] = np.asarray(rec.read_imu_arrays(files[0], f"/robot{n}/imu")["angular_velocity"])
    assert len({str(f) for n in ROBOTS for f in (tmp_path / f"rec{n}").glob("*.mcap")}) == 3
    # uncorrelated noise: the first >= 5 s of each recording matched by sample index
    m = int(5 * RATE_HZ)
    assert all(r.shape[0] >= m for r in rates.values())
    for a, b in ((1, 2), (1, 3), (2, 3)):
        for ax in range(3):
            c = np.corrcoef(rates[a][:m, ax], rates[b][:m, ax])[0, 1]
            # 4 sigma of a correlation of 1000 samples of noise low-passed at 48 Hz (noise bandwidth;
            # ~480 independent samples at 200 Hz): 4 / sqrt(480) = 0.18; a shared stream gives ~1
            assert abs(c) < 0.18, f"robot{a} vs robot{b} axis {'xyz'[ax]}: correlation {c:.3f}"
