r"""What the device feels: its temperature, the quasi-static acceleration and a vibration tone, per output period.

Temperature
-----------
The device (die and package) follows the ambient temperature ``T_a`` through a first-order thermal
lag of time constant ``tau`` (``EmulatorConfig.thermal_time_constant_s``). With the ambient held over
each output period ``T`` (as the rate is), the exact discretisation is

.. math::  T_{k+1} = T_{a,k} + (T_k - T_{a,k})\, e^{-T/\tau},

``T_k`` the device temperature at the start of period ``k`` and the period's temperature; with
``tau = 0`` the device is at the ambient of each period, ``T_k = T_{a,k}``.

Acceleration
------------
The input is the specific force ``A`` (m/s^2) in the body frame, what an accelerometer reads and
``sensor_msgs/Imu.linear_acceleration`` carries (at rest on the ground ``+9.81`` up). The proof
masses feel the inertial load ``-m A``. Device ``i`` has its beam along body axis ``i``, its sense
plane along axis ``i + 1`` and its drive plane along ``i + 2`` (cyclic: x senses along y and drives
along z; the right-hand convention of every axis), so its planes see ``(A_d, A_s) = (A_{i+2}, A_{i+1})``;
the axial component ``A_i`` loads no bending mode (its geometric stiffness, ``~5e-7`` per g, is
neglected).

Vibration tone
--------------
Vibration at kHz cannot travel on a 400 Hz topic, so it is a configured tone
``A_v cos(w_v t + phi_v)`` along one body axis (``vibration_m_s2``, ``vibration_frequency_hz``,
``vibration_axis``, ``vibration_phase_rad``; ``t`` from the emulator start). Its phasor at the start of
period ``k`` is ``V_k = A_v e^{i (w_v t_k + phi_v)}`` (the acceleration within the period is
``Re(V_k e^{i w_v tau})``); the phase is one function of the period count, reduced mod ``2 pi`` exactly
once per block of periods (:class:`ToneClock`), the same however a run is split into calls.

Operating point and its rebuilds
--------------------------------
The device's linearised model depends on its temperature and on the quasi-static acceleration (the
static point, hence the electrostatic stiffness, :mod:`gyro_sim.emulator.operating_point`). The
emulator holds one operating point ``(T_b, A_b)`` and rebuilds it, with its period maps, at the
start of the first period where ``|T_k - T_b| > temperature_tol_k`` or ``|A_k - A_b| >
acceleration_tol_m_s2`` (any plane of any axis). The tolerances bound the frequency error:
``|df/f| <= |TCF| temperature_tol_k`` (``TCF ~ -30 ppm/K`` at 10 V: 0.025 K gives 7.5e-7) and
``|df/f| <= 8e-7 (m/s^2)^-1 acceleration_tol_m_s2`` (0.5 m/s^2 gives 4e-7), both within the 1e-6 the
emulator promises at every period's own temperature (tested). Between rebuilds two things follow
every period exactly, as constant forces on the linear model: the inertial load of the acceleration
change ``-b (A_k - A_b)`` (``b`` the inertial coupling: exact in the linear model) and the static
point's thermal drift ``K_0 (dx_s/dT) (T_k - T_b)`` (its equilibrium moves with the true static
point), so a rebuild, which re-references the state to the new static point (the displacement is
continuous), excites no transient.
"""
from __future__ import annotations

import math

import numpy as np

from gyro_sim.emulator import dsp
from gyro_sim.emulator.phase_blocks import PHASE_BLOCK, block_start, phases
from gyro_sim.validation import ParameterError

__all__ = ["ThermalLag", "plane_accelerations", "ToneClock", "AXIS_NAMES", "rebuild_points"]

AXIS_NAMES = "xyz"


class ThermalLag:
    """Device temperature following the ambient through ``tau`` (module docstring).

    Parameters
    ----------
    temperature_k : float
        Initial device (and ambient) temperature (K).
    time_constant_s : float
        ``tau`` (s); 0: the device is at the ambient of each period.
    period_s : float
        Output period ``T`` (s).
    """

    def __init__(self, temperature_k: float, time_constant_s: float, period_s: float):
        self.device_k = float(temperature_k)
        self.ambient_k = float(temperature_k)
        self.tau_s = float(time_constant_s)
        self._decay = math.exp(-period_s / self.tau_s) if self.tau_s > 0 else 0.0

    def advance(self, ambient_k) -> np.ndarray:
        """Device temperature at the start of each period ``(n,)`` for the ambient of each period ``(n,)``
        (K); the state moves to the end of the last period."""
        amb = np.asarray(ambient_k, dtype=float)
        if self.tau_s == 0.0:
            if len(amb):
                self.device_k, self.ambient_k = float(amb[-1]), float(amb[-1])
            return amb.copy()
        a = self._decay
        # T_{k+1} = a T_k + (1 - a) T_a,k : the starts are T_0 and T_1 .. T_{n-1}
        ends, _ = dsp.lfilter([1.0 - a], [1.0, -a], amb, zi=[a * self.device_k])
        starts = np.concatenate([[self.device_k], ends[:-1]])
        if len(amb):
            self.device_k, self.ambient_k = float(ends[-1]), float(amb[-1])
        return starts

    def advance_one(self) -> np.ndarray:
        """:meth:`advance` for one period at the held ambient (the node's tick): the same arithmetic on scalars
        (the recursion's first step, ``z_0 + b_0 x_0``), the start temperature ``(1,)`` returned."""
        amb = self.ambient_k
        if self.tau_s == 0.0:
            self.device_k = amb
            return np.array([amb])
        a, start = self._decay, self.device_k
        self.device_k = a * start + (1.0 - a) * amb
        return np.array([start])


def plane_accelerations(accel_m_s2: np.ndarray, n_axes: int) -> np.ndarray:
    """``(A_drive, A_sense)`` of each device ``(n, n_axes, 2)`` from body-frame specific forces ``(n, 3)``."""
    acc = np.asarray(accel_m_s2, dtype=float)
    out = np.empty(acc.shape[:-1] + (n_axes, 2))
    for i in range(n_axes):
        out[..., i, 0] = acc[..., (i + 2) % 3]
        out[..., i, 1] = acc[..., (i + 1) % 3]
    return out


def tone_planes(axis: str, n_axes: int) -> np.ndarray:
    """Unit components ``(drive, sense)`` of a tone along body ``axis`` for each device ``(n_axes, 2)``."""
    if axis not in AXIS_NAMES:
        raise ParameterError("vibration_axis", axis, "must be 'x', 'y' or 'z'")
    e = np.zeros(3)
    e[AXIS_NAMES.index(axis)] = 1.0
    return plane_accelerations(e, n_axes)


class ToneClock:
    """The vibration tone's phasor at each period start, ``V_k = A_v e^{i (w_v t_k + phi_v)}`` (module docstring).

    The phase of period ``k`` is one function of ``k``, whatever the calls: ``phi_b + s j`` (one product and
    one sum) for ``k = b P + j``, ``0 <= j < P`` (:data:`~gyro_sim.emulator.phase_blocks.PHASE_BLOCK`
    periods), ``s = fmod(w_v T, 2 pi)`` and ``phi_b`` the exact ``(phi_(b-1) + P s) mod 2 pi``, rounded once
    (``phi_0 = phi_v mod 2 pi``), as the carrier's phase (:mod:`gyro_sim.emulator.output_rate`, "Carrier
    phase"; :mod:`~gyro_sim.emulator.phase_blocks`).
    Before, each call reduced its end phase: one period a call and one batch drifted apart by
    ~1e-15 rad a call, 3e-12 rad/s in the quadrature after 4 s (of the 0.25 rad/s a 0.5 m/s^2 tone at the
    drive frequency puts there).
    """

    def __init__(self, amplitude_m_s2: float, frequency_hz: float, phase_rad: float, period_s: float):
        self.amplitude = float(amplitude_m_s2)
        self.w_v = 2 * math.pi * float(frequency_hz)
        self.step = math.fmod(self.w_v * period_s, 2 * math.pi)
        self.phase = float(phase_rad) % (2 * math.pi)  # the phase of the next period
        self._base, self._j = self.phase, 0  # the current block's first phase (reduced, exact), periods since

    def advance(self, n: int) -> np.ndarray:
        """Phasors ``(n,)`` complex of the next ``n`` periods (m/s^2)."""
        if n == 1:  # the node's call: the same operations on scalars
            ph = self._base + self.step * float(self._j)
            j = self._j + 1
            if j == PHASE_BLOCK:
                self._base, j = block_start(self._base, self.step), 0
            self._j, self.phase = j, self._base + self.step * float(j)
            return self.amplitude * np.exp(1j * np.array([ph]))
        ph, base, self._j = phases(np.array([self._base]), self._j, np.array([self.step]), n)
        ph = ph[0]
        self._base, self.phase = float(base[0]), float(ph[-1])
        return self.amplitude * np.exp(1j * ph[:-1])


def rebuild_points(temps_k: np.ndarray, accel_planes: np.ndarray, t_built: float, a_built: np.ndarray,
                   tol_k: float, tol_m_s2: float) -> list:
    """Periods ``k`` at whose start the operating point is rebuilt (module docstring), with their ``(T_k, A_k)``.

    ``temps_k (n,)``, ``accel_planes (n, a, 2)``; ``(t_built, a_built (a, 2))`` the operating point in
    force at the first period. Returns ``[k, ...]`` in order (each rebuild moves the reference to that
    period's values).
    """
    out = []
    n = len(temps_k)
    k = 0
    tb, ab = float(t_built), np.asarray(a_built, dtype=float)
    look = 64  # scan ahead in growing windows: a ramp's next rebuild is near, a hold's far
    while k < n:
        k1 = min(n, k + look)
        dT = np.abs(temps_k[k:k1] - tb) > tol_k
        dA = np.any(np.abs(accel_planes[k:k1] - ab[None]) > tol_m_s2, axis=(1, 2))
        hit = np.nonzero(dT | dA)[0]
        if not len(hit):
            if k1 == n:
                break
            look *= 4
            continue
        k += int(hit[0])
        out.append(k)
        tb, ab = float(temps_k[k]), accel_planes[k]
        look = max(64, 2 * int(hit[0]) + 1)
    return out
