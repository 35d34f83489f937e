r"""One output period of the output-rate integrator for every axis: what the node runs on every tick.

The equations are those of :meth:`gyro_sim.emulator.output_rate.OutputRateIntegrator.run` with
``n = 1`` (tested equal to rounding, noise included). For axis ``i`` the period's real rows (the
new state ``s`` (4), then the LPF head and tail inputs as interleaved (re, im) pairs) are one
product

.. math::

    y_i = \mathcal M_i(\Omega_i)\, v_i ,\qquad
    v_i = (s_i,\ F_0\cos\theta_i,\ F_0\sin\theta_i,\ \Omega_i^2,\
           \delta_i q_i,\ \delta_i p_i,\ \delta_i,\ \eta_i),

``delta_i = Omega_i - Omega_{i, prev}`` the rate step at the period start. The columns of
``M_i`` are those of the period map ``M`` (:mod:`gyro_sim.emulator.period_map`) acting on
the kicked state ``s^+ = s + delta (E s + e_0)`` and the centrifugal force
``f_c = Omega^2 m_c x_s``, folded in:

* ``s``: ``M_s``; ``F cos``, ``F sin``: ``M_F``; ``Omega^2``: ``M_fc (m_c x_s)``;
* ``delta q, delta p``: ``M_{s, q'p'} (-M^-1 N)``, ``delta``: ``M_{s, q'p'} (-M^-1 N x_s)``
  (the Euler impulse of a rate step, :mod:`gyro_sim.emulator.discretization`);
* ``eta`` (``r`` unit normals): the noise factor ``L`` (:mod:`gyro_sim.emulator.axis_maps`).

Then the carrier phase factor ``e^{-i theta}`` and one product for the LPF period step and its
output. ``M_i`` at a held rate is cached (a period is then one batched matrix-vector product);
at a **new** rate it is summed from the Taylor series of the map and of the noise factor,
stacked once per device as ``C_i (n_t, rows cols)``: ``M_i = sum_n Omega_i^n C_{i,n}``, one
batched ``(1, n_t) x (n_t, rows cols)`` product over the axes, with ``n_t`` for ``max |Omega|``
from a lookup table. There is no per-rate set-up (no decomposition, no matrix exponential), so
a rate streamed in every period costs about what a held one does. Rates beyond the series
(``|Omega| > rho / 2``) take ``M`` from the exact maps (cached per rate).

Rebuilt operating points
------------------------
The maps of an operating point the environment or the control loops rebuilt
(:class:`~gyro_sim.emulator.real_device.LazyAxisMaps`,
:class:`~gyro_sim.emulator.thermal_maps.ThermalAxisMaps`) serve a held rate from its exact map and build
their series only when a rate changes. Which of the two serves a period is one function of the
periods since the rebuild, the same in a batch and one period at a time: the exact maps until the
first period whose rate differs from its predecessor's on any axis, the series from that period on
(:meth:`OnePeriodSteps._series_switch`; a batch is cut there; a point met before, an axis the loops did
not move, keeps its maps as they were). The two agree to rounding only (1e-12
rad/s in the rate), which the split of the calls would otherwise decide (before: the one-period
step took the exact maps for its first two rates, a batch the series for all of them).
"""
from __future__ import annotations

import math

import numpy as np

__all__ = ["OnePeriodSteps"]

#: deterministic columns of the one-period matrix: s (4), F cos, F sin, Omega^2, delta q, delta p, delta
N_DET = 10


class OnePeriodSteps:
    """The one-period step of :class:`~gyro_sim.emulator.output_rate.OutputRateIntegrator` (a mixin).

    Uses the integrator's ``maps``, ``demod``, state (``s``, ``x``, ``tail``, ``theta``,
    ``omega_prev``), drive (``w``, ``f0``, ``T_s``), device terms (``_euler``, ``_xs``,
    ``_cfxs``) and noise (``rng``, ``noisy``, ``_r_noise``).
    """

    def _reset_one(self) -> None:
        """Forget the cached one-period matrix and set up the LPF map (called by ``reset``)."""
        self._one_key = None  # rate of the cached matrix
        self._ser_cache = {}
        self._one_r = self._r_noise if self.noisy else 0
        nn = self.n_iir
        Q = np.zeros((2 * nn + 1, nn + 1), dtype=complex)  # [x, v] -> [x A^R + v[:n], x c + v[n]]
        Q[:nn, :nn] = self.demod._AR_T
        Q[:nn, nn] = self.demod._out_x
        Q[nn:2 * nn, :nn] = np.eye(nn)
        Q[2 * nn, nn] = 1.0
        self._one_Q = Q  # the LPF period step and its output in one product
        self._one_z = np.empty((self.n_axes, 2 * nn + 1), dtype=complex)
        self._one_step = self.w * self.T_s
        self._one_v = np.zeros((self.n_axes, N_DET + self.n_x + self._one_r, 1))
        if not hasattr(self, "_nt_tab"):
            self._term_table()

    def _step_one(self, om: np.ndarray, xk=None):
        """One period for all axes at held rates ``om (a,)`` (rad/s); returns ``(bb, s_end, theta_end)``.

        ``xk (a, n_x)``: the real device's deterministic inputs of the period (the columns after the
        Euler kick's), or None."""
        key = om.tobytes()
        if key != self._one_key:
            self._one_M = self._matrix_at(om)
            self._one_key = key
        v = self._one_v
        s = self.s
        v[:, :4, 0] = s
        c, sn = np.cos(self.theta), np.sin(self.theta)
        np.multiply(self.f0, c, out=v[:, 4, 0])
        np.multiply(self.f0, sn, out=v[:, 5, 0])
        v[:, 6, 0] = om * om
        if xk is not None:
            v[:, N_DET:N_DET + self.n_x, 0] = xk
        kicked = key != self.omega_prev.tobytes()  # a rate step at the period start
        if kicked:
            dw = om - self.omega_prev
            np.multiply(dw[:, None], s[:, :2], out=v[:, 7:9, 0])
            v[:, 9, 0] = dw
            self.omega_prev = om.copy()
        if self._one_r:
            v[:, N_DET + self.n_x:, 0] = self.rng.standard_normal((self.n_axes, self._one_r))  # period-major draws
        y = np.matmul(self._one_M, v)[:, :, 0]
        if kicked:
            v[:, 7:10, 0] = 0.0
        return self._finish_one(y, c, sn)

    def _finish_one(self, y: np.ndarray, c: np.ndarray, sn: np.ndarray):
        """Carrier phase factor, LPF period step and output, state update from the rows ``y (a, rows)``."""
        nn = self.n_iir
        r = y[:, 4:].view(complex)  # head (n + 1) and tail (n + 1), before the carrier phase factor
        r *= (c - 1j * sn)[:, None]
        z = self._one_z  # (x, v) -> (x', out): one product for the LPF period step and its output
        z[:, :nn] = self.x
        np.add(r[:, :nn + 1], self.tail, out=z[:, nn:])
        xo = z @ self._one_Q
        self.x = xo[:, :nn]
        self.tail = r[:, nn + 1:]
        self.s = s_new = y[:, :4]
        self.next_phase(self._one_step)  # the batch's phase of the next period, bit for bit
        return xo[None, :, nn], s_new[None], self.theta[None, :]

    # ------------------------------------------------------------------ rebuilt operating points
    def _series_switch(self, omega: np.ndarray):
        """The first period of ``omega (n, a)`` at which a rebuilt operating point's maps switch to their series
        (module docstring, "Rebuilt operating points"; ``_ser_max < 0``: not yet), or None."""
        if self._ser_max >= 0:
            return None
        prev = np.concatenate([self.omega_prev[None], omega[:-1]])
        moved = np.nonzero(np.any(omega != prev, axis=1))[0]
        return int(moved[0]) if len(moved) else None

    def _switch_to_series(self) -> None:
        """Every map serves its series from now on (:meth:`_term_table`); the matrices built from the exact
        maps are dropped (the LPF's own terms stay)."""
        self._term_table()
        self._mat_cache = {k: v for k, v in self._mat_cache.items()
                           if k == "lpf" or (isinstance(k, tuple) and k[0] == "lpf_pow")}
        self._one_key = None
        self._one_ftr = {}  # FTR's one-period factors

    def _split_at_switch(self, omega: np.ndarray, extra, run):
        """``run`` (the batch method) over ``omega`` with the switch of :meth:`_series_switch` in place: the
        periods before it on the exact maps, the rest on the series; None if there is no switch here."""
        p = self._series_switch(omega)
        if p is None:
            return None
        if p == 0:
            self._switch_to_series()
            return None
        head = run(omega[:p], None if extra is None else extra[:p])
        tail = run(omega[p:], None if extra is None else extra[p:])  # switches at its first period
        return tuple(np.concatenate([h, t]) for h, t in zip(head, tail, strict=True))

    # ------------------------------------------------------------------ the matrix
    def _matrix_at(self, om: np.ndarray) -> np.ndarray:
        """``M (a, rows, N_DET + r)`` at the rates ``om`` (rad/s): from the series, or the exact maps."""
        a = self.n_axes
        big = max(map(abs, om.tolist()))
        if big <= self._ser_max:  # (a rebuilt point's maps: the series from its first rate change, run())
            nt = self._n_terms_fast(big)
            pw = om[:, None] ** self._ar[:nt]  # (a, nt)
            C = self._series_stack(nt)
            M = pw @ C if C.ndim == 2 else np.matmul(pw[:, None, :], C)  # one GEMM when the axes share a device
            return M.reshape(a, -1, N_DET + self.n_x + self._one_r)
        return np.stack([self._columns(i, self.maps[i].at(float(om[i]))[None],
                                       self._padded_factor(i, float(om[i]))[None] if self._one_r else None)[0]
                         for i in range(a)])

    def _columns(self, i: int, M: np.ndarray, L) -> np.ndarray:
        """The one-period columns of axis ``i`` from maps ``M (m, 4 + 2 nr, cols)`` (complex, the
        ``N_FIXED`` deterministic columns first) and noise factors ``L (m, rows, r)`` (real form)."""
        nr = self.n_iir + 1
        rows = 4 + 4 * nr
        r = self._one_r
        m = M.shape[0]
        nd = N_DET + self.n_x
        det = np.empty((m, M.shape[1], nd), dtype=complex)
        det[:, :, 0:6] = M[:, :, 0:6]
        det[:, :, 6] = M[:, :, 6:8] @ self._cfxs[i]
        sk = M[:, :, 2:4]  # the columns of q', p': the Euler impulse enters there
        det[:, :, 7:9] = sk @ self._euler[i]
        det[:, :, 9] = sk @ (self._euler[i] @ self._xs[i])
        if self.n_x:  # the real device's inputs: the map's columns 6 .. 6 + n_x (constant forces, tone)
            det[:, :, N_DET:] = M[:, :, 6:6 + self.n_x]
        out = np.empty((m, rows, nd + r))
        out[:, :4, :nd] = det[:, :4].real
        out[:, 4::2, :nd] = det[:, 4:].real
        out[:, 5::2, :nd] = det[:, 4:].imag
        if r:
            out[:, :4, nd:] = L[:, :4]
            out[:, 4::2, nd:] = L[:, 4:4 + 2 * nr]
            out[:, 5::2, nd:] = L[:, 4 + 2 * nr:]
        return out

    def _series_stack(self, nt: int) -> np.ndarray:
        """``C (a, nt, rows (N_DET + r))``: the first ``nt`` Taylor terms of :meth:`_columns` per axis
        (``(nt, rows (N_DET + r))`` when every axis has the same device map)."""
        C = self._ser_cache.get(nt)
        if C is None:
            r = self._one_r
            per = []
            for i, mp in enumerate(self.maps):
                L = None
                if r:
                    L = mp.noise_coef[:nt]
                    if L.shape[2] < r:  # pad like _padded_factor (zeros first)
                        L = np.concatenate([np.zeros(L.shape[:2] + (r - L.shape[2],)), L], axis=2)
                per.append(self._columns(i, mp.series.coef[:nt, :, :mp.n_det], L))
            C = np.stack(per).reshape(self.n_axes, nt, -1)
            if len({id(mp) for mp in self.maps}) == 1:  # one device for every axis: (nt, rows cols)
                C = C[0]
            C = self._ser_cache[nt] = np.ascontiguousarray(C)
        return C

    #: grid steps per octave of the term-count table
    _NT_STEPS = 8

    def _term_table(self) -> None:
        """``_nt_tab[j]``: series terms for ``|Omega| <= rho/2 * 2^(-j / _NT_STEPS)`` on every axis."""
        self._ser_max = m = min(mp.series.max_rate_rad_s for mp in self.maps)  # the rate every series serves
        for mp in self.maps:  # a rebuilt operating point's maps serve their series from now on
            mp.use_series = True
        g = m * 2.0 ** (-np.arange(50 * self._NT_STEPS + 1) / self._NT_STEPS)  # 50 octaves
        self._nt_tab = np.max([_n_terms_many(mp.series, g) for mp in {id(m): m for m in self.maps}.values()],
                              axis=0).tolist()
        self._ar = np.arange(max(self._nt_tab) + 1, dtype=float)

    def _n_terms_fast(self, om_abs: float) -> int:
        """Series terms for ``|Omega| <= om_abs`` from the table: the count at the grid point at or
        above ``om_abs`` (conservative: a count at a larger rate is never smaller)."""
        tab = self._nt_tab
        if om_abs <= 0.0:
            return tab[-1]
        j = int(self._NT_STEPS * math.log2(self._ser_max / om_abs))  # floor: the grid point >= om_abs
        return tab[j] if j < len(tab) else tab[-1]


def _n_terms_many(series, rates: np.ndarray) -> np.ndarray:
    """``series.n_terms(x)`` for every ``x`` of ``rates`` at once (same rule, vectorised)."""
    q = np.maximum(rates, 1e-300) / series.max_rate_rad_s
    size = series._size[None, :] * q[:, None] ** np.arange(series.n_points)[None, :]
    big = size > 1e-16
    last = np.where(big.any(axis=1), series.n_points - 1 - np.argmax(big[:, ::-1], axis=1), -1)
    return np.where(last >= 0, np.minimum(series.n_points // 2, last + 2), 1)
