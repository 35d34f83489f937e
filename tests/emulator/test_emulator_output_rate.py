"""The output-rate integrator (default fidelity) against the carrier-resolved reference path.

Independent checks:
* noise-free, sample by sample, against the reference path (``fidelity='carrier'``, exact
  rebuild of the discretisation at every rate change): 1e-9 of full scale required, ~1e-12
  measured, for held, stepped, sine and chirp rates with Euler kicks, 3 axes (also with
  fabrication mismatch: distinct maps per axis), and beyond the Taylor series' reach;
* with noise, exactly: the reference's own noise draws, rotated into the period frame, fed to the
  new path give the same samples to 1e-9 of full scale (the noise map is the same linear map);
* with noise, in distribution: the sampler (``L L^T = G G^T``) against the reference's statistics;
* the mechanical state against ``solve_ivp`` (a third method).
"""
from __future__ import annotations

import numpy as np
import pytest
from scipy import signal
from scipy.integrate import solve_ivp

from gyro_sim.analysis.allan import overlapping_adev
from gyro_sim.emulator import EmulatorConfig, GyroEmulator
from gyro_sim.emulator.period_map import N_FIXED

QUIET = dict(thermomechanical_noise=False, pickoff_noise_f_rthz=0.0)
FS = np.radians(2000.0)  # full scale (rad/s)


def _pair(n_axes=3, seed=1, **kw):
    new = GyroEmulator(EmulatorConfig.make(n_axes=n_axes, **kw), seed=seed)
    ref = GyroEmulator(EmulatorConfig.make(n_axes=n_axes, fidelity="carrier", omega_cache_tol_rad_s=0.0, **kw),
                       seed=seed)
    assert new.fidelity == "output" and ref.fidelity == "carrier"
    return new, ref


def _profiles(n):
    t = np.arange(n) / 400.0
    return {
        "held": np.tile([0.5, -3.0, 20.0], (n, 1)),
        "stepped": np.stack([np.where(t > 0.5, 1.0, 0.0) + 0.3 * np.round(np.sin(3 * t)),
                             np.where(t > 1.0, -FS, 0.0), 5.0 * np.floor(4 * t)], 1),
        "sine": np.stack([20.0 * np.sin(2 * np.pi * 5 * t), 1.0 * np.sin(2 * np.pi * 37 * t),
                          FS * np.sin(2 * np.pi * 0.7 * t)], 1),
        "chirp": np.stack([30.0 * np.sin(2 * np.pi * (1 + 20 * t) * t)] * 3, 1) * [1.0, -0.5, 0.1],
    }


@pytest.mark.parametrize("name", ["held", "stepped", "sine", "chirp"])
def test_noise_free_equals_reference(name):
    n = 1200
    w = _profiles(n)[name]
    new, ref = _pair(**QUIET)
    a, b = new.run(w), ref.run(w)
    for k in ("rate_i_rad_s", "quadrature_rad_s"):
        assert np.max(np.abs(getattr(a, k) - getattr(b, k))) < 1e-9 * FS, k
    assert np.max(np.abs(a.drive_amplitude_m - b.drive_amplitude_m)) < 1e-9 * new.drive_amplitude_m.max()
    assert np.array_equal(a.t_s, b.t_s)


def test_noise_free_equals_reference_with_mismatched_axes_and_beyond_the_series():
    """Distinct devices per axis (one map each) and rates past rho/2 (exact maps at their own rate)."""
    n = 600
    t = np.arange(n) / 400.0
    big = 3 * FS  # beyond rho / 2 = 2 FS: the exact per-rate maps
    w = np.stack([big * np.sin(2 * np.pi * 2 * t), np.where(t > 0.4, 500.0, 0.0), 10 * np.sin(9 * t)], 1)
    new, ref = _pair(axis_mismatch_fraction=0.01, **QUIET)
    assert len({id(m) for m in new._out_int.maps}) == 3
    assert np.abs(w).max() > new._out_int.maps[0].series.max_rate_rad_s
    a, b = new.run(w), ref.run(w)
    assert np.max(np.abs(a.rate_i_rad_s - b.rate_i_rad_s)) < 1e-9 * FS
    assert np.max(np.abs(a.quadrature_rad_s - b.quadrature_rad_s)) < 1e-9 * FS


def test_series_truncation_is_below_rounding():
    new = GyroEmulator(EmulatorConfig.make(n_axes=1), seed=0)
    mp = new._out_int.maps[0]
    for om in (0.0, 0.3, 1.0, FS, mp.series.max_rate_rad_s):
        exact = mp.fn(np.array([om]))[0]
        assert np.max(np.abs(mp.at(om) - exact)) < 1e-12 * np.abs(exact).max(), om


def _period_frame(draws, theta):
    """The reference's noise draws ``(n, 2, a, R)`` as the period-frame phasors ``(a, n, 2R)``:
    (re, im) of ``(x_re + i x_im) e^{i theta_k}``."""
    n, _, a, R = draws.shape
    z = (draws[:, 0] + 1j * draws[:, 1]) * np.exp(1j * theta)[:, :, None]
    out = np.empty((n, a, 2 * R))
    out[..., 0::2], out[..., 1::2] = z.real, z.imag
    return np.swapaxes(out, 0, 1)


def _feeder(xi):
    """``callable(m)`` handing out the next ``m`` periods of ``xi (a, n, 6R)``, as the integrators take it."""
    pos = [0]

    def source(m):
        x = xi[:, pos[0]:pos[0] + m]
        pos[0] += m
        return x

    return source


class _Recorder:
    """Wraps a Generator and keeps what it drew."""

    def __init__(self, g):
        self.g, self.draws = g, []

    def standard_normal(self, shape):
        x = self.g.standard_normal(shape)
        self.draws.append(x)
        return x


def test_same_noise_realisation_gives_the_same_samples():
    """Exactness of the noise path: the reference's draws, rotated by theta_k, drive the new path."""
    new, ref = _pair(seed=5)
    recs = [_Recorder(g) for g in (ref._rng_drive_noise, ref._rng_sense_noise, ref._rng_pickoff)]
    ref._rng_drive_noise, ref._rng_sense_noise, ref._rng_pickoff = recs
    n = 640
    t = np.arange(n) / 400.0
    w = np.stack([np.where(t > 0.3, 2.0, 0.0), 10 * np.sin(2 * np.pi * 3 * t), np.zeros(n)], 1)
    o_ref = ref.run(w)
    th = np.mod(ref.w_drive_nominal[None, :] * ref.dt_s * np.arange(n)[:, None], 2 * np.pi)

    xi = np.concatenate([_period_frame(np.concatenate(r.draws), th) for r in recs], axis=2)
    assert xi.shape[2] == new._out_int.maps[0].series.coef.shape[2] - N_FIXED
    new._out_int._xi_source = _feeder(xi)
    o_new = new.run(w)
    sigma = o_ref.rate_i_rad_s[:100].std()
    assert sigma > 0.1  # the noise is there
    assert np.max(np.abs(o_new.rate_i_rad_s - o_ref.rate_i_rad_s)) < 1e-9 * FS
    assert np.max(np.abs(o_new.quadrature_rad_s - o_ref.quadrature_rad_s)) < 1e-9 * FS


def test_sampled_noise_covariance_is_the_map_covariance():
    """``L L^T`` reproduces ``G G^T`` to 1e-9 of ``sigma_i sigma_j`` at any rate, on and off the grid
    that fixes the basis and beyond the series; the batch sampler is ``L(Omega_k) eta_k`` per period."""
    new = GyroEmulator(EmulatorConfig.make(n_axes=1), seed=0)
    mp = new._out_int.maps[0]
    n_xi = mp.series.coef.shape[2] - N_FIXED
    assert 16 <= mp.noise_rank < n_xi  # at least the rank at one rate, fewer than the 6 R normals
    top = mp.series.max_rate_rad_s
    for om in (0.0, 0.37, 7.0, -FS, 0.987 * top, top, 1.5 * top):
        G = mp.at(om)[:, N_FIXED:]
        G = np.concatenate([G[:4].real, G[4:].real, G[4:].imag])
        S = G @ G.T
        L = mp.noise_factor(om)
        d = np.sqrt(np.diag(S))
        assert np.max(np.abs(L @ L.T - S) / np.outer(d, d)) < 1e-9, om
    rng = np.random.default_rng(5)
    om = np.concatenate([rng.uniform(-top, top, 40), [1.2 * top, 0.0]])
    eta = rng.standard_normal((len(om), mp.noise_rank))
    want = np.stack([mp.noise_factor(float(o)) @ e for o, e in zip(om, eta, strict=True)])
    got = mp.noise_rows(om, eta)  # its series truncated at NOISE_SERIES_TOL of the leading term
    assert np.max(np.abs(got - want)) < 10 * mp.NOISE_SERIES_TOL * np.abs(want).max()


def _streamed(n, seed=3):
    """A rate that changes every period on every axis (a simulator's stream), within the series."""
    t = np.arange(n) / 400.0
    r = np.random.default_rng(seed).normal(0.0, 0.05, (n, 3))
    return np.stack([2.0 * np.sin(2 * np.pi * 3 * t), -0.7 + 0.2 * np.cos(2 * np.pi * 11 * t), 15 * t], 1) + r


@pytest.mark.parametrize("mismatch", [0.0, 0.01])
def test_one_period_calls_at_a_streamed_rate_equal_the_reference(mismatch):
    """The node's path at a rate that changes every period (the stacked series, no per-rate set-up),
    noise-free, against the carrier path: 1e-9 of full scale; with fabrication mismatch the axes
    have distinct maps (the batched product), and a few periods go beyond the series (exact maps)."""
    n = 400
    w = _streamed(n)
    new, ref = _pair(**QUIET, axis_mismatch_fraction=mismatch)
    if mismatch:
        assert len({id(m) for m in new._out_int.maps}) == 3
    top = new._out_int.maps[0].series.max_rate_rad_s
    w[200:203, 1] = [1.3 * top, -1.6 * top, 0.4]  # beyond the series, then back
    got = np.concatenate([new.run(w[k:k + 1]).rate_i_rad_s for k in range(n)])
    want = ref.run(w).rate_i_rad_s
    assert np.max(np.abs(got - want)) < 1e-9 * FS


def test_one_period_calls_at_a_streamed_rate_equal_one_batch_with_noise():
    """Noise included: one-period calls at a new rate every period, mixed with held periods and batches,
    give the samples of one batch call (the same draws, each period's noise at its own rate), to rounding."""
    n = 300
    w = _streamed(n)
    w[100:140] = w[100]  # held for a while (the cached matrix), then streamed again
    whole = GyroEmulator(EmulatorConfig.make(), seed=21).run(w).rate_rad_s
    emu = GyroEmulator(EmulatorConfig.make(), seed=21)
    parts, k = [], 0
    for n_k in [1] * 120 + [17, 1, 1, 5] + [1] * (n - 144):
        parts.append(emu.run(w[k:k + n_k]).rate_rad_s)
        k += n_k
    got = np.concatenate(parts)
    assert k == n and np.std(whole) > 0.1
    assert np.max(np.abs(got - whole)) < 1e-9 * FS


def _stats(out, fs=400.0, skip=400, block_s=10.0):
    """Per 10 s block and axis: variance and band PSDs; plus ADEV per axis (noise process at a held rate)."""
    x = out.rate_rad_s[skip:]
    nb = int(block_s * fs)
    nblk = len(x) // nb
    blocks = x[:nblk * nb].reshape(nblk, nb, -1)
    var = blocks.var(axis=1).ravel()
    f, p = signal.welch(blocks, fs=fs, nperseg=1000, axis=1)
    bands = [(0.5, 30), (30, 80), (80, 200)]  # below, at and above the 50 Hz rate filter
    bp = np.stack([p[:, (f >= lo) & (f < hi)].mean(axis=1).ravel() for lo, hi in bands], 1)
    taus = np.array([0.01, 0.1, 1.0, 10.0])
    ad = overlapping_adev(x, fs, taus=taus).adev.T  # (axes, taus)
    return var, bp, taus, ad, len(x) / fs


@pytest.mark.slow
def test_noise_distribution_matches_reference():
    """Variance, Welch PSD (3 bands) and Allan deviation (tau 0.01-10 s) of the published rate.

    3 axes x 900 s per path, held rate 0.7 rad/s, independent seeds. Variance and band PSDs:
    means over 270 blocks of 10 s (independent: the rate filter's correlation time is ~10 ms);
    measured per-block scatter 4-6 %, so each mean has a relative standard error < 0.4 % and their
    ratio < 0.7 % (asserted): agreement within 2 % is then a 3-sigma statement or better.
    ADEV: relative SE ~ 1/sqrt(2 (T/tau - 1) n_axes) per path; where 4 combined SE exceed 2 %
    (tau >= 1 s here: the estimates' own scatter) the bound is 4 SE (99.99 % two-sided).
    """
    w = np.full((int(900.5 * 400), 3), 0.7)
    new = GyroEmulator(EmulatorConfig.make(), seed=11)
    ref = GyroEmulator(EmulatorConfig.make(fidelity="carrier"), seed=12)
    vn, bn, taus, an, T = _stats(new.run(w))
    vr, br, _, ar, _ = _stats(ref.run(w))
    for a_, b_ in ((vn, vr), *((bn[:, j], br[:, j]) for j in range(bn.shape[1]))):
        ratio = a_.mean() / b_.mean()
        se = np.hypot(a_.std(ddof=1) / a_.mean(), b_.std(ddof=1) / b_.mean()) / np.sqrt(len(a_))
        assert se < 0.007
        assert abs(ratio - 1) < 0.02, (ratio, se)
    se_ad = np.sqrt(2) / np.sqrt(2 * (T / taus - 1) * 3)
    tol = np.maximum(0.02, 4 * se_ad)
    ratio = an.mean(axis=0) / ar.mean(axis=0)
    assert np.all(np.abs(ratio - 1) < tol), (ratio, tol)
    # and both equal the published variance (figures), the covariance the node puts in /imu
    fig = new.figures()["rate_variance_rad2_s2"]
    assert vn.mean() == pytest.approx(float(np.mean(fig)), rel=0.02)


def test_reproducible_from_one_seed():
    w = _profiles(400)["sine"]
    a = GyroEmulator(EmulatorConfig.make(), seed=42).run(w)
    b = GyroEmulator(EmulatorConfig.make(), seed=42).run(w)
    c = GyroEmulator(EmulatorConfig.make(), seed=43).run(w)
    assert np.array_equal(a.rate_rad_s, b.rate_rad_s)
    assert not np.array_equal(a.rate_rad_s, c.rate_rad_s)


def test_state_matches_solve_ivp():
    """Third method: the period-end mechanical state against DOP853 with the Euler impulses."""
    emu = GyroEmulator(EmulatorConfig.make(n_axes=1, **QUIET), seed=3, _calibrate=False)
    m = emu.models[0]
    f0, w = emu._f0[0], emu._w[0]
    Minv = 1.0 / m.mass_kg
    y, prev = np.zeros(4), 0.0
    for k, om in enumerate([0.0, 0.7, 3.0, -2.0, -2.0, 10.0]):
        emu.run([[om]])
        y[2:] += -(om - prev) * (m.euler_kg @ (y[:2] + m.static_offset_m)) / m.mass_kg
        prev = om
        K, CG = m.K(om), m.C + m.G(om)
        fc = om**2 * m.centrifugal_kg * m.static_offset_m

        def rhs(t, s, K=K, CG=CG, fc=fc):
            f = np.array([f0 * np.cos(w * t), 0.0]) + fc
            return np.concatenate([s[2:], Minv * (f - K @ s[:2] - CG @ s[2:])])

        t0 = k * emu.dt_s
        y = solve_ivp(rhs, (t0, t0 + emu.dt_s), y, method="DOP853", rtol=1e-12,
                      atol=[1e-22, 1e-22, 1e-17, 1e-17]).y[:, -1]
        got = emu.state()[0]
        assert np.allclose(got[:2], y[:2], rtol=0, atol=1e-9 * np.abs(y[:2]).max()), (k, got, y)
        assert np.allclose(got[2:], y[2:], rtol=0, atol=1e-9 * np.abs(y[2:]).max()), (k, got, y)


@pytest.mark.parametrize("name", ["stepped", "sine", "chirp"])
def test_closed_loop_noise_free_equals_reference(name):
    """PLL + AGC closed around every period (NCO started 20 Hz off): the bivariate (rate, frequency)
    series against the carrier path, lock-in transient included."""
    n = 800
    w = _profiles(n)[name]
    new, ref = _pair(drive_mode="closed_loop", **QUIET)
    a, b = new.run(w), ref.run(w)
    assert np.max(np.abs(a.rate_i_rad_s - b.rate_i_rad_s)) < 1e-9 * FS
    assert np.max(np.abs(a.quadrature_rad_s - b.quadrature_rad_s)) < 1e-9 * FS
    assert np.max(np.abs(a.drive_frequency_hz - b.drive_frequency_hz)) < 1e-6  # Hz
    assert np.max(np.abs(a.drive_amplitude_m - b.drive_amplitude_m)) < 1e-9 * new.drive_target_m
    assert np.array_equal(a.locked, b.locked) and a.locked[-1].all()


def test_closed_loop_same_noise_realisation_gives_the_same_samples():
    a = 3
    new, ref = _pair(seed=6, drive_mode="closed_loop")
    recs = [_Recorder(g) for g in (ref._rng_drive_noise, ref._rng_sense_noise, ref._rng_pickoff)]
    ref._rng_drive_noise, ref._rng_sense_noise, ref._rng_pickoff = recs
    n = 400
    w = _profiles(n)["sine"] * 0.5
    o_ref = ref.run(w)
    w_k = 2 * np.pi * o_ref.drive_frequency_hz  # the NCO frequency of each period
    th = np.zeros((n, a))
    for k in range(1, n):
        th[k] = np.mod(th[k - 1] + w_k[k - 1] * ref.dt_s, 2 * np.pi)

    xi = np.concatenate([_period_frame(np.concatenate(r.draws), th) for r in recs], axis=2)
    new._out_int._xi_source = _feeder(xi)
    o_new = new.run(w)
    assert o_ref.rate_i_rad_s[100:].std() > 0.1
    assert np.max(np.abs(o_new.rate_i_rad_s - o_ref.rate_i_rad_s)) < 1e-9 * FS


def test_drive_loop_gains_are_config_fields_both_paths_follow():
    """PLL/AGC gains and lock thresholds come from EmulatorConfig: a slower loop changes the
    lock-in transient, and the output-rate and carrier paths still agree to 1e-9 FS."""
    from gyro_sim.validation import ParameterError

    n = 400
    w = _profiles(n)["sine"]
    kw = dict(drive_mode="closed_loop", pll_lock_rate_1_s=40.0, agc_gain=0.1, **QUIET)
    new, ref = _pair(**kw)
    a, b = new.run(w), ref.run(w)
    assert np.max(np.abs(a.rate_i_rad_s - b.rate_i_rad_s)) < 1e-9 * FS
    assert np.max(np.abs(a.drive_frequency_hz - b.drive_frequency_hz)) < 1e-6
    assert np.array_equal(a.locked, b.locked)
    default, _ = _pair(drive_mode="closed_loop", **QUIET)
    c = default.run(w)
    assert np.max(np.abs(c.drive_frequency_hz - a.drive_frequency_hz)) > 1e-3  # the gain is used (Hz)
    for field, bad in (("agc_gain", 0.0), ("pll_lock_rate_1_s", -1.0), ("lock_phase_tol_rad", 4.0),
                       ("lock_amplitude_tol_fraction", 0.0)):
        with pytest.raises(ParameterError, match=field):
            EmulatorConfig(**{field: bad})


@pytest.mark.parametrize("order", [2, 6])
def test_noisy_run_with_any_lpf_order(order):
    """The noise path is sized from the LPF order (a fixed 24-row layout once broke orders != 4).

    The sample variance over 100 s matches the stated ``rate_variance_rad2_s2`` within 5 standard
    errors of 10 s block variances.
    """
    emu = GyroEmulator(EmulatorConfig.make(n_axes=1, lpf_order=order), seed=3)
    x = emu.run(np.zeros((40400, 1))).rate_rad_s[400:, 0]
    blocks = x.reshape(10, -1).var(axis=1)
    stated = emu.figures()["rate_variance_rad2_s2"][0]
    assert abs(blocks.mean() - stated) < 5 * blocks.std(ddof=1) / np.sqrt(len(blocks))


def test_one_period_calls_mixed_with_batches_equal_one_batch():
    """The node's one-period path and batch calls interleaved (late ticks) give the samples of one
    batch call, noise included (period-major draws), held and stepped rates, to rounding."""
    w = np.concatenate([np.full((9, 3), 0.5), np.full((6, 3), 0.5), np.full((5, 3), 0.5),
                        np.tile([1.0, -2.0, 0.5], (4, 1)), np.full((3, 3), 2.0), np.full((4, 3), 2.0)])
    splits = [1, 1, 1, 1, 1, 7, 1, 1, 1, 1, 1, 1, 3, 1, 1, 2, 1, 1, 1, 1, 2]
    assert sum(splits) == len(w)
    whole = GyroEmulator(EmulatorConfig.make(), seed=11).run(w).rate_rad_s
    emu = GyroEmulator(EmulatorConfig.make(), seed=11)
    parts, k = [], 0
    for n in splits:
        parts.append(emu.run(w[k:k + n]).rate_rad_s)
        k += n
    got = np.concatenate(parts)
    assert np.max(np.abs(got - whole)) < 1e-9 * FS
    assert np.std(whole) > 0.1  # the noise is there, so the draws line up
