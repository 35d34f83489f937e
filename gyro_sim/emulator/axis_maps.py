r"""Period maps of one device at any held rate, and the factor that samples their noise.

:mod:`gyro_sim.emulator.period_map` gives the exact map ``M(Omega)`` of one output period
(rows: state ``s`` (4), LPF head and tail inputs; columns: ``N_FIXED`` deterministic inputs, then
the ``6 R`` unit normals ``xi`` of the period's noise phasors) and its Taylor series in the rate.
:class:`AxisMaps` serves both to the output-rate integrators: ``M(Omega)`` from the series for
``|Omega| <= rho / 2``, from the exact closed forms (cached) beyond.

Noise factor
------------
In real form (rows ``s``, then the real and imaginary parts of head and tail) the period's noise is
``w = G(Omega) xi`` with ``G = [M]_{:, N_FIXED:}``: Gaussian, covariance ``Sigma(Omega) = G G^T``
(24 x 24 for the default device, rank ~16 at any one rate). Drawing all ``6 R = 96`` normals would
be exact but wasteful; a per-rate eigen-decomposition of ``Sigma`` (the earlier design) costs a
``24 x 24`` ``eigh`` for every new rate, which is what made a streamed rate slow.

Instead one **fixed orthonormal basis** ``P`` (``6 R x r``) of the rows of ``G`` over the whole
series range is taken once per device: the right singular vectors of the stacked row-normalised
``G(Omega_g) / d(0)`` on a grid ``Omega_g`` of ``[-rho/2, rho/2]`` (the eigenvectors of its
``6 R x 6 R`` Gram matrix), kept down to singular value ``sqrt(NOISE_REL_FLOOR)``. With
``eta = P^T xi`` (``r`` independent unit normals, since ``P`` has orthonormal columns)

.. math::

    w = G(\Omega) P \eta + G(\Omega)(I - P P^T) \xi ,

and the second term is dropped. At every grid rate its covariance is below
``s_{r+1}^2 \le`` ``NOISE_REL_FLOOR`` of ``d_i d_j`` (a block's norm is bounded by the stack's
dropped singular value); between grid points ``G`` is entire and slowly varying (tested at
off-grid rates: ``< 1e-10``). So ``L(Omega) = G(Omega) P = sum_n Omega^n (G_n P)`` is a
**Taylor series in the rate** with the same coefficients' decay as the map's: the noise of a
period at any rate is ``L(Omega_k) eta_k``, exact in distribution to that floor, a smooth
function of ``Omega_k``, and the same whether the periods are stepped one at a time or in a
batch. Beyond the series (``|Omega| > rho / 2``) ``L`` comes from the eigen-decomposition of the
exact ``Sigma`` at that rate (cached), padded to ``r`` columns.

Every such basis and factor has its columns' signs fixed (:func:`canonical_signs`): an eigenvector is
defined up to its sign, and which sign LAPACK returns depends on its kernel (AVX2 or AVX-512, the BLAS
core's blocking). With the sign left to it, one seed gave a different noise realisation on another CPU
(the same covariance, 13 % of the rate apart in a 200-period default run); with it the realisations
agree to the rounding of the decomposition (its vectors to ~1e-10 where the eigenvalues are 0.6 % apart).
"""
from __future__ import annotations

import numpy as np

from gyro_sim.emulator.period_map import N_FIXED, RateSeries

__all__ = ["AxisMaps", "real_form", "grid_noise_basis", "canonical_signs"]


def canonical_signs(V: np.ndarray) -> np.ndarray:
    """``V (n, k)`` with each column's sign fixed: its entry of largest magnitude positive (among entries within
    1e-6 of that magnitude, the first), so that an eigenvector is the same vector whichever LAPACK kernel
    found it (module docstring)."""
    mag = np.abs(V)
    idx = np.argmax(mag >= (1.0 - 1e-6) * mag.max(axis=0), axis=0)
    sign = np.where(V[idx, np.arange(V.shape[1])] < 0, -1.0, 1.0)
    return V * sign


def real_form(g: np.ndarray) -> np.ndarray:
    """Complex map rows ``(s (4), head, tail)`` as real rows ``(s, Re(head, tail), Im(head, tail))``."""
    return np.concatenate([g[..., :4, :].real, g[..., 4:, :].real, g[..., 4:, :].imag], axis=-2)


def grid_noise_basis(G: np.ndarray, g_ref: np.ndarray, rank: int) -> np.ndarray:
    """``P (6 R, rank)``: the leading ``rank`` right singular vectors of the noise rows ``G (..., rows_r, 6 R)``
    (real form; any leading axes: rates, temperatures), each row normalised by its norm in ``g_ref
    (rows_r, 6 R)`` (the eigenvectors of the stack's Gram matrix), as :meth:`AxisMaps._basis` takes them.
    A function of ``G``'s values alone: the same bits give the same basis whichever path computes it."""
    d0 = np.sqrt((g_ref ** 2).sum(axis=1))
    d0 = np.where(d0 > 0, d0, 1.0)
    stack = (G / d0[:, None]).reshape(-1, G.shape[-1])
    _, V = np.linalg.eigh(stack.T @ stack)  # ascending
    return np.ascontiguousarray(canonical_signs(V[:, ::-1][:, :rank]))


class AxisMaps:
    """Period maps of one device (Taylor series + exact fallback) and its noise factor.

    Parameters
    ----------
    fn : callable
        ``fn(omegas) -> (N, rows, N_FIXED + 6 R)`` exact period maps at (complex) rates (rad/s).
    rho_rad_s : float
        Taylor contour radius (rad/s); the series serves ``|Omega| <= rho / 2``.
    """

    #: singular values of the normalised noise rows below ``sqrt`` of this fraction are dropped:
    #: every covariance entry is reproduced to this fraction of ``sigma_i sigma_j``
    NOISE_REL_FLOOR = 1e-9
    #: rates of the grid that fixes the noise basis (over ``[-rho/2, rho/2]``)
    NOISE_GRID = 41
    #: deterministic input columns before the noise (``N_FIXED``; more for the maps of
    #: :mod:`gyro_sim.emulator.period_map_fast` with a vibration tone)
    n_det = N_FIXED

    def __init__(self, fn, rho_rad_s: float):
        self.fn = fn
        self.series = RateSeries(fn, rho_rad_s)
        self._exact: dict[float, np.ndarray] = {}
        self._noise: dict[float, np.ndarray] = {}
        self._gemm: dict = {}
        self.n_rows = self.series.coef.shape[1]

    def exact(self, om: float) -> np.ndarray:
        """The exact map at one rate (rad/s), cached."""
        m = self._exact.get(om)
        if m is None:
            if len(self._exact) > 256:
                self._exact.clear()
            m = self._exact[om] = self.fn(np.array([om]))[0]
        return m

    def at(self, om: float) -> np.ndarray:
        """Full map (rows, cols) at one rate."""
        if abs(om) > self.series.max_rate_rad_s:
            return self.exact(om)
        nt = self.series.n_terms(abs(om))
        return np.tensordot(om ** np.arange(nt), self.series.coef[:nt], axes=1)

    # ------------------------------------------------------------------ noise
    def _basis(self):
        """``P (6 R, r)`` and the noise coefficients ``L_n = real_form(G_n) P (n_points, rows_r, r)``."""
        got = getattr(self, "_basis_cache", None)
        if got is None:
            coef = self.series.coef[:, :, self.n_det:]
            rmax = self.series.max_rate_rad_s
            grid = np.linspace(-rmax, rmax, self.NOISE_GRID)
            nt = self.series.n_terms(rmax)
            g = real_form(np.tensordot(grid[:, None] ** np.arange(nt), coef[:nt], axes=1))  # (grid, rows, 6 R)
            d0 = np.sqrt((real_form(coef[0]) ** 2).sum(axis=1))  # the rows' norms at Omega = 0
            d0 = np.where(d0 > 0, d0, 1.0)
            stack = (g / d0[:, None]).reshape(-1, g.shape[2])
            lam, V = np.linalg.eigh(stack.T @ stack)  # right singular vectors: sv^2 = lam (ascending)
            r = max(1, int(np.count_nonzero(lam > self.NOISE_REL_FLOOR)))
            P = canonical_signs(V[:, ::-1][:, :r])
            got = self._basis_cache = (P, real_form(coef) @ P)
        return got

    @property
    def noise_rank(self) -> int:
        """Unit normals per period ``r`` (columns of the fixed basis; fixed per device)."""
        return self._basis()[0].shape[1]

    @property
    def noise_coef(self) -> np.ndarray:
        """Taylor coefficients ``L_n (n_points, rows_r, r)`` of the noise factor, real form."""
        return self._basis()[1]

    def noise_factor(self, om: float) -> np.ndarray:
        """``L (rows_r, noise_rank)``: the period's noise at rate ``om`` (rad/s) is ``L eta``, cached.

        Within the series ``L = sum_n om^n L_n`` (:attr:`noise_coef`); beyond it from the exact
        covariance's eigen-decomposition (its leading ``noise_rank`` directions).
        """
        L = self._noise.get(om)
        if L is None:
            if len(self._noise) > 64:
                self._noise.clear()
            if abs(om) <= self.series.max_rate_rad_s:
                nt = self.series.n_terms(abs(om))
                L = np.tensordot(om ** np.arange(nt), self.noise_coef[:nt], axes=1)
            else:
                L = self._eigen_factor(om)
            self._noise[om] = L
        return L

    #: truncation of the noise factor's series in a batch, relative to its leading term: an
    #: amplitude error ``e`` moves a covariance entry by ``<= 2 e`` of ``sigma_i sigma_j``, so 1e-10
    #: keeps it within the ``NOISE_REL_FLOOR`` = 1e-9 of the basis itself
    NOISE_SERIES_TOL = 1e-10

    def noise_n_terms(self, max_abs_rate_rad_s: float) -> int:
        """Terms of the noise factor's series for ``|Omega| <= max_abs_rate`` (to :attr:`NOISE_SERIES_TOL`)."""
        size = self.__dict__.get("_noise_size")
        if size is None:
            c = np.abs(self.noise_coef).reshape(self.noise_coef.shape[0], -1).max(axis=1)
            size = self._noise_size = c * self.series.max_rate_rad_s ** np.arange(len(c)) / c[0]
        q = max(float(max_abs_rate_rad_s), 1e-300) / self.series.max_rate_rad_s
        big = np.nonzero(size * q ** np.arange(len(size)) > self.NOISE_SERIES_TOL)[0]
        return int(min(len(size) // 2, (big[-1] + 2) if len(big) else 1))

    def _eigen_factor(self, om: float) -> np.ndarray:
        G = real_form(self.exact(om)[:, self.n_det:])
        S = G @ G.T
        d = np.sqrt(np.maximum(np.diag(S), 0.0))
        d_safe = np.where(d > 0, d, 1.0)
        lam, V = np.linalg.eigh(S / np.outer(d_safe, d_safe))  # ascending
        r = min(self.noise_rank, len(lam))
        L = d[:, None] * (canonical_signs(V[:, -r:]) * np.sqrt(np.maximum(lam[-r:], 0.0)))
        if r < self.noise_rank:
            L = np.concatenate([np.zeros((L.shape[0], self.noise_rank - r)), L], axis=1)
        return L

    def noise_rows(self, om: np.ndarray, eta: np.ndarray) -> np.ndarray:
        """The noise ``L(om_k) eta_k`` of every period, real form ``(N, rows_r)``.

        ``om (N,)`` rates (rad/s), ``eta (N, noise_rank)`` unit normals. Within the series one
        product ``eta . [L_n]`` and a sum over the powers; periods beyond it at their own rate.
        """
        n = len(om)
        outside = np.abs(om) > self.series.max_rate_rad_s
        inside = np.where(outside, 0.0, om)
        nt = self.noise_n_terms(float(np.abs(inside).max()) if n else 0.0)
        c = self.noise_coef[:nt]  # (nt, rows, r)
        y = (eta @ np.ascontiguousarray(np.moveaxis(c, 2, 0)).reshape(c.shape[2], -1)).reshape(n, nt, -1)
        pw = np.empty((n, nt))
        pw[:, 0] = 1.0
        for j in range(1, nt):
            np.multiply(pw[:, j - 1], inside, out=pw[:, j])
        w = np.einsum("nk,nkr->nr", pw, y)
        for k in np.nonzero(outside)[0]:
            w[k] = self.noise_factor(float(om[k])) @ eta[k]
        return w

    # ------------------------------------------------------------------ batches
    def powers(self, om: np.ndarray):
        """Rate powers ``(N, nt)`` for the series (0 where the exact map is used) and the out-of-series mask."""
        outside = np.abs(om) > self.series.max_rate_rad_s
        inside = np.where(outside, 0.0, om)
        nt = self.series.n_terms(float(np.abs(inside).max()) if len(om) else 0.0)
        pw = np.empty((nt, len(om)))
        pw[0] = 1.0
        for i in range(1, nt):
            np.multiply(pw[i - 1], inside, out=pw[i])
        return pw.T, outside

    def apply(self, om: np.ndarray, pw, outside, u: np.ndarray, cols: slice, rows: slice) -> np.ndarray:
        """``M(Omega_k)[rows, cols] u_k`` for every period (complex ``(N, n_rows)``).

        One GEMM: ``sum_n Omega_k^n M_n u_k = [Omega_k^n u_k]_{(n, c)} . [M_n]_{(n, c), r}``, the
        result's (re, im) interleaved (a complex view, no copy).
        """
        n, nt = pw.shape
        c0, c1, _ = cols.indices(self.series.coef.shape[2])
        key = (c0, c1, rows.start, rows.stop, nt)
        mats = self._gemm.get(key)
        if mats is None:
            mats = self._gemm[key] = interleave(self.series.coef[:nt, rows, c0:c1])
        x = np.empty((nt, u.shape[1], n))  # (n, c) rows, periods along the fast axis
        np.multiply(pw.T[:, None, :], u.T[None], out=x)
        y = (x.reshape(-1, n).T @ mats).view(complex)
        for k in np.nonzero(outside)[0]:
            y[k] = self.exact(float(om[k]))[rows, cols] @ u[k]
        return y


def interleave(blk: np.ndarray) -> np.ndarray:
    """Complex ``(m, rows, cols)`` as the real ``(m cols, 2 rows)`` right factor: row ``(n, c)``,
    columns ``(re, im)`` of each output row side by side (a product's result is viewable as complex)."""
    m, rows, cols = blk.shape
    return np.ascontiguousarray(np.swapaxes(blk, 1, 2)).reshape(m * cols, rows).view(float)
