"""The vectorised period map (:mod:`gyro_sim.emulator.period_map_fast`) against today's map built
interval by interval and sample by sample (:func:`gyro_sim.emulator.period_map.period_maps`): every
entry to rounding on the default device, at real and complex rates and NCO frequencies (the Cauchy
contours of both series), with and without noise columns."""
from __future__ import annotations

import numpy as np
import pytest

from gyro_sim.emulator import EmulatorConfig, GyroEmulator
from gyro_sim.emulator.period_map import N_FIXED, period_maps
from gyro_sim.emulator.period_map_fast import fast_period_maps, n_det_columns


def _args(emu, omegas, w=None):
    dm = emu.demod
    return (emu.models[0], omegas, float(emu.w_drive_nominal[0]) if w is None else w, emu.h_s, emu.D, emu.R,
            dm._h_blocks, dm._Gam_T, dm._out_u, float(emu.phi_ref[0]), emu._force_sigma[0], float(emu._pick_sigma[0]))


@pytest.fixture(scope="module")
def emu():
    return GyroEmulator(EmulatorConfig.make(n_axes=1), seed=0, _calibrate=False)


def _rel(new, old):
    """Largest error relative to the map's largest entry in the same row and in the same column
    (the rows and columns carry different units: m, m/s, N, unit normals)."""
    r = np.abs(old).max(axis=(0, 2))
    c = np.abs(old).max(axis=(0, 1))
    scale = np.sqrt(np.maximum(r, 1e-300)[None, :, None] * np.maximum(c, 1e-300)[None, None, :])
    return float((np.abs(new - old) / scale).max())


@pytest.mark.parametrize("case", ["real", "rate_contour", "frequency_contour"])
def test_fast_map_equals_todays_map(emu, case):
    w0 = float(emu.w_drive_nominal[0])
    if case == "real":
        om, w = np.array([0.0, 0.37, -35.0, 70.0]), w0
    elif case == "rate_contour":
        om, w = 140.0 * np.exp(2j * np.pi * np.arange(8) / 8), w0
    else:
        om, w = np.array([3.0 + 1.0j, -40.0]), w0 + 2 * np.pi * 50.0 * np.exp(0.7j)
    old = period_maps(*_args(emu, om, w))
    new = fast_period_maps(*_args(emu, om, w))
    assert new.shape == old.shape
    assert _rel(new, old) < 1e-12
    det = fast_period_maps(*_args(emu, om, w), noise=False)
    assert det.shape[2] == N_FIXED == n_det_columns(False)
    assert np.array_equal(det, new[:, :, :N_FIXED])


def test_one_call_over_rate_frequency_pairs_equals_one_call_per_frequency(emu, monkeypatch):
    """``w_rad_s`` as an array, one NCO frequency per rate (a held rate's series: its Cauchy circle in ``w`` in one
    call): every map equals the scalar-``w`` call's to rounding (1e-13 of the row/column scale; the same
    operations in another broadcast, measured 0), with feedthrough and a vibration tone on, real and complex
    ``w``, and against today's map as well; on the compiled steps (:mod:`.period_map_kernel`) and on numpy's.
    The two sum in another order: within 1e-11 of each other (measured 4.4e-12, the tone's generator, whose
    ``E_D`` takes 14 squarings: numpy's and the compiled exponential agree with scipy's Pade ``expm`` to 1.0e-12
    and 7.6e-13)."""
    import gyro_sim.emulator.period_map_kernel as kernel

    w0 = float(emu.w_drive_nominal[0])
    ws = w0 + 19.6 * np.exp(2j * np.pi * np.arange(6) / 6)
    oms = np.array([0.5, 0.5, -3.0, 0.0, 70.0, 2.0 + 1.0j])
    kw = dict(feedthrough_m_per_n=3e-4, tone=(2 * np.pi * 3100.0, np.array([1e-9, -2e-9])))
    for w in (ws, ws.real):
        one = fast_period_maps(*_args(emu, oms, w), **kw)
        each = np.concatenate([fast_period_maps(*_args(emu, oms[j:j + 1], w[j]), **kw) for j in range(len(w))])
        assert one.shape == each.shape and _rel(one, each) < 1e-13
        with monkeypatch.context() as m:
            m.setattr(kernel, "MAX_BATCH", 0)  # numpy's batched steps
            one_np = fast_period_maps(*_args(emu, oms, w), **kw)
            each_np = np.concatenate([fast_period_maps(*_args(emu, oms[j:j + 1], w[j]), **kw)
                                      for j in range(len(w))])
        assert _rel(one_np, each_np) < 1e-13 and 0 < _rel(one, one_np) < 1e-11
    old = np.concatenate([period_maps(*_args(emu, oms[j:j + 1], ws.real[j])) for j in range(2)])
    new = fast_period_maps(*_args(emu, oms[:2], ws.real[:2]))
    assert _rel(new, old) < 1e-12


def test_thermal_map_table_interpolates_exact_maps():
    """A temperature window's interpolated maps (10 Chebyshev nodes on 20 K) against the exact map at
    random temperatures: every entry to 1e-12 (row and column scaled), noise factor included: its
    covariance against the exact map's noise columns to 1e-9 of ``sigma_i sigma_j`` (the basis floor,
    :attr:`~gyro_sim.emulator.axis_maps.AxisMaps.NOISE_REL_FLOOR`) at rates on and off the basis' grid,
    though the window's basis comes from three of its ten nodes (``ThermalMapTable.NOISE_NODES``)."""
    from gyro_sim.emulator.axis_maps import real_form
    from gyro_sim.emulator.thermal_maps import ThermalMapTable

    emu = GyroEmulator(EmulatorConfig.make(n_axes=1, feedthrough_capacitance_f=1e-15), seed=0, _calibrate=False)
    real = emu._real
    tab = ThermalMapTable(lambda T: real._axis_map_fn(0, T, np.zeros(2), True), 140.0, 36, True)
    assert tab.NOISE_NODES == (0, 4, 9)
    assert tab.HALF_WIDTH_K == 10.0
    for T in (300.2, 303.7, 296.1, 290.01, 309.99):
        for om in (0.4, -7.0, 0.987 * 70.0):
            want = real._axis_map_fn(0, T, np.zeros(2), True)[0](np.array([om]))[0]
            got, L = tab.held(T, om, N_FIXED)
            assert _rel(got[None], want[None]) < 1e-12
            G = real_form(want[:, N_FIXED:])
            S = G @ G.T
            d = np.sqrt(np.diag(S))
            assert np.max(np.abs(L @ L.T - S) / np.outer(d, d)) < 1e-9, (T, om)


def test_compiled_exponential_and_noise_columns_equal_numpy_and_scipy(emu, monkeypatch):
    """The single maps' compiled steps (:mod:`gyro_sim.emulator.period_map_kernel`) against independent checks:
    the exponential against scipy's Pade ``expm`` (1e-13 of the row/column scale over one sample, a whole
    interval of the drive at a 70 rad/s rate; measured ~7e-15 and ~8e-13 for numpy's batched one as well), and a
    whole map with its noise columns against the numpy steps, at real NCO frequencies and on a complex one (a
    series' contour) (1e-12: the sums' order; measured 2e-14 to 1.5e-13)."""
    import scipy.linalg

    import gyro_sim.emulator.period_map_fast as pmf
    from gyro_sim.emulator.period_map_kernel import expm_taylor

    model, h, D, w0 = emu.models[0], emu.h_s, emu.D, float(emu.w_drive_nominal[0])
    Aug = pmf._generator(model, np.array([70.0]), np.array([w0 + 3.0]), None)
    for t in (h, h * D):
        X = Aug * t / np.abs(Aug * t).sum(-1).max() * 40.0  # a norm of 40: six squarings
        ref = scipy.linalg.expm(X[0])
        got = expm_taylor(X, 16)[0]
        scale = np.sqrt(np.outer(np.abs(ref).max(axis=1), np.abs(ref).max(axis=0)))
        assert np.max(np.abs(got - ref) / scale) < 1e-13
    with pytest.raises(ValueError, match="must be"):
        expm_taylor(np.zeros((2, 3)), 16)
    from gyro_sim.emulator.period_map_kernel import noise_columns

    N, R, K, nd = 2, 3, 2, 8
    z = np.zeros
    args = [z((N, R + K - 1, nd + 6 * R), complex), z((N, 14, nd + 6 * R), complex), z((N, R + 1, 10, 10), complex),
            z((N, K, 10), complex), z((N, 10, 10), complex), R, K, nd, z(N), 1.0, z((N, R), complex),
            z((N, R), complex), z(K), z((N, K), complex), 1.0, 1.0, 1.0]
    noise_columns(*args)  # all extents right: runs
    with pytest.raises(ValueError, match="S2 has 1 along axis 0"):  # one map's row where two are indexed
        noise_columns(*args[:13], z((1, K), complex), *args[14:])
    for om, dw in ((0.37, 0.0), (-3.0, 2.1), (25.0, -5.0), (3.0 + 1.0j, 40.0 * np.exp(0.7j))):
        new = fast_period_maps(*_args(emu, np.array([om]), w0 + dw))
        with monkeypatch.context() as m:
            import gyro_sim.emulator.period_map_kernel as kernel

            m.setattr(kernel, "MAX_BATCH", 0)
            old = fast_period_maps(*_args(emu, np.array([om]), w0 + dw))
        assert 0 < _rel(new, old) < 1e-12, om
