"""The emulator's rate validity domain (gyro_sim.emulator.domain), checked by independent methods."""
from __future__ import annotations

import numpy as np
import pytest

from gyro_sim.emulator import EmulatorConfig, GyroEmulator
from gyro_sim.emulator.domain import displacement_ratio, stability_limit_rad_s
from gyro_sim.physics.dynamics import DRIVE, SENSE


@pytest.fixture(scope="module")
def emu():
    return GyroEmulator(EmulatorConfig.make(n_axes=1, thermomechanical_noise=False, pickoff_noise_f_rthz=0.0), seed=0)


def test_stability_limit_is_where_an_eigenvalue_crosses_into_the_right_half_plane(emu):
    """Second method: the eigenvalues of the full state matrix A(Omega) (numpy.linalg.eig)."""
    m = emu.models[0]
    om_c = stability_limit_rad_s(m)
    below = np.linalg.eigvals(m.state_space(om_c * (1 - 1e-6))[0]).real.max()
    above = np.linalg.eigvals(m.state_space(om_c * (1 + 1e-6))[0]).real.max()
    assert below < 0 < above, (below, above)


def test_linearity_edge_matches_the_coupled_frequency_response(emu):
    """At the edge, the largest displacement is the linearity limit; checked with GyroModel.frequency_response."""
    m = emu.models[0]
    lim = float(emu.rate_limit_rad_s[0])
    cfg = emu.config
    gap = cfg.device.gap_m
    assert emu.rate_limit_set_by[0] == "linearity"
    assert 0.5 * stability_limit_rad_s(m) < lim < stability_limit_rad_s(m)
    w = float(emu.w_drive_nominal[0])
    f0 = float(emu._f0_nominal[0])

    def largest(om):
        H = np.asarray(m.frequency_response([w], omega_rad_s=om))[0]  # (2, 2) receptance
        amp = np.abs(H[:, DRIVE]) * f0
        dx = np.linalg.solve(m.K(om), om**2 * m.centrifugal_kg * m.static_offset_m)
        return max(np.abs(dx).max(), amp.max()) / gap

    assert largest(lim * (1 - 1e-6)) <= cfg.linearity_limit_fraction < largest(lim * (1 + 1e-6))
    # the criterion is even in the rate (the Coriolis matrix is skew)
    r = displacement_ratio(m, [lim / 3, -lim / 3], w, f0, gap)
    assert r[0] == pytest.approx(r[1], rel=1e-12)


def test_closed_loop_domain_holds_the_agc_amplitude():
    emu = GyroEmulator(EmulatorConfig.make(n_axes=1, drive_mode="closed_loop", thermomechanical_noise=False,
                                      pickoff_noise_f_rthz=0.0), seed=0)
    m = emu.models[0]
    lim = float(emu.rate_limit_rad_s[0])
    w = float(emu.w_drive_nominal[0])
    H = np.asarray(m.frequency_response([w], omega_rad_s=lim))[0]
    a_s = abs(H[SENSE, DRIVE] / H[DRIVE, DRIVE]) * emu.drive_target_m
    assert a_s / emu.config.device.gap_m == pytest.approx(emu.config.linearity_limit_fraction, rel=1e-6)


def test_run_refuses_rates_outside_the_domain_and_keeps_the_state(emu):
    emu.run(np.full((10, 1), 0.5))
    z, t, steps = emu._z.copy(), emu.time_s, emu._steps
    lim = float(emu.rate_limit_rad_s[0])
    for bad in (1e6, -1e30, lim * (1 + 1e-6)):
        with pytest.raises(ValueError, match=r"axis x.*outside the model's validity domain.*<= 19\d{4}"):
            emu.run(np.array([[0.5], [bad], [0.5]]))
        assert np.array_equal(emu._z, z) and emu.time_s == t and emu._steps == steps
    out = emu.run(np.full((40, 1), lim * (1 - 1e-6)))  # at the edge: finite, the state stays bounded
    assert np.all(np.isfinite(out.rate_i_rad_s)) and np.all(np.isfinite(emu.state()))
    assert np.abs(emu.state()[:, :2]).max() < emu.config.linearity_limit_fraction * emu.config.device.gap_m * 1.5


def test_domain_in_figures(emu):
    f = emu.figures()
    assert f["rate_limit_rad_s"].shape == (1,)
    assert f["rate_limit_rad_s"][0] == emu.rate_limit_rad_s[0]
    assert f["rate_limit_rad_s"][0] > 100 * f["config.errors.measurement_range_rad_s"]
    assert f["rate_limit_set_by"] == ["linearity"]
