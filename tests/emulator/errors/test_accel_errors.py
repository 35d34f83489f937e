"""The accelerometer error model (IEEE 1293, gyro_sim.emulator.errors.accel): the gyro's terms, in m/s^2."""
from __future__ import annotations

import allantools
import numpy as np
import pytest

from gyro_sim.design.presets import ACCEL_GRADES, accel_config, list_presets, load_preset
from gyro_sim.emulator.errors import AccelErrorModel, AccelErrorModelConfig, ErrorModelConfig, ImuErrorModel
from gyro_sim.emulator.errors.accel import accel_seed
from gyro_sim.validation import ParameterError

FS = 400.0
G = 9.80665
REST = np.array([0.0, 0.0, G])  # REP-103 body frame at rest, z up: the specific force is +g on z


def test_same_code_as_the_gyro():
    """Equal terms under the two names give bit-identical output: one implementation, not a copy."""
    acc = AccelErrorModelConfig(velocity_random_walk_m_s2_rthz=1e-3, bias_instability_m_s2=2e-4,
                                acceleration_random_walk_m_s2_rts=1e-5, turn_on_bias_sigma_m_s2=0.01,
                                scale_factor_sigma_ppm=300.0, misalignment_sigma_rad=1e-3, cross_axis_sigma=1e-3,
                                measurement_range_m_s2=50.0, quantum_m_s2=1e-4, quantization_mode="velocity")
    gyro = ErrorModelConfig(angle_random_walk_rad_s_rthz=1e-3, bias_instability_rad_s=2e-4,
                            rate_random_walk_rad_s_rts=1e-5, turn_on_bias_sigma_rad_s=0.01,
                            scale_factor_sigma_ppm=300.0, misalignment_sigma_rad=1e-3, cross_axis_sigma=1e-3,
                            measurement_range_rad_s=50.0, quantum_rad_s=1e-4, quantization_mode="angle")
    assert acc.term_spec() == gyro.term_spec()
    x = np.random.default_rng(0).normal(0.0, 5.0, (3000, 3))
    a = AccelErrorModel(acc, 3, seed=accel_seed(5), fs_hz=FS).apply(x, FS)
    g = ImuErrorModel(gyro, 3, seed=accel_seed(5), fs_hz=FS).apply(x, FS)
    assert np.array_equal(a, g)


def test_seeding_reproducible_and_apart_from_the_gyro():
    """One node seed reproduces the accelerometer bit for bit; its streams are not the gyro emulator's
    (the gyro spawns SeedSequence(seed).spawn(n) children, the accelerometer spawn_key=(ACCEL_STREAM,))."""
    cfg = AccelErrorModelConfig(velocity_random_walk_m_s2_rthz=1e-3)
    x = np.tile(REST, (1000, 1))
    one = AccelErrorModel(cfg, seed=accel_seed(3), fs_hz=FS).apply(x, FS)
    two = AccelErrorModel(cfg, seed=accel_seed(3), fs_hz=FS).apply(x, FS)
    assert np.array_equal(one, two)
    assert not np.array_equal(one, AccelErrorModel(cfg, seed=accel_seed(4), fs_hz=FS).apply(x, FS))
    keys = {tuple(c.spawn_key) for c in np.random.SeedSequence(3).spawn(64)}
    assert tuple(accel_seed(3).spawn_key) not in keys


def test_covariance_is_the_sample_variance():
    """At rest, consumer grade (VRW 70 ug/sqrt(Hz), quantum 2048 LSB/g): the published samples' variance
    per axis equals sample_variance_m2_s4 (N^2 fs + B^2 sum w + q^2/12) within 4 block standard errors
    (20 blocks of 10 s). The flicker band is cut to 2 s so that its whole process variance shows within a
    block; the turn-on bias and scale factor shift the mean only."""
    cfg = accel_config("consumer_1deg_rt_h", bias_instability_tau_max_s=2.0)
    model = AccelErrorModel(cfg, seed=accel_seed(1), fs_hz=FS)
    y = model.apply(np.tile(REST, (80_000, 1)), FS)
    blocks = y.reshape(20, -1, 3)
    v = blocks.var(axis=1, ddof=1)  # (20, 3)
    mean, se = v.mean(axis=0), v.std(axis=0, ddof=1) / np.sqrt(v.shape[0])
    want = model.sample_variance_m2_s4(FS)
    assert np.all(np.abs(mean - want) < 4 * se), (mean, want, se)
    white = cfg.velocity_random_walk_m_s2_rthz ** 2 * FS
    assert want[0] == pytest.approx(white + cfg.quantum_m_s2 ** 2 / 12 + model.variance_terms(FS)[1], rel=1e-12)


def test_vrw_from_allantools():
    """White specific-force noise N = 1e-3 m/s^2/sqrt(Hz): allantools' overlapping Allan deviation at
    tau = 0.1..3 s equals N / sqrt(tau) within 4 standard errors (IEEE 1293 VRW, slope -1/2). The standard
    error is that of the chi-squared estimate with Greenhall's equivalent degrees of freedom for white
    noise (allantools.edf_greenhall): sigma / sqrt(2 edf) (the overlapping terms are correlated, so
    allantools' own sigma / sqrt(n_terms) would be several times too small)."""
    N = 1e-3
    model = AccelErrorModel(AccelErrorModelConfig(velocity_random_walk_m_s2_rthz=N), seed=accel_seed(2), fs_hz=FS)
    y = model.apply(np.tile(REST, (120_000, 1)), FS)[:, 2]
    taus, adev, _, _ = allantools.oadev(y, rate=FS, data_type="freq", taus=np.array([0.1, 0.3, 1.0, 3.0]))
    want = N / np.sqrt(taus)
    edf = np.array([allantools.edf_greenhall(alpha=0, d=2, m=int(round(t * FS)), N=y.size, overlapping=True,
                                             modified=False) for t in taus])
    err = want / np.sqrt(2.0 * edf)
    assert np.all(np.abs(adev - want) < 4 * err), (adev, want, err)
    assert np.allclose(model.theoretical_adev(taus, FS), want, rtol=1e-12)


def test_frame_and_range():
    """No term: the specific force passes unchanged (+9.81 on z stays on z); the range clips and flags."""
    x = np.array([[0.0, 0.0, G], [200.0, -200.0, G]])
    assert np.array_equal(AccelErrorModel(None, fs_hz=FS).apply(x, FS), x)
    out, sat = AccelErrorModel(AccelErrorModelConfig(measurement_range_m_s2=16 * G), fs_hz=FS).apply_with_flags(x, FS)
    assert out[1, 0] == 16 * G and out[1, 1] == -16 * G and out[0, 2] == G
    assert sat.tolist() == [[False, False, False], [True, True, False]]


def test_validation_names_the_accelerometer_field():
    with pytest.raises(ParameterError, match=r"^measurement_range_m_s2=-1\.0: must be > 0"):
        AccelErrorModelConfig(measurement_range_m_s2=-1.0)
    with pytest.raises(ParameterError, match="^quantization_mode='rate'"):
        AccelErrorModelConfig(quantization_mode="rate")
    with pytest.raises(ParameterError, match="^velocity_random_walk_m_s2_rthz"):
        AccelErrorModelConfig(velocity_random_walk_m_s2_rthz=-1e-3)


def test_presets_carry_their_grade():
    """Every shipped preset names an accelerometer grade; its figures are ACCEL_GRADES' (the docstring table)."""
    grades = {"consumer_1deg_rt_h": "consumer", "tactical_0p1deg_rt_h": "tactical", "paper_air": "industrial",
              "paper_vacuum": "industrial"}
    for name in list_presets():
        assert load_preset(name)["accelerometer"] == ACCEL_GRADES[grades[name]], name
    # the consumer VRW is 70 ug/sqrt(Hz), the tactical 0.008 m/s/sqrt(h)
    assert accel_config("consumer_1deg_rt_h").velocity_random_walk_m_s2_rthz == pytest.approx(70e-6 * G)
    assert accel_config("tactical_0p1deg_rt_h").velocity_random_walk_m_s2_rthz == pytest.approx(0.008 / 60)
