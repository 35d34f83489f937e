r"""The closed loop's period-map series at the operating points it stays at: bought or rented, at held rates.

:func:`~gyro_sim.emulator.closed_loop_fast.run_two_pass` steps every period on a series of the period map in the
rate and the NCO offset (:class:`~gyro_sim.emulator.period_map.RateFrequencySeries`). This module keeps the
series of a rebuilt operating point (:class:`SeriesCache`: exact maps rented per period until a series pays for
itself), the cheaper series of a held rate (:class:`HeldRateSeries`: 12 exact maps), and a bivariate series
seen at one held rate (:class:`HeldRateView`: no new maps; its own noise basis, 30 directions instead of 46
for the Table-1 device, :mod:`gyro_sim.emulator.closed_loop_noise`).
"""
from __future__ import annotations

import numpy as np

__all__ = ["SeriesCache", "HeldRateSeries", "HeldRateView", "held_view", "model_key", "VIEW_BUY_PERIODS"]


def model_key(model, *extra) -> bytes:
    """A key of everything a model's period maps depend on (its numbers, exactly) and ``extra``."""
    parts = [repr(model.op).encode(), repr(extra).encode()]
    for name in ("mass_kg", "stiffness_bending_n_m", "stiffness_electrostatic_n_m", "centrifugal_kg", "damping_n_s_m",
                 "euler_kg", "static_offset_m"):
        parts.append(np.asarray(getattr(model, name), dtype=float).tobytes())
    parts.append(np.array([model.coriolis_kg, model.drive_force_per_vac_n_v, model.stiffness_coupling_n_m]).tobytes())
    return b"|".join(parts)


class SeriesCache:
    r"""The bivariate series of the operating points a closed-loop run stays at (rent or buy).

    After a rebuild (:meth:`RealDevice._swap_closed <gyro_sim.emulator.real_device.RealDevice._swap_closed>`)
    each period's map is exact at its own rate and NCO frequency (one map per period and axis, ~0.6 ms;
    the "rent"). An operating point's :class:`~gyro_sim.emulator.period_map.RateFrequencySeries` costs
    ``16 x 16`` exact maps on its Cauchy circles, about :attr:`BUY_PERIODS` periods' worth (the "buy").
    The cache counts the periods each point has been rented for (over all its visits: the mode-matching
    pilot alternates between two points, like axes share a point, a temperature hold stays at one) and
    buys the series once they reach :attr:`BUY_PERIODS`: a point never costs more than twice its
    cheaper option (the ski-rental bound), a point used long is served by its series from then on, a
    point seen for a few periods (a temperature ramp's, a noisy loop's command) keeps the exact maps.
    A batch at a held rate (the loops' update windows at a held input) rents and buys the cheaper
    :class:`HeldRateSeries` of that rate instead (12 maps, after :attr:`HELD_BUY_PERIODS` periods at
    that rate: the same bound). At most :attr:`MAX` held-rate series (~0.4 MB each with noise) and
    :attr:`MAX_BIVARIATE` bivariate ones (~6 MB each: the pilot's two points on 3 axes and a command's move;
    4 thrashed under one-period calls, each point bought again every pilot pair) are kept, the least recently
    used out first (a settled loop's few built levels stay: :func:`~gyro_sim.emulator.mode_matching.built_level`).
    One-period calls (the node's tick, a new rate each) always rent the bivariate series: a held rate's would
    be bought per rate and never pay for itself.
    """

    MAX = 16
    MAX_BIVARIATE = 8
    #: rent counts kept (a count is a key's bytes and an int; cleared beyond: a long run's memory stays flat)
    MAX_RENTED = 4096
    #: periods of exact maps worth one series (~80 ms against ~0.6 ms per map, measured with the compiled steps of
    #: :mod:`~gyro_sim.emulator.period_map_kernel`; 0.2 s against ~1.6 ms before them)
    BUY_PERIODS = 128
    #: periods of exact maps worth one held rate's series (:attr:`HeldRateSeries.N_W` maps)
    HELD_BUY_PERIODS = 12

    def __init__(self):
        self.rented = {}
        self.series = {}
        self.held = {}

    def get(self, key: bytes, fn2, w0: float, rho_om: float, rho_w: float, periods: int = 0, held_om=None):
        """The key's series, after ``periods`` more periods rented at it; with the rate held at ``held_om``
        (rad/s) through them, the held rate's :class:`HeldRateSeries` from :attr:`HELD_BUY_PERIODS` on; None
        while it is rented."""
        from gyro_sim.emulator.period_map import RateFrequencySeries

        if len(self.rented) > self.MAX_RENTED:  # a week's temperature ramp: the counts of points long left
            self.rented.clear()
        got = self.series.get(key)
        if got is not None:
            self.series[key] = self.series.pop(key)  # the most recently used last: the first out is the least
            return got
        if held_om is not None:  # a held rate: its own series (rented by rate)
            hk = (key, float(held_om))
            got = self.held.get(hk)
            if got is not None:
                self.held[hk] = self.held.pop(hk)
            else:
                self.rented[hk] = self.rented.get(hk, 0) + int(periods)
                if self.rented[hk] < self.HELD_BUY_PERIODS:
                    return None
                if len(self.held) >= self.MAX:
                    self.held.pop(next(iter(self.held)))
                got = self.held[hk] = HeldRateSeries(fn2, float(held_om), w0, rho_w * HeldRateSeries.RHO_FRACTION)
            return got
        self.rented[key] = self.rented.get(key, 0) + int(periods)
        if self.rented[key] < self.BUY_PERIODS:
            return None
        if len(self.series) >= self.MAX_BIVARIATE:
            self.series.pop(next(iter(self.series)))
        got = self.series[key] = RateFrequencySeries(fn2, w0, rho_om, rho_w)
        return got


class _OneRate:
    """A series at one held rate ``held_om`` in the NCO offset ``d = w - w0``: ``coef (1, n_w, rows, cols)``, term
    sizes ``_size (n_w,)`` at ``|d| = max_dw_rad_s``; beyond (another rate, ``|d| > max_dw_rad_s``) ``_beyond``."""

    def terms(self, om_abs: float, dw_abs: float, tol: float = 1e-16):
        """``(1, n_w)`` terms for ``|d| <= dw_abs`` (the rule of ``RateFrequencySeries.terms``; ``om_abs``: the held
        rate's)."""
        q = max(dw_abs, 1e-300) / self.max_dw_rad_s
        big = np.nonzero(self._size * q ** np.arange(len(self._size)) > tol)[0]
        return 1, int(min(len(self._size) // 2 + 2, big.max() + 2)) if len(big) else 1

    def at(self, om: float, w: float, cols: slice = slice(None)) -> np.ndarray:
        d = w - self.w0
        if om != self.held_om or abs(d) > self.max_dw_rad_s:
            return self._beyond(om, w, cols)
        n2 = self.terms(0.0, abs(d))[1]
        return np.tensordot(d ** np.arange(n2), self.coef[0, :n2, :, cols], axes=1)


class HeldRateSeries(_OneRate):
    r"""The period map at one held rate ``Omega_h`` as a Taylor series in the NCO offset ``d = w - w0`` only:
    ``M(Omega_h, w0 + d) = sum_m C_m d^m``, the coefficients from ``n_w`` exact maps on the circle
    ``|d| = rho_w`` (Cauchy's integral as an FFT, as :class:`~gyro_sim.emulator.period_map.RateFrequencySeries`
    in its second variable; the map is entire in ``w``). It serves ``Omega = Omega_h`` exactly and
    ``|d| <= rho_w / 2``; at any other rate :meth:`at` gives the exact map. ``coef`` has the bivariate
    layout with one rate power, ``(1, n_w, rows, cols)``.

    The cache builds it from :attr:`N_W` = 12 maps on :attr:`RHO_FRACTION` = 1/4 of the closed loop's NCO
    radius (78.5 rad/s, a reach of 39 rad/s = 6.2 Hz for the Table-1 device, against a locked PLL's ~0.8 rad/s
    and the ~20 rad/s by which a tuning step moves the drive resonance away from it early in the acquisition):
    the same agreement with the exact maps as 16 maps on the full radius (2e-14 to 2e-13 of the map, their own
    rounding; tested to 1e-12), at 3/4 of the cost of a new operating point (the tuning loop's commands).
    8 maps leave 1e-11 on that radius and 6e-7 on the full one (aliasing); a reach of 9.8 rad/s sent the
    periods after a tuning step to their exact maps.
    """

    max_rate_rad_s = float("inf")
    #: exact maps per series, and its radius as a fraction of the closed loop's NCO radius (class docstring)
    N_W = 12
    RHO_FRACTION = 0.25

    def __init__(self, fn2, om_rad_s: float, w0_rad_s: float, rho_w_rad_s: float, n_w: int | None = None):
        n_w = self.N_W if n_w is None else int(n_w)
        self.fn2, self.held_om, self.w0 = fn2, float(om_rad_s), float(w0_rad_s)
        self.rho_w = float(rho_w_rad_s)
        z = self.rho_w * np.exp(2j * np.pi * np.arange(n_w) / n_w)
        if getattr(fn2, "vector_w", False):  # all n_w maps in one call (fast_period_maps: w per rate)
            vals = fn2(np.full(n_w, self.held_om), self.w0 + z)
        else:
            vals = np.stack([fn2(np.array([self.held_om]), self.w0 + dz)[0] for dz in z])  # (n_w, rows, cols)
        coef = np.fft.fft(vals, axis=0) / n_w  # the terms' sizes at |d| = rho_w
        size = np.abs(coef).reshape(n_w, -1).max(axis=1)
        coef *= (self.rho_w ** -np.arange(n_w, dtype=float)).reshape((n_w,) + (1,) * (coef.ndim - 1))
        self.coef = coef[None]
        self._size = size / size.max() * 0.5 ** np.arange(n_w)
        self.max_dw_rad_s = 0.5 * self.rho_w

    def _beyond(self, om: float, w: float, cols) -> np.ndarray:
        return self.fn2(np.array([om]), w)[0][:, cols]


class HeldRateView(_OneRate):
    r"""A bivariate series seen at one held rate ``Omega_h``: ``C_m = sum_n Omega_h^n C_nm``, so that
    ``M(Omega_h, w0 + d) = sum_m C_m d^m`` with the bivariate series' own coefficients (no new maps), in the layout
    of :class:`HeldRateSeries` (``coef (1, n_w, rows, cols)``, ``held_om``).

    What it changes is the noise basis (:mod:`gyro_sim.emulator.closed_loop_noise`): a series' basis spans its
    noise rows over its whole rate reach and the NCO box, 46 directions for the Table-1 device; at one rate it spans
    30. A batch at a held rate then draws 30 normals per period and axis, not 46, and its readout's noise product
    shrinks by as much -- the same covariance (to the basis' 1e-9), another stream. Its truncation rule is the
    bivariate one's at ``|Omega_h|``: ``_size[m] = max_n size_nm q_1^n`` (``q_1 = |Omega_h| / `` the rate reach),
    so ``size_m q_2^m > tol`` holds where some ``size_nm q_1^n q_2^m`` does (to rounding: the same numbers of
    terms as the bivariate rule at that rate, tested). At any other rate, or beyond
    the NCO reach, :meth:`at` is the bivariate series' own.

    A view costs ~0.3 ms (the coefficients over all ``n_om`` rate powers), its basis ~1.3 ms and its coefficient
    stacks about as much: ~2.5 ms in all, measured as a 10 s batch of 3 axes at a new held rate against one at the
    same rate. The batch saves ~1.5 us per period (3 axes: 24 -> 18 ms per 10 s), so a view pays for itself after
    ~1700 periods, and a run takes one only for a rate held that long (:data:`VIEW_BUY_PERIODS`, counted per
    rate: ski rental again, never more than twice the cheaper choice).
    """

    def __init__(self, base, om_rad_s: float):
        self.base, self.held_om, self.w0 = base, float(om_rad_s), base.w0
        n1 = base.coef.shape[0]
        pw = self.held_om ** np.arange(n1)
        self.coef = np.tensordot(pw, base.coef, axes=1)[None]  # (1, n_w, rows, cols)
        q1 = abs(self.held_om) / base.max_rate_rad_s
        self._size = (base._size * (q1 ** np.arange(n1))[:, None]).max(axis=0)
        self.max_rate_rad_s, self.max_dw_rad_s = base.max_rate_rad_s, base.max_dw_rad_s

    def _beyond(self, om: float, w: float, cols) -> np.ndarray:
        return self.base.at(om, w, cols)


#: periods a bivariate series must have run at one held rate before a batch there takes its
#: :class:`HeldRateView` (its class docstring: the view's cost in the normals it saves)
VIEW_BUY_PERIODS = 2048
#: held rates whose views (and periods) a series keeps (the least recently used out first)
VIEWS_KEPT = 4


def held_view(base, om_rad_s: float, periods: int):
    """The view of the bivariate series ``base`` at the held rate ``om_rad_s`` once ``periods`` more at it bring
    the rate's count to :data:`VIEW_BUY_PERIODS`, else None (the count kept on the series)."""
    views = base.__dict__.setdefault("_held_views", {})
    key = float(om_rad_s)
    got = views.pop(key, None)
    if got is None or isinstance(got, int):
        count = (got or 0) + int(periods)
        got = HeldRateView(base, key) if count >= VIEW_BUY_PERIODS else count
    views[key] = got  # the most recently used last
    while len(views) > VIEWS_KEPT:
        views.pop(next(iter(views)))
    return None if isinstance(got, int) else got
