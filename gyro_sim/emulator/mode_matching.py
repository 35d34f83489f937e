r"""Automatic mode matching (``EmulatorConfig.mode_matching = 'auto'``): the sense bias tuned at run time.

Actuator
--------
The sense electrode's DC bias ``V_s`` softens the sense plane by ``K_e,s = -V_s^2 t^T (df/dx)(x_s) t`` at
its own static equilibrium ``x_s(V_s)`` (:mod:`gyro_sim.physics.tuning`). :func:`retuned` moves a
model to a new bias exactly as :func:`~gyro_sim.physics.dynamics.build_model` builds it: the plane's
equilibrium solved again, its electrostatic stiffness there, the static offset, the damping
``c = omega M / Q`` at the new frequency and on the drive plane its force per volt (tested equal to a
full build to rounding). Tuning only softens, so the loop raises the bias of the stiffer plane: the
sense plane's when ``f_s > f_d``, else the drive plane's (the emulator's default device: the drive is
8.5 Hz stiffer at ``V_AC = 0.06 V``), which needs the PLL drive (``drive_mode='closed_loop'``) so
that the drive frequency follows. The bias is limited to the pull-in margin ``mode_match_pull_in_margin``.

Detector: the phase of the response to a quadrature pilot
---------------------------------------------------------
The chip's readout is designed for matched operation: its I/Q reference and scale factor are those of
the matched device (sense phase ``-pi/2`` at the drive frequency, ``|H_ss| = 1 / (w C_s)``;
:meth:`ModeMatchingLoop.design_readout`). A force in phase with the drive displacement (quadrature)
reaches the sense pickoff through ``H_ss(w) = 1 / Z_s``, ``Z_s = K_s - w^2 M_s + i w C_s``. Against the
matched reference it reads, in the rate (I) and quadrature (Q) channels,

.. math::

    I + i Q \propto -(\sin\delta + i\cos\delta), \qquad
    \tan\delta = \frac{K_s - w^2 M_s}{w C_s} = \frac{I}{Q}.

The static quadrature cannot serve as the probe: a rate adds to ``I`` and the loop would detune until
it cancels it (``Delta f = (Omega / Omega_q) f / 2 Q``: 4 Hz for 1 rad/s against 20 rad/s of quadrature),
and quadrature nulling removes it. The loop therefore injects its own **pilot**: the quadrature
electrodes (:mod:`gyro_sim.physics.quadrature_electrodes`) add ``+k_p`` and ``-k_p`` of cross-stiffness in
alternate update windows (``k_p = 2 gamma_c w mode_match_pilot_rad_s``: a square wave at
``1 / (2 N T)``, 12.5 Hz with the 16-period window), and the detector is the difference of the window
means against the pilot's ``Q_+ - Q_- = -2 A`` at the match,

.. math::  e_k = \frac{I_+ - I_-}{-2 A}\, w C_s = \sin\delta\cos\delta\, w C_s \approx \tan\delta\, w C_s,

in which a rate slower than the pilot, the static quadrature and any offset cancel (linear in the
measurement: no division by a noisy ``Q_+ - Q_-``; bounded far from the match, with the sign of
``delta``). Its zero is exact at the match: there the sense's baseband response to the modulated
pilot is real (a pure decay, no rotation), whatever the filter and sense transients, so
``I_+ - I_- = 0`` exactly; off the match it is ``sin(delta) cos(delta)`` for a pilot slow against
the sense time constant ``2 Q / w`` (its gain, not its zero, changes otherwise). A demodulation
phase error ``phi`` moves the zero to ``delta = -phi`` (``Delta f = phi f / 2 Q``: 0.09 Hz for
1 mrad at Q = 200). The detector is nonlinear in the bias (``sin delta cos delta``), so the loop
updates once per pilot pair (two windows), as the PLL and AGC update per period
(:mod:`gyro_sim.emulator.closed_loop`).

Loop, steady state and lock time
--------------------------------
Each update takes the fraction ``g = mode_match_lock_rate_1_s * 2 N T`` of the Newton step on the bias:
``V_{j+1} = V_j - g e_k / (de_k/dV)`` with the slope of the design point. With the detector's static gain
the error obeys ``e_{j+1} = (1 - g) e_j``: the split decays as ``(1 - g)^j ~ exp(-lambda t)`` and the
integral action leaves no steady-state split. From the start split ``Delta f_0`` to the lock threshold
``mode_match_lock_hz`` the lock time is ``~ln(|Delta f_0| / f_lock) / lambda``. The model is rebuilt when
the commanded bias has moved by more than ``delta V = mode_match_tol_hz / |d Delta f / dV|`` from the
built one: the residual split is within ``mode_match_tol_hz`` (quantisation).

Noise: the estimate of one pair has the spread ``sigma_e = (sigma_dI / dQ) w C_s`` (``sigma_dI`` of the
difference of two half-window means), and an integral loop of gain ``g`` holds the bias to
``sigma_e sqrt(g / (2 - g))``. So the loop acquires at ``mode_match_lock_rate_1_s`` until the estimate
first changes sign (noise-free: at the quantum, after the lock) and then tracks at
``mode_match_track_rate_1_s``; with noise it reports locked when the tracking average of the
estimate is below ``mode_match_lock_hz``. The split is known to
``~ (f / 2 Q) N / (A sqrt(tau))`` at best (noise density ``N``, pilot ``A``, averaging ``tau``).
Measured at Q = 200 in air (16-period windows, the design bias held): one pair's estimate spreads by
``sigma_1 = D / (A sqrt(T_pair))``, ``D = 7.0 Hz (rad/s) sqrt(s)`` (49.6 Hz at A = 0.5 rad/s, 5.06 Hz
at 5 rad/s), so tracking at ``lambda = mode_match_track_rate_1_s`` holds the split to
``sigma_1 sqrt(g / (2 - g)) ~ D sqrt(lambda / 2) / A``: 2.2 Hz with the default pilot, 0.055 Hz with
``mode_match_pilot_rad_s = 20`` (the setting for < 0.1 Hz there; docs/PHYSICS.md for why it is not
the default).

Acquisition with the exact detector: before the first sign change the update takes
``e_k = (I_+ - I_-) / (Q_+ - Q_-) w C_s = tan(delta) w C_s`` (:data:`ACQ_MIN_COS2`: while
``cos^2 delta`` reads above it) and up to :data:`ACQ_MAX_GAIN` of the Newton step: the bounded
detector's ``sin(delta) cos(delta)`` reads 1/25 of ``tan(delta)`` at an 8.5 Hz split at Q = 1e4, so its
updates crawled (0.4 Hz after 30 s); with ``tan(delta)`` the split after an update is ``1 - g`` of the
one before (tested), < 0.1 Hz after ~10 s there.

Split estimate and the window's gain: the detector's ``K_s - w^2 M_s`` is the split
``Delta f = (K_s - w^2 M_s) / (8 pi^2 f M_s)`` (``df/dK = 1 / (4 pi sqrt(K M))``). The pilot is not slow against
the sense at high Q (``W`` = 8 sense time constants at Q = 1e4): the baseband ``z' = -p z + b u``,
``p = sigma (1 + i tan(delta))``, ``sigma = C_s / (2 M_s)``, under the square ``u = +-1`` of windows ``W`` has in
the + window ``z = (b / p) (1 - 2 e^{-pt} / (1 + e^{-pW}))``, whose second-half mean is ``(b / p) F(pW)``,

.. math::  F(x) = 1 - \frac{4}{x}\, \frac{e^{-x/2} - e^{-x}}{1 + e^{-x}},

real at the match (the zero stays exact) and complex off it: the read angle is ``delta - arg F``, its slope at
the match ``G(x) = 1 - x F'(x) / F(x)`` (:func:`window_gains`; 0.956 at ``x = sigma W = 8.0``, 1.0000 at the
Q = 200 window's 21.7). The exact detector divides by ``G``, the bounded one by ``F G``; ``split_est_hz`` then
follows the true split through ``tan(delta - arg F) / G`` (tested at Q = 200 and 1e4). The readout is designed
for the matched device and, with quadrature nulling on, for the nulled one (:meth:`ModeMatchingLoop.design_readout`):
the coupling's receptance at the match is ``1 / (w C_s) / (1 + r^2)``, ``r = k_vw Q / (M w^2)`` (1.84 for the
0.01 deg skew at Q = 1e4), and a readout designed with it read the nulled device 4.4x too large. With the
quadrature electrodes in common mode the loop's design point is the softened device's
(``softening_n_m``; the tuned plane's pull-in margin is that of the softened plane).

Rebuild quantum: ``mode_match_tol_hz`` (noise-free and while acquiring), while tracking with noise
:data:`QUANTUM_SIGMAS` = 4 standard deviations of the bias command's own noise if larger
(:attr:`ModeMatchingLoop.quantum_v`; as :mod:`gyro_sim.emulator.quadrature_nulling`).

Read at the command: between rebuilds the device is the built bias ``V_b``'s while the integrator holds its
command ``V``. A detector read at ``V_b`` alone gives the integrator no feedback of its own moves inside the
quantum: ``V`` integrates the estimate's noise as a random walk (``g sigma_e sqrt(j) / |de/dV|`` after ``j``
pairs) and crosses a quantum of ``k`` stationary spreads ``s = sigma_e sqrt(g / (2 - g)) / |de/dV|`` after
``~k^2 / (g (2 - g))`` pairs: a rebuild every ~2000 pairs at ``k = 4``, each a new operating point with its maps,
for moves the loop cannot tell from its noise. While the noise quantum is in force the update therefore takes
the detector at the command, to first order in ``V - V_b`` (``|V - V_b| <= q``; the design slope):

.. math::  e_k' = e_k + \frac{de}{dV} (V_j - V_b), \qquad
           V_{j+1} - V^* = (1 - g)(V_j - V^*) - g\, n_j / (de/dV),

the continuous-bias loop: stationary, of spread ``s`` (tested: 1.01 s, against 1.6 s and 24 rebuilds in 20 000
pairs read at ``V_b``). A rebuild then needs a ``4 s`` excursion of a stationary loop, ~1e3 correlation times
``1 / g``, and the built bias follows the command's slow moves (a temperature ramp) but not its noise; the
device stays within a quantum of the command, as before. The split, the lock and their averages are read at
``V_b`` (the device's own), the quantum's running variance at the command. Noise-free and while acquiring the
quantum is the tolerance and the read is ``V_b``'s: those runs are unchanged bit for bit.

Built levels (:func:`built_level`): while that noise quantum is in force, the bias is built on the levels
``V_design + g Z`` with ``g`` the largest power-of-two multiple of the tolerance's ``delta V`` at most half
the quantum (so ``g`` in ``(q / 4, q / 2]``), not at the command itself: a DAC's output levels. A loop
that has settled wanders over a few levels and comes back to them, and a level once built keeps its
operating point's maps and series (cached by the model's bytes, shared by like axes), where a bias built at
the command was a new point at every move (each ~10 held-rate maps for the pilot's two points). The
rounding adds at most ``g / 2 <= q / 4`` (one of the command's own standard deviations) to the
hysteresis' ``q``; noise-free and while acquiring (quantum ``delta V``) the bias is the command, as before.
"""
from __future__ import annotations

import dataclasses
import math

import numpy as np
from scipy.optimize import brentq

from gyro_sim.physics.dynamics import DRIVE, SENSE
from gyro_sim.physics.electrostatics import force_jacobian_per_v2, generalized_force_per_v2
from gyro_sim.physics.quadrature_electrodes import with_cross_correction
from gyro_sim.physics.statics import equilibrium
from gyro_sim.physics.tuning import max_bias_v
from gyro_sim.validation import ParameterError

__all__ = ["retuned", "sense_error_n_m", "window_gains", "ModeMatchingLoop", "ACQ_MIN_COS2", "ACQ_MAX_GAIN",
           "QUANTUM_SIGMAS", "built_level"]

#: acquisition takes the exact ``tan(delta) = (I+ - I-) / (Q+ - Q-)`` while ``cos^2(delta)`` reads above this
#: (``|delta| < 82 deg``, ``|tan delta| < 7``: 12 Hz at Q = 1e4; beyond, the bounded detector's sign drives
#: the bias towards the match)
ACQ_MIN_COS2 = 0.02
#: the tracking loops' rebuild quantum in standard deviations of their own command noise (module docstring; shared
#: with :mod:`gyro_sim.emulator.quadrature_nulling`): read at the command, a stationary loop's excursion beyond it
#: takes ~1e3 correlation times (no rebuild in 20 000 white windows, tested); read at the built level, 4 rather than
#: 3 rebuilt 14 -> 8 times there and took the matched + nulled device from 32 to 22 new operating points in 60 s
QUANTUM_SIGMAS = 4.0
#: the acquisition's largest fraction of the Newton step: ``e_{j+1} = (1 - g) e_j`` is monotone for ``g <= 1``;
#: 0.8 leaves 20 % for the slope's change along the way (``de/dV`` of the design point) and the detector's lag
ACQ_MAX_GAIN = 0.8


def built_level(x: float, quantum: float, tol: float, step: float, anchor: float = 0.0) -> float | None:
    """The level a tracking loop builds its command ``x`` at once it has moved by more than ``quantum`` (module
    docstring, *Built levels*): ``anchor + g round((x - anchor) / g)``, ``g = step 2^m`` the largest such at most
    ``quantum / 2``. None while the quantum is the tolerance ``tol`` (noise-free, acquiring: the caller builds at
    the command) or too small for a level above ``step``."""
    if not quantum > tol or quantum < 4.0 * step:
        return None
    g = step * 2.0 ** math.floor(math.log2(quantum / (2.0 * step)))
    return anchor + g * round((x - anchor) / g)


def sign_of(x) -> float:
    """``float(np.sign(x))`` of a scalar without a numpy call (the loops' rules run once per window)."""
    x = float(x)
    return float((x > 0) - (x < 0))


def retuned(model, plane: str, v_dc_v: float):
    """``model`` with ``plane``'s electrode at the DC bias ``v_dc_v`` (V), as ``build_model`` would build it:
    that plane's static equilibrium (on the drive plane at the effective ``V_d^2 + V_AC^2 / 2`` with
    ``mean_square``), its electrostatic stiffness there, the static offset, the damping ``omega M / Q``
    and, on the drive plane, the drive force per volt ``2 V_d t^T f(x_s)``."""
    op = model.op
    field = f"v_dc_{plane}_v"
    if float(v_dc_v) == getattr(op, field):
        return model
    i = DRIVE if plane == "drive" else SENSE
    new_op = op.replace(**{field: float(v_dc_v)})
    v_eff = math.sqrt(new_op.drive_bias_v2) if plane == "drive" else float(v_dc_v)
    p = model.params
    st = equilibrium(p, v_eff, op.model, plane, op.omega_op_rad_s, op.beam_rotary_inertia)
    t = np.asarray(model.shapes[i].tip, dtype=float)
    ke = np.array(model.stiffness_electrostatic_n_m, dtype=float)
    ke[i] = -v_eff**2 * float(t @ force_jacobian_per_v2(p, st.beam_end_m, st.theta_rad, op.model) @ t)
    xs = np.array(model.static_offset_m, dtype=float)
    xs[i] = st.com_m
    c = np.array(model.damping_n_s_m, dtype=float)
    k_i = model.stiffness_bending_n_m[i] + ke[i] - op.omega_op_rad_s**2 * model.centrifugal_kg[i]
    c[i] = math.sqrt(k_i / model.mass_kg[i]) * model.mass_kg[i] / (op.q_drive, op.q_sense)[i]
    for arr in (ke, xs, c):
        arr.setflags(write=False)
    statics = list(model.statics)
    statics[i] = st
    extra = {}
    if plane == "drive":
        f_hat = generalized_force_per_v2(p, st.beam_end_m, st.theta_rad, op.model)
        extra["drive_force_per_vac_n_v"] = 2.0 * float(v_dc_v) * float(t @ f_hat)
    return dataclasses.replace(model, op=new_op, stiffness_electrostatic_n_m=ke, static_offset_m=xs, damping_n_s_m=c,
                               statics=tuple(statics), **extra)


def sense_error_n_m(model, plane: str, w_rad_s: float) -> float:
    """The detector's quantity ``K_s - w^2 M_s`` (N/m): against the fixed drive frequency ``w`` (rad/s) when
    the sense plane is tuned, against the drive's own natural frequency (the PLL follows it) when the
    drive plane is."""
    k = np.diag(model.K())
    if plane == "drive":
        w_rad_s = math.sqrt(k[DRIVE] / model.mass_kg[DRIVE])
    return float(k[SENSE] - w_rad_s**2 * model.mass_kg[SENSE])


def window_gains(x: float) -> tuple[float, float]:
    """The square pilot's window factors at ``x = sigma W`` (the sense decay rate ``sigma = C_s / (2 M_s)`` times
    the window ``W``; module docstring): ``F(x) = 1 - (4 / x) (e^{-x/2} - e^{-x}) / (1 + e^{-x})``, the second
    half's mean response over the static one at the match, and ``G(x) = 1 - x F'(x) / F(x)``, the slope of the
    read angle against ``delta`` at the match."""
    a, b = math.exp(-x / 2), math.exp(-x)
    f = 1.0 - (4.0 / x) * (a - b) / (1.0 + b)
    # F'(x) = (4 / x^2) u / v - (4 / x) (u' v - u v') / v^2 with u = a - b, v = 1 + b
    u, v, du, dv = a - b, 1.0 + b, -a / 2 + b, -b
    fp = 4.0 / x**2 * u / v - 4.0 / x * (du * v - u * dv) / v**2
    return f, 1.0 - x * fp / f


class ModeMatchingLoop:
    """The tuning loop's state and update (module docstring).

    Parameters
    ----------
    model : GyroModel
        The first axis's model at construction (the design point).
    w_drive_rad_s : float
        Drive frequency the sense is matched to (rad/s).
    cfg : EmulatorConfig
    window_s : float
        Update window ``N T`` (s).
    """

    def __init__(self, model, w_drive_rad_s: float, cfg, window_s: float, softening_n_m: float | None = None):
        self.w = float(w_drive_rad_s)
        op = model.op

        def soft(m):  # the quadrature electrodes' constant common-mode softening on top of the plane's build
            return with_cross_correction(m, 0.0, softening_n_m) if softening_n_m else m

        e0 = sense_error_n_m(soft(model), "sense", self.w)
        #: the stiffer plane is tuned: the sense (e0 > 0) or, with the PLL following it, the drive
        self.plane = plane = "sense" if e0 > 0 else "drive"
        if plane == "drive" and cfg.drive_mode != "closed_loop":
            raise ParameterError("mode_matching", cfg.mode_matching,
                                 f"the drive plane is {-e0 * 1e3:.4g} mN/m stiffer than the sense: tuning it needs "
                                 "drive_mode='closed_loop' (an open-loop drive frequency would not follow); or start "
                                 "with the sense stiffer (a lower v_dc_sense_v)")
        self.v_max = max_bias_v(model.params, op, plane, cfg.mode_match_pull_in_margin)
        self.v0 = self.v = self.v_built = float(getattr(op, f"v_dc_{plane}_v"))
        if self.v0 >= self.v_max:
            raise ParameterError("mode_match_pull_in_margin", cfg.mode_match_pull_in_margin,
                                 f"the {plane} bias {self.v0:g} V is already beyond {self.v_max:.6g} V")

        if softening_n_m:  # the softening takes the plane to pull-in at a lower bias: the margin of that one
            def k_plane(v):
                m = soft(retuned(model, plane, v))
                i = DRIVE if plane == "drive" else SENSE
                return float(np.diag(m.K())[i])

            if k_plane(self.v_max / (1.0 - cfg.mode_match_pull_in_margin) * (1 - 1e-9)) <= 0.0:
                v_pi = brentq(k_plane, self.v0, self.v_max / (1.0 - cfg.mode_match_pull_in_margin) * (1 - 1e-9))
                self.v_max = min(self.v_max, v_pi * (1.0 - cfg.mode_match_pull_in_margin))

        def err(v):
            return sense_error_n_m(soft(retuned(model, plane, v)), plane, self.w)

        if (err(self.v_max) > 0) == (e0 > 0):
            raise ParameterError("mode_matching", cfg.mode_matching, f"raising the {plane} bias to {self.v_max:.6g} V "
                                 "(mode_match_pull_in_margin) cannot take out the split")
        #: the design (matched) bias: the root of the detector's quantity
        self.v_design = brentq(err, self.v0, self.v_max, xtol=1e-12)
        self._design_bare = retuned(model, plane, self.v_design)
        self._softening = softening_n_m
        self.design_model = soft(self._design_bare)
        dv = 1e-4
        self.de_dv = (err(self.v_design + dv) - err(self.v_design - dv)) / (2 * dv)  # N/m per V
        self.c_s = float(self.design_model.damping_n_s_m[SENSE])
        m_s = float(model.mass_kg[SENSE])
        self.hz_per_n_m = 1.0 / (8 * np.pi**2 * (self.w / (2 * np.pi)) * m_s)  # d(f_s)/dK_s (Hz per N/m)
        #: the window's gains on the detector (module docstring): tan(delta) read as G tan(delta), sin cos as F G
        self.win_f, self.win_g = window_gains(self.c_s / (2 * m_s) * window_s)
        self.tol_v = cfg.mode_match_tol_hz / abs(self.de_dv * self.hz_per_n_m)
        self.gain = min(0.5, cfg.mode_match_lock_rate_1_s * 2 * window_s)  # one update per pilot pair
        #: acquisition with the exact detector: up to ACQ_MAX_GAIN of the Newton step (module docstring)
        self.gain_acq = min(ACQ_MAX_GAIN, cfg.mode_match_lock_rate_1_s * 2 * window_s)
        self.gain_track = min(0.5, cfg.mode_match_track_rate_1_s * 2 * window_s)
        #: acquisition until the estimate first changes sign, then the tracking gain (noise)
        self.tracking = False
        self._sign = 0.0
        self._avg = 0.0
        self._var = 0.0  # tracking: the running mean of e_k^2 ((N/m)^2)
        self._quantum = self.tol_v  # quantum_v (_set_var)
        self.lock_hz = cfg.mode_match_lock_hz
        #: the pilot's cross-stiffness amplitude (N/m): +-k_p on the quadrature electrodes, window by window
        self.k_pilot = 2.0 * model.coriolis_kg * self.w * cfg.mode_match_pilot_rad_s
        #: the pilot's Q_+ - Q_- at the match, ``-2 A`` (the readout's design): the detector's denominator
        self.dq_ref = -2.0 * cfg.mode_match_pilot_rad_s
        self.split_est_hz = float("nan")
        self.locked = False
        self.active = True

    @property
    def quantum_v(self) -> float:
        """The rebuild quantum (V): ``mode_match_tol_hz``'s, or while tracking :data:`QUANTUM_SIGMAS` standard
        deviations of the bias command's own noise ``sigma_e sqrt(g / (2 - g)) / |de/dV|`` if larger (module
        docstring)."""
        return self._quantum

    def _set_var(self, var: float) -> None:
        """The tracking's running mean of ``e_k^2`` and the quantum it sets (:attr:`quantum_v`, made once here: the
        update reads it twice)."""
        g = self.gain_track
        self._var = var
        self._quantum = max(self.tol_v, QUANTUM_SIGMAS * math.sqrt(var * g / (2.0 - g)) / abs(self.de_dv))

    @property
    def predicted_tan_delta(self) -> float:
        """``tan(delta)`` the design slope predicts at the built bias: ``de/dV (V - V_design) / (w C_s)``."""
        return self.de_dv * (self.v_built - self.v_design) / (self.w * self.c_s)

    def design_readout(self, emu, i: int, nulled: bool = False) -> None:
        """Set axis ``i``'s I/Q reference and scale factor to the matched device's (module docstring), with its
        cross-coupling cancelled when ``nulled`` (quadrature nulling on: the device the loops make)."""
        from gyro_sim.emulator.discretization import discretize

        w = emu.w_drive_nominal[i]
        h_mis = emu._disc[i].receptance(w)[SENSE, SENSE]
        k_null = -float(self._design_bare.stiffness_coupling_n_m) if nulled else 0.0
        dm = with_cross_correction(self._design_bare, k_null, self._softening)
        w_m = w if self.plane == "sense" else float(dm.natural_frequencies_rad_s()[DRIVE])  # the PLL's frequency
        h_mat = discretize(dm, 0.0, emu.h_s, emu.D, emu.R).receptance(w_m)[SENSE, SENSE]
        emu.phi_ref[i] += float(np.angle(h_mat) - np.angle(h_mis))
        emu.scale_factor[i] *= abs(h_mis) * w / (abs(h_mat) * w_m)
        emu.scale_factor_model[i] = emu.scale_factor[i]
        emu.h_ss_abs[i] = abs(h_mat)
        emu._ref_rot = np.exp(1j * emu.phi_ref)

    def update(self, di: float, dq: float) -> bool:
        """One pilot pair's update from the differences of the channel means (rad/s) between the ``+`` and
        ``-`` windows; True when the model must be rebuilt."""
        if not self.active:
            return False
        c2 = dq / self.dq_ref  # cos^2(delta): the pilot's quadrature response against the matched design's
        if not self.tracking and c2 > ACQ_MIN_COS2:  # acquisition: the exact tan(delta) = sin cos / cos^2
            e_k = (di / dq) * self.w * self.c_s / self.win_g
        else:  # tracking: the linear, bounded detector (no division by a noisy dQ)
            e_k = (di / self.dq_ref) * self.w * self.c_s / (self.win_f * self.win_g)  # K_s - w^2 M_s (N/m)
        self.split_est_hz = e_k * self.hz_per_n_m
        sign = sign_of(e_k)
        if not self.tracking and self._sign and sign and sign != self._sign:
            self.tracking, self._avg = True, self.split_est_hz
        self._sign = sign or self._sign
        g = self.gain_track if self.tracking else self.gain_acq
        self._avg += self.gain_track * (self.split_est_hz - self._avg)
        self.locked = abs(self.split_est_hz) < self.lock_hz or (self.tracking and abs(self._avg) < self.lock_hz)
        if self.quantum_v > self.tol_v:  # the noise quantum: read at the command, not the built level (docstring)
            e_k += self.de_dv * (self.v - self.v_built)
        self.v = float(min(max(float(self.v - g * e_k / self.de_dv), 0.0), self.v_max))  # np.clip's value
        if self.tracking:  # the estimate's spread, and the quantum against the command's own noise
            self._set_var(self._var + self.gain_track * (e_k**2 - self._var))
        q = self.quantum_v
        if abs(self.v - self.v_built) > q:
            lv = built_level(self.v, q, self.tol_v, self.tol_v, self.v_design)  # a DAC's level (module docstring)
            self.v_built = self.v if lv is None else float(min(max(lv, 0.0), self.v_max))
            return True
        return False
