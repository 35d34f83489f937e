"""Emulator readout, noise, reproducibility and validation."""
import math

import numpy as np
import pytest
from scipy import signal

from gyro_sim.analysis.allan import fit_noise_terms, overlapping_adev
from gyro_sim.emulator import EmulatorConfig, GyroEmulator
from gyro_sim.emulator.readout import Demodulator, _sos_to_ss
from gyro_sim.validation import ParameterError, PullInError

QUIET = dict(thermomechanical_noise=False, pickoff_noise_f_rthz=0.0)


def cfg(**kw):
    return EmulatorConfig().replace(**kw)


# ----------------------------------------------------------------- filters
def test_state_space_lowpass_equals_sosfilt():
    d = Demodulator(2, 10, 16, 4, 1.6e5, 4, 50.0)
    x = np.random.default_rng(0).standard_normal((2, 16 * 20)) + 1j * np.random.default_rng(1).standard_normal((2, 320))
    got = np.concatenate([d.lowpass(x[:, 16 * k:16 * (k + 3)]) for k in range(0, 20, 3)] +
                         [d.lowpass(x[:, 16 * 21:])], axis=1)  # last output of each period, uneven calls
    ref = signal.sosfilt(d.sos, x.real, axis=-1) + 1j * signal.sosfilt(d.sos, x.imag, axis=-1)
    assert np.allclose(got, ref[:, 15::16], rtol=0, atol=1e-12)
    # long calls take the modal (lfilter) path: same result
    d.reset()
    got2 = np.concatenate([d.lowpass(x[:, :16 * 12]), d.lowpass(x[:, 16 * 12:])], axis=1)
    assert np.allclose(got2, ref[:, 15::16], rtol=0, atol=1e-12)
    A, B, C, D = _sos_to_ss(d.sos)
    assert np.isclose((C @ np.linalg.solve(np.eye(len(A)) - A, B) + D).item(), 1.0, rtol=1e-9)  # unit DC gain


def test_fir_rejects_the_2w_mixing_product_and_passes_the_band():
    emu = GyroEmulator(cfg(n_axes=1, **QUIET), seed=0, _calibrate=False)
    d = emu.demod
    w, h = signal.freqz(d.fir_taps, worN=[0.0, 50.0, 2 * emu.w_drive_nominal[0] / (2 * np.pi)], fs=d.fs_hz)
    mag = np.abs(h)
    assert abs(mag[0] - 1) < 1e-12
    assert abs(mag[1] - 1) < 1e-3  # < 0.1 % droop at the 50 Hz rate cutoff (included in rate_transfer)
    assert mag[2] < 1e-3  # 2w product at ~69 kHz: below -60 dB


# ------------------------------------------------------ accuracy, bandwidth
def test_constant_rates_read_back_within_the_stated_scale_factor_accuracy():
    """Accuracy statement (README): |output/input - 1| < 0.5 % after settling, noise-free, |rate| <= 1000 deg/s."""
    emu = GyroEmulator(cfg(n_axes=3, **QUIET), seed=0)
    for r in (0.05, 1.0, 5.0, 17.0):  # rad/s, up to ~1000 deg/s
        w = np.tile([r, -r, 0.5 * r], (160, 1))
        out = emu.run(w)
        got = out.rate_i_rad_s[-40:].mean(axis=0)
        assert np.allclose(got, w[0], rtol=5e-3), (r, got)
        assert np.allclose(out.rate_rad_s[-40:].mean(axis=0), got)  # error model off by default
    assert np.allclose(emu.calibration["gain_ratio"], 1.0, atol=1e-4)  # start-up calibration agrees with the model


def test_step_response_bandwidth_matches_the_predicted_transfer():
    """The -3 dB bandwidth measured from a step response equals the model transfer (LPF x mode split)."""
    emu = GyroEmulator(cfg(n_axes=1, **QUIET), seed=0, _calibrate=False)
    emu.run(np.zeros((40, 1)))
    out = emu.run(np.ones((400, 1)))
    y = out.rate_i_rad_s[:, 0]
    # the step response's derivative is the impulse response; its spectrum the transfer
    h = np.diff(np.concatenate([[0.0], y]))
    f = np.fft.rfftfreq(4096, d=emu.dt_s)
    H = np.abs(np.fft.rfft(h, 4096))
    H /= H[0]
    bw_meas = f[np.nonzero(H < 1 / np.sqrt(2))[0][0]]
    bw_pred = emu.bandwidth_hz()[0]
    assert abs(bw_meas - bw_pred) < 0.1 * 400 / 4096 * 4 + 0.02 * bw_pred  # FFT bin resolution + 2 %
    # the mechanical part matters: the bandwidth differs from the bare 50 Hz filter
    assert bw_pred < 50.0


# ---------------------------------------------------------------- noise
@pytest.mark.slow
def test_thermomechanical_arw_matches_the_fluctuation_dissipation_value():
    """ARW of a zero-rate run (Allan fit around tau = 1 s) equals sqrt(4 kT c) / (2 gamma w a_d) within 10 %.

    200 s at 400 Hz: the slope -1/2 fit over tau 0.04-10 s has a 1-sigma CI of ~2 %.
    """
    emu = GyroEmulator(cfg(n_axes=1, pickoff_noise_f_rthz=0.0), seed=11, _calibrate=False)
    out = emu.run(np.zeros((200 * 400, 1)))
    r = overlapping_adev(out.rate_i_rad_s[:, 0], 400.0)
    terms = fit_noise_terms(r.taus_s, r.adev, n_samples=len(out.t_s), fs_hz=400.0)
    n_meas = terms.arw_rad_s_rthz.value
    n_pred = emu.figures()["arw_thermomechanical_rad_s_rthz"][0]
    # independent recomputation from the fluctuation-dissipation theorem and the model
    m = emu.models[0]
    kT = 1.380649e-23 * 300.0
    c_s = m.damping_n_s_m[1]
    n_fdt = math.sqrt(4 * kT * c_s) / (2 * m.coriolis_kg * emu.w_drive_nominal[0] * emu.drive_amplitude_m[0])
    assert n_pred == pytest.approx(n_fdt, rel=1e-9)
    assert n_meas == pytest.approx(n_pred, rel=0.10)
    # the published-sample variance used for the Imu covariance matches the run
    assert out.rate_i_rad_s.var() == pytest.approx(emu.figures()["rate_variance_rad2_s2"][0], rel=0.05)


def test_configured_ieee952_terms_come_back_from_the_allan_deviation():
    fs = 400.0
    N = 1e-3  # rad/s/sqrt(Hz)
    B = 2e-3  # rad/s: the ARW line crosses the 0.664 B floor at tau ~ 0.6 s, the floor spans 2-100 s here
    emu = GyroEmulator(cfg(n_axes=1, angle_random_walk_rad_s_rthz=N, bias_instability_rad_s=B, **QUIET), seed=5,
                       _calibrate=False)
    out = emu.run(np.zeros((200 * 400, 1)))
    r = overlapping_adev(out.rate_rad_s[:, 0], fs)
    t = fit_noise_terms(r.taus_s, r.adev, n_samples=len(out.t_s), fs_hz=fs)
    assert t.arw_rad_s_rthz.value == pytest.approx(N, rel=0.10)  # few-% CI for 200 s plus the flicker share
    # bias instability: the flat floor (tau 2-100 s) is 0.664 B; its median over ~6 octave points of a
    # 200 s run scatters by ~15 % (few clusters at long tau), so 25 %
    floor = np.median(r.adev[(r.taus_s >= 2) & (r.taus_s <= 100)])
    assert floor / 0.6643 == pytest.approx(B, rel=0.25)


# ----------------------------------------------------- reproducibility
def test_same_seed_identical_different_seed_different_and_streams_independent():
    c = cfg(n_axes=3, angle_random_walk_rad_s_rthz=1e-3)
    w = np.zeros((200, 3))
    a = GyroEmulator(c, seed=42).run(w)
    b = GyroEmulator(c, seed=42).run(w)
    d = GyroEmulator(c, seed=43).run(w)
    assert np.array_equal(a.rate_rad_s, b.rate_rad_s) and np.array_equal(a.quadrature_rad_s, b.quadrature_rad_s)
    assert not np.allclose(a.rate_rad_s, d.rate_rad_s)
    # thermal (physics) stream vs configured error-model stream: uncorrelated
    phys = a.rate_i_rad_s[50:].ravel()
    err = (a.rate_rad_s - a.rate_i_rad_s)[50:].ravel()
    rho = np.corrcoef(phys, err)[0, 1]
    assert abs(rho) < 4 / math.sqrt(len(phys))
    # axes are independent devices
    rxy = np.corrcoef(a.rate_i_rad_s[50:, 0], a.rate_i_rad_s[50:, 1])[0, 1]
    assert abs(rxy) < 4 / math.sqrt(150) * 3  # filtered noise: ~1/9 as many independent samples


# -------------------------------------------------------- bad input
def test_non_finite_rates_are_rejected_and_do_not_poison_the_state():
    emu = GyroEmulator(cfg(n_axes=3, **QUIET), seed=0, _calibrate=False)
    emu.run(np.ones((20, 3)))
    state = emu.state().copy()
    t = emu.time_s
    for bad in (np.nan, np.inf, -np.inf):
        w = np.ones((5, 3))
        w[3, 1] = bad
        with pytest.raises(ValueError, match="axis y"):
            emu.run(w)
    assert np.array_equal(emu.state(), state) and emu.time_s == t
    out = emu.run(np.ones((20, 3)))
    assert np.all(np.isfinite(out.rate_rad_s))


def test_rates_beyond_the_range_saturate():
    emu = GyroEmulator(cfg(n_axes=1, measurement_range_rad_s=2.0, **QUIET), seed=0, _calibrate=False)
    out = emu.run(np.full((120, 1), 5.0))
    assert out.rate_rad_s.max() <= 2.0 and out.saturated[-10:].all()


@pytest.mark.parametrize(
    "changes, field",
    [
        (dict(output_rate_hz=-400.0), "output_rate_hz"),
        (dict(output_rate_hz=1e9), "output_rate_hz"),
        (dict(lpf_cutoff_hz=-5.0), "lpf_cutoff_hz"),
        (dict(lpf_cutoff_hz=300.0), "lpf_cutoff_hz"),  # above the output Nyquist
        (dict(quality_factor=0.0), "quality_factor"),
        (dict(quality_factor=float("nan")), "quality_factor"),
        (dict(n_axes=2), "n_axes"),
        (dict(drive_mode="magic"), "drive_mode"),
        (dict(samples_per_cycle=4), "samples_per_cycle"),
        (dict(temperature_k=-1.0), "temperature_k"),
        (dict(v_dc_v=0.0), "v_dc_v"),
    ],
)
def test_bad_parameters_name_the_field(changes, field):
    with pytest.raises(ParameterError, match=field):
        EmulatorConfig().replace(**changes)


def test_pull_in_and_linearity_limit_are_refused_or_flagged():
    with pytest.raises(PullInError, match="v_dc_v"):
        GyroEmulator(cfg(n_axes=1, v_dc_v=30.0), seed=0)
    with pytest.raises(ParameterError, match="linearity limit"):
        GyroEmulator(cfg(n_axes=1, v_ac_v=3.0), seed=0)  # the paper's V_AC at Q = 200: ~5 um > gap
    emu = GyroEmulator(cfg(n_axes=1, v_ac_v=3.0, allow_nonlinear=True, **QUIET), seed=0, _calibrate=False)
    out = emu.run(np.zeros((4, 1)))
    assert out.nonlinear and emu.figures()["amplitude_gap_ratio"] > 2.0


def test_closed_loop_drive_locks_from_an_offset_start():
    emu = GyroEmulator(cfg(n_axes=1, drive_mode="closed_loop", pll_start_offset_hz=20.0, **QUIET), seed=0)
    out = emu.run(np.zeros((120, 1)))
    f = out.drive_frequency_hz[:, 0]
    assert f[0] - emu.w_drive_nominal[0] / (2 * np.pi) == pytest.approx(20.0, abs=0.5)  # start-up transient
    assert not out.locked[0, 0] and out.locked[-20:, 0].all()
    assert f[-1] == pytest.approx(emu.w_drive_nominal[0] / (2 * np.pi), abs=0.2)  # locked to resonance
    assert out.drive_amplitude_m[-1, 0] == pytest.approx(emu.drive_target_m, rel=0.01)  # AGC holds amplitude
    o2 = emu.run(np.full((200, 1), 2.0))
    assert o2.rate_i_rad_s[-50:].mean() == pytest.approx(2.0, rel=5e-3)


def test_summed_carrier_readout_equals_explicit_samples():
    """The default readout sums the FIR over the internal samples in closed form; the explicit path
    (keep_samples) forms every carrier-rate sample. Same chain, only the order of the sums differs."""
    w = np.concatenate([np.zeros((60, 3)), np.tile([2.0, -1.0, 0.5], (140, 1)),
                        np.sin(np.linspace(0, 20, 200))[:, None] * [1.0, 3.0, -2.0]])
    a = GyroEmulator(cfg(n_axes=3, fidelity="carrier"), seed=21)
    b = GyroEmulator(cfg(n_axes=3, fidelity="carrier"), seed=21)
    b.keep_samples = True
    oa, ob = a.run(w), b.run(w)
    assert np.max(np.abs(oa.rate_i_rad_s - ob.rate_i_rad_s)) < 1e-10  # measured 1.3e-12
    assert np.max(np.abs(oa.quadrature_rad_s - ob.quadrature_rad_s)) < 1e-10
    # closed loop too (one period per batch, the NCO frequency changes every period)
    c1 = GyroEmulator(cfg(n_axes=1, drive_mode="closed_loop"), seed=2)
    c2 = GyroEmulator(cfg(n_axes=1, drive_mode="closed_loop"), seed=2)
    c2.keep_samples = True
    r1, r2 = c1.run(np.full((80, 1), 1.0)), c2.run(np.full((80, 1), 1.0))
    assert np.max(np.abs(r1.rate_i_rad_s - r2.rate_i_rad_s)) < 1e-10


def test_envelope_fidelity_agrees_with_carrier_resolved():
    """Same seed, same noise draws: the envelope readout differs only by the intra-interval variation
    of the transient baseband (noise re-excites it every interval) and the FIR's stop-band leakage.

    Measured: noise-free < 1e-4 of full scale; with noise ~3 % of the noise sigma sample by sample,
    and the same noise level to < 1 %."""
    w = np.concatenate([np.zeros((60, 3)), np.tile([2.0, -1.0, 0.5], (140, 1)),
                        np.sin(np.linspace(0, 20, 200))[:, None] * [1.0, 3.0, -2.0]])
    outs = {}
    for fid in ("carrier", "envelope"):
        emu = GyroEmulator(cfg(n_axes=3, fidelity=fid), seed=21)
        outs[fid] = emu.run(w)
    c, e = outs["carrier"].rate_i_rad_s, outs["envelope"].rate_i_rad_s
    noise = c[:60].std()
    assert np.max(np.abs(c - e)) < 0.06 * noise
    assert e[:60].std() == pytest.approx(noise, rel=0.01)
    assert np.array_equal(outs["carrier"].drive_amplitude_m, outs["envelope"].drive_amplitude_m)  # same state
    # noise-free: rates agree to 1e-3 relative
    q = {}
    for fid in ("carrier", "envelope"):
        q[fid] = GyroEmulator(cfg(n_axes=3, fidelity=fid, **QUIET), seed=0, _calibrate=False).run(w).rate_i_rad_s
    assert np.max(np.abs(q["carrier"] - q["envelope"])) < 1e-3 * np.abs(w).max()


def test_configured_rate_random_walk_comes_back_from_the_allan_deviation():
    """K (rad/s/sqrt(s)) read at tau = 3 s off the +1/2 slope; 300 s: the slope region 10-100 s has
    few clusters (EDF ~ 10-30), so 25 %."""
    fs = 400.0
    N, K = 1e-3, 1e-3
    emu = GyroEmulator(cfg(n_axes=1, angle_random_walk_rad_s_rthz=N, rate_random_walk_rad_s_rts=K,
                           fidelity="envelope", **QUIET), seed=8, _calibrate=False)
    out = emu.run(np.zeros((300 * 400, 1)))
    r = overlapping_adev(out.rate_rad_s[:, 0], fs)
    t = fit_noise_terms(r.taus_s, r.adev, n_samples=len(out.t_s), fs_hz=fs)
    assert t.arw_rad_s_rthz.value == pytest.approx(N, rel=0.10)
    assert t.rrw_rad_s_rts is not None and t.rrw_rad_s_rts.value == pytest.approx(K, rel=0.25)


def test_triaxial_fabrication_mismatch_gives_distinct_devices_that_still_read_true():
    """axis_mismatch_fraction draws per-axis beam width/thickness errors from the seed: the three devices
    get their own resonances and scale factors (derived per axis), and each reads its rate within 0.5 %."""
    c = cfg(n_axes=3, axis_mismatch_fraction=0.01, **QUIET)
    emu = GyroEmulator(c, seed=4)
    f = emu.figures()["drive_frequency_hz"]
    assert len(set(np.round(f, 3))) == 3 and np.ptp(f) > 10.0  # ~1 % stiffness spread -> >10 Hz apart
    assert np.ptp(emu.scale_factor) > 0
    out = emu.run(np.tile([1.5, -0.7, 3.0], (200, 1)))
    assert np.allclose(out.rate_i_rad_s[-40:].mean(axis=0), [1.5, -0.7, 3.0], rtol=5e-3)
    # the same seed reproduces the same devices
    assert np.array_equal(GyroEmulator(c, seed=4, _calibrate=False).figures()["drive_frequency_hz"], f)
