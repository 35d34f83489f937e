r"""Period maps of one axis at any temperature of a window, by interpolation in the temperature.

A temperature ramp moves the operating point, and the emulator rebuilds its period maps every
``temperature_tol_k`` (:mod:`gyro_sim.emulator.environment`): over -40..85 degC, 5000 times. An exact
map costs a millisecond or more (:mod:`gyro_sim.emulator.period_map_fast`); this module makes a
rebuild cost tens of microseconds.

The map ``M(Omega; T)`` of a held rate is an entire function of the model's stiffness, damping and
forcing, and those are analytic in ``T`` (:mod:`gyro_sim.emulator.operating_point`). On a window of
``2 W`` (``W`` = :attr:`ThermalMapTable.HALF_WIDTH_K` = 10 K) the exact maps at ``n`` = 10 Chebyshev
temperatures are interpolated (barycentric formula). The map depends on ``T`` through the modes'
frequency shift (~1 Hz/K) over one period ``T_s``: ``M ~ e^{i dw(T) t}``, ``t <= T_s``, whose Chebyshev
coefficients on the window fall like ``(dw(W) T_s / 2)^k / k!`` with ``dw(W) T_s = 2 pi 10 Hz 2.5 ms
= 0.16``: ten nodes leave ``~3e-18``, far below rounding (tested against exact maps: 1e-12). The
damping, forcing and static point move with ``T`` through the material and gas laws (powers of ``T``,
smooth on 20 K), which the same nodes resolve alike. (The window was 10 K wide; 20 K halves the windows
a -40..85 degC ramp builds, each 10 node models and their maps.)

Noise: the noise columns ``G(T)`` interpolate like the rest, so every ``G(T)`` of the window lies in the
span of the nodes' rows, and one orthonormal basis ``P_w`` of that span turns the noise factor
``L(T) = G(T) P_w`` into the same interpolation of the nodes' ``L_j``. For a changing rate the nodes
are whole Taylor series in the rate (32 maps each), their coefficients interpolated likewise.

``P_w`` is one function of the window: the exact maps of three of its nodes
(:attr:`ThermalMapTable.NOISE_NODES`: both ends and the middle) at :attr:`ThermalMapTable.NOISE_GRID`
rates of ``[-rho/2, rho/2]``, stacked (as :class:`~gyro_sim.emulator.axis_maps.AxisMaps` takes one
over rates, capped at the device's noise rank; :func:`~gyro_sim.emulator.axis_maps.grid_noise_basis`).
A held rate's factor (``G_j(Omega) P_w`` of the nodes' exact maps) and the series' (``G_{j,n} P_w``)
then agree to rounding, so a period draws the same noise from the same normals whether it runs in a
batch or a one-period call, before or after the window's series exists. (Before, a held rate took a
basis of its own rate's node maps and the series one of the series' grid: two factors, two noises for
the same draws.) Beyond the series a held rate keeps a basis of its own rate's node maps.
"""
from __future__ import annotations

import math

import numpy as np

from gyro_sim.emulator.axis_maps import AxisMaps, canonical_signs, grid_noise_basis, real_form
from gyro_sim.emulator.period_map import RateSeries

__all__ = ["ThermalMapTable", "ThermalAxisMaps", "barycentric_weights"]


def barycentric_weights(nodes: np.ndarray, x: float) -> np.ndarray:
    """Weights ``c`` with ``f(x) = sum_j c_j f(x_j)`` for the Chebyshev points of the first kind ``nodes``."""
    n = len(nodes)
    w = (-1.0) ** np.arange(n) * np.sin((2 * np.arange(n) + 1) * np.pi / (2 * n))
    d = x - nodes
    hit = np.nonzero(d == 0.0)[0]
    if len(hit):
        c = np.zeros(n)
        c[hit[0]] = 1.0
        return c
    c = w / d
    return c / c.sum()


def _weights_many(nodes: np.ndarray, xs: np.ndarray) -> np.ndarray:
    """:func:`barycentric_weights` of every ``xs (m,)``: ``(m, n)``."""
    n = len(nodes)
    w = (-1.0) ** np.arange(n) * np.sin((2 * np.arange(n) + 1) * np.pi / (2 * n))
    d = np.asarray(xs, dtype=float)[:, None] - nodes[None, :]
    hit = d == 0.0
    with np.errstate(divide="ignore", invalid="ignore"):
        c = w[None, :] / d
    rows = hit.any(axis=1)
    c[rows] = hit[rows].astype(float)
    return c / c.sum(axis=1, keepdims=True)


_LAST_WEIGHTS: list = [None]  # (key, groups) of the last window_weights call


def window_weights(Ts) -> list:
    """``[(k, indices into Ts, weights (m, n))]``: the temperatures ``Ts`` grouped by window ``k`` with their
    barycentric weights on its nodes. The same for every table (the nodes are a function of ``k``), so
    the last call's answer is kept: an epoch batch asks once per axis and per kind of term."""
    Ts = np.ascontiguousarray(Ts, dtype=float)
    key = Ts.tobytes()
    last = _LAST_WEIGHTS[0]
    if last is not None and last[0] == key:
        return last[1]
    ks = np.floor(Ts / (2 * ThermalMapTable.HALF_WIDTH_K) + 0.5).astype(int)  # window_index, vectorised
    out = []
    for k in np.unique(ks):
        idx = np.nonzero(ks == k)[0]
        out.append((int(k), idx, _weights_many(ThermalMapTable.window_nodes(int(k)), Ts[idx])))
    _LAST_WEIGHTS[0] = (key, out)
    return out


class _SeriesAt:
    """A :class:`~gyro_sim.emulator.period_map.RateSeries` with given coefficients (an interpolated one)."""

    def __init__(self, like: RateSeries, coef: np.ndarray, size: np.ndarray):
        self.rho_rad_s, self.max_rate_rad_s, self.n_points = like.rho_rad_s, like.max_rate_rad_s, like.n_points
        self.coef = coef
        self._size = size

    n_terms = RateSeries.n_terms


class ThermalMapTable:
    """Exact period maps of one axis over temperature windows (module docstring).

    Parameters
    ----------
    make_fn : callable
        ``make_fn(temperature_k) -> (fn, terms)``: the period-map function ``fn(omegas)`` of the axis'
        device at that temperature (its model, noise sigmas, feedthrough and tone there) and a vector of
        its operating point's smooth terms, interpolated alike (:meth:`terms_many`).
    rho_rad_s : float
        Rate contour radius of the series.
    noise_rank : int
        Columns of the noise factor (the device's, fixed).
    noisy : bool
        Whether the maps carry the noise columns.
    """

    HALF_WIDTH_K = 10.0
    NODES = 10

    def __init__(self, make_fn, rho_rad_s: float, noise_rank: int, noisy: bool):
        self.make_fn = make_fn
        self.rho = float(rho_rad_s)
        self.rank = int(noise_rank)
        self.noisy = bool(noisy)
        self._win: dict[int, dict] = {}

    @classmethod
    def window_index(cls, T: float) -> int:
        """The window ``k`` of ``T`` (K): ``[2 W k - W, 2 W k + W)``."""
        return int(math.floor(T / (2 * cls.HALF_WIDTH_K) + 0.5))

    @classmethod
    def window_nodes(cls, k: int) -> np.ndarray:
        """The Chebyshev temperatures (K) of window ``k``: the same for every table."""
        n = cls.NODES
        return 2 * cls.HALF_WIDTH_K * k + cls.HALF_WIDTH_K * np.cos((2 * np.arange(n) + 1) * np.pi / (2 * n))

    def _window(self, T: float) -> dict:
        return self._window_at(self.window_index(T))

    def _window_at(self, k: int) -> dict:
        got = self._win.get(k)
        if got is None:
            nodes = self.window_nodes(k)
            if len(self._win) > 16:
                self._win.clear()
            made = [self.make_fn(float(t)) for t in nodes]
            got = self._win[k] = {"nodes": nodes, "fns": [f for f, _ in made], "terms": np.array([v for _, v in made]),
                                  "held": {}, "series": None}
        return got

    def _held_nodes(self, win: dict, om: float, n_det: int):
        """The window's node maps ``(n, rows, cols)`` at rate ``om`` and their noise factors (or None), cached."""
        got = win["held"].get(om)
        if got is None:
            if len(win["held"]) > 64:
                win["held"].clear()
            maps = np.stack([fn(np.array([om]))[0] for fn in win["fns"]])  # (n, rows, cols)
            Ls = None
            if self.noisy:
                G = real_form(maps[:, :, n_det:])  # (n, rows_r, 6 R)
                Ls = G @ (self._window_basis(win, n_det) if abs(om) <= 0.5 * self.rho else self._basis(G))
            got = win["held"][om] = (maps, Ls)
        return got

    def held(self, T: float, om: float, n_det: int):
        """``(M, L)`` at rate ``om`` and temperature ``T``: the map (rows, cols) and the noise factor
        ``(rows_r, rank)`` (None noise-free)."""
        win = self._window(T)
        maps, Ls = self._held_nodes(win, om, n_det)
        c = barycentric_weights(win["nodes"], float(T))
        M = (c @ maps.reshape(len(c), -1)).reshape(maps.shape[1:])
        return M, (None if Ls is None else (c @ Ls.reshape(len(c), -1)).reshape(Ls.shape[1:]))

    def _groups(self, Ts: np.ndarray) -> list:
        """``[(indices into Ts, barycentric weights (m, n), window)]`` of the temperatures ``Ts``."""
        return [(idx, c, self._window_at(k)) for k, idx, c in window_weights(Ts)]

    def held_many(self, Ts, om: float, n_det: int):
        """:meth:`held` at every temperature of ``Ts (m,)``: ``M (m, rows, cols)``, ``L (m, rows_r, rank)`` or None."""
        Ts = np.asarray(Ts, dtype=float)
        M = L = None
        for idx, c, win in self._groups(Ts):
            maps, Ls = self._held_nodes(win, om, n_det)
            Mi = (c @ maps.reshape(len(win["nodes"]), -1)).reshape((len(idx),) + maps.shape[1:])
            if M is None:
                M = np.empty((len(Ts),) + maps.shape[1:], dtype=complex)
                L = None if Ls is None else np.empty((len(Ts),) + Ls.shape[1:])
            M[idx] = Mi
            if Ls is not None:
                L[idx] = (c @ Ls.reshape(len(win["nodes"]), -1)).reshape((len(idx),) + Ls.shape[1:])
        return M, L

    def terms_many(self, Ts) -> np.ndarray:
        """The operating point's terms (``make_fn``'s vector) at every temperature of ``Ts``: ``(m, k)``."""
        Ts = np.asarray(Ts, dtype=float)
        out = None
        for idx, c, win in self._groups(Ts):
            v = c @ win["terms"]
            if out is None:
                out = np.empty((len(Ts), v.shape[1]))
            out[idx] = v
        return out

    def _basis(self, G: np.ndarray) -> np.ndarray:
        """``P_w (6 R, rank)``: the leading right singular vectors of the stacked, row-normalised
        ``G (m, rows_r, 6 R)``."""
        d0 = np.sqrt((G[0] ** 2).sum(axis=1))
        d0 = np.where(d0 > 0, d0, 1.0)
        stack = (G / d0[None, :, None]).reshape(-1, G.shape[2])
        lam, V = np.linalg.eigh(stack.T @ stack)
        return canonical_signs(V[:, ::-1][:, :self.rank])

    #: rates of the nodes' exact maps that fix a window's noise basis (``-rho/2, 0, rho/2``; module docstring):
    #: the window's covariance is reproduced to ~4e-10 of ``sigma_i sigma_j``, set by the rank cap (5 or 11
    #: rates: the same)
    NOISE_GRID = 3
    #: the nodes whose exact maps at those rates fix the basis: the window's two end nodes and a middle one
    #: (module docstring). Its span is the rank-capped span of all ten nodes' to the same ~4e-10 (the
    #: noise rows move smoothly with ``T``); 3 nodes instead of 10 make a window's basis cost 9 exact maps,
    #: not 30, which was a tenth of an all-effects run over a temperature ramp
    NOISE_NODES = (0, 4, 9)

    def _window_basis(self, win: dict, n_det: int) -> np.ndarray:
        """``P_w (6 R, rank)`` of a window (module docstring), cached: one function of its nodes."""
        key = ("P", n_det)
        P = win.get(key)
        if P is None:
            grid = np.linspace(-0.5 * self.rho, 0.5 * self.rho, self.NOISE_GRID)  # the middle rate is 0
            fns = [win["fns"][j] for j in self.NOISE_NODES]
            G = np.stack([real_form(fn(grid)[:, :, n_det:]) for fn in fns])  # (nodes, grid, rows_r, 6 R)
            P = win[key] = grid_noise_basis(G, G[0, self.NOISE_GRID // 2], self.rank)
        return P

    def has_series(self, T: float) -> bool:
        """Whether the window of ``T`` has its Taylor series already (then a new rate costs a sum)."""
        win = self._win.get(self.window_index(T))
        return win is not None and win["series"] is not None

    def series(self, T: float, n_det: int):
        """``(series, noise_coef)`` at ``T``: the interpolated Taylor series in the rate and its noise factor's."""
        win = self._window(T)
        if win["series"] is None:
            sers = [RateSeries(fn, self.rho) for fn in win["fns"]]
            coef = np.stack([s.coef for s in sers])  # (n, n_points, rows, cols)
            size = np.max([s._size for s in sers], axis=0)
            Lc = None
            if self.noisy:  # the window's basis, as a held rate's
                Lc = real_form(coef[:, :, :, n_det:]) @ self._window_basis(win, n_det)  # (n, n_points, rows_r, rank)
            win["series"] = (sers[0], coef, size, Lc)
        like, coef, size, Lc = win["series"]
        c = barycentric_weights(win["nodes"], float(T))
        ser = _SeriesAt(like, (c @ coef.reshape(len(c), -1)).reshape(coef.shape[1:]), size)
        return ser, (None if Lc is None else (c @ Lc.reshape(len(c), -1)).reshape(Lc.shape[1:]))


class ThermalAxisMaps(AxisMaps):
    """The maps of one axis at one temperature, served by a :class:`ThermalMapTable`: a held rate's map
    and noise factor interpolated at once, the Taylor series (and its noise factor) when a changing
    rate asks for them; the interface of :class:`~gyro_sim.emulator.axis_maps.AxisMaps`."""

    def __init__(self, table: ThermalMapTable, temperature_k: float, n_det: int, noise_rank: int, n_rows: int):
        self.table, self.T, self._rho = table, float(temperature_k), table.rho
        self.n_det, self._rank, self.n_rows = int(n_det), int(noise_rank), int(n_rows)
        self._exact, self._noise, self._gemm = {}, {}, {}
        self._held_noise = {}  # the held rates' interpolated noise factors (the series' are in _noise)
        self._series = self._ncoef = None
        self.fn = None

    @property
    def series(self):
        if self._series is None:
            self._series, self._ncoef = self.table.series(self.T, self.n_det)
        return self._series

    @property
    def noise_rank(self) -> int:
        return self._rank

    def _basis(self):
        _ = self.series
        return None, self._ncoef

    def exact(self, om: float) -> np.ndarray:
        m = self._exact.get(om)
        if m is None:
            if len(self._exact) > 256:
                self._exact.clear()
                self._held_noise.clear()
            m, self._held_noise[om] = self.table.held(self.T, om, self.n_det)
            self._exact[om] = m
        return m

    #: set by the integrator at the first rate change since the rebuild (:mod:`gyro_sim.emulator.one_period`,
    #: "Rebuilt operating points")
    use_series = False

    def _serial(self) -> bool:
        """Serve from the Taylor series: switched to it, or its window has it (a new rate then costs a sum,
        not ten exact maps)."""
        return self.use_series or self.table.has_series(self.T)

    @property
    def serves_exact(self) -> bool:
        return not self._serial()

    def at(self, om: float) -> np.ndarray:
        return AxisMaps.at(self, om) if self._serial() else self.exact(om)

    def noise_factor(self, om: float) -> np.ndarray:
        if self._serial() and abs(om) <= self.series.max_rate_rad_s:
            return AxisMaps.noise_factor(self, om)
        if om not in self._held_noise:
            self.exact(om)
        return self._held_noise[om]

    _eigen_factor = noise_factor
