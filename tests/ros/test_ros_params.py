"""Parameters through the ROS parameter services: validation by the core, live changes, YAML."""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from conftest import diag_values

_NS = 1_000_000_000

pytestmark = pytest.mark.ros

ROOT = Path(__file__).resolve().parents[2]


def _client(ros):
    from rclpy.parameter_client import AsyncParameterClient

    client = AsyncParameterClient(ros.node, "gyro_sim")
    assert client.wait_for_services(timeout_sec=20.0), "parameter services of /gyro_sim not found"
    return client


def _wait(ros, future, what="service reply"):
    ros.spin_until(future.done, 60.0, what)  # a core rebuild may take seconds
    return future.result()


def _set(ros, client, **values):
    from rclpy.parameter import Parameter

    res = _wait(ros, client.set_parameters([Parameter(k, value=v) for k, v in values.items()]))
    return res.results


def _get(ros, client, *names):
    res = _wait(ros, client.get_parameters(list(names)))
    from rclpy.parameter import parameter_value_to_python

    return [parameter_value_to_python(v) for v in res.values]


def test_pull_in_and_q_rejected_with_reason_node_keeps_publishing(ros):
    from test_ros_node import figures_for

    from gyro_sim.emulator import EmulatorConfig

    figs = figures_for()
    pull_in = float(np.min(figs["pull_in_v"])) if "pull_in_v" in figs else 27.9
    node = ros.start_node()
    imu = ros.subscribe_imu()
    ros.wait_for_imu(imu, 20)
    client = _client(ros)
    v_dc0, q0 = _get(ros, client, "v_dc", "quality_factor")
    assert v_dc0 == EmulatorConfig().v_dc_v and q0 == EmulatorConfig().quality_factor

    # V_DC at and beyond pull-in: rejected by the core, with the reason
    for v in (pull_in, pull_in * 1.1, 900.0):
        (r,) = _set(ros, client, v_dc=v)
        assert not r.successful, v
        assert "v_dc" in r.reason and "pull-in" in r.reason, r.reason
    # non-positive Q: zero reaches the core, negative is outside the declared range
    for q in (0.0, -5.0):
        (r,) = _set(ros, client, quality_factor=q)
        assert not r.successful and r.reason, q
    (r,) = _set(ros, client, quality_factor=0.0)
    assert "quality_factor" in r.reason
    assert _get(ros, client, "v_dc", "quality_factor") == [v_dc0, q0]
    # read-only structure
    (r,) = _set(ros, client, rate_hz=100.0)
    assert not r.successful and "read-only" in r.reason.lower()
    # bad choice of a string parameter
    (r,) = _set(ros, client, stale_policy="sometimes")
    assert not r.successful and "hold" in r.reason

    # the node kept publishing at its rate throughout: the samples stamped in one second, counted after
    # a margin for delivery (arrivals during a 1 s spin also count this process's own receive hiccups:
    # 265 of 400 once on a loaded machine)
    t_mark = ros.node.get_clock().now().nanoseconds
    ros.spin_for(1.5)
    st = np.array([m.header.stamp.sec * _NS + m.header.stamp.nanosec for _, m in imu])
    n1 = int(np.count_nonzero((st > t_mark) & (st <= t_mark + _NS)))
    assert n1 >= 0.9 * 400, n1
    assert node.alive(), node.log()


def test_accepted_change_applied_without_restart(ros):
    from test_ros_node import figures_for

    node = ros.start_node({"rate_hz": 200.0})
    imu = ros.subscribe_imu()
    diags = ros.subscribe_diagnostics()
    ros.wait_for_imu(imu, 20)
    client = _client(ros)
    ros.spin_until(lambda: len(diags) >= 1, 5.0, "diagnostics")
    margin0 = float(diag_values(diags[-1])["gyro_sim: gyroscope"]["pull-in margin [-]"])

    arw = 4.0e-2
    from rclpy.parameter import Parameter

    res = _wait(ros, client.set_parameters_atomically(
        [Parameter("errors.arw", value=arw), Parameter("v_dc", value=20.0)])).result
    assert res.successful, res.reason
    assert _get(ros, client, "errors.arw", "v_dc") == [arw, 20.0]
    n0 = len(imu)
    nd = len(diags)
    ros.spin_until(lambda: len(diags) >= nd + 2, 5.0, "diagnostics after change")
    var = np.asarray(figures_for(rate_hz=200.0, v_dc=20.0, **{"errors.arw": arw})["rate_variance_rad2_s2"])
    after = [m for _, m in imu[n0 + 5:]]
    assert after
    np.testing.assert_allclose(np.diag(np.reshape(after[-1].angular_velocity_covariance, (3, 3))), var)
    margin1 = float(diag_values(diags[-1])["gyro_sim: gyroscope"]["pull-in margin [-]"])
    assert margin1 < margin0
    # time base kept: the stamp grid runs on without a gap or restart
    stamps = [m.header.stamp.sec * 10**9 + m.header.stamp.nanosec for _, m in imu]
    d = np.diff(stamps)
    assert np.all(d > 0) and np.max(d) <= 3 * 5_000_000, np.max(d)
    assert node.alive()


def test_shipped_params_file_loads(ros):
    import yaml

    path = ROOT / "ros_node" / "config" / "gyro_sim.params.yaml"
    data = yaml.safe_load(path.read_text())["gyro_sim"]["ros__parameters"]

    def flat(d, prefix=""):
        for k, v in d.items():
            if isinstance(v, dict):
                yield from flat(v, f"{prefix}{k}.")
            else:
                yield f"{prefix}{k}", v

    expected = dict(flat(data))
    node = ros.start_node(extra_args=["--params-file", str(path)])
    imu = ros.subscribe_imu()
    ros.wait_for_imu(imu, 10)
    client = _client(ros)
    names = sorted(expected)
    got = dict(zip(names, _get(ros, client, *names), strict=False))
    assert got == expected
    assert node.alive()


def test_every_row_names_an_existing_config_field():
    """Core and node ship together: each config-mapped row's dotted path exists in EmulatorConfig."""
    from gyro_sim.emulator import EmulatorConfig
    from ros_node import params as P

    cfg = EmulatorConfig()
    rows = [s for s in P.PARAMETERS if s.field is not None]
    assert len(rows) >= 10
    for s in rows:
        P._get_path(cfg, s.field)  # AttributeError names the missing path
    with pytest.raises(AttributeError):
        P._get_path(cfg, "readout.no_such_field")
