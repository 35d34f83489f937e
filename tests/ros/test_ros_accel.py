"""The accelerometer channel (issue 19 part 3) and split recordings read as one run (part 1), over Fast DDS.

One node run serves every assertion: ``input_type:=imu``, ``acceleration_input:=imu``,
``accel_model:=noisy`` with the consumer preset's accelerometer grade, recording in 1 s pieces. A
ground-truth Imu at rest (REP-103: +9.81 m/s^2 on z, the specific force of a body on the ground)
goes in; the published ``linear_acceleration`` comes out on +z with the model's covariance; the
recorded truth fed through an independent AccelErrorModel with the documented seed
(``SeedSequence(seed, spawn_key=(ACCEL_STREAM,))``) gives the recorded output bit for bit; and
``gyro-sim analyze`` / ``gyro-sim replay`` take the pieces' directory or glob as one run.
"""
from __future__ import annotations

import re
import shutil

import numpy as np
import pytest
from conftest import diag_values

from gyro_sim import mcap as rec
from gyro_sim.design.presets import accel_config
from gyro_sim.emulator.errors import AccelErrorModel
from gyro_sim.emulator.errors.accel import accel_seed
from gyro_sim.emulator.errors.stochastic import bias_instability_variance

pytestmark = pytest.mark.ros
_NS = 1_000_000_000
FS = 400.0
SEED = 7
G = 9.81


@pytest.fixture(scope="module")
def accel_run(tmp_path_factory, request):
    """The node run: (received /imu messages, ordered piece paths)."""
    from sensor_msgs.msg import Imu

    ros = request.getfixturevalue("ros_module")
    d = tmp_path_factory.mktemp("accel") / "rec"
    node = ros.start_node({"rate_hz": FS, "noise": "off", "seed": SEED, "device_preset": "consumer_1deg_rt_h",
                           "input_type": "imu", "acceleration_input": "imu", "accel_model": "noisy",
                           "record": True, "record_dir": str(d), "record_max_duration_s": 1.0})
    imu = ros.subscribe_imu()
    diags = ros.subscribe_diagnostics()
    pub = ros.node.create_publisher(Imu, "imu_truth", 10)
    truth = Imu()
    truth.linear_acceleration.z = G
    ros.wait_for_imu(imu, 20)
    for _ in range(700):  # 3.5 s at 200 Hz
        pub.publish(truth)
        ros.spin_for(0.005)
    assert node.stop() == 0, node.log_path.read_text()
    pieces = sorted(d.glob("*.mcap"), key=lambda p: int(re.search(r"_(\d+)\.mcap$", p.name).group(1)))
    accel_diag = [d for arr in diags for name, d in diag_values(arr).items() if name.endswith(": accelerometer")]
    return imu, pieces, accel_diag


@pytest.fixture(scope="module")
def ros_module(tmp_path_factory):
    """A module-scoped twin of the ``ros`` fixture (one node run for the module's tests)."""
    import os

    import conftest

    mp = pytest.MonkeyPatch()
    domain = conftest._unique_domain_id()
    mp.setenv("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    mp.setenv("ROS_DOMAIN_ID", str(domain))
    mp.setenv("RMW_IMPLEMENTATION", os.environ.get("RMW_IMPLEMENTATION", "rmw_fastrtps_cpp"))
    mp.setenv("FASTDDS_BUILTIN_TRANSPORTS", os.environ.get("FASTDDS_BUILTIN_TRANSPORTS", "UDPv4"))
    mp.setenv("AMENT_PREFIX_PATH", conftest.ros_base_env(domain)["AMENT_PREFIX_PATH"])
    harness = conftest.RosHarness(tmp_path_factory.mktemp("ros"), domain)
    yield harness
    harness.close()
    mp.undo()


def _read(pieces, what):
    """A topic's arrays over the pieces (a last piece may hold only the closing /diagnostics)."""
    parts = []
    for p in pieces:
        try:
            parts.append(what(p))
        except LookupError:
            continue
    return {k: np.concatenate([x[k] for x in parts]) for k in parts[0] if k != "frame_id"}


def test_rest_reads_plus_g_on_z_with_the_model_covariance(accel_run):
    """REP-103: the truth's +9.81 on z comes out on z (x, y near 0); the covariance diagonal is the
    consumer grade's N^2 fs + q^2/12 + B^2 sum w (70 ug/sqrt(Hz), 2048 LSB/g, 40 ug) computed here."""
    imu, _, accel_diag = accel_run
    assert accel_diag and accel_diag[-1]["accel_model"] == "noisy" and accel_diag[-1]["model failures"] == "0"
    assert accel_diag[-1]["truth [m/s^2]"].split()[-1] == "9.81"  # /diagnostics: the latest truth
    la = np.array([[m.linear_acceleration.x, m.linear_acceleration.y, m.linear_acceleration.z]
                   for _, m in imu[-400:]])
    cfg = accel_config("consumer_1deg_rt_h")
    # turn-on bias sigma 0.098 m/s^2, scale factor 0.25 %, cross-axis 0.5 %: 6 sigma is < 0.7 m/s^2
    assert abs(la[:, 2].mean() - G) < 0.7 and np.all(np.abs(la[:, :2].mean(axis=0)) < 0.7), la.mean(axis=0)
    white = (70e-6 * 9.80665) ** 2 * FS
    quant = (9.80665 / 2048) ** 2 / 12
    want = white + quant + bias_instability_variance(cfg.term_spec(), FS)
    cov = np.array(imu[-1][1].linear_acceleration_covariance).reshape(3, 3)
    assert np.allclose(np.diag(cov), want, rtol=1e-12) and np.all(cov[~np.eye(3, dtype=bool)] == 0)
    # sample variance per axis: 8 blocks of 50 samples, within 4 block standard errors
    v = la.reshape(8, 50, 3).var(axis=1, ddof=1)
    assert np.all(np.abs(v.mean(axis=0) - want) < 4 * v.std(axis=0, ddof=1) / np.sqrt(8)), (v.mean(axis=0), want)


def test_recorded_channel_is_the_seeded_model_bit_for_bit(accel_run):
    """The recorded truth (/gyro_sim/linear_acceleration, per sample) through AccelErrorModel seeded with
    accel_seed(seed) reproduces every recorded linear_acceleration exactly, across the pieces."""
    _, pieces, _ = accel_run
    assert len(pieces) >= 3
    imu = _read(pieces, rec.read_imu_arrays)
    truth = _read(pieces, lambda p: rec.read_vector3_arrays(p, rec.TOPIC_LINEAR_ACCELERATION))
    # one truth per published sample at its stamp (a skip-ahead on a loaded machine leaves a gap in both:
    # the model, like the gyro emulator, steps only the published samples, so the pairing still holds)
    assert np.array_equal(imu["t_ns"], truth["t_ns"]) and np.all(np.diff(imu["t_ns"]) >= _NS // 400)
    assert np.any(truth["xyz"][:, 2] == G)
    model = AccelErrorModel(accel_config("consumer_1deg_rt_h"), 3, seed=accel_seed(SEED), fs_hz=FS)
    assert np.array_equal(model.apply(truth["xyz"], FS), imu["linear_acceleration"])
    assert np.all(imu["linear_acceleration_covariance"][:, 0] > 0)


def test_analyze_and_replay_take_the_pieces_as_one_run(accel_run, tmp_path):
    """A directory and a glob of the pieces analyse as one run (all samples, one grid); replay loads every
    piece's messages in order; a missing piece or a stranger file is one clear line, exit 2."""
    from gyro_sim.cli import main as cli
    from gyro_sim.mcap.pieces import run_pieces
    from ros_node import replay

    _, pieces, _ = accel_run
    n_all = len(_read(pieces, rec.read_imu_arrays)["t_ns"])
    d = pieces[0].parent
    assert run_pieces(str(d)) == pieces == run_pieces(str(d / "*.mcap"))
    out = tmp_path / "an"
    assert cli(["analyze", str(d), "--out", str(out), "--no-plots", "--quiet"]) == 0
    import json

    report = json.loads((out / "report.json").read_text())
    assert report["samples"] == n_all, report.get("notes")
    # the accelerometer section (gyro_sim.analysis.accel_report) against the seeded model's own draws
    acc = report["accelerometer"]
    assert acc["truth"] and acc["samples"] == n_all
    truth = _read(pieces, lambda p: rec.read_vector3_arrays(p, rec.TOPIC_LINEAR_ACCELERATION))["xyz"]
    model = AccelErrorModel(accel_config("consumer_1deg_rt_h"), 3, seed=accel_seed(SEED), fs_hz=FS)
    sensed = (1 + model.scale_factor_error) * (truth @ model.axis_matrix.T) + model.turn_on_bias
    want_bias = (sensed - truth).mean(axis=0)
    # the bias SE comes from N_BLOCKS block means, so (bias - want) / SE is Student-t with N_BLOCKS - 1
    # degrees of freedom: 4 SE is exceeded by chance 0.3 % of the time per axis (it was, once in CI, at
    # 4.07); the t quantile of a 1e-4 false alarm is 6.6, while a wrong turn-on bias or scale factor
    # (>= 0.1 m/s^2 here) is hundreds of SE away
    from scipy.stats import t as student_t

    from gyro_sim.analysis.accel_report import N_BLOCKS

    k_bias = float(student_t.ppf(1 - 0.5e-4, N_BLOCKS - 1))
    for j, ax in enumerate("xyz"):
        r = acc["axes"][ax]
        assert abs(r["bias_m_s2"] - want_bias[j]) < k_bias * r["bias_se_m_s2"], (ax, r, want_bias)
        sigma = 0.5 * (r["vrw_ci_m_s2_rthz"][1] - r["vrw_ci_m_s2_rthz"][0])  # 68 % chi-squared half-width
        assert abs(r["vrw_m_s2_rthz"] - r["vrw_published_m_s2_rthz"]) < 4 * sigma, (ax, r)
        # the fitted response to the truth's z: the model's (1 + s) A - I, column z
        m_z = (1 + model.scale_factor_error[j]) * model.axis_matrix[j, 2] - (j == 2)
        assert abs(r["per_truth"]["z"]["value"] - m_z) < 4 * r["per_truth"]["z"]["se"], (ax, r["per_truth"], m_z)
    msgs, channels = replay.prepare(str(d / "*.mcap"))
    assert len(msgs) == sum(sum(1 for _ in rec.read_serialized(p, warn=False)) for p in pieces)
    assert all(a[0] <= b[0] for a, b in zip(msgs, msgs[1:], strict=False))
    gap = tmp_path / "gap"
    gap.mkdir()
    for p in pieces[:1] + pieces[2:]:
        shutil.copy(p, gap / p.name)
    with pytest.raises(Exception, match=r"piece 1 missing"):
        run_pieces(str(gap))
    assert cli(["analyze", str(gap), "--out", str(tmp_path / "an2"), "--quiet"]) == 2


def test_start_errors_name_the_parameter_and_unit():
    """accel_model without a truth source, and an invalid accel.* value, are one line naming the ROS
    parameter (and its unit) as the user typed it (ros_node.accel, no node process needed)."""
    from ros_node import params as P
    from ros_node.accel import NodeAccelerometer, accel_base

    base = accel_base("consumer_1deg_rt_h")
    values = {s.name: P.default_value(s, None, base) for s in P.PARAMETERS if s.name in P.ACCEL_FIELDS}
    values.update(accel_model="noisy", acceleration_input="none", input_type="cmd", rate_hz=FS, seed=0)
    with pytest.raises(ValueError, match=r"^accel_model='noisy': needs the truth specific force"):
        NodeAccelerometer(None, values, base)
    values.update(acceleration_input="imu")  # imu needs input_type:=imu
    with pytest.raises(ValueError, match=r"^accel_model='noisy'.*acceleration_input='imu'"):
        NodeAccelerometer(None, values, base)
    values.update(acceleration_input="accel_cmd", **{"accel.range": -1.0})
    with pytest.raises(ValueError, match=r"^accel\.range=-1\.0 m/s\^2: must be > 0"):
        NodeAccelerometer(None, values, base)
    values["accel.range"] = 0.0  # 0 = no limit
    acc = NodeAccelerometer(None, values, base)
    assert acc.config.measurement_range_m_s2 is None and acc.config.quantum_m_s2 == pytest.approx(9.80665 / 2048)
    assert NodeAccelerometer(None, dict(values, accel_model="none"), base).covariance()[0] == -1.0
