r"""Quadrature nulling (``EmulatorConfig.quadrature_nulling = 'on'``): a DC voltage on diagonal electrodes
cancels the elastic cross-coupling at run time.

Actuator
--------
The electrode pairs of :mod:`gyro_sim.physics.quadrature_electrodes` add the symmetric cross-stiffness
``k_q`` (and soften both planes by ``|k_q|``; :func:`~gyro_sim.physics.quadrature_electrodes.with_cross_correction`),
``|k_q| <= eps A_q V_max^2 / g_q^3`` (a limiter). The sense row's displacement-phase force becomes
``-(k_vw + k_q) q``.

Detector and loop
-----------------
The quadrature channel reads ``Q = -(k_vw + k_q) / (2 gamma_c w)`` in steady state
(:mod:`gyro_sim.physics.cross_section`; ``cos(phi)`` of it with a demodulation phase error ``phi``).
Each update window of ``N = loop_update_periods`` output periods the loop integrates the window mean
``Q_j``:

.. math::  k_{q,j+1} = \mathrm{clip}\left(k_{q,j} + g\, 2\gamma_c w\, Q_j,\ \pm k_{max}\right),
           \qquad g = \lambda_q N T,

``lambda_q = quadrature_lock_rate_1_s``. With the plant settled within a window the error
``e = k_vw + k_q`` obeys ``e_{j+1} = (1 - g) e_j``: no steady-state quadrature (integral action), and the
quadrature decays as ``(1 - g)^j ~ exp(-lambda_q t)``; from ``Q_0`` to ``quadrature_lock_tol_rad_s``
it locks after ``ln(|Q_0| / Q_lock) / lambda_q`` (+ one window). The loop acts on the operating point
(the cross-stiffness is a coefficient of the state, ``k_q q``: a product of the loop's state and the
mechanics', not a linear input), so each change is a rebuild of the model and its period maps; the
model is rebuilt only when the command moves by more than the quantum ``delta k`` from the built one,
so the residual quadrature is at most ``delta k / (2 gamma_c w)``. Noise-free (and in acquisition)
``delta k = 2 gamma_c w quadrature_tol_rad_s`` (1e-3 rad/s by default, 5e-5 of the 19.7 rad/s a
0.01 deg skew gives). While tracking with noise, the command itself wanders with the standard
deviation ``sigma_k = 2 gamma_c w sigma_Q sqrt(g / (2 - g))`` (below), ~7e-3 rad/s in the default noisy
device: a quantum below it rebuilds at nearly every window (151 rebuilds in 10 s, 3 axes) for moves
the loop cannot tell from its noise. So the quantum is ``max(2 gamma_c w quadrature_tol_rad_s,
4 sigma_k)`` (:data:`~gyro_sim.emulator.mode_matching.QUANTUM_SIGMAS`), ``sigma_Q^2`` the tracking's running
mean of ``(Q_j - <Q>)^2`` about its tracking average ``<Q>`` (a settled nonzero residual is no noise; the
residual then stays within four of the loop's own standard deviations, ``4 sqrt(g / (2 - g))`` = 0.18 of
its noise floor ``sigma_Q`` at the default tracking gain, which the window means show anyway). Each
rebuild is a new operating point with its maps: four sigma rebuild 8 times in 20 000 white windows
against three sigma's 14 (tested), and the matched + nulled device makes 22 new points in 60 s against 32
(the run-time loops' cost, issue 18).

Read at the command (as :mod:`~gyro_sim.emulator.mode_matching`'s tuning): between rebuilds the device is the
built correction's, ``k_built``, while the integrator holds ``k``. While the noise quantum is in force the update
takes the window mean at the command, ``Q_j' = Q_j - (k_j - k_built) / (2 gamma_c w)`` (exact: ``Q`` is linear
in ``k_q``), so that ``e_{j+1} = (1 - g) e_j`` holds for ``e = k_vw + k`` between rebuilds too: the command is the
stationary loop of spread ``sigma_k`` (tested: 0.96 sigma_k, against 1.76 sigma_k and 22 rebuilds in 20 000
windows read at ``k_built``, where it random-walks between rebuilds), and a rebuild needs a four-sigma excursion
(~1e3 correlation times ``1 / g``). The quadrature channel, the lock and their averages are the device's, read
at ``k_built``. Noise-free and while acquiring the read is ``k_built``'s: those runs are unchanged bit for bit.

The built correction sits on a grid of :data:`BUILT_STEPS` steps per quantum ``2 gamma_c w
quadrature_tol_rad_s`` (``k_built = delta round(k / delta)``, 1e-6 rad/s of quadrature by default; the
loop's own state ``k`` is not rounded): a DAC's step, far below every residual the loop can tell. The
same run computes ``k`` with a different rounding in a batch and one period at a time (the window
means are sums in another order, ~1e-16 relative); on the grid both build the same model bit for bit,
hence the same period maps and the same noise basis (an eigenbasis, whose weak directions a 1e-13
change of the model turns by up to ~1e-6 or flips: 1e-5 rad/s of the noise after a rebuild otherwise).
While the noise quantum is in force the correction is built on the coarser levels of
:func:`~gyro_sim.emulator.mode_matching.built_level` instead (power-of-two multiples of the grid step, at most
half the quantum: a settled loop comes back to levels it has built, whose maps are kept).

Noise: the window mean of ``Q`` has the spread ``sigma_Q`` and an integral loop of gain ``g`` holds the
correction to ``sigma_Q sqrt(g / (2 - g))`` of quadrature; the loop acquires at ``quadrature_lock_rate_1_s``
until ``Q`` first changes sign (noise-free: at the quantum, after the lock) and then tracks at
``quadrature_track_rate_1_s``, locked when the tracking average of ``Q`` is within the lock tolerance.

Phase-error bias
----------------
A reference phase error ``phi`` turns the quadrature into the bias ``Omega_q sin(phi)``
(:mod:`gyro_sim.emulator.real_device`). Nulled, ``Omega_q`` is the residual: the bias falls by the
same factor as the quadrature channel. (With a rate ``Omega`` held, the nulled *measured* quadrature
``Omega_q cos(phi) - Omega sin(phi)`` leaves the true ``Omega_q = Omega tan(phi)``: the loop changes the
scale factor from ``cos(phi)`` to ``1 / cos(phi)``, second order in ``phi``.)

With mode matching on, the nulling runs first and the tuning waits for its lock (an uncancelled coupling
of ~ a half-bandwidth couples the modes and biases the pilot detector; :mod:`gyro_sim.emulator.mode_matching`).
While the tuning acquires, the nulling reads the pilot-referenced ``Q_c = dQ_ref F Re(z / dz)``
(:meth:`ControlLoops._pilot_referenced <gyro_sim.emulator.control_loops.ControlLoops._pilot_referenced>`):
the static coupling and the pilot pass the same ``H_ss``, so their ratio reads the coupling at any split,
where the plain ``Q`` reads ``cos^2 delta`` of it; with that estimate's unit gain an update takes up to
``ACQ_MAX_GAIN`` of the step (``e_{j+1} = (1 - g) e_j``, 0.2 per pair). Both loops together drive the
electrodes in common mode (:mod:`gyro_sim.physics.quadrature_electrodes`): the softening stays constant
under the command and the pilot, and the check below is not needed (the device is built softened, the
drive designed for it).
"""
from __future__ import annotations

import math

from gyro_sim.emulator.mode_matching import ACQ_MAX_GAIN, QUANTUM_SIGMAS, built_level, sign_of

__all__ = ["QuadratureNullingLoop", "check_open_loop_detuning", "MAX_OPEN_LOOP_DETUNING"]

#: steps of the built correction's grid per rebuild quantum ``2 gamma_c w quadrature_tol_rad_s`` (module docstring)
BUILT_STEPS = 1024

#: the largest detuning of a fixed (open-loop) drive by the correction's softening, in drive half-bandwidths
MAX_OPEN_LOOP_DETUNING = 0.25


def check_open_loop_detuning(model, w_drive_rad_s: float) -> float:
    """The fixed drive's detuning by the full correction's softening, ``|k_vw| Q_d / (m_d w_d^2)`` half-bandwidths
    (module docstring); raises :class:`~gyro_sim.validation.ParameterError` beyond :data:`MAX_OPEN_LOOP_DETUNING`."""
    from gyro_sim.validation import ParameterError

    k_vw = abs(float(model.stiffness_coupling_n_m))
    m_d, q_d = float(model.mass_kg[0]), float(model.op.q_drive)
    r = k_vw * q_d / (m_d * w_drive_rad_s**2)
    if r > MAX_OPEN_LOOP_DETUNING:
        df = k_vw / (2 * m_d * w_drive_rad_s) / (2 * math.pi)
        raise ParameterError("quadrature_nulling", "on",
                             f"with drive_mode='open_loop' at Q_drive = {q_d:g} the electrodes' softening by "
                             f"|k_vw| = {k_vw:.4g} N/m detunes the fixed drive by {df:.3g} Hz, {r:.3g} of its "
                             f"half-bandwidth (> {MAX_OPEN_LOOP_DETUNING:g}): use drive_mode='closed_loop'")
    return r


class QuadratureNullingLoop:
    """The nulling loop's state and update (module docstring).

    Parameters
    ----------
    model : GyroModel
        The first axis's model at construction.
    w_drive_rad_s : float
        Drive frequency (rad/s).
    electrodes : gyro_sim.physics.quadrature_electrodes.QuadratureElectrodes
    cfg : EmulatorConfig
    window_s : float
        Update window ``N T`` (s).
    """

    def __init__(self, model, w_drive_rad_s: float, electrodes, cfg, window_s: float):
        if cfg.drive_mode == "open_loop" and electrodes.softening_n_m is None:  # common mode: designed for it
            check_open_loop_detuning(model, float(w_drive_rad_s))
        self.electrodes = electrodes
        self.k_per_q = 2.0 * model.coriolis_kg * float(w_drive_rad_s)  # N/m per rad/s of quadrature
        self.k_max = electrodes.max_correction_n_m
        self.tol_n_m = self.k_per_q * cfg.quadrature_tol_rad_s
        self.step_n_m = self.tol_n_m / BUILT_STEPS  # the built correction's grid (module docstring)
        self.gain = min(0.5, cfg.quadrature_lock_rate_1_s * window_s)
        self.gain_track = min(0.5, cfg.quadrature_track_rate_1_s * window_s)
        #: with the pilot-referenced estimate (:mod:`gyro_sim.emulator.control_loops`), as the tuning's exact one
        self.gain_exact = min(ACQ_MAX_GAIN, cfg.quadrature_lock_rate_1_s * window_s)
        #: acquisition until the quadrature first changes sign, then the tracking gain (noise)
        self.tracking = False
        self._sign = 0.0
        self._avg = 0.0
        self._var = 0.0  # tracking: the running mean of Q_j^2 (rad^2/s^2)
        self._quantum = self.tol_n_m  # quantum_n_m (_set_var)
        self.lock_tol = cfg.quadrature_lock_tol_rad_s
        self.k = self.k_built = 0.0
        self.q_mean = float("nan")
        self.locked = False
        self.active = True
        self.saturated = False

    @property
    def quantum_n_m(self) -> float:
        """The rebuild quantum (N/m): ``quadrature_tol_rad_s``, or while tracking ``QUANTUM_SIGMAS`` standard deviations
        of the command's own noise ``k_per_q sigma_Q sqrt(g / (2 - g))`` if larger (module docstring)."""
        return self._quantum

    def _set_var(self, var: float) -> None:
        """The tracking's running mean of ``(Q_j - <Q>)^2`` and the quantum it sets (:attr:`quantum_n_m`, made once
        here: the update reads it twice)."""
        g = self.gain_track
        self._var = var
        self._quantum = max(self.tol_n_m, QUANTUM_SIGMAS * self.k_per_q * math.sqrt(var * g / (2.0 - g)))

    @property
    def voltage_v(self) -> float:
        """The signed electrode voltage of the built correction (V)."""
        return self.electrodes.voltage_v(self.k_built)

    def update(self, q_mean: float, exact: bool = False) -> bool:
        """One window's update from the quadrature channel's mean (rad/s); True when the model must be rebuilt.
        ``exact``: the pilot-referenced estimate (its gain one at any split: up to ``ACQ_MAX_GAIN`` of the step)."""
        self.q_mean = float(q_mean)
        if not self.active:
            return False
        sign = sign_of(q_mean)
        if not self.tracking and self._sign and sign and sign != self._sign:
            self.tracking, self._avg = True, float(q_mean)
        self._sign = sign or self._sign
        self._avg += self.gain_track * (q_mean - self._avg)
        self.locked = abs(q_mean) < self.lock_tol or (self.tracking and abs(self._avg) < self.lock_tol)
        g = self.gain_track if self.tracking else (self.gain_exact if exact else self.gain)
        q_cmd = q_mean
        if self.quantum_n_m > self.tol_n_m:  # the noise quantum: read at the command, not the built level (docstring)
            q_cmd = q_mean - (self.k - self.k_built) / self.k_per_q
        k = self.k + g * self.k_per_q * q_cmd
        self.saturated = abs(k) > self.k_max
        self.k = float(min(max(float(k), -self.k_max), self.k_max))  # np.clip's value
        if self.tracking:  # the window mean's spread (about its tracking average), and the quantum against it
            self._set_var(self._var + self.gain_track * ((q_mean - self._avg)**2 - self._var))
        q = self.quantum_n_m
        if abs(self.k - self.k_built) > q:
            k_grid = built_level(self.k, q, self.tol_n_m, self.step_n_m)  # tracking with noise: a level, as the tuning
            if k_grid is None:
                k_grid = self.step_n_m * round(self.k / self.step_n_m)  # on the grid: the same bits in any split
            self.k_built = float(min(max(float(k_grid), -self.k_max), self.k_max))
            return True
        return False
