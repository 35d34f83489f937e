"""The closed-loop drive's two-pass stepping and the loops' high-Q and open-loop limits (issue 18, item 6 and the
Q = 10 000 rows), each against an independent check: the one-pass stepping, the ski-rental bound, the loop's
geometric decay ``(1 - g)^j`` with the exact acquisition detector, the drive's detuning in half-bandwidths."""
from __future__ import annotations

import math

import numpy as np
import pytest

from gyro_sim.emulator import EmulatorConfig, GyroEmulator
from gyro_sim.emulator.mode_matching import ACQ_MAX_GAIN
from gyro_sim.emulator.series_cache import SeriesCache
from gyro_sim.physics.params import DeviceParams
from gyro_sim.validation import ParameterError

FS = math.radians(2000.0)
SKEW = DeviceParams(cross_section_skew_rad=math.radians(0.01))


def test_two_pass_equals_the_one_pass_stepping():
    """A skewed device with the PLL drive: the two-pass stepping (closed_loop_fast, its state pass compiled) and
    the one-pass one give the same outputs to 1e-12 of full scale (the order of the sums; measured ~6e-14) from
    the same noise phasors (given to both: from a generator each draws its own basis' normals, below), through
    the start-up pull-in (full maps), a held rate (its powers summed first) and a changing one (the noise-free
    real device's closed-loop runs go through it in the carrier-agreement tests)."""
    xi = np.random.default_rng(11).standard_normal((3, 360, 6 * 16))

    def make(two_pass):
        e = GyroEmulator(EmulatorConfig.make(n_axes=3, device=SKEW, drive_mode="closed_loop"), seed=5,
                         _calibrate=False)
        e._out_int.two_pass = two_pass
        assert e._out_int.series[0].coef.shape[3] - e._out_int.n_det == xi.shape[2]
        pos = [0]

        def source(m):
            pos[0] += m
            return xi[:, pos[0] - m:pos[0]]
        e._out_int._xi_source = source
        return e

    a, b = make(True), make(False)
    t = np.arange(360) / 400.0
    w = np.stack([np.where(t < 0.5, 0.5, 2.0 * np.sin(2 * np.pi * 3 * t)), np.full_like(t, -0.7), np.zeros_like(t)], 1)
    for part in (slice(0, 5), slice(5, 200), slice(200, 360)):
        oa, ob = a.run(w[part]), b.run(w[part])
        assert np.std(oa.rate_i_rad_s) > 0.05  # the noise is there
        for f in ("rate_i_rad_s", "quadrature_rad_s"):
            assert np.max(np.abs(getattr(oa, f) - getattr(ob, f))) < 1e-12 * FS, (part, f)
        np.testing.assert_allclose(oa.drive_amplitude_m, ob.drive_amplitude_m, rtol=1e-12)


def test_noise_on_the_fixed_basis_keeps_the_covariance():
    """The two-pass stepping draws ``r`` normals per period on each point's fixed basis (closed_loop_noise), not
    ``6 R``: at random rates over the series' reach and NCO offsets over the basis' reach (twice its box and more),
    ``L L^T`` with ``L = G P`` equals the exact map's ``G G^T`` within 1e-9 of ``sigma_i sigma_j`` (the floor
    of the open-loop basis; measured 6e-11 at the reach's edge), with fewer than half the normals; a period
    beyond takes its own eigen factor, exact to rounding (1e-12). Checked to fail with the basis' box shrunk to
    a point (the rate reach alone: 5.7e-7 at 12 rad/s)."""
    from gyro_sim.emulator.axis_maps import real_form
    from gyro_sim.emulator.closed_loop_noise import eigen_factor, noise_basis, noise_rank, reach_rad_s

    e = GyroEmulator(EmulatorConfig.make(n_axes=1, device=SKEW, drive_mode="closed_loop"), seed=1, _calibrate=False)
    it = e._out_int
    ser, nd = it.series[0], it.n_det
    r = noise_rank(ser, nd)
    assert 16 <= r <= (ser.coef.shape[3] - nd) // 2
    P = noise_basis(ser, nd, r)
    np.testing.assert_allclose(P.T @ P, np.eye(r), atol=1e-12)
    reach = 4 * math.pi  # 12.6 rad/s (2 Hz): a locked PLL moves by ~0.8 rad/s
    assert reach_rad_s(ser) == pytest.approx(reach)
    rng = np.random.default_rng(2)

    def rel(S2, S):
        d = np.sqrt(np.diag(S))
        return np.abs((S2 - S) / np.outer(d, d)).max()
    for _ in range(6):
        om = rng.uniform(-1, 1) * ser.max_rate_rad_s
        d = rng.uniform(-1, 1) * reach
        G = real_form(it._fns[0](np.array([om]), ser.w0 + d)[0][:, nd:])
        L = G @ P
        assert rel(L @ L.T, G @ G.T) < 1e-9, (om, d)
    g = it._fns[0](np.array([3.0]), ser.w0 + 10 * reach_rad_s(ser))[0][:, nd:]
    L, G = eigen_factor(g, r), real_form(g)
    assert L.shape == (G.shape[0], r) and rel(L @ L.T, G @ G.T) < 1e-12
    u = e.run(np.full((40, 1), 0.5))  # the batch draws r normals per period and axis
    assert np.std(u.rate_i_rad_s) > 0.05


def test_series_cache_rents_then_buys():
    """A point is served by exact maps until its rented periods reach BUY_PERIODS, then by its series (built once);
    like points (equal keys) share it; the oldest series goes first beyond MAX_BIVARIATE."""
    calls = []

    def fn2(om, w):
        calls.append(w)
        return np.zeros((len(om), 2, 3))

    c = SeriesCache()
    assert c.get(b"a", fn2, 1.0, 1.0, 1.0, periods=c.BUY_PERIODS - 1) is None and not calls
    s = c.get(b"a", fn2, 1.0, 1.0, 1.0, periods=1)
    assert s is not None and len(calls) == 16  # one exact-map call per frequency node (16 rates each)
    assert c.get(b"a", fn2, 1.0, 1.0, 1.0, periods=5) is s and len(calls) == 16
    for k in range(c.MAX_BIVARIATE):
        c.get(bytes([k]), fn2, 1.0, 1.0, 1.0, periods=c.BUY_PERIODS)
    assert b"a" not in c.series and len(c.series) == c.MAX_BIVARIATE


def test_matching_at_q_10000_acquires_with_the_exact_detector():
    """Q = 10 000, noise-free, the PLL drive, 8.5 Hz start split: acquisition takes the exact tan(delta) =
    dI / dQ and g = ACQ_MAX_GAIN of the Newton step, so each update leaves (1 - g) of the split (the
    integral loop's decay; 0.19-0.24 measured: the slope de/dV of the design point against the local one),
    < 0.1 Hz within 10 s (before: 0.4 Hz after 30 s)."""
    e = GyroEmulator(EmulatorConfig.make(n_axes=1, noise="off", drive_mode="closed_loop", mode_matching="auto",
                                         quality_factor=1e4, allow_nonlinear=True), seed=0, _calibrate=False)
    splits = [float(e._loops.split_hz()[0])]
    for _ in range(10):
        e.run(np.zeros((400, 1)))
        s = float(e._loops.split_hz()[0])
        if abs(s - splits[-1]) > 0.01 * abs(splits[-1]):  # an update (the pilot's first build moves it ~2e-6)
            splits.append(s)
    assert abs(splits[-1]) < 0.1
    ratios = np.array(splits[1:4]) / np.array(splits[:3])
    np.testing.assert_allclose(ratios, 1 - ACQ_MAX_GAIN, atol=0.06)


def test_open_loop_nulling_at_high_q_is_refused_by_name():
    """The fixed drive would be detuned by the correction's softening |k_vw| Q / (m w^2) = 1.8 half-bandwidths at
    Q = 10 000 (0.036 at Q = 200: accepted): refused naming the field and the closed-loop drive."""
    cfg = EmulatorConfig.make(n_axes=1, noise="off", device=SKEW, quadrature_nulling="on", quality_factor=1e4,
                              allow_nonlinear=True)
    with pytest.raises(ParameterError, match=r"quadrature_nulling.*1\.8\d of its half-bandwidth.*'closed_loop'"):
        GyroEmulator(cfg, seed=0, _calibrate=False)


def _tracked(update, read, cmd, sigma: float, n: int, seed: int):
    """``n`` windows of a tracking loop (``update(x)`` True at a rebuild) whose detector reads ``read()`` (the plant
    at the built command) plus white noise of spread ``sigma``: the commands after the first quarter (the quantum's
    running variance settled) and the rebuilds."""
    cmds, moves = [], 0
    for j, x in enumerate(sigma * np.random.default_rng(seed).standard_normal(n)):
        moves += bool(update(read() + float(x)))
        if j >= n // 4:
            cmds.append(cmd())
    return np.array(cmds), moves


def test_nulling_quantum_follows_the_command_noise():
    """Tracking with white window means of spread sigma about the plant's quadrature at the built correction,
    ``Q = -(k_vw + k_built) / k_per_q``: the rebuild quantum becomes QUANTUM_SIGMAS = 4 standard deviations of the
    integral command's own noise, ``4 k_per_q sigma sqrt(g / (2 - g))`` (within 10 %: the running mean of Q^2 over
    ~1/g updates). Read at the command (the built level's offset added back: the module docstring's *Read at the
    command*), the command is the stationary loop whose spread that is: its standard deviation over 15 000 windows
    (60 correlation times ``1 / g``: ~9 % sampling error) is the formula's within 35 % (measured 0.96); read at the
    built level it random-walks between rebuilds (measured: 1.76x the spread, 22 rebuilds on 8 levels). It is
    rebuilt at few windows (0 of 20 000 measured, < 3 asserted: a 4-sigma excursion of a stationary loop takes ~1e3
    correlation times) and stays within a quantum of the true null."""
    from types import SimpleNamespace

    from gyro_sim.emulator.quadrature_nulling import QuadratureNullingLoop

    cfg = SimpleNamespace(drive_mode="closed_loop", quadrature_tol_rad_s=1e-3, quadrature_lock_rate_1_s=10.0,
                          quadrature_track_rate_1_s=0.1, quadrature_lock_tol_rad_s=0.01)
    k_vw = 3e-6
    model = SimpleNamespace(coriolis_kg=1e-9, stiffness_coupling_n_m=k_vw)
    el = SimpleNamespace(max_correction_n_m=1.0, voltage_v=lambda k: 0.0)
    loop = QuadratureNullingLoop(model, 2e5, el, cfg, 0.04)
    loop.update(1.0)
    loop.update(-1.0)  # a sign change: tracking from here
    loop.k = loop.k_built = -k_vw  # at the null, as the acquisition leaves it
    sigma = 0.15
    cmds, moves = _tracked(loop.update, lambda: -(k_vw + loop.k_built) / loop.k_per_q, lambda: loop.k, sigma, 20000,
                           seed=3)
    g = loop.gain_track
    spread = loop.k_per_q * sigma * math.sqrt(g / (2 - g))
    assert loop.tracking and loop.quantum_n_m == pytest.approx(4 * spread, rel=0.1)
    assert 4 * spread > 3 * loop.tol_n_m and moves < 3
    assert cmds.std() == pytest.approx(spread, rel=0.35)
    assert abs(loop.k_built + k_vw) < loop.quantum_n_m


def test_tuning_command_is_the_stationary_loop():
    """The tuning loop tracking with the pilot's detector read at the built bias, ``e = de/dV (V_built - V*)``
    (the linear plant about the match ``V*``) plus white noise of spread ``sigma_e``: read at the command (the
    built level's offset added back), the bias command's spread is the stationary loop's ``sigma_e sqrt(g / (2 -
    g)) / |de/dV|`` within 35 % (15 000 pairs, 60 correlation times: ~9 % sampling error; measured 1.01); read at
    the built level it random-walks (measured: 1.62x the spread, 24 rebuilds on 24 levels). Few rebuilds (0
    measured, < 3 asserted), and the built bias within a quantum of the match."""
    e = GyroEmulator(EmulatorConfig.make(n_axes=1, device=SKEW, drive_mode="closed_loop", mode_matching="auto"),
                     seed=0, _calibrate=False)
    mm = e._loops.mm[0]
    v_star = mm.v_design + 0.01
    unit = mm.dq_ref * mm.win_f * mm.win_g / (mm.w * mm.c_s)  # di per N/m of K_s - w^2 M_s (the tracking detector)
    mm.update(unit, mm.dq_ref)
    mm.update(-unit, mm.dq_ref)  # a sign change: tracking from here
    mm.v = mm.v_built = v_star
    sigma_n_m = 20.0 * mm.tol_v * abs(mm.de_dv)
    cmds, moves = _tracked(lambda di: mm.update(di, mm.dq_ref), lambda: unit * mm.de_dv * (mm.v_built - v_star),
                           lambda: mm.v, sigma_n_m * unit, 20000, seed=4)
    g = mm.gain_track
    spread = sigma_n_m * math.sqrt(g / (2 - g)) / abs(mm.de_dv)
    assert mm.tracking and mm.quantum_v == pytest.approx(4 * spread, rel=0.1)
    assert 4 * spread > 3 * mm.tol_v and moves < 3
    assert cmds.std() == pytest.approx(spread, rel=0.35)
    assert abs(mm.v_built - v_star) < mm.quantum_v


def test_held_rate_series_equals_the_exact_maps():
    """A held rate's series (12 maps on 1/4 of the NCO radius, as the cache builds it) against the exact maps at
    NCO offsets over its reach: within 1e-12 of the map (measured 2e-14 to 2e-13, the maps' own rounding: 16
    maps on the full radius give the same); 12 maps on the full radius alias to 1e-11, 8 to 6e-7."""
    from gyro_sim.emulator.series_cache import HeldRateSeries

    e = GyroEmulator(EmulatorConfig.make(n_axes=1, device=SKEW, drive_mode="closed_loop"), seed=1, _calibrate=False)
    it = e._out_int
    ser, fn2 = it.series[0], it._fns[0]
    rho = ser.rho_w * HeldRateSeries.RHO_FRACTION
    h = HeldRateSeries(fn2, 0.5, ser.w0, rho, n_w=HeldRateSeries.N_W)
    bad = HeldRateSeries(fn2, 0.5, ser.w0, ser.rho_w, n_w=8)
    for d in (0.1, -0.8, 3.0, -20.0, 0.99 * h.max_dw_rad_s):
        ex = fn2(np.array([0.5]), ser.w0 + d)[0]
        assert np.abs(h.at(0.5, ser.w0 + d) - ex).max() < 1e-12 * np.abs(ex).max(), d
        assert np.abs(bad.at(0.5, ser.w0 + d) - ex).max() > 1e-9 * np.abs(ex).max(), d


def test_one_period_calls_rent_the_bivariate_series(monkeypatch):
    """A rebuilt closed-loop point under one-period calls (the node's tick, a new rate each call) rents towards its
    bivariate series: one period says nothing of a held rate, and a held rate's series bought per rate would never
    pay for itself under a streamed rate (each tick 3 exact maps, 5.5 ms for 3 axes with the tuning loop, against
    ~1.1 ms on the series). Batches at a held rate still rent the held rate's series."""
    seen = []
    orig = SeriesCache.get

    def get(self, key, fn2, w0, rho_om, rho_w, periods=0, held_om=None):
        seen.append((periods, held_om))
        return orig(self, key, fn2, w0, rho_om, rho_w, periods=periods, held_om=held_om)
    monkeypatch.setattr(SeriesCache, "get", get)
    e = GyroEmulator(EmulatorConfig.make(n_axes=1, device=SKEW, drive_mode="closed_loop", quadrature_nulling="on"),
                     seed=3)
    e.run(np.full((800, 1), 0.5))
    assert any(p > 1 and h == 0.5 for p, h in seen)  # the batch at a held rate: its held rate's series
    seen.clear()
    t = np.arange(1200) / 400.0
    for k in range(1200):
        e.run(np.array([[np.sin(2 * np.pi * 3 * t[k])]]))
    assert seen and all(p == 1 and h is None for p, h in seen)


def test_built_level_truth_table():
    """built_level: None while the quantum is the tolerance (or below four steps); else the nearest point of
    ``anchor + g Z``, ``g = step 2^m`` the largest at most half the quantum (so in (q/4, q/2])."""
    from gyro_sim.emulator.mode_matching import built_level

    assert built_level(1.234, 1.0, 1.0, 0.1) is None  # the tolerance: at the command
    assert built_level(1.234, 0.3, 0.1, 0.1) is None  # below four steps
    #        x      q    tol  step anchor  ->  g        level
    rows = [(1.234, 1.0, 0.1, 0.1, 0.0, 0.4, 1.2),
            (1.234, 0.8, 0.1, 0.1, 0.0, 0.4, 1.2),
            (1.234, 0.79, 0.1, 0.1, 0.0, 0.2, 1.2),
            (1.334, 0.79, 0.1, 0.1, 0.0, 0.2, 1.4),
            (1.234, 0.79, 0.1, 0.1, 0.05, 0.2, 1.25),
            (-0.31, 0.5, 0.01, 0.01, 0.0, 0.16, -0.32)]
    for x, q, tol, step, anchor, g, level in rows:
        got = built_level(x, q, tol, step, anchor)
        assert got == pytest.approx(level, abs=1e-12), (x, q, got)
        assert q / 4 < g <= q / 2 and abs(got - x) <= g / 2 + 1e-12


def test_compiled_terms_rule_equals_the_series_rule():
    """The two-pass run's compiled truncation rule (``drive_kernel.terms_rule`` on the rule's own powers) gives the
    same numbers of terms as the series' interpreted rule, for both series types, on a grid of 1/16 octaves over
    40 octaves of both arguments (where the counts step from (1, 1) to the caps) and both tolerances: any
    difference is a failure (the two must make the same products)."""
    from gyro_sim.emulator.closed_loop_fast import NOISE_SERIES_TOL, _terms_rule
    from gyro_sim.emulator.series_cache import HeldRateSeries, HeldRateView

    e = GyroEmulator(EmulatorConfig.make(n_axes=1, device=SKEW, drive_mode="closed_loop"), seed=1, _calibrate=False)
    ser, fn2 = e._out_int.series[0], e._out_int._fns[0]
    held = HeldRateSeries(fn2, 0.5, ser.w0, ser.rho_w * HeldRateSeries.RHO_FRACTION, n_w=HeldRateSeries.N_W)
    counts = set()
    for x in (ser, held, HeldRateView(ser, 0.5)):
        om_max = getattr(x, "max_rate_rad_s", 1.0)
        for g1 in range(-640, 17, 7):
            for g2 in range(-640, 17, 5):
                for tol in (1e-16, NOISE_SERIES_TOL):
                    a, b = 2.0 ** (g1 / 16) * om_max, 2.0 ** (g2 / 16) * x.max_dw_rad_s
                    got = _terms_rule(x, a, b, tol)
                    assert got == x.terms(a, b, tol=tol), (type(x).__name__, g1, g2, tol)
                    counts.add(got)
    assert len(counts) > 20  # the grid crosses the rule's steps, not one corner of it


def test_series_lookup_table_is_the_rule_at_every_pair():
    """A new bivariate series' lookup table (``RateFrequencySeries._terms_table``: every pair of its 1/16-octave grid
    at once) equals the interpreted rule pair by pair, on the table's own grid and at an off-grid one, and at a
    tolerance no term passes ((1, 1) everywhere): any difference is a failure (the same products)."""
    e = GyroEmulator(EmulatorConfig.make(n_axes=1, device=SKEW, drive_mode="closed_loop"), seed=1, _calibrate=False)
    ser = e._out_int.series[0]
    for g in (2.0 ** (np.arange(-640, 1, 16) / 16.0), 2.0 ** (np.arange(-603, 17, 13) / 16.0)):
        a, b = g * ser.max_rate_rad_s, g[::-1] * ser.max_dw_rad_s
        for tol in (1e-16, 1e-9, 1e300):
            want = np.array([[ser.terms(x, y, tol=tol) for y in b] for x in a])
            got = ser._terms_table(a, b, tol)
            assert np.array_equal(got, want), tol
            assert tol < 1 or np.all(got == 1)
    assert len(np.unique(ser._terms_table(a, b)[..., 0])) > 4  # the grid crosses the rule's steps


def test_held_rate_view_is_the_bivariate_series_at_that_rate():
    """A bivariate series seen at a held rate (``HeldRateView``: its coefficients summed over the rate's powers)
    against the series itself: the same map within 1e-13 of the map at NCO offsets over the series' reach (the sums'
    rounding), the series' own map at any other rate or beyond the reach; the same numbers of terms as the
    bivariate rule at that rate (its ``n_w``); and its own noise basis: fewer directions (30 against 46 for the
    Table-1 device), and ``L L^T = G G^T`` within 1e-9 of ``sigma_i sigma_j`` at that rate over the basis' reach,
    which the same basis misses at another rate (the check can fail)."""
    from gyro_sim.emulator.axis_maps import real_form
    from gyro_sim.emulator.closed_loop_noise import noise_basis, noise_rank, reach_rad_s
    from gyro_sim.emulator.series_cache import HeldRateView

    e = GyroEmulator(EmulatorConfig.make(n_axes=1, device=SKEW, drive_mode="closed_loop"), seed=1, _calibrate=False)
    it = e._out_int
    ser, nd = it.series[0], it.n_det
    v = HeldRateView(ser, 0.5)
    for d in (0.0, 0.1, -0.8, 3.0, -20.0, 0.99 * v.max_dw_rad_s):
        ref = ser.at(0.5, ser.w0 + d)
        assert np.abs(v.at(0.5, ser.w0 + d) - ref).max() < 1e-13 * np.abs(ref).max(), d
        assert v.terms(0.5, abs(d) + 1e-3) == (1, ser.terms(0.5, abs(d) + 1e-3)[1]), d
    for om, w in ((0.6, ser.w0 + 1.0), (0.5, ser.w0 + 1.01 * v.max_dw_rad_s)):
        np.testing.assert_array_equal(v.at(om, w), ser.at(om, w))
    r, r_full = noise_rank(v, nd), noise_rank(ser, nd)
    assert 16 <= r < r_full - 10  # measured 30 of 46
    P = noise_basis(v, nd, r)

    def rel(om, d):
        G = real_form(it._fns[0](np.array([om]), ser.w0 + d)[0][:, nd:])
        L, S = G @ P, G @ G.T
        sd = np.sqrt(np.diag(S))
        return np.abs((L @ L.T - S) / np.outer(sd, sd)).max()
    reach = reach_rad_s(v)
    for d in np.random.default_rng(4).uniform(-1, 1, 5) * reach:
        assert rel(0.5, d) < 1e-9, d
    assert rel(5.0, 0.0) > 1e-7  # another rate: outside the view's basis


def test_held_views_are_bought_after_their_periods(monkeypatch):
    """``held_view`` counts a held rate's periods on the series and gives its view from VIEW_BUY_PERIODS on (then the
    same object), at most VIEWS_KEPT rates; a noisy PLL batch at a held rate runs on the views once bought (the
    installed series back after it), a streamed one never, and a noise-free run through views equals the bivariate
    series' within 1e-12 of full scale (the state pass and readout at one rate power: the sums' rounding)."""
    import gyro_sim.emulator.closed_loop as cl
    from gyro_sim.emulator.closed_loop_fast import run_two_pass
    from gyro_sim.emulator.series_cache import VIEW_BUY_PERIODS, VIEWS_KEPT, HeldRateView, held_view

    e = GyroEmulator(EmulatorConfig.make(n_axes=3, device=SKEW, drive_mode="closed_loop"), seed=1, _calibrate=False)
    it = e._out_int
    ser = it.series[0]
    assert held_view(ser, 0.25, VIEW_BUY_PERIODS - 1) is None
    v = held_view(ser, 0.25, 1)
    assert isinstance(v, HeldRateView) and held_view(ser, 0.25, 1) is v
    for k in range(VIEWS_KEPT):
        held_view(ser, 1.0 + k, VIEW_BUY_PERIODS)
    assert 0.25 not in ser._held_views and len(ser._held_views) == VIEWS_KEPT
    seen = []

    def spy(integ, omega, extra=None, schedule=None):
        seen.append([type(x).__name__ for x in integ.series])
        return run_two_pass(integ, omega, extra, schedule)
    monkeypatch.setattr(cl, "run_two_pass", spy)
    e.run(np.full((VIEW_BUY_PERIODS // 2, 3), 0.5))
    e.run(np.full((VIEW_BUY_PERIODS // 2, 3), 0.5))
    e.run(np.full((400, 3), 0.5))
    assert seen == [["RateFrequencySeries"] * 3] + [["HeldRateView"] * 3] * 2  # the count takes the batch in
    assert all(type(x).__name__ == "RateFrequencySeries" for x in it.series)
    seen.clear()
    e.run(np.linspace(0.1, 0.2, 1200)[:, None] * np.ones(3))
    assert seen == [["RateFrequencySeries"] * 3]

    def quiet():
        q = GyroEmulator(EmulatorConfig.make(n_axes=3, device=SKEW, drive_mode="closed_loop", noise="off"), seed=1,
                         _calibrate=False)
        q.run(np.full((400, 3), 0.5))
        return q
    a, b = quiet(), quiet()
    b._out_int.series = [HeldRateView(x, 0.5) for x in b._out_int.series]
    oa, ob = a.run(np.full((600, 3), 0.5)), b.run(np.full((600, 3), 0.5))
    assert np.abs(oa.rate_i_rad_s).min() > 0.4  # the held 0.5 rad/s, read
    for f in ("rate_i_rad_s", "quadrature_rad_s"):
        assert np.max(np.abs(getattr(oa, f) - getattr(ob, f))) < 1e-12 * FS, f


@pytest.mark.parametrize("loops", [dict(mode_matching="auto", quadrature_nulling="on"), dict(quadrature_nulling="on")],
                         ids=["pilot", "nulling"])
def test_a_cut_speculative_batch_equals_running_its_periods_again(monkeypatch, loops):
    """The loops' speculative batches cut at a rebuild (``ControlLoops._cut``: the integrator's state at the cut
    from the batch's own record) against running the periods up to the cut again (the path before it, and the one
    for integrators without a record): the matched and nulled device, default noise, through its acquisition's
    rebuilds, and the PLL drive with nulling alone (whole windows, no pilot). Every output within 1e-12 of full
    scale (the two differ in their numbers of series terms only: the sums' rounding; measured ~1e-15), the same
    rebuilds, and the noise streams where they were (the later
    batches agree too: a cut that left the stream behind, or the LPF state, the FIR tail, the drive force or the
    PLL integrator of another period, fails here by far more)."""
    import gyro_sim.emulator.closed_loop as cl
    from gyro_sim.emulator.control_loops import ControlLoops

    cfg = EmulatorConfig.make(n_axes=3, device=SKEW, drive_mode="closed_loop", **loops)
    cuts = []
    orig = ControlLoops._cut

    def counted(self, e, m, steps):
        got = orig(self, e, m, steps)
        cuts.append(got)
        return got
    monkeypatch.setattr(ControlLoops, "_cut", counted)

    def run():
        e = GyroEmulator(cfg, seed=7)
        return [e.run(np.full((n, 3), 0.5)) for n in (1200, 1600, 800)], e
    a, ea = run()
    assert any(cuts)  # cut without running again
    cuts.clear()
    monkeypatch.setattr(cl.ClosedLoopIntegrator, "cut_last_batch", lambda self, e, n: False)
    b, eb = run()
    assert cuts and not any(cuts)
    assert ea._loops.rebuilds == eb._loops.rebuilds > 3
    assert np.std(a[0].rate_i_rad_s) > 0.05  # the noise is there
    for oa, ob in zip(a, b, strict=True):
        for f in ("rate_i_rad_s", "quadrature_rad_s"):
            assert np.max(np.abs(getattr(oa, f) - getattr(ob, f))) < 1e-12 * FS, f
        np.testing.assert_allclose(oa.drive_amplitude_m, ob.drive_amplitude_m, rtol=1e-12)
