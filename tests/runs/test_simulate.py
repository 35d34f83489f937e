"""Headless runs (`gyro-sim simulate`): profiles, MCAP contents, reproducibility, errors."""
import subprocess
import sys

import numpy as np
import pytest

from gyro_sim import mcap as rec
from gyro_sim.cli.app import main
from gyro_sim.emulator import EmulatorConfig, GyroEmulator
from gyro_sim.runs.profiles import AXIS_GAINS, hold_onto_grid, make_profile, profile_from_csv, profile_from_mcap
from gyro_sim.runs.simulate import run_to_mcap

QUIET = dict(thermomechanical_noise=False, pickoff_noise_f_rthz=0.0)


@pytest.mark.parametrize("name", ["step", "ramp", "sine", "chirp", "zero", "demo"])
def test_builtin_profiles_shape_and_levels(name):
    w = make_profile(name, 4.0, 400.0, 3, amplitude_rad_s=0.5, freq_hz=2.0, segment_s=1.0)
    assert w.shape == (1600, 3) and np.all(np.isfinite(w))
    assert np.abs(w[:, 0]).max() <= 0.5 + 1e-12
    assert np.allclose(w[:, 1], AXIS_GAINS[1] * w[:, 0]) and np.allclose(w[:, 2], AXIS_GAINS[2] * w[:, 0])
    if name == "step":
        assert set(np.round(w[:, 0], 9)) == {0.0, 0.5, -0.5}  # 4 s of 1 s segments: 0, +A, 0, -A
        assert w[400, 0] == 0.5 and w[1200, 0] == -0.5  # 0, +A, 0, -A per 1 s segment
    if name == "sine":
        t = np.arange(1600) / 400.0
        assert np.allclose(w[:, 0], 0.5 * np.sin(2 * np.pi * 2.0 * t))


def test_hold_onto_grid_is_a_zero_order_hold():
    t = np.array([0.0, 0.1, 0.25])
    v = np.array([[1.0], [2.0], [3.0]])
    g = hold_onto_grid(t, v, np.array([0.0, 0.05, 0.1, 0.2, 0.3]))
    assert g[:, 0].tolist() == [1.0, 1.0, 2.0, 2.0, 3.0]


def test_run_to_mcap_writes_every_topic_interleaved_and_reproducibly(tmp_path):
    cfg = EmulatorConfig.make(n_axes=3, angle_random_walk_rad_s_rthz=1e-3)
    w = make_profile("step", 1.5, 400.0, 3, 0.4, segment_s=0.5)
    p1, p2 = tmp_path / "a.mcap", tmp_path / "b.mcap"
    s1 = run_to_mcap(cfg, w, p1, seed=7, block_steps=100)
    run_to_mcap(cfg, w, p2, seed=7, block_steps=100)
    assert p1.read_bytes() == p2.read_bytes()  # one seed reproduces the file bit for bit
    topics = rec.list_topics(p1)
    for t in (rec.TOPIC_IMU, rec.TOPIC_ANGULAR_RATE_CMD, rec.TOPIC_TRUE_RATE, rec.TOPIC_RATE_I,
              rec.TOPIC_QUADRATURE, rec.TOPIC_DRIVE_AMPLITUDE, rec.TOPIC_DIAGNOSTICS):
        assert t in topics
    imu = rec.read_imu_arrays(p1)
    assert len(imu["t_ns"]) == 600 and s1.n_steps == 600
    assert np.all(np.diff(imu["t_ns"]) == 2_500_000)  # 400 Hz grid, stamps = end of each period
    assert imu["t_ns"][0] == 2_500_000
    # the published samples equal a direct emulator run with the same seed (in one call instead of
    # blocks of 100: same arithmetic up to BLAS summation order, not bit equality)
    direct = GyroEmulator(cfg, seed=7).run(w)
    assert np.allclose(imu["angular_velocity"], direct.rate_rad_s, rtol=0, atol=1e-10)  # measured 1.5e-12
    var = GyroEmulator(cfg, seed=7).figures()["rate_variance_rad2_s2"]
    assert np.allclose(imu["covariance"][0].reshape(3, 3), np.diag(var))
    meta = rec.read_metadata(p1)
    assert meta["seed"] == 7 and meta["config"]["n_axes"] == 3 and "figures" in meta
    truth = rec.read_vector3_arrays(p1, rec.TOPIC_TRUE_RATE)
    assert np.array_equal(truth["xyz"], w)


def test_profiles_from_csv_and_recorded_mcap_replay_through_the_emulator(tmp_path):
    csv = tmp_path / "t.csv"
    csv.write_text("t_s,wx,wy,wz\n0,0,0,0\n0.5,1.0,-1.0,0.5\n")
    w = profile_from_csv(csv, 400.0, 3, duration_s=1.0)
    assert w.shape == (400, 3) and np.all(w[:200] == 0) and np.allclose(w[200:], [1.0, -1.0, 0.5])
    # a recorded ground truth (here an Imu topic) drives a new run
    src = tmp_path / "src.mcap"
    with rec.McapRecorder(src) as r:
        t = np.arange(1, 201) * 5_000_000  # 200 Hz
        av = np.zeros((200, 3))
        av[100:] = [0.3, 0.0, -0.2]
        r.write_imu_batch(t, av, np.zeros(9))
    w2 = profile_from_mcap(src, 400.0, 3, topic="/imu")
    assert w2.shape[1] == 3 and np.allclose(w2[-1], [0.3, 0.0, -0.2]) and w2[0, 0] == 0.0


def test_simulate_cli_end_to_end_and_errors(tmp_path, capsys):
    out = tmp_path / "s.mcap"
    assert main(["simulate", "--profile", "sine", "--duration", "0.5", "--axes", "1", "--quiet",
                 "--out", str(out), "--seed", "3"]) == 0
    assert "wrote" in capsys.readouterr().out
    assert rec.list_topics(out)[rec.TOPIC_IMU] == rec.IMU_TYPE
    # bad arguments: one clear line, non-zero exit, no traceback
    cases = [
        (["simulate", "--profile", "nonsense", "--duration", "1"], "unknown profile"),
        (["simulate", "--profile", "step"], "--duration is required"),
        (["simulate", "--profile", "step", "--duration", "1", "--vdc", "40"], "pull-in"),
        (["simulate", "--profile", "step", "--duration", "1", "--vac", "3"], "linearity limit"),
        (["simulate", "--profile", str(tmp_path / "missing.csv")], "not found"),
    ]
    for argv, msg in cases:
        p = subprocess.run([sys.executable, "-m", "gyro_sim.cli", *argv, "--out", str(tmp_path / "x.mcap")],
                           capture_output=True, text=True)
        assert p.returncode == 2, (argv, p.stderr)
        lines = [ln for ln in p.stderr.splitlines() if ln.strip()]
        assert len(lines) == 1 and msg in lines[0] and "Traceback" not in p.stderr, (argv, p.stderr)


def test_run_writers_share_one_metadata_layout_and_rate_i(tmp_path):
    """simulate and the synthesiser (also sweep --mcap) write the same description layout, and
    /gyro_sim/rate_i is the pre-error-model in-phase rate (a turn-on bias separates it from /imu)."""
    from gyro_sim.runs import synth

    cfg = EmulatorConfig.make(n_axes=3, turn_on_bias_sigma_rad_s=0.5)
    w = make_profile("step", 1.0, 400.0, 3, 0.4, segment_s=0.5)
    sim = tmp_path / "sim.mcap"
    run_to_mcap(cfg, w, sim, seed=3, extra_metadata={"profile": "step"})
    out, fig, emu = synth.emulate(w, cfg, seed=3)
    syn = synth.emulator_mcap(tmp_path / "syn.mcap", out, fig, cfg, 3)
    metas = [rec.read_metadata(p) for p in (sim, syn)]
    for meta, source in zip(metas, (rec.SOURCE_SIMULATE, rec.SOURCE_SYNTH), strict=False):
        assert set(meta) == set(rec.RUN_KEYS) and meta["source"] == source
        assert meta["metadata_version"] == rec.METADATA_VERSION and meta["seed"] == 3
        assert meta["config"]["n_axes"] == 3 and meta["config"]["device"]["gap_m"] > 0
        assert meta["config"]["errors"]["turn_on_bias_sigma_rad_s"] == 0.5
        assert len(meta["figures"]["bandwidth_hz"]) == 3
    assert metas[0]["run"] == {"profile": "step"}
    assert metas[0]["config"] == metas[1]["config"]
    assert metas[0]["figures"].keys() == metas[1]["figures"].keys()
    for path in (sim, syn):
        imu = rec.read_imu_arrays(path)["angular_velocity"]
        rate_i = rec.read_vector3_arrays(path, rec.TOPIC_RATE_I)["xyz"]
        bias = np.asarray(rec.read_metadata(path)["figures"]["error_model"]["turn_on_bias_rad_s"])
        assert np.abs(bias).max() > 1e-3
        np.testing.assert_allclose(imu - rate_i, np.broadcast_to(bias, imu.shape), rtol=0, atol=1e-12)
