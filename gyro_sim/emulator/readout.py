r"""Readout electronics: synchronous demodulation, decimation FIR, rate low-pass.

The sense pickoff signal ``p(t)`` (centre-of-mass displacement plus pickoff
noise, m) is mixed at the internal rate with the complex reference
``2 exp(-i (theta + phi_I))``: the real part is the rate channel I (reference
in phase with the Coriolis response to drive velocity), minus the imaginary
part the quadrature channel Q (in phase with drive displacement). The
``2 w`` mixing product is removed in two stages:

1. a Kaiser-windowed FIR (beta = 8, about -80 dB stopband) spanning
   ``K`` mid-rate intervals decimates by ``D`` to the mid rate
   ``R * f_out``; its cutoff is a quarter of the mid rate, so the pass band is
   flat to < 1e-4 over the rate bandwidth and the ``2 w`` product (~70 kHz) is
   deep in the stop band;
2. a Butterworth low-pass (``lpf_order``, ``lpf_cutoff_hz``, second-order
   sections) at the mid rate sets the rate bandwidth and is the anti-aliasing
   filter of the final decimation by ``R`` to the output rate (the output is
   the last mid-rate sample of each period: the sample represents the end of
   the period).

Both filters have unit DC gain, so the DC value of I is the in-phase sense
amplitude in metres.
"""
from __future__ import annotations

import numpy as np

from gyro_sim.emulator import dsp

__all__ = ["Demodulator", "butterworth_sos", "lpf_enbw_hz"]


def butterworth_sos(order: int, cutoff_hz: float, fs_hz: float) -> np.ndarray:
    """``scipy.signal.butter(order, cutoff_hz, output="sos", fs=fs_hz)``, bit for bit (:mod:`gyro_sim.emulator.dsp`)."""
    return dsp.butter_sos(int(order), cutoff_hz, fs_hz)


def lpf_enbw_hz(order: int, cutoff_hz: float) -> float:
    """One-sided equivalent noise bandwidth of an analog Butterworth low-pass (Hz).

    ``int_0^inf |H|^2 df = f_c (pi / 2n) / sin(pi / 2n)``.
    """
    x = np.pi / (2 * order)
    return float(cutoff_hz * x / np.sin(x))


def _sos_to_ss(sos: np.ndarray):
    """Cascade of biquads as one discrete state space (block lower-triangular, well conditioned)."""
    A = np.zeros((0, 0))
    B = np.zeros((0, 1))
    C = np.zeros((1, 0))
    D = np.ones((1, 1))
    for sec in sos:
        a2, b2, c2, d2 = dsp.tf2ss(sec[:3], sec[3:])
        n1, n2 = A.shape[0], a2.shape[0]
        An = np.zeros((n1 + n2, n1 + n2))
        An[:n1, :n1] = A
        An[n1:, :n1] = b2 @ C
        An[n1:, n1:] = a2
        Bn = np.vstack([B, b2 @ D])
        Cn = np.hstack([d2 @ C, c2])
        A, B, C, D = An, Bn, Cn, d2 @ D
    return A, B, C, D


class Demodulator:
    """Streaming mixer + FIR decimator + IIR low-pass for ``n_axes`` sense channels.

    Parameters
    ----------
    n_axes : int
    D : int
        Internal samples per mid-rate interval.
    R : int
        Mid-rate intervals per output period.
    K : int
        FIR length in intervals (``K * D`` taps).
    fs_hz : float
        Internal sample rate (Hz).
    lpf_order, lpf_cutoff_hz
        Butterworth rate filter.

    Notes
    -----
    Only the last low-pass output of each period is published, so the IIR is
    advanced by a whole period at once with its exact state-space form
    (``x <- A^R x + Gamma u``), identical to running the cascade of sections
    sample by sample (tested against ``scipy.signal.sosfilt``).
    """

    def __init__(self, n_axes: int, D: int, R: int, K: int, fs_hz: float, lpf_order: int, lpf_cutoff_hz: float):
        self.n_axes, self.D, self.R, self.K = n_axes, D, R, K
        self.fs_hz = fs_hz
        self.f_mid_hz = fs_hz / D
        taps = dsp.firwin_kaiser(K * D, 0.25 * self.f_mid_hz, 8.0, fs_hz)  # = signal.firwin(window=("kaiser", 8.0))
        taps = taps / taps.sum()
        self.fir_taps = taps
        # y_j = sum_t taps[t] x[end_j - t]; blocks of D samples, reversed order
        self._h_blocks = taps[::-1].reshape(K, D)
        self.fir_delay_s = (K * D - 1) / 2 / fs_hz
        self.sos = butterworth_sos(lpf_order, lpf_cutoff_hz, self.f_mid_hz)
        A, B, C, Dm = _sos_to_ss(self.sos)
        n = A.shape[0]
        pw = [np.eye(n)]
        for _ in range(R):
            pw.append(A @ pw[-1])
        self._AR_T = pw[R].T.copy()
        # state after R inputs: x_R = A^R x0 + sum_i A^(R-1-i) B u_i
        self._Gam_T = np.hstack([pw[R - 1 - i] @ B for i in range(R)]).T.copy()  # (R, n)
        # last output: y_(R-1) = C A^(R-1) x0 + sum_(i<R-1) C A^(R-2-i) B u_i + D u_(R-1)
        self._out_x = (C @ pw[R - 1]).ravel()
        g = np.array([(C @ pw[R - 2 - i] @ B).item() for i in range(R - 1)] + [Dm.item()])
        self._out_u = g
        self._n_iir = n
        # eigenbasis of the per-period state transition (row-vector convention x <- x A^R^T)
        mu, T = np.linalg.eig(self._AR_T)
        self._modal = (T.astype(complex), np.linalg.inv(T).astype(complex), mu.astype(complex))
        self.reset()

    def reset(self):
        a, K, D = self.n_axes, self.K, self.D
        self._hist_r = np.zeros((2, a, (K - 1) * D))  # last K-1 intervals of mixed samples (re, im), unrotated
        self._rot_prev = np.ones(a, dtype=complex)
        self._x = np.zeros((a, self._n_iir), dtype=complex)
        self._env_hist = np.zeros((a, K - 1), dtype=complex)
        self._sum_hist = np.zeros((a, K - 1, K), dtype=complex)  # summed-readout history (engine)
        self._h_sums = self._h_blocks.sum(axis=1)

    def mix_buffer(self, n_intervals: int):
        """Buffer for ``n`` new intervals of mixed samples, history in front; and a view ``(2, a, n, D)``
        of the new part."""
        a, D, K = self.n_axes, self.D, self.K
        if n_intervals < K - 1:
            raise ValueError(f"need at least {K - 1} intervals per call, got {n_intervals}")
        buf = np.empty((2, a, (K - 1 + n_intervals) * D))
        buf[:, :, : (K - 1) * D] = self._hist_r
        return buf, buf[:, :, (K - 1) * D :].reshape(2, a, n_intervals, D)

    def fir(self, buf: np.ndarray, n_intervals: int, rot: np.ndarray) -> np.ndarray:
        """Decimating FIR of a filled :meth:`mix_buffer`, output per interval end, ``(n_axes, n)`` complex.

        The new samples were mixed with a carrier that is ``conj(rot)`` (per axis, unit
        modulus up to a gain) away from the true one; the history with the previous call's
        ``rot``. Since the FIR is linear, each part is filtered and rotated on its own:
        ``y = rot FIR(new) + rot_prev FIR(history)``.
        """
        a, D, K = self.n_axes, self.D, self.K
        n = n_intervals
        hist = buf[:, :, : (K - 1) * D].reshape(2 * a, (K - 1) * D)
        new = buf[:, :, (K - 1) * D :].reshape(2 * a, n * D)
        self._hist_r = buf[:, :, n * D :].copy()
        t_hist, t_new = self._fir_matrices(n)
        y_hist = (hist @ t_hist).reshape(2, a, K - 1)  # history only reaches the first K-1 outputs
        if t_new is not None:  # short calls: one matrix product
            y = (new @ t_new).reshape(2, a, n)
        else:
            blocks = buf.reshape(2, a, K - 1 + n, D)
            blocks[:, :, : K - 1, :] = 0.0
            h = self._h_blocks
            y = blocks[:, :, 0:n, :] @ h[0]
            for k in range(1, K):
                y += blocks[:, :, k : k + n, :] @ h[k]
        out = rot[:, None] * (y[0] + 1j * y[1])
        out[:, : K - 1] += self._rot_prev[:, None] * (y_hist[0] + 1j * y_hist[1])
        self._rot_prev = rot.copy()
        return out

    def _fir_matrices(self, n: int):
        """Banded FIR matrices: history part ``((K-1) D, K-1)`` and, for short calls, new part ``(n D, n)``."""
        cache = self.__dict__.setdefault("_fir_cache", {})
        if n not in cache:
            K, D = self.K, self.D
            t_hist = np.zeros(((K - 1) * D, K - 1))
            for j in range(K - 1):
                for b in range(K - 1 - j):
                    t_hist[(j + b) * D : (j + b + 1) * D, j] = self._h_blocks[b]
            t_new = None
            if n <= 64:
                full = np.zeros(((K - 1 + n) * D, n))
                for j in range(n):
                    for b in range(K):
                        full[(j + b) * D : (j + b + 1) * D, j] = self._h_blocks[b]
                t_new = full[(K - 1) * D :].copy()
            cache[n] = (t_hist, t_new)
        return cache[n]

    def fir_intervals(self, ybar: np.ndarray) -> np.ndarray:
        """Envelope-fidelity FIR: per-interval means ``ybar (n_axes, n)`` weighted by the taps' block sums.

        Exact for a baseband that is constant within each interval (it varies by the
        mode-split phase ``2 pi df D / fs`` per interval, ~0.03 rad here).
        """
        K = self.K
        x = np.concatenate([self._env_hist, ybar], axis=1)
        self._env_hist = x[:, -(K - 1) :] if K > 1 else x[:, :0]
        n = ybar.shape[1]
        y = self._h_sums[0] * x[:, 0:n]
        for k in range(1, K):
            y = y + self._h_sums[k] * x[:, k : k + n]
        return y

    def lowpass(self, y: np.ndarray) -> np.ndarray:
        """Butterworth over mid-rate samples ``(n_axes, n R)``; the output at the end of each period ``(n_axes, n)``.

        Advanced a whole period at a time in exact state-space form (``x <- A^R x + Gamma u``,
        output ``c x + g . u``), identical to the cascade of sections sample by sample
        (tested against ``scipy.signal.sosfilt``). Over many periods the period recurrence is run
        in the eigenbasis of ``A^R`` as first-order ``lfilter`` recursions (C speed).
        """
        a, R = self.n_axes, self.R
        n = y.shape[1] // R
        u = y.reshape(a, n, R)
        if n <= 4:
            out = np.empty((a, n), dtype=complex)
            x = self._x
            for k in range(n):
                uk = u[:, k, :]
                out[:, k] = x @ self._out_x + uk @ self._out_u
                x = x @ self._AR_T + uk @ self._Gam_T
            self._x = x
            return out
        # modal form: xi = x T (row vectors), xi_k = xi_{k-1} mu + u_k Gamma T
        T, Tinv, mu = self._modal
        xi0 = self._x @ T  # (a, n_iir)
        v = u @ (self._Gam_T @ T)  # (a, n, n_iir)
        xi = np.empty_like(v)
        for i in range(len(mu)):
            xi[:, :, i], _ = dsp.lfilter([1.0], [1.0, -mu[i]], v[:, :, i], axis=-1, zi=(mu[i] * xi0[:, i])[:, None])
        # output of period k uses the state before it: xi_{k-1} (xi_{-1} = xi0)
        prev = np.concatenate([xi0[:, None, :], xi[:, :-1, :]], axis=1)
        out = prev @ (Tinv @ self._out_x) + u @ self._out_u
        self._x = xi[:, -1, :] @ Tinv
        return out
