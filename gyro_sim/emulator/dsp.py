"""The few ``scipy.signal`` routines the emulator needs on its way to the first sample, in numpy.

``import scipy.signal`` costs about half a second to two seconds (it imports ``scipy.stats`` and
parses docstrings), several times the whole emulator's set-up; the node and the CLI would pay it
before their first sample. These are the same computations as ``scipy.signal`` 1.17, step by step
(the same numpy operations in the same order), so their results are **bit for bit** equal to it;
``tests/emulator/test_dsp.py`` checks that against ``scipy.signal`` over a grid of orders, cut-offs
and rates, and ``tests/emulator/test_default_pinned.py`` pins the emulator's outputs.

* :func:`firwin_kaiser` = ``signal.firwin(numtaps, cutoff, window=("kaiser", beta), fs=fs)``
  (low-pass, scaled to unit DC gain) and :func:`i0` = ``scipy.special.i0`` for its Kaiser window;
* :func:`butter_sos` = ``signal.butter(order, cutoff, output="sos", fs=fs)`` (digital low-pass);
* :func:`butter_analog_ba` = ``signal.butter(order, wc, analog=True)``;
* :func:`tf2ss`, :func:`freqs` and :func:`freqz` (``worN`` an array of frequencies);
* :func:`lfilter`: real recursions (``len(a) > 1``, with ``zi``) run here, as scipy's transposed
  direct form II does (about 8 us a sample of a 6-row second-order filter against scipy's C loop's
  few tens of ns) while ``scipy.signal`` is not imported yet and the call is at most
  :data:`RECUR_BUDGET` samples long (~8 ms of recursion): the node's start-up calibration (calls of
  80-1024 samples for the shipped presets), its ticks and its catch-up batches (0.5 s of samples by
  default) never import it, however long the node runs -- the rule is per call, so a real-time
  process never pays the 0.5-2 s import mid-run. A longer call (a batch run's) imports it once and
  from then on every call uses its C loop (a batch run says so up front with :func:`batch_run`, and
  so does ``GyroEmulator.run`` of more than :data:`RECUR_BUDGET` periods: the closed loops' windows
  would each stay under the budget and recur here at ~8 us a sample for the whole batch).
  Complex inputs and every other case call ``scipy.signal.lfilter``.

Port of scipy's code (BSD-3-Clause, Copyright (c) 2001-2002 Enthought, Inc. 2003, SciPy
Developers), restricted to the cases above.
"""
from __future__ import annotations

import math
import sys
import warnings

import numpy as np

__all__ = ["RECUR_BUDGET", "firwin_kaiser", "i0", "butter_sos", "butter_analog_ba", "tf2ss", "freqs", "freqz",
           "lfilter", "batch_run"]

#: the longest call (samples along ``axis``) :func:`lfilter` recurs in numpy; a longer one imports ``scipy.signal``
RECUR_BUDGET = 1024
#: samples recurred in numpy so far (informational: tests check which path a call took)
_recurred = 0


# ----------------------------------------------------------------------------------- FIR design
def firwin_kaiser(numtaps: int, cutoff: float, beta: float, fs: float) -> np.ndarray:
    """``scipy.signal.firwin(numtaps, cutoff, window=("kaiser", beta), fs=fs)``: a low-pass, unit DC gain."""
    nyq = 0.5 * float(fs)
    c = np.atleast_1d(np.asarray(cutoff, dtype=np.float64)) / float(nyq)
    if c.size != 1 or not (0 < c[0] < 1):
        raise ValueError(f"cutoff {cutoff!r}: must be one frequency within 0 < cutoff < fs/2")
    bands = np.concatenate((np.zeros(1), c)).reshape(-1, 2)
    alpha = 0.5 * (numtaps - 1)
    m = np.arange(0, numtaps, dtype=c.dtype) - alpha
    h = 0
    left, right = bands[0, 0], bands[0, 1]
    h += right * np.sinc(right * m)
    h -= left * np.sinc(left * m)
    h *= _kaiser(numtaps, beta)
    s = np.sum(h * np.cos(np.pi * m * 0.0))
    h /= s
    return h


def _kaiser(M: int, beta: float) -> np.ndarray:
    """``scipy.signal.windows.kaiser(M, beta, sym=True)``."""
    if M <= 1:
        return np.ones(M, dtype=np.float64)
    n = np.arange(0, M, dtype=np.float64)
    alpha = (M - 1) / 2.0
    return i0(beta * np.sqrt(1 - ((n - alpha) / alpha) ** 2.0)) / i0(np.asarray(beta, dtype=np.float64))


#: Chebyshev coefficients of ``exp(-x) I0(x)`` on [0, 8] and of ``exp(-x) sqrt(x) I0(x)`` on (8, inf) (Cephes)
_I0_A = (-4.4153416464793395e-18, 3.3307945188222384e-17, -2.431279846547955e-16, 1.715391285555133e-15,
         -1.1685332877993451e-14, 7.676185498604936e-14, -4.856446783111929e-13, 2.95505266312964e-12,
         -1.726826291441556e-11, 9.675809035373237e-11, -5.189795601635263e-10, 2.6598237246823866e-09,
         -1.300025009986248e-08, 6.046995022541919e-08, -2.670793853940612e-07, 1.1173875391201037e-06,
         -4.4167383584587505e-06, 1.6448448070728896e-05, -5.754195010082104e-05, 0.00018850288509584165,
         -0.0005763755745385824, 0.0016394756169413357, -0.004324309995050576, 0.010546460394594998,
         -0.02373741480589947, 0.04930528423967071, -0.09490109704804764, 0.17162090152220877,
         -0.3046826723431984, 0.6767952744094761)
_I0_B = (-7.233180487874754e-18, -4.830504485944182e-18, 4.46562142029676e-17, 3.461222867697461e-17,
         -2.8276239805165836e-16, -3.425485619677219e-16, 1.7725601330565263e-15, 3.8116806693526224e-15,
         -9.554846698828307e-15, -4.150569347287222e-14, 1.54008621752141e-14, 3.8527783827421426e-13,
         7.180124451383666e-13, -1.7941785315068062e-12, -1.3215811840447713e-11, -3.1499165279632416e-11,
         1.1889147107846439e-11, 4.94060238822497e-10, 3.3962320257083865e-09, 2.266668990498178e-08,
         2.0489185894690638e-07, 2.8913705208347567e-06, 6.889758346916825e-05, 0.0033691164782556943,
         0.8044904110141088)


def _chbevl(x: float, c: tuple) -> float:
    b0, b1, b2 = c[0], 0.0, 0.0
    for v in c[1:]:
        b2, b1 = b1, b0
        b0 = x * b1 - b2 + v
    return 0.5 * (b0 - b2)


def _i0(x: float) -> float:
    x = abs(x)
    if x <= 8.0:
        return math.exp(x) * _chbevl(x / 2.0 - 2.0, _I0_A)
    return math.exp(x) * _chbevl(32.0 / x - 2.0, _I0_B) / math.sqrt(x)


def i0(x) -> np.ndarray:
    """The modified Bessel function ``I0`` elementwise: ``scipy.special.i0`` (Cephes' ``i0``, libm ``exp``)."""
    x = np.asarray(x, dtype=np.float64)
    return np.array([_i0(float(v)) for v in x.ravel()]).reshape(x.shape)


# ----------------------------------------------------------------------------------- Butterworth
def _buttap(N: int):
    z = np.asarray([], dtype=np.float64)
    m = np.arange(-N + 1, N, 2, dtype=np.float64)
    p = -np.exp(1j * np.pi * m / (2 * N))
    return z, p, 1.0


def _lp2lp_zpk(z, p, k, wo):
    wo = float(wo)
    degree = p.shape[0] - z.shape[0]
    return wo * z, wo * p, k * wo**degree


def _poly(seq_of_zeros) -> np.ndarray:
    seq_of_zeros = np.atleast_1d(np.asarray(seq_of_zeros))
    if seq_of_zeros.shape[0] == 0:
        return np.asarray(1.0, dtype=np.real(seq_of_zeros).dtype)
    a = np.ones((1,), dtype=seq_of_zeros.dtype)
    one = np.ones_like(seq_of_zeros[0])
    for zero in seq_of_zeros:
        a = np.convolve(a, np.stack((one, -zero)), mode="full")
    if np.iscomplexobj(a):
        roots = np.asarray(seq_of_zeros, dtype=np.complex128)
        if np.all(np.sort(np.imag(roots)) == np.sort(np.imag(np.conj(roots)))):
            a = np.asarray(np.real(a), copy=True)
    return a


def _zpk2tf(z, p, k):
    z, p = np.asarray(z), np.asarray(p)
    k = np.asarray(k, dtype=np.result_type(np.real(z), np.real(p), k))
    z, k = np.atleast_1d(z), np.atleast_1d(k)
    b = np.multiply(k, _poly(z))
    return b, np.atleast_1d(np.asarray(_poly(p)))


def butter_analog_ba(order: int, wc_rad_s: float):
    """``scipy.signal.butter(order, wc_rad_s, analog=True)``: ``(b, a)`` of the analog low-pass."""
    z, p, k = _buttap(int(order))
    z, p, k = _lp2lp_zpk(z, p, k, np.asarray(wc_rad_s, dtype=np.float64))
    return _zpk2tf(z, p, k)


def butter_sos(order: int, cutoff_hz: float, fs_hz: float) -> np.ndarray:
    """``scipy.signal.butter(order, cutoff_hz, btype="low", output="sos", fs=fs_hz)``."""
    Wn = np.asarray(cutoff_hz, dtype=np.float64) / (float(fs_hz) / 2)
    if not (0 < Wn < 1):
        raise ValueError(f"Digital filter critical frequencies must be 0 < Wn < fs/2 (fs={fs_hz})")
    z, p, k = _buttap(int(order))
    fs = 2.0
    warped = 2 * fs * np.tan(np.pi * Wn / fs)
    z, p, k = _lp2lp_zpk(z, p, k, warped)
    # bilinear transform (scipy.signal.bilinear_zpk)
    degree = p.shape[0] - z.shape[0]
    fs2 = 2.0 * fs
    z_z = np.concatenate(((fs2 + z) / (fs2 - z), -np.ones(degree)))
    p_z = (fs2 + p) / (fs2 - p)
    k_z = k * np.real(np.prod(fs2 - z) / np.prod(fs2 - p))
    return _zpk2sos_nearest(z_z, p_z, k_z)


def _cplxreal(z):
    z = np.atleast_1d(z)
    if z.size == 0:
        return z, z
    tol = 100 * np.finfo((1.0 * z).dtype).eps
    z = z[np.lexsort((abs(z.imag), z.real))]
    real_indices = abs(z.imag) <= tol * abs(z)
    zr = z[real_indices].real
    if len(zr) == len(z):
        return np.array([]), zr
    z = z[~real_indices]
    zp = z[z.imag > 0]
    zn = z[z.imag < 0]
    if len(zp) != len(zn):
        raise ValueError("Array contains complex value with no matching conjugate.")
    same_real = np.diff(zp.real) <= tol * abs(zp[:-1])
    diffs = np.diff(np.concatenate(([0], same_real, [0])))
    run_starts = np.nonzero(diffs > 0)[0]
    run_stops = np.nonzero(diffs < 0)[0]
    for i in range(len(run_starts)):
        start, stop = run_starts[i], run_stops[i] + 1
        for chunk in (zp[start:stop], zn[start:stop]):
            chunk[...] = chunk[np.lexsort([abs(chunk.imag)])]
    if any(abs(zp - zn.conj()) > tol * abs(zn)):
        raise ValueError("Array contains complex value with no matching conjugate.")
    return (zp + zn.conj()) / 2, zr


def _nearest_idx(fro, to, which: str):
    order = np.argsort(np.abs(fro - to))
    if which == "any":
        return order[0]
    mask = np.isreal(fro[order])
    if which == "complex":
        mask = ~mask
    return order[np.nonzero(mask)[0][0]]


def _section(z, p) -> np.ndarray:
    sos = np.zeros(6)
    b, a = _zpk2tf(z, p, 1)
    sos[3 - len(b):3] = b
    sos[6 - len(a):6] = a
    return sos


def _zpk2sos_nearest(z, p, k) -> np.ndarray:  # noqa: C901 - scipy's zpk2sos, digital, pairing "nearest"
    z, p, k = np.asarray(z), np.asarray(p), np.asarray(k)
    p = np.concatenate((p, np.zeros(max(len(z) - len(p), 0))))
    z = np.concatenate((z, np.zeros(max(len(p) - len(z), 0))))
    n_sections = (max(len(p), len(z)) + 1) // 2
    if len(p) % 2 == 1:
        p = np.concatenate((p, [0.0]))
        z = np.concatenate((z, [0.0]))
    z = np.concatenate(_cplxreal(z))
    p = np.concatenate(_cplxreal(p))
    k = k.real

    def idx_worst(p):  # the pole closest to the unit circle
        return np.argmin(np.abs(1 - np.abs(p)))

    sos = np.zeros((n_sections, 6))
    for si in range(n_sections - 1, -1, -1):
        p1_idx = idx_worst(p)
        p1 = p[p1_idx]
        p = np.delete(p, p1_idx)
        if np.isreal(p1) and np.isreal(p).sum() == 0:  # the last real pole
            z1_idx = _nearest_idx(z, p1, "real")
            z1 = z[z1_idx]
            z = np.delete(z, z1_idx)
            sos[si] = _section([z1, 0], [p1, 0])
        elif len(p) + 1 == len(z) and not np.isreal(p1) and np.isreal(p).sum() == 1 and np.isreal(z).sum() == 1:
            z1_idx = _nearest_idx(z, p1, "complex")
            z1 = z[z1_idx]
            z = np.delete(z, z1_idx)
            sos[si] = _section([z1, z1.conj()], [p1, p1.conj()])
        else:
            if np.isreal(p1):
                prealidx = np.flatnonzero(np.isreal(p))
                p2_idx = prealidx[idx_worst(p[prealidx])]
                p2 = p[p2_idx]
                p = np.delete(p, p2_idx)
            else:
                p2 = p1.conj()
            if len(z) > 0:
                z1_idx = _nearest_idx(z, p1, "any")
                z1 = z[z1_idx]
                z = np.delete(z, z1_idx)
                if not np.isreal(z1):
                    sos[si] = _section([z1, z1.conj()], [p1, p2])
                elif len(z) > 0:
                    z2_idx = _nearest_idx(z, p1, "real")
                    z2 = z[z2_idx]
                    z = np.delete(z, z2_idx)
                    sos[si] = _section([z1, z2], [p1, p2])
                else:
                    sos[si] = _section([z1], [p1, p2])
            else:
                sos[si] = _section([], [p1, p2])
    sos[0][:3] *= k
    return sos


# ----------------------------------------------------------------------------------- LTI helpers
def tf2ss(num, den):
    """``scipy.signal.tf2ss(num, den)`` for one proper SISO transfer function: ``(A, B, C, D)``."""
    den = np.atleast_1d(np.asarray(den))
    num = np.atleast_2d(np.asarray(num))
    first = 0
    for v in den:  # leading zeros of the denominator
        if v != 0.0:
            break
        first += 1
    den = den[first:]
    num, den = num / den[0], den / den[0]
    lead = 0
    for j in range(num.shape[-1]):
        if np.all(np.abs(num[:, j]) <= 1e-14):
            lead += 1
        else:
            break
    if lead:
        warnings.warn("Badly conditioned filter coefficients (numerator): the results may be meaningless",
                      RuntimeWarning, stacklevel=2)
        num = num[:, min(lead, num.shape[1] - 1):]
    M, K = num.shape[1], len(den)
    if M > K:
        raise ValueError("Improper transfer function. `num` is longer than `den`.")
    num = np.hstack((np.zeros((num.shape[0], K - M), dtype=num.dtype), num))
    D = np.atleast_2d(num[:, 0])
    if K == 1:
        return np.zeros((1, 1)), np.zeros((1, D.shape[1])), np.zeros((D.shape[0], 1)), D.reshape(num.shape)
    A = np.r_[-np.array([den[1:]]), np.eye(K - 2, K - 1)]
    B = np.eye(K - 1, 1)
    C = num[:, 1:] - np.outer(num[:, 0], den[1:])
    return A, B, C, D.reshape((C.shape[0], B.shape[1]))


def freqs(b, a, w_rad_s) -> np.ndarray:
    """``scipy.signal.freqs(b, a, worN=w_rad_s)[1]``: the analog response at ``w_rad_s``."""
    s = 1j * np.atleast_1d(np.asarray(w_rad_s))
    return _polyval(np.asarray(b), s) / _polyval(np.asarray(a), s)


def _polyval(p, x):
    y = np.zeros_like(x)
    for j in range(p.shape[0]):
        y = y * x + p[j, ...]
    return y


def freqz(b, f_hz, fs_hz: float) -> np.ndarray:
    """``scipy.signal.freqz(b, worN=f_hz, fs=fs_hz)[1]`` of an FIR ``b`` (``a = 1``) at the frequencies ``f_hz``."""
    b, a = np.atleast_1d(np.asarray(b)), np.atleast_1d(np.asarray(1))
    a = a.astype(np.float64)
    w = np.atleast_1d(np.asarray(f_hz, dtype=np.result_type(b, a)))
    w = 2 * math.pi * w / float(fs_hz)
    zm1 = np.exp(-1j * w)
    return _npp_polyval(zm1, b) / _npp_polyval(zm1, a)


def _npp_polyval(x, c):
    c0 = np.broadcast_to(np.asarray(c[-1, ...], dtype=np.result_type(c, x)), x.shape)
    for i in range(2, c.shape[0] + 1):
        c0 = c[-i, ...] + c0 * x
    return c0


# ----------------------------------------------------------------------------------- filtering
def lfilter(b, a, x, axis: int = -1, zi=None):
    """``scipy.signal.lfilter(b, a, x, axis, zi)``; short real recursions without scipy (see the module notes)."""
    global _recurred
    b, a, x = np.atleast_1d(b), np.atleast_1d(a), np.asarray(x)
    if (zi is None or len(a) < 2 or b.ndim != 1 or a.ndim != 1 or x.ndim == 0 or "scipy.signal" in sys.modules
            or x.shape[axis] > RECUR_BUDGET
            or np.iscomplexobj(b) or np.iscomplexobj(a) or np.iscomplexobj(x) or np.iscomplexobj(zi)):
        from scipy import signal

        return signal.lfilter(b, a, x, axis=axis, zi=zi)
    _recurred += x.shape[axis]
    dt = np.result_type(b, a, x, np.asarray(zi), np.float64)
    n = max(len(a), len(b))
    bb, aa = np.zeros(n, dt), np.zeros(n, dt)
    bb[:len(b)], aa[:len(a)] = b, a
    if aa[0] != 1.0:
        bb, aa = bb / aa[0], aa / aa[0]
    xs = np.moveaxis(x.astype(dt, copy=False), axis, 0)
    z = np.array(np.moveaxis(np.broadcast_to(np.asarray(zi, dtype=dt), _zi_shape(x.shape, axis, n)), axis, 0))
    y = np.empty(xs.shape, dtype=dt)
    for k in range(xs.shape[0]):  # transposed direct form II, as scipy's C loop
        xk = xs[k]
        yk = z[0] + bb[0] * xk
        for j in range(1, n - 1):
            z[j - 1] = z[j] + xk * bb[j] - yk * aa[j]
        z[n - 2] = xk * bb[n - 1] - yk * aa[n - 1]
        y[k] = yk
    return np.moveaxis(y, 0, axis), np.moveaxis(z, 0, axis)


def batch_run() -> None:
    """A long batch run follows (``gyro-sim simulate``): import ``scipy.signal`` now, so that :func:`lfilter`
    uses its C loop throughout rather than switching to it (and paying the import) somewhere mid-run."""
    from scipy import signal  # noqa: F401


def _zi_shape(shape, axis: int, n: int) -> tuple:
    s = list(shape)
    s[axis] = n - 1
    return tuple(s)
