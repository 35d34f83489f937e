r"""A held-rate batch of the output-rate integrator through several operating points, in one band solve.

A temperature ramp rebuilds the operating point every ``temperature_tol_k`` (:mod:`gyro_sim.emulator.environment`),
every few hundred periods. Cutting the batch at each rebuild would pay the batch's fixed cost (the
phase factors, the noise draws, the band solve, the LPF) for every piece; here the pieces stay one
batch. Within epoch ``e`` (periods ``k0_e .. k1_e - 1``) the period map is ``M_e`` (deterministic
columns, :class:`~gyro_sim.emulator.thermal_maps.ThermalAxisMaps`) with the noise factor ``L_e``, and
with ``u_k = (Re F~_k, Im F~_k, f_c,k, x_k)`` (drive phasor, constant forces, tone)

.. math::

    s_{k+1} = \Phi_e s_k^+ + \Psi_e u_k + L_{e,s} \eta_k, \qquad
    y_k = H_e (s_k^+, u_k) + L_{e,y} \eta_k ,

``Phi_e = [M_e]_{s,s}``, ``Psi_e = [M_e]_{s,u}``, ``H_e = [M_e]_{head/tail,:}`` (the equations of
:mod:`gyro_sim.emulator.output_rate` at a held rate, written out). The epoch's start re-references the
state to its static point, ``s_{k0}^+ = s_{k0} + Delta_e`` (``Delta_e`` the old static point minus the
new), which in the recursion is the known term ``Phi_e Delta_e`` on the right-hand side of ``k0``.
The recursion is one LTV band solve over the whole batch (``Phi`` gathered per period); the right-hand
sides and the readout are one product per epoch; the LPF is advanced once. A rate step at the batch's
first period gets the Euler impulse as in every batch. Tested equal to the same periods cut at every
rebuild (to rounding), and through them to the carrier path.
"""
from __future__ import annotations

import numpy as np

from gyro_sim.emulator.output_rate import _band, _ltv_solve

__all__ = ["Epoch", "held_epochs"]


class Epoch:
    """One operating point's share of a batch: periods ``k0 .. k1 - 1`` and, per axis, the map's
    deterministic columns ``M (a, rows, n_det)``, the noise factor ``L (a, rows_r, r)`` (or None),
    the re-reference of the positions ``delta (a, 2)`` at ``k0``, the drive force ``f0 (a,)``, the
    centrifugal ``cfxs (a, 2)`` and the static point ``xs (a, 2)`` (the Euler impulse's).

    ``prep``: the factors the band solve and the readout take from ``M`` and ``L`` (:func:`prepared`),
    made once per operating point and shared by its pieces in several batches."""

    __slots__ = ("k0", "k1", "M", "L", "delta", "f0", "cfxs", "xs", "prep")

    def __init__(self, k0, k1, M, L, delta, f0, cfxs, xs, prep=None):
        self.k0, self.k1, self.M, self.L, self.delta, self.f0, self.cfxs, self.xs = k0, k1, M, L, delta, f0, cfxs, xs
        self.prep = prepared(M, L) if prep is None else prep


def prepared(M: np.ndarray, L) -> tuple:
    """Every axis' factors of one operating point, stacked over the axes: the band rows of ``Phi``
    ``(a, 32)``, ``Phi``'s position columns ``(a, 4, 2)`` (the re-reference), ``Psi^T (a, n_u, 4)``, the
    noise rows of the state ``L_s^T (a, r, 4)`` (or None) and the readout's right factors, real
    interleaved (:func:`_interleaved`): ``H (a, 4 + n_u, 2 nr)`` and ``L_y (a, r, 2 nr)`` (or None)."""
    phi = M[:, :4, :4].real
    band = _band(phi)
    psi_t = np.ascontiguousarray(np.swapaxes(M[:, :4, 4:].real, 1, 2))
    H = _interleaved(M[:, 4:])
    if L is None:
        return band, phi[:, :, 0:2].copy(), psi_t, None, H, None
    nr = M.shape[1] - 4
    ls_t = np.ascontiguousarray(np.swapaxes(L[:, :4], 1, 2))
    ly = _interleaved(L[:, 4:4 + nr] + 1j * L[:, 4 + nr:4 + 2 * nr])
    return band, phi[:, :, 0:2].copy(), psi_t, ls_t, H, ly


def held_epochs(integ, om: np.ndarray, extra: np.ndarray, epochs: list):
    """Advance ``integ`` (an open-loop :class:`~gyro_sim.emulator.output_rate.OutputRateIntegrator`) by
    ``n = epochs[-1].k1`` periods at the held rates ``om (a,)`` through ``epochs`` (module docstring).

    ``extra (n, a, n_x)``: the real device's inputs. Returns ``(bb, s_end, theta_end)`` as the
    integrator's ``run``. The integrator's own maps are not used (the caller installs the last
    epoch's afterwards).
    """
    a = integ.n_axes
    n = epochs[-1].k1
    theta, phase = integ.carrier_phases(n)  # the integrator's own phase rule (one-period calls' bits)
    cos, sin = np.cos(theta[:, :-1]), np.sin(theta[:, :-1])  # (a, n)
    eta = None
    r = integ._r_noise if integ.noisy else 0
    if r:
        eta = integ.rng.standard_normal((n, a, r))  # period-major, as every batch
    nr = epochs[0].M.shape[1] - 4
    y = np.empty((a, n, 2 * nr))  # (re, im) interleaved: a complex view
    s_next = np.empty((a, n, 4))
    dW = om - integ.omega_prev
    for i in range(a):
        s_next[i] = _axis_epochs(integ, i, float(om[i]), float(dW[i]), cos[i], sin[i], extra[:, i], eta, r, epochs,
                                 y[i])
    yc = y.view(complex)  # (a, n, nr)
    yr = np.empty_like(yc)
    yr.real = yc.real * cos[:, :, None] + yc.imag * sin[:, :, None]  # times e^{-i theta_k}
    yr.imag = yc.imag * cos[:, :, None] - yc.real * sin[:, :, None]
    m1 = integ.n_iir + 1
    v = np.empty((a, m1, n), dtype=complex)
    v[:, :, 0] = yr[:, 0, :m1] + integ.tail
    v[:, :, 1:] = np.swapaxes(yr[:, 1:, :m1] + yr[:, :-1, m1:], 1, 2)
    integ.tail = yr[:, -1, m1:].copy()
    integ.s = s_next[:, -1].copy()
    bb = integ._lowpass(v)
    integ.set_phase(phase)
    integ.omega_prev = om.copy()
    return bb, np.swapaxes(s_next, 0, 1), theta[:, 1:].T


def _interleaved(Mc: np.ndarray) -> np.ndarray:
    """Complex ``(..., rows, cols)`` as the real right factor ``(..., cols, 2 rows)``: ``x @ it``, viewed as
    complex, is ``x @ Mc.T``."""
    mt = np.swapaxes(Mc, -1, -2)
    out = np.empty(mt.shape + (2,))
    out[..., 0], out[..., 1] = mt.real, mt.imag
    return out.reshape(mt.shape[:-1] + (2 * Mc.shape[-2],))


def _axis_epochs(integ, i, om, dw, cos, sin, xin, eta, r, epochs, y) -> np.ndarray:
    """Axis ``i``: the band solve over the batch and the readout ``y (n, 2 nr)`` ((re, im) interleaved,
    before the carrier phase factor). Returns ``s_{k+1} (n, 4)``."""
    n = epochs[-1].k1
    band = np.zeros((n + 1, 32))
    rhs = np.empty((n, 4))
    n_u = epochs[0].M.shape[2] - 4  # (Re F~, Im F~, f_c (2), then the tone's phasor when there is one)
    x = np.empty((n, 4 + n_u))  # (s^+, u) per period
    u = x[:, 4:]
    s0 = integ.s[i].copy()
    first = epochs[0]
    if first.k0 == 0:  # an operating point that starts with the batch: re-referenced first
        s0[0:2] += first.delta[i]
    if dw:  # the Euler impulse of the rate step at the batch start (at the first epoch's static point)
        s0[2:4] += dw * (integ._euler[i] @ (s0[0:2] + first.xs[i]))
    u[:, 2:4] = xin[:, :2]  # the environment's constant forces
    u[:, 4:] = xin[:, 2:]
    for ep in epochs:
        sl = slice(ep.k0, ep.k1)
        band_e, phid, psi_t, ls_t, _, _ = ep.prep
        np.multiply(ep.f0[i], cos[sl], out=u[sl, 0])
        np.multiply(ep.f0[i], sin[sl], out=u[sl, 1])
        u[sl, 2:4] += om * om * ep.cfxs[i]
        band[sl] = band_e[i]
        np.matmul(u[sl], psi_t[i], out=rhs[sl])
        if r:
            rhs[sl] += eta[sl, i] @ ls_t[i]
        if ep.k0 > 0:  # re-referenced at the epoch's start
            rhs[ep.k0] += phid[i] @ ep.delta[i]
    s = _ltv_solve(band, rhs, s0)
    x[0, :4] = s0
    x[1:, :4] = s[:-1]
    for ep in epochs:
        sl = slice(ep.k0, ep.k1)
        H, ly = ep.prep[4], ep.prep[5]
        if ep.k0 > 0:
            x[ep.k0, 0:2] += ep.delta[i]
        np.matmul(x[sl], H[i], out=y[sl])
        if r:
            y[sl] += eta[sl, i] @ ly[i]
    return s
