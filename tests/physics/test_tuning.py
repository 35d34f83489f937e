"""Electrostatic mode matching (:mod:`gyro_sim.physics.tuning`) against independent solutions.

* lumped model: the closed form of the module docstring (no iteration, built from the modal mass,
  bending stiffness and the centre-of-mass stiffness only) gives the same bias;
* distributed model: a direct secant root solve of the split on ``build_model`` gives the same bias;
* tuning only softens: each plane's frequency falls strictly with its own bias, the other's is untouched;
* what cannot be matched says why.
"""
from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.optimize import root_scalar

from gyro_sim.physics.dynamics import DRIVE, SENSE, OperatingPoint, build_model
from gyro_sim.physics.params import DeviceParams
from gyro_sim.physics.statics import pull_in, stiffness_at_com
from gyro_sim.physics.tuning import MatchError, match_biases, max_bias_v, mode_split_hz

P = DeviceParams()
#: V_AC = 3 V (the paper's): the drive's V_AC^2/2 softens it, the sense plane is 26 Hz stiffer;
#: V_AC = 0.06 V (the emulator's 100 nm drive): the drive plane is 8.5 Hz stiffer
CASES = [(3.0, "sense"), (0.06, "drive")]


def _closed_form_bias_v(params, op, plane):
    """Lumped model: the tuned plane's DC bias from ``c = -K_e* g / (2 k_c - K_e*)``, ``V^2 = -K_e* u^3 / (eps A)``."""
    m = build_model(params, op)
    i, j = (SENSE, DRIVE) if plane == "sense" else (DRIVE, SENSE)
    w_target2 = (m.stiffness_bending_n_m[j] + m.stiffness_electrostatic_n_m[j]) / m.mass_kg[j]
    ke = m.mass_kg[i] * w_target2 - m.stiffness_bending_n_m[i]  # required softening (< 0)
    kc, g = stiffness_at_com(params, plane), params.gap_m
    c = -ke * g / (2 * kc - ke)
    v2 = -ke * (g - c) ** 3 / (params.permittivity_f_m * params.electrode_area_m2)
    if plane == "drive":  # the effective drive bias holds V_AC^2/2 (mean_square)
        v2 -= 0.5 * op.v_ac_v**2
    return math.sqrt(v2)


@pytest.mark.parametrize("v_ac, plane", CASES)
def test_lumped_match_equals_the_closed_form(v_ac, plane):
    op = OperatingPoint(v_ac_v=v_ac)
    m = match_biases(P, op)
    assert m.tuned_plane == plane
    assert getattr(m.op, f"v_dc_{'drive' if plane == 'sense' else 'sense'}_v") == 10.0  # the softer plane is kept
    v = getattr(m.op, f"v_dc_{plane}_v")
    # the closed form is exact to rounding; Brent stops within xtol + rtol V = 1.1e-11 V (~1.6e-9 Hz
    # at ~144 Hz/V): 1e-10 V
    assert v == pytest.approx(_closed_form_bias_v(P, op, plane), abs=1e-10)
    assert abs(m.split_hz) < 2e-9 and abs(mode_split_hz(P, m.op)) < 2e-9  # 1.1e-11 V x 144 Hz/V
    assert m.start_split_hz == pytest.approx(26.18 if plane == "sense" else -8.48, abs=0.01)
    assert m.drive_frequency_hz == pytest.approx(m.sense_frequency_hz, abs=2e-9)


def test_distributed_match_equals_a_direct_root_solve():
    op = OperatingPoint(model="distributed")
    m = match_biases(P, op)
    direct = root_scalar(lambda v: mode_split_hz(P, op.replace(v_dc_sense_v=v)), x0=10.0, x1=10.5,
                         method="secant", xtol=1e-13)
    assert direct.converged
    assert m.tuned_plane == "sense"
    assert m.op.v_dc_sense_v == pytest.approx(direct.root, abs=1e-10)  # Brent to 1.1e-11 V, secant to 1e-13 V
    # the distributed and lumped electrostatics differ (the moment of the tilted face): so do their biases
    assert abs(m.op.v_dc_sense_v - match_biases(P, OperatingPoint()).op.v_dc_sense_v) > 1e-4


@pytest.mark.parametrize("plane", ["drive", "sense"])
def test_tuning_only_softens_its_own_plane(plane):
    """Each plane's natural frequency falls strictly with its own bias; the other plane's stays put."""
    v = np.linspace(0.0, 0.95 * pull_in(P, "lumped", plane)[0], 12)
    fn = np.array([build_model(P, OperatingPoint(v_ac_v=0.0, **{f"v_dc_{plane}_v": x})).natural_frequencies_hz()
                   for x in v])
    i, j = (DRIVE, SENSE) if plane == "drive" else (SENSE, DRIVE)
    assert np.all(np.diff(fn[:, i]) < 0)
    assert np.ptp(fn[:, j]) == 0.0


def test_already_matched_tunes_nothing():
    m = match_biases(P, match_biases(P, OperatingPoint()).op)
    assert m.tuned_plane == "none"
    assert abs(m.split_hz) < 2e-9


def test_a_split_beyond_the_bias_range_says_why():
    wide = P.replace(body_width_m=150e-6)  # J33 large: the drive plane 258 Hz stiffer
    op = OperatingPoint(v_ac_v=0.06)
    assert match_biases(wide, op).tuned_plane == "drive"  # possible with any stable bias (13.34 V)...
    with pytest.raises(MatchError) as e:  # ...but not above a 55 % pull-in margin (12.57 V)
        match_biases(wide, op, min_pull_in_margin=0.55)
    assert e.value.field == "v_dc_drive_v"
    assert "only softens" in e.value.reason and "-69.1" in e.value.reason
    with pytest.raises(MatchError, match="already at or beyond"):
        match_biases(P, OperatingPoint(v_ac_v=0.06), min_pull_in_margin=0.65)


def test_max_bias_leaves_room_for_the_ac_drive():
    op = OperatingPoint(v_ac_v=3.0)
    v_pi = pull_in(P, "lumped", "drive")[0]
    assert max_bias_v(P, op, "drive", 0.1) == pytest.approx(math.sqrt((0.9 * v_pi) ** 2 - 4.5), rel=1e-15)
    assert max_bias_v(P, op, "sense", 0.1) == pytest.approx(0.9 * v_pi, rel=1e-15)
