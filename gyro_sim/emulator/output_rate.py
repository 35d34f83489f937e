r"""Output-rate integrator: the whole linear chain advanced once per output period, exactly.

:mod:`gyro_sim.emulator.period_map` gives, for a held rate ``Omega_k``, the
exact linear map of one output period from its inputs ``u_k = (s_k^+, Re F~_k,
Im F~_k, f_c)`` and noise ``xi_k`` to the next mechanical state ``s_{k+1}``
and to the LPF *head* and *tail* inputs (``e^{-i theta_k}`` factored out).
This module strings the periods together:

1. **Rate steps.** A held-rate step ``dOmega_k = Omega_k - Omega_{k-1}`` at the
   boundary is the Euler impulse (:mod:`gyro_sim.emulator.discretization`):
   ``s_k^+ = s_k + dOmega_k (E s_k + e_0)``, ``E = [[0, 0], [-M^-1 N, 0]]``,
   ``e_0 = (0, -M^-1 N x_s)``.
2. **Mechanics**, a linear time-varying recursion
   ``s_{k+1} = Phi_k (I + dOmega_k E) s_k + Phi_k e_0 dOmega_k + Psi_k F~_k + P_k f_c + nu_k``.
   Over a batch of ``n`` periods this is, per axis, one block-bidiagonal lower-triangular
   system with identity diagonal, solved in one LAPACK call (``dtbtrs``, band
   width 7): forward substitution, i.e. exactly the recursion, in C.
3. **Readout.** ``head_k, tail_k = e^{-i theta_k} (H(Omega_k) u_k + nu'_k)``; the
   LPF input of period ``k`` is ``head_k + tail_{k-1}`` and the LPF itself is
   LTI: its output from parallel real ``lfilter`` sections (one per real eigenvalue or
   conjugate pair of its per-period transition, the eigenbasis taken pair by pair), its end
   state as one product with the transition's powers.

``M(Omega_k)`` comes from the Taylor series of :class:`~gyro_sim.emulator.period_map.RateSeries`
(truncated below ``1e-16`` of the leading term for the largest ``|Omega|`` of the axis in the
batch), applied as ``sum_n Omega_k^n (M_n u_k)``: per axis, the stacked inputs
``x_k = (Omega_k^n, dOmega_k Omega_k^n, Omega_k^n u_k, eta_k)`` meet the stacked coefficients in
one matrix product each for ``Phi_k (I + dOmega_k E)`` (in band storage), for the right-hand side
of the mechanics and, once ``s_k^+`` is known, for the readout. An axis with a single rate in the
batch sums the series once (``n = 0`` only, ``M_0 = M(Omega)``). Periods with ``|Omega| > rho / 2``
use exact maps at their own rate (cached).

Noise
-----
The noise phasors of a period (drive and sense force, pickoff; ``6 R`` unit
normals ``xi``) enter linearly: ``w_k = G(Omega_k) xi_k`` with ``G`` the noise
columns of the period map (real form: ``s`` (4), head and tail (re, im)).
It is sampled as ``w_k = L(Omega_k) eta_k`` with ``r`` unit normals ``eta_k``
per axis and period and ``L(Omega) = G(Omega) P`` on one fixed orthonormal
basis ``P`` per device (:mod:`gyro_sim.emulator.axis_maps`: every covariance
entry to ``1e-9`` of ``sigma_i sigma_j``, ``r = 36`` for the default device).
``L`` is a Taylor series in the rate like the map itself, so *every* period's
noise is taken at its own rate, held or changing, in a batch or one period at
a time, with no per-rate decomposition. The normals are drawn in period-major
order, so one seed gives the same samples however a run is split into calls
(the node's one-period ticks and a batch ``simulate`` agree to rounding). The
circular noise phasors keep their distribution under the ``e^{i theta_k}``
rotation, so the covariance does not depend on the carrier phase: this is
exact in distribution, and the published samples are the same Gaussian
process as the carrier-resolved path's.

Carrier phase
-------------
The open-loop carrier phase of period ``k`` is one function of ``k`` alone, whatever the calls:
``theta_k = theta_b + (w T) j`` (one product and one sum in floating point), ``k = b P + j``,
``0 <= j < P`` with ``P =`` :data:`~gyro_sim.emulator.phase_blocks.PHASE_BLOCK` periods, and ``theta_b`` the exact
``(theta_(b-1) + P w T) mod 2 pi`` (rational arithmetic on the floats' values, 2 pi to 60
digits, rounded once; ``theta_0 = 0``). A batch and the node's one-period calls therefore rotate
by the same ``e^{i theta_k}`` bit for bit, however the periods are split (a phase accumulated
``theta += w T`` per call and one reduced per batch drift apart by ~1e-11 rad/s after 1 s, which
the noise phasors, fixed in the device frame, turn into ~1e-11 rad/s of output). The phase is
unreduced within a block (``|theta| < 2 pi + P w T ~ 6e5`` rad: rounding ~1e-10 rad, bounded,
not accumulated; ``cos``/``sin`` reduce exactly); each block start rounds ``theta_b`` once
(<= 4.4e-16 rad), and no error of a float ``2 pi`` accumulates (:mod:`gyro_sim.emulator.phase_blocks`).

One period at a time
--------------------
:meth:`OutputRateIntegrator.run` with one period (the node's call) goes through
:mod:`gyro_sim.emulator.one_period`: the same equations with the map at a held
rate cached as one matrix, and at a new rate summed from the series in two
small products (a streamed rate costs about what a held one does).
"""
from __future__ import annotations

import numpy as np
from scipy.linalg import lapack

from gyro_sim.emulator import dsp
from gyro_sim.emulator.axis_maps import AxisMaps, interleave
from gyro_sim.emulator.one_period import OnePeriodSteps
from gyro_sim.emulator.period_map import period_maps
from gyro_sim.emulator.phase_blocks import PHASE_BLOCK, block_starts, phases

__all__ = ["OutputRateIntegrator"]


#: band-row entry of ``phi[r, c]`` (:func:`_band`)
_BAND_AT = np.array([[8 * c + 4 + r - c for c in range(4)] for r in range(4)])


def _band(phi: np.ndarray) -> np.ndarray:
    """Band rows ``(m, 32)`` of ``-phi (m, 4, 4)``: entry ``8 c + 4 + r - c`` holds ``-phi[r, c]``.

    Row ``k`` is column block ``k - 1`` of the LAPACK lower band storage (``kd = 7``, the Fortran
    ``(8, 4 n)`` array seen as C ``(4 n, 8)``) of the system ``s_{k+1} - phi_k s_k = rhs_k``.
    Linear in ``phi``, so the band of a power series is the series of the bands.
    """
    out = np.zeros((phi.shape[0], 32))
    out[:, _BAND_AT.ravel()] = -phi.reshape(-1, 16)
    return out


def _unband(row: np.ndarray) -> np.ndarray:
    """``phi (4, 4)`` back from one band row (inverse of :func:`_band`)."""
    return -row[_BAND_AT]


def _ltv_solve(band: np.ndarray, rhs: np.ndarray, s0: np.ndarray) -> np.ndarray:
    """Solve ``s_{k+1} = phi_k s_k + rhs_k`` (``k = 0 .. n-1``) from ``s_0 = s0``, in one band solve.

    ``band (n + 1, 32)``: rows ``0 .. n-1`` are :func:`_band` of ``phi_k`` (row ``n`` is not
    referenced; rows ``1 .. n`` are the band storage as they lie in memory, no copy). ``rhs (n, 4)``
    is overwritten. Forward substitution, i.e. exactly the recursion. Returns ``s_{k+1} (n, 4)``.
    """
    n = rhs.shape[0]
    rhs[0] += _unband(band[0]) @ s0
    ab = band[1:].reshape(4 * n, 8).T  # Fortran (8, 4 n)
    x, info = lapack.dtbtrs(ab, rhs.reshape(-1, 1), uplo="L", diag="U")
    if info != 0:  # pragma: no cover - unit diagonal: never singular
        raise RuntimeError(f"dtbtrs failed (info={info})")
    return x.reshape(n, 4)


class PeriodState:
    """The state both output-rate integrators carry between periods, per axis.

    ``s`` mechanical state (4), ``x`` LPF state (``n_iir``, complex), ``tail`` the FIR part that
    reaches into the next period (``n_iir + 1``, complex), ``theta`` carrier phase (rad),
    ``omega_prev`` the last held rate (rad/s, for the Euler kick of the next step). The open loop's
    phase is ``theta = phase_base + (w T) phase_j`` (:meth:`carrier_phases`); the closed loop
    carries ``theta`` itself (its frequency moves every period).
    """

    def reset_period_state(self) -> None:
        a, n = self.n_axes, self.n_iir
        self.s = np.zeros((a, 4))
        self.x = np.zeros((a, n), dtype=complex)
        self.tail = np.zeros((a, n + 1), dtype=complex)
        self.theta = np.zeros(a)
        self.omega_prev = np.zeros(a)
        self.phase_base = np.zeros(a)  # theta of the current block's first period (reduced, exact)
        self.phase_j = 0  # periods since then

    def carrier_phases(self, n: int):
        """The open-loop carrier phase at the next ``n + 1`` period boundaries, ``(a, n + 1)`` (rad), and
        the phase state after ``n`` periods (for :meth:`set_phase`): one function of the period count,
        the same in a batch and one period at a time (:mod:`gyro_sim.emulator.phase_blocks`)."""
        theta, base, j = phases(self.phase_base, self.phase_j, self.w * self.T_s, n)
        return theta, (base, j, theta[:, -1].copy())

    def set_phase(self, state) -> None:
        """Install a phase state of :meth:`carrier_phases`."""
        self.phase_base, self.phase_j, self.theta = state

    def next_phase(self, step: np.ndarray) -> np.ndarray:
        """Advance the open-loop phase by one period (``step = w T``); returns the new ``theta``."""
        j = self.phase_j + 1
        if j == PHASE_BLOCK:
            self.phase_base, j = block_starts(self.phase_base, step), 0
        self.phase_j = j
        self.theta = self.phase_base + step * j
        return self.theta

    def clone_noise_free(self):
        """Same device and maps, fresh state, no noise (start-up calibration)."""
        new = type(self).__new__(type(self))
        new.__dict__.update(self.__dict__)
        new.rng, new.noisy = None, False
        new.reset()
        return new


class OutputRateIntegrator(OnePeriodSteps, PeriodState):
    """Exact output-rate stepping of ``n_axes`` open-loop devices (see module docstring).

    Parameters
    ----------
    models : sequence of GyroModel
        One per axis.
    w_drive_rad_s : ndarray (a,)
        Drive frequency per axis (rad/s), fixed (open loop).
    f0_n : ndarray (a,)
        Drive force amplitude per axis (N).
    h_s, D, R
        Internal step (s), samples per mid-rate interval, intervals per output period.
    demod : Demodulator
        Its FIR blocks and LPF state-space matrices are used (not its state).
    phi_ref_rad : ndarray (a,)
        Rate-channel reference phase per axis (rad).
    force_sigma_n : ndarray (a, 2)
        Std of each quadrature of the drive/sense force-noise phasor per interval (N).
    pick_sigma_m : ndarray (a,)
        Std of each quadrature of the pickoff-noise phasor per interval (m).
    rho_rad_s : float
        Taylor contour radius (rad/s); the series serves ``|Omega| <= rho / 2``.
    rng : numpy.random.Generator or None
        Noise stream; ``None`` or zero sigmas: noise-free.
    maps_factory : callable or None
        ``maps_factory(i, model) -> AxisMaps`` for a real device's maps
        (:mod:`gyro_sim.emulator.period_map_fast`: feedthrough, vibration tone); None: today's maps.
    n_x : int
        Extra deterministic inputs per period and axis (``run(..., extra)``): the added constant
        forces on drive and sense, then the vibration tone's phasor, the map columns ``6 .. 6 + n_x``.
    """

    #: extra deterministic inputs per period (0: today's device)
    n_x = 0

    def __init__(self, models, w_drive_rad_s, f0_n, h_s, D, R, demod, phi_ref_rad, force_sigma_n, pick_sigma_m,
                 rho_rad_s: float, rng=None, _maps=None, maps_factory=None, n_x: int = 0):
        self.n_x = int(n_x)
        self.models = list(models)
        self.n_axes = len(self.models)
        self.w = np.asarray(w_drive_rad_s, dtype=float).copy()
        self.f0 = np.asarray(f0_n, dtype=float).copy()
        self.T_s = h_s * D * R
        self.demod = demod
        self.n_iir = demod._n_iir
        self.force_sigma = np.asarray(force_sigma_n, dtype=float)
        self.pick_sigma = np.asarray(pick_sigma_m, dtype=float)
        self.rng = rng
        self.noisy = rng is not None and bool(np.any(self.force_sigma) or np.any(self.pick_sigma))
        self._euler = np.array([-(1.0 / m.mass_kg)[:, None] * m.euler_kg for m in self.models])  # (a, 2, 2)
        self._xs = np.array([m.static_offset_m for m in self.models])
        self._cfxs = np.array([m.centrifugal_kg * m.static_offset_m for m in self.models])
        if _maps is None and maps_factory is not None:  # the factory shares maps between like axes itself
            _maps = [maps_factory(i, m) for i, m in enumerate(self.models)]
        if _maps is None:
            _maps, shared = [], {}
            for i, m in enumerate(self.models):
                key = (repr(m.mass_kg.tolist()), repr(m.stiffness_electrostatic_n_m.tolist()),
                       repr(m.damping_n_s_m.tolist()), float(self.w[i]), float(phi_ref_rad[i]),
                       tuple(self.force_sigma[i]), float(self.pick_sigma[i]))
                if key not in shared:
                    fn = _map_fn(m, float(self.w[i]), h_s, D, R, demod, float(phi_ref_rad[i]),
                                 self.force_sigma[i], float(self.pick_sigma[i]))
                    shared[key] = AxisMaps(fn, rho_rad_s)
                _maps.append(shared[key])
        self.maps = _maps
        self.reset()

    def reset(self):
        self._reset_one()
        self._mat_cache = {}
        self._bufs = {}
        self._out_x = self.demod._out_x.astype(complex)
        self.reset_period_state()

    def run(self, omega: np.ndarray, extra=None):
        """Advance ``n`` periods at held rates ``omega (n, a)``.

        ``extra (n, a, n_x)``: the real device's deterministic inputs of each period (:attr:`n_x`), or
        None (today's device: no such inputs).

        Returns
        -------
        bb : ndarray (n, a) complex
            LPF output at each period end (m; ``SF Re`` is the rate channel, ``-SF Im`` quadrature).
        s_end : ndarray (n, a, 4)
            Mechanical state at each period end.
        theta_end : ndarray (n, a)
            Carrier phase at each period end (rad; reduced mod 2 pi once per :data:`PHASE_BLOCK` periods).
        """
        n, a = omega.shape
        if extra is None and self.n_x:  # no environment this call (the start-up calibration): inputs 0
            extra = np.zeros((n, a, self.n_x))
        if self._ser_max < 0:  # a rebuilt point's exact maps, then its series (one_period, "Rebuilt operating points")
            got = self._split_at_switch(omega, extra, self.run)
            if got is not None:
                return got
        if n == 1 and self._xi_source is None:
            return self._step_one(omega[0]) if extra is None else self._step_one(omega[0], extra[0])
        if self._xi_source is None and n <= self.SMALL_BATCH and (n <= 4 or np.any(omega[1:] != omega[:-1])):
            return self._small_batch(np.ascontiguousarray(omega, dtype=float), extra)
        theta, phase = self.carrier_phases(n)  # (a, n + 1): the one-period calls' phases, bit for bit
        om = np.ascontiguousarray(omega.T)  # (a, n): axis by axis
        dW = np.empty_like(om)
        dW[:, 0] = om[:, 0] - self.omega_prev
        np.subtract(om[:, 1:], om[:, :-1], out=dW[:, 1:])
        rot = np.empty((a, n), dtype=complex)  # e^{i theta_k}
        np.cos(theta[:, :-1], out=rot.real)
        np.sin(theta[:, :-1], out=rot.imag)
        f = np.empty((a, 2, n))  # (Re F~, Im F~), periods along the fast axis
        np.multiply(self.f0[:, None], rot.real, out=f[:, 0])
        np.multiply(self.f0[:, None], rot.imag, out=f[:, 1])
        eta = None
        if self.noisy and self._xi_source is None:  # period-major: independent of the split
            eta = self.rng.standard_normal((n, a, self._r_noise))
        noise_given = self._noise_from_phasors(om, n) if self._xi_source is not None else None
        nr = self.maps[0].n_rows - 4
        out = self._buf("out", (a, 2 * nr, n))  # readout (head, tail) before the phase factor: real, imaginary parts
        s_next = np.empty((a, n, 4))
        held = np.all(om == om[:, :1], axis=1)
        xin = None if extra is None else np.ascontiguousarray(np.transpose(extra, (1, 2, 0)))  # (a, n_x, n)
        for i in range(a):
            nu = None if noise_given is None else noise_given[i]
            s_next[i] = self._axis(i, om[i], bool(held[i]), dW[i], f[i], eta, nu, out[i],
                                   None if xin is None else xin[i])
        r = self._buf("r", (a, nr, n), complex)  # with the phase factor
        r.real, r.imag = out[:, :nr], out[:, nr:]
        r *= rot.conj()[:, None, :]
        m1 = self.n_iir + 1
        v = np.empty((a, m1, n), dtype=complex)  # LPF input: head_k + tail_{k-1}
        np.add(r[:, :m1, 0], self.tail, out=v[:, :, 0])
        np.add(r[:, :m1, 1:], r[:, m1:, :-1], out=v[:, :, 1:])
        self.tail = r[:, m1:, -1].copy()
        self.s = s_next[:, -1].copy()
        bb = self._lowpass(v)
        self.set_phase(phase)
        self.omega_prev = omega[-1].copy()
        return bb, np.swapaxes(s_next, 0, 1), theta[:, 1:].T

    #: a changing rate over at most this many periods (a node's catch-up tick) is stepped period by
    #: period: the band solve and the stacked products only pay off over longer batches
    SMALL_BATCH = 16

    def _small_batch(self, omega: np.ndarray, extra=None):
        """``n`` one-period steps (the same equations and draws as one batch, tested equal to rounding)."""
        parts = [self._step_one(omega[k]) if extra is None else self._step_one(omega[k], extra[k])
                 for k in range(omega.shape[0])]
        return tuple(np.concatenate([p[j] for p in parts]) for j in range(3))

    def _buf(self, name: str, shape: tuple, dtype=float) -> np.ndarray:
        """A work array reused between calls (never handed out)."""
        key = (name, shape)
        b = self._bufs.get(key)
        if b is None:
            if len(self._bufs) > 32:
                self._bufs.clear()
            b = self._bufs[key] = np.empty(shape, dtype=dtype)
        return b

    def _axis(self, i: int, o, held: bool, dw, f, eta, nu, out, xin=None) -> np.ndarray:
        """Axis ``i`` over the batch: mechanics (one band solve) and readout ``out (2 nr, n)``.

        ``x`` stacks, periods along the fast axis, the rows ``dOmega Omega^j`` (``j < m``),
        ``Omega^j`` (``j < m + 2``: ``f_c`` is ``Omega^2`` times a constant), ``Omega^j F~``,
        ``eta`` and ``Omega^j s^+`` (``m = 1`` and ``Omega^0 = 1`` only for a held rate, whose maps
        are summed once): ``Phi_k (I + dOmega_k E)`` (band rows), the mechanical right-hand side and
        the readout are each one product of a slice of ``x`` with stacked coefficients
        (:meth:`_mats`). ``nu (n, rows)``: noise given as phasors (tests) or at several rates.
        ``xin (n_x, n)``: the real device's inputs; their rows ``Omega^j x`` follow those of ``F~``.
        Returns ``s_{k+1} (n, 4)``.
        """
        n, mp = len(o), self.maps[i]
        lkey, nu_rates = self._noise_plan(i, o, held, eta)
        nu = nu_rates if nu is None else nu
        idx, inside = (), o
        if held:
            kind = ("held", float(o[0]))
        else:
            big = float(np.abs(o).max())
            if big > mp.series.max_rate_rad_s:  # some periods beyond the series
                outside = np.abs(o) > mp.series.max_rate_rad_s
                inside = np.where(outside, 0.0, o)
                big = float(np.abs(inside).max())
                idx = np.nonzero(outside)[0]
            kind = ("series", mp.series.n_terms(big))
        b_band, b_pre, b_post = self._mats(i, kind, lkey)
        m, p = (1, 1) if held else (kind[1], kind[1] + 2)
        nx = self.n_x
        r = b_pre.shape[0] - (3 + nx) * m - p
        x = self._buf("x", ((7 + nx) * m + p + r, n))
        pw = x[m:m + p]
        pw[0] = 1.0
        if not held:
            pw[0, idx] = 0.0  # the exact maps there (below)
            for j in range(1, p):
                np.multiply(pw[j - 1], inside, out=pw[j])
        np.multiply(pw[:m], dw, out=x[:m])
        q = (3 + nx) * m + p  # rows of x before eta
        np.multiply(pw[:m, None, :], f[None], out=x[m + p:3 * m + p].reshape(m, 2, n))
        if nx:
            np.multiply(pw[:m, None, :], xin[None], out=x[3 * m + p:q].reshape(m, nx, n))
        if r:
            x[q:q + r] = eta[:, i].T
        band = self._buf("band", (n + 1, 32))
        band[n] = 0.0
        np.matmul(x[:2 * m].T, b_band, out=band[:n])
        rhs = np.matmul(x[:q + r].T, b_pre, out=self._buf("rhs", (n, 4)))
        eul, xs = self._euler[i], self._xs[i]
        exact = {k: self._fix_exact(i, float(o[k]), dw[k], f[:, k], band[k], rhs[k],
                                    None if xin is None else xin[:, k]) for k in idx}
        if nu is not None:
            rhs += nu[:, :4].real
        s = _ltv_solve(band, rhs, self.s[i])
        sp = x[q + r:] if held else self._buf("sp", (4, n))  # s_k^+
        sp[:, 0] = self.s[i]
        sp[:, 1:] = s[:-1].T
        if held:
            sp[2:4, 0] += dw[0] * (eul @ (sp[0:2, 0] + xs))
        else:
            sp[2:4] += dw * (eul @ (sp[0:2] + xs[:, None]))
            np.multiply(pw[:m, None, :], sp[None], out=x[q + r:].reshape(m, 4, n))
        np.matmul(b_post, x[m:], out=out)
        nr = out.shape[0] // 2
        for k, (mx, uk) in exact.items():
            y = mx[4:, :len(uk) + 4] @ np.concatenate([sp[:, k], uk])
            out[:nr, k] += y.real
            out[nr:, k] += y.imag
        if nu is not None:
            out[:nr] += nu[:, 4:].real.T
            out[nr:] += nu[:, 4:].imag.T
        return s

    def _fix_exact(self, i: int, om: float, dw: float, fk, band_k, rhs_k, xk=None):
        """A period beyond the series: its band row and right-hand side from the exact map (the
        series rows of ``x`` are 0 there). Returns the map and the period's inputs ``u`` for the readout."""
        mx = self.maps[i].exact(om)
        ph = mx[:4, :4].real
        eul = self._euler[i]
        pht = ph.copy()
        pht[:, 0:2] += dw * (ph[:, 2:4] @ eul)
        band_k[:] = _band(pht[None])[0]
        uk = np.concatenate([fk, om**2 * self._cfxs[i]])
        if xk is not None:  # the real device's inputs: constant forces add to f_c, then the tone
            uk = np.concatenate([fk, om**2 * self._cfxs[i] + xk[:2], xk[2:]])
        rhs_k += mx[:4, 4:4 + len(uk)].real @ uk + dw * (ph[:, 2:4] @ (eul @ self._xs[i]))
        return mx, uk

    def _mats(self, i: int, kind: tuple, lkey):
        """Stacked coefficients of axis ``i`` for the rows of ``x`` (:meth:`_axis`), cached.

        ``kind``: ``("series", m)`` (the first ``m`` Taylor coefficients) or ``("held", Omega)``
        (the map at that rate); ``lkey``: the rate of the noise factor, or None (no ``eta`` rows).
        Returns the band ``(2 m, 32)`` and mechanics ``(3 m + p + r, 4)`` right factors and the
        readout left factor ``(2 nr, 6 m + p + r)`` (real parts of the rows, then imaginary parts).
        """
        key = (i, kind, lkey)
        got = self._mat_cache.get(key)
        if got is None:
            b_band, pre, post = self._base_mats(i, kind)
            if lkey is not None:
                L = self._padded_factor(i, lkey)
                nr = self.maps[i].n_rows - 4
                pre = pre + [L[:4].T]
                post = post[:-1] + [interleave((L[4:4 + nr] + 1j * L[4 + nr:4 + 2 * nr])[None]), post[-1]]
            if len(self._mat_cache) > 64:
                self._mat_cache.clear()
            post = np.concatenate(post)
            post = np.concatenate([post[:, 0::2], post[:, 1::2]], axis=1).T
            got = self._mat_cache[key] = (b_band, np.concatenate(pre), np.ascontiguousarray(post))
        return got

    def _base_mats(self, i: int, kind: tuple):
        """The noise-free blocks of :meth:`_mats` (cached apart: the noise factor of a varying rate
        changes from batch to batch, the series does not)."""
        key = ("base", i, kind)
        got = self._mat_cache.get(key)
        if got is None:
            mp = self.maps[i]
            if kind[0] == "series":
                c = mp.series.coef[:kind[1], :, :mp.n_det]
                fc = np.zeros((kind[1] + 2, mp.n_rows), dtype=complex)  # f_c = Omega^2 cfxs: powers 2 ..
                fc[2:] = c[:, :, 6:8] @ self._cfxs[i]
            else:
                c = mp.at(kind[1])[None, :, :mp.n_det]
                fc = c[:, :, 6:8] @ (kind[1] ** 2 * self._cfxs[i])
            m = c.shape[0]
            ph = c[:, :4, :4].real
            eul = self._euler[i]
            phe = np.zeros_like(ph)  # Phi_n E
            phe[:, :, 0:2] = ph[:, :, 2:4] @ eul
            e0 = ph[:, :, 2:4] @ (eul @ self._xs[i])  # Phi_n e_0
            pre = [e0, fc[:, :4].real, np.swapaxes(c[:, :4, 4:6].real, 1, 2).reshape(2 * m, 4)]
            post = [np.ascontiguousarray(fc[:, 4:]).view(float), interleave(c[:, 4:, 4:6]),
                    interleave(c[:, 4:, 0:4])]
            nx = self.n_x
            if nx:  # the real device's inputs: map columns 6 .. 6 + n_x, rows Omega^j x after Omega^j F~
                pre.append(np.swapaxes(c[:, :4, 6:6 + nx].real, 1, 2).reshape(nx * m, 4))
                post.insert(2, interleave(c[:, 4:, 6:6 + nx]))
            if len(self._mat_cache) > 64:
                self._mat_cache.clear()
            got = self._mat_cache[key] = (np.concatenate([_band(phe), _band(ph)]), pre, post)
        return got

    def _noise_plan(self, i: int, o, held: bool, eta):
        """Sampled noise of axis ``i``: for a held rate the rate of its factor (the ``eta`` rows go into
        the products), else ``(None, nu (n, rows))`` with each period's noise at its own rate
        (:meth:`~gyro_sim.emulator.axis_maps.AxisMaps.noise_rows`)."""
        if eta is None:
            return None, None
        if held:
            return float(o[0]), None
        nr = self.maps[i].n_rows - 4
        w = self.maps[i].noise_rows(o, eta[:, i])
        nu = np.empty((len(o), 4 + nr), dtype=complex)
        nu[:, :4] = w[:, :4]
        nu[:, 4:] = w[:, 4:4 + nr] + 1j * w[:, 4 + nr:4 + 2 * nr]
        return None, nu

    @property
    def _r_noise(self) -> int:
        """Normals per axis and period: the largest noise rank over the axes."""
        return max(mp.noise_rank for mp in self.maps)

    def _padded_factor(self, i: int, om: float) -> np.ndarray:
        L = self.maps[i].noise_factor(om)
        r = self._r_noise
        return L if L.shape[1] == r else np.concatenate([np.zeros((L.shape[0], r - L.shape[1])), L], axis=1)

    def _groups(self):
        """Axes that share one device map: ``[(maps, [axes])]``."""
        out = {}
        for i, mp in enumerate(self.maps):
            out.setdefault(id(mp), (mp, []))[1].append(i)
        return list(out.values())

    #: ``callable(n) -> (a, n, 6 R)`` unit normals of the noise phasors in the period frame, or None (sampled)
    _xi_source = None

    def _noise_from_phasors(self, om, n):
        """Given noise phasors (tests): ``w_k = G(Omega_k) xi_k`` exactly, ``(a, n, rows)`` complex."""
        xi = self._xi_source(n)  # (a, n, 6R)
        y = np.empty((self.n_axes, n, self.maps[0].n_rows), dtype=complex)
        for mp, axes in self._groups():
            o = om[axes].reshape(-1)
            pw, outside = mp.powers(o)
            u = np.concatenate([xi[i] for i in axes])
            y[axes] = mp.apply(o, pw, outside, u, slice(mp.n_det, None), slice(None)).reshape(len(axes), n, -1)
        return y

    def _lpf_sections(self):
        """The LPF ``x_{k+1} = x_k A + w_k``, ``y_k = x_k c`` as parallel real sections, one per
        eigenvalue of ``A`` (a conjugate pair: second order), cached.

        In the eigenbasis ``xi = x T`` a real input ``w`` gives conjugate coordinates for a pair
        ``(mu, conj mu)``, so the pair's share of ``y`` is ``2 Re(gamma xi_k)``, ``gamma = T^-1 c``:
        ``q_k - 2 Re(mu) q_{k-1} + |mu|^2 q_{k-2} = w_{k-1} e_1 + w_{k-2} e_2``, ``e_1 = 2 Re(gamma t)``,
        ``e_2 = -2 Re(conj(mu) gamma t)`` (``t`` the eigenvector). Returns ``[(den, taps, zi_map)]``:
        ``taps (n_iir, order)`` the input taps ``e_l`` (``w_{k-1-l}``), ``zi_map (n_iir, order)`` the
        ``lfilter`` initial state from ``x_0`` (the free response ``x_0 A^k c``).
        """
        got = self._mat_cache.get("lpf")
        if got is None:
            T, Tinv, mu = self.demod._modal
            g = Tinv @ self.demod._out_x
            got = []
            for j in np.nonzero(mu.imag >= 0)[0]:
                gt = g[j] * T[:, j]
                if mu[j].imag == 0:  # a real eigenvalue: first order
                    e = gt.real[:, None]
                    got.append((np.array([1.0, -mu[j].real]), e, e.copy()))
                    continue
                den = np.array([1.0, -2 * mu[j].real, abs(mu[j]) ** 2])
                taps = np.stack([2 * gt.real, -2 * (np.conj(mu[j]) * gt).real], axis=1)
                zmap = np.stack([2 * gt.real, 2 * (mu[j] * gt).real + den[1] * 2 * gt.real], axis=1)
                got.append((den, taps, zmap))
            self._mat_cache["lpf"] = got
        return got

    def _lpf_powers(self, n: int):
        """``A^n`` and the stacked ``[A^(n-1-j)]_(i, j), :`` (``(n_iir n, n_iir)``) that give
        ``x_n = x_0 A^n + sum_j w_j A^(n-1-j)`` as one product, cached.

        The powers from the eigenbasis, ``A^k = T diag(mu^k) T^-1`` (``A`` is far from normal: products
        of ``A`` would lose digits that the modal form keeps)."""
        key = ("lpf_pow", n)
        got = self._mat_cache.get(key)
        if got is None:
            T, Tinv, mu = self.demod._modal
            nn = len(mu)
            pw = np.einsum("il,kl,lj->kij", T, mu[None, :] ** np.arange(n + 1)[:, None], Tinv).real
            stack = np.ascontiguousarray(np.swapaxes(pw[n - 1::-1], 0, 1)).reshape(nn * n, nn)  # rows (i, j)
            if len(self._mat_cache) > 64:
                self._mat_cache.clear()
            got = self._mat_cache[key] = (pw[n], stack.astype(complex))
        return got

    #: periods per product for the LPF end state (bounds the cached power stacks)
    LPF_BLOCK = 1024

    def _lowpass(self, v):
        """LPF over periods, all axes: ``x_{k+1} = x_k A^R + v_k[:n]``, ``out_k = x_k c + v_k[n]``.

        The outputs from the parallel real sections (:meth:`_lpf_sections`, ``lfilter`` over the real
        and imaginary parts of every axis at once), the end state as one product per block of
        :attr:`LPF_BLOCK` periods. ``v (a, n_iir + 1, n)``; returns the outputs ``(n, a)``.
        """
        a, m1, n = v.shape
        nn = m1 - 1
        secs = self._lpf_sections()
        x0 = np.concatenate([self.x.real, self.x.imag])  # (2 a, nn): real parts of the axes, then imaginary
        taps = np.concatenate([t for _, t, _ in secs], axis=1)
        gv = taps.T @ v[:, :nn]  # (a, sum of orders, n): e_l . w_k
        y = np.empty((2 * a, n))  # the direct term, then the sections' outputs added
        y[:a], y[a:] = v[:, nn].real, v[:, nn].imag
        g = np.empty((2 * a, n))
        col = 0
        for den, t, zmap in secs:  # g_k = sum_l e_l . w_(k-1-l)
            g[:, 0] = 0.0
            g[:a, 1:], g[a:, 1:] = gv[:, col, :-1].real, gv[:, col, :-1].imag
            if t.shape[1] > 1:
                g[:a, 2:] += gv[:, col + 1, :-2].real
                g[a:, 2:] += gv[:, col + 1, :-2].imag
            col += t.shape[1]
            q, _ = dsp.lfilter([1.0], den, g, axis=1, zi=x0 @ zmap)
            y += q
        self.x = self._lpf_advance(self.x, v)
        bb = np.empty((n, a), dtype=complex)
        bb.real, bb.imag = y[:a].T, y[a:].T
        return bb

    def _lpf_advance(self, x, v):
        """The LPF state ``x (a, n_iir)`` after the periods of ``v (a, n_iir + 1, n)``: ``x_n = x_0 A^n +
        sum_j v_j A^(n-1-j)``, one product per block of :attr:`LPF_BLOCK` periods (:meth:`_lpf_powers`)."""
        a, m1, n = v.shape
        nn = m1 - 1
        for s0 in range(0, n, self.LPF_BLOCK):
            s1 = min(n, s0 + self.LPF_BLOCK)
            An, stack = self._lpf_powers(s1 - s0)
            x = x @ An + v[:, :nn, s0:s1].reshape(a, -1) @ stack
        return x


def _map_fn(model, w, h_s, D, R, demod, phi_ref, force_sigma, pick_sigma):
    def fn(omegas):
        return period_maps(model, omegas, w, h_s, D, R, demod._h_blocks, demod._Gam_T, demod._out_u, phi_ref,
                           force_sigma, pick_sigma)
    return fn
