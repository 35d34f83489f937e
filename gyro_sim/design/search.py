r"""Search of the paper's topology for a device that meets an ARW / bandwidth / range spec.

Physics of the trade-off
------------------------
The sense mode (modal mass ``M``, ``c = w M / Q``, receptance ``H_ss(w)``)
sees the Coriolis force ``2 gamma_c Omega w a_d`` (in phase with the drive
velocity; ``a_d`` drive amplitude, ``w`` drive frequency) and the Brownian
force of one-sided PSD ``S_F = 4 k_B T c``; both pass through ``H_ss``. The
pickoff adds a displacement noise ``n_x = C_n / (dC/dp)``,
``dC/dp = eps A / g^2`` (``C_n`` in F/sqrt(Hz)), seen through the mechanical
gain ``2 gamma_c w a_d |H_ss|``. The white rate noise (IEEE 952 ``N``,
``sigma_Allan(tau) = N / sqrt(tau)``) is, as the emulator computes it,

.. math::

    N^2 = \frac{S_F}{(2 \gamma_c w a_d)^2} + \frac{n_x^2}{(2 \gamma_c w a_d |H_{ss}|)^2}.

With ``gamma_c = gamma M`` (``gamma`` ~ 1) and
``|H_ss| = 1 / (M w^2 sqrt(4 D^2 + 1/Q^2))``, ``D = (w_s - w) / w`` the
relative mode split:

.. math::

    N_{th} = \frac{1}{\gamma a_d} \sqrt{\frac{k_B T}{M Q w}}, \qquad
    N_{pk} = \frac{C_n g^2 w \sqrt{4 D^2 + Q^{-2}}}{2 \gamma \varepsilon A a_d}.

So the thermomechanical floor falls with mass, Q, frequency and drive
amplitude; the pickoff term falls with electrode area and drive amplitude and
rises with the gap and the split (matched: ``~ w / Q``; split ``|Df| >> f / 2Q``:
``~ 2 pi |Df|``). ARW[deg/sqrt(h)] = N[rad/s/sqrt(Hz)] (180/pi) 60.

The other requirements pull the other way:

* **bandwidth.** Matched modes give one pole at ``f / (2 Q)``; a split
  ``|Df| >> f / 2Q`` gives a flat response up to about ``|Df|`` with a resonant
  peak there, which the rate LPF must tame (the peaking limit, +3 dB). Hence
  ``Q <~ f / (2 B)`` or ``|Df| >~ B`` — a lower Q or a larger pickoff term.
* **range.** The sense amplitude at full scale,
  ``a_s ~ a_d R / sqrt(Dw^2 + (w / 2Q)^2)``, and ``a_d`` itself must stay below
  the linearity limit ``lambda g`` (the emulator's validity domain).
* **pull-in.** The bias stays below 70 % of pull-in; it barely enters ``N``
  (it sets the drive force per volt), so it follows a rule
  (:func:`~gyro_sim.design.candidate.bias_rule_v`).

Scaling every length by ``s`` at fixed shape, Q, drive fraction and bias
fraction of pull-in: ``M ~ s^3``, ``w ~ 1/s``, ``a_d ~ s``, ``g ~ s``,
``A ~ s^2`` (``dC/dp`` and ``n_x`` unchanged), so **N ~ s^-2 exactly**, while every
frequency — ``w``, ``Df``, ``f / 2Q``, hence the mechanical bandwidth and the
range limit — goes as ``1/s``. Q is not fixed, though: it is each candidate's physical
damping (:mod:`gyro_sim.physics.damping`) at the spec's package pressure. In air the squeeze
film ``c ~ mu L W^3 / g^3 ~ s`` (continuum) gives ``Q = w M / c ~ s``, so the thermomechanical
term falls faster, ``~ s^-2.5``, and the gap, which enters ``c`` as ``g^-3``, becomes the knob
that trades the pickoff term (``~ g^2``) against the gas damping; in vacuum Q sits at the
thermoelastic/anchor floor and the law is ``s^-2`` again. The mode split is set by the body width alone in
this process (``J33 - J22 = M (a_M^2 - t^2) / 12``, :mod:`gyro_sim.design.limits`).

Method
------
1. **Scaled seeds.** A grid of shapes (slenderness ``L/t``, body length ``L_M/L``,
   body width ``a_M/t``, gap ``g/t``, with the spec's damping: physical, or the fixed Q)
   is evaluated with the real emulator at the Table-1 scale, then
   rescaled with ``s = sqrt(N_0 / N_target)`` onto the ARW target (the ``s^-2`` law; with
   the air film's ``s^-2.5`` this errs on the large, feasible side) and evaluated again
   (2 emulator builds per seed).
2. **Refinement.** From the best seeds (feasible: smallest footprint; else least
   violation), COBYLA (:func:`scipy.optimize.minimize`) minimises the footprint
   ``(L + L_M)(a_M + 2 g)`` over ``log`` of (``t, L, L_M, a_M, g``, drive
   fraction, LPF cutoff) within the box of
   :class:`~gyro_sim.design.limits.FabricationLimits`, every requirement of
   :data:`~gyro_sim.design.candidate.CONSTRAINTS` a constraint evaluated by
   the real emulator (:func:`~gyro_sim.design.candidate.evaluate`, ~25 ms); a last,
   finer COBYLA run (smaller trust region) polishes the best point found.
3. **Result.** The smallest feasible candidate ever evaluated that also passes
   with the exact preset configuration (3 axes, default fidelity, start-up
   calibration, the emulator's own ``bandwidth_hz``). If there is
   none, the requirement violated most at the least-violating candidate is
   the binding one; a last COBYLA run pushes that requirement as far as the
   others allow and reports how far it stays from the spec, with the limits
   that are active there (:class:`Infeasible`). If that run ends next to the
   feasible set (every requirement within 0.1 %: tight specs where several
   requirements bind at once, e.g. in vacuum), a last constrained run from there
   (``REPAIR_EVALS``) looks for a feasible candidate before giving up.
"""
from __future__ import annotations

import itertools
import math
import time
from dataclasses import dataclass, field

import numpy as np

from gyro_sim.design.candidate import (
    CONSTRAINTS,
    RAD_S_RTHZ_PER_DEG_RT_H,
    Candidate,
    DesignSpec,
    Evaluation,
    bias_rule_v,
    evaluate,
)
from gyro_sim.design.limits import LIMITS, FabricationLimits
from gyro_sim.design.record import scalar_figures
from gyro_sim.physics.params import DeviceParams
from gyro_sim.validation import ParameterError, UserError

__all__ = ["DesignResult", "Infeasible", "design", "SearchSpace"]

#: shapes of the seed grid: L/t, L_M/L, a_M/t, g/t
SEED_SLENDERNESS = (30.0, 100.0)
SEED_BODY_LENGTH = (0.1, 0.3)
SEED_BODY_WIDTH = (1.5, 4.0, 12.0)
SEED_GAP = (0.15, 0.5)
#: drive amplitude / gap of the seeds
SEED_DRIVE_FRACTION = 0.06
#: reference scale of the seeds (Table 1 layer, m)
SEED_LAYER_M = 5e-6


class Infeasible(UserError):
    """No candidate within the limits meets the spec; the message names the binding requirement."""

    def __init__(self, message: str, constraint: str, best: Evaluation | None = None, required=None, achieved=None):
        super().__init__(message)
        self.constraint = constraint
        self.best = best
        self.required = required
        self.achieved = achieved


@dataclass
class DesignResult:
    """The chosen candidate, its search evaluation, its verified figures and the search's book-keeping.

    ``figures`` are the axis-x scalars (SI) of ``GyroEmulator(config).figures()`` for the exact
    configuration the preset gives (:func:`verified_figures`).
    """

    candidate: Candidate
    evaluation: Evaluation
    spec: DesignSpec
    limits: FabricationLimits
    n_evaluations: int
    wall_s: float
    figures: dict
    history: list = field(default_factory=list, repr=False)


class SearchSpace:
    """Map between the unit cube ``u`` and candidates: log-uniform in each variable within the limits.

    Variables: layer ``t``, beam ``L``, body ``L_M`` and ``a_M``, gap ``g``, drive fraction and
    the LPF cutoff; the bias follows :func:`bias_rule_v`. Q is no variable: it is the physical
    damping of the candidate at the spec's package pressure, or the spec's fixed Q.
    """

    def __init__(self, spec: DesignSpec, limits: FabricationLimits = LIMITS):
        self.spec, self.limits = spec, limits
        lim = limits
        lpf_max = spec.lpf_max_hz()
        b = [("layer_thickness_m", lim.layer_min_m, lim.layer_max_m),
             ("beam_length_m", lim.beam_length_min_m, lim.beam_length_max_m),
             ("body_length_m", lim.body_length_min_m, lim.beam_length_max_m),
             ("body_width_m", lim.layer_min_m, lim.body_width_max_m),
             ("gap_m", lim.gap_min_m, lim.gap_max_m),
             ("drive_amplitude_fraction", lim.drive_fraction_min, lim.linearity_limit_fraction),
             ("lpf_cutoff_hz", min(0.5 * spec.bandwidth_hz, lpf_max), lpf_max)]
        self.names = [x[0] for x in b]
        self.lo = np.log([x[1] for x in b])
        self.hi = np.log([x[2] for x in b])

    def candidate(self, u) -> Candidate:
        """The candidate at ``u`` (clipped to the cube)."""
        x = np.exp(self.lo + np.clip(np.asarray(u, dtype=float), 0.0, 1.0) * (self.hi - self.lo))
        kw = dict(zip(self.names, (float(v) for v in x), strict=True))
        q = self.spec.quality_factor
        kw["quality_factor"] = None if q is None else float(q)
        kw["v_dc_v"] = 0.0
        c = Candidate(**kw)
        try:
            v = bias_rule_v(c.device(), self.limits)
        except ParameterError:
            v = self.limits.v_dc_min_v
        return c.replace(v_dc_v=v)

    def u_of(self, c: Candidate) -> np.ndarray:
        """The cube point of ``c`` (not clipped)."""
        x = np.log([getattr(c, n) for n in self.names])
        return (x - self.lo) / (self.hi - self.lo)

    def at_bounds(self, u, tol: float = 0.02) -> list[str]:
        """``'name min'`` / ``'name max'`` for each variable within ``tol`` of its bound."""
        u = np.asarray(u)
        out = []
        for n, ui in zip(self.names, u, strict=True):
            if ui <= tol:
                out.append(f"{n} min")
            elif ui >= 1 - tol:
                out.append(f"{n} max")
        return out


class _Book:
    """Cache of every evaluation (by cube point) and the best feasible / least violating so far."""

    def __init__(self, space: SearchSpace, max_evals: int):
        self.space, self.max_evals = space, max_evals
        self.cache: dict = {}
        self.history: list[Evaluation] = []

    def __call__(self, u) -> Evaluation:
        key = tuple(np.round(np.clip(np.asarray(u, dtype=float), 0.0, 1.0), 12))
        ev = self.cache.get(key)
        if ev is None:
            ev = evaluate(self.space.candidate(key), self.space.spec, self.space.limits)
            self.cache[key] = ev
            self.history.append(ev)
        return ev

    @property
    def exhausted(self) -> bool:
        return len(self.history) >= self.max_evals

    def best_feasible(self) -> Evaluation | None:
        ok = [e for e in self.history if e.feasible]
        return min(ok, key=lambda e: e.candidate.footprint_m2) if ok else None

    def least_violating(self) -> Evaluation:
        return min(self.history, key=lambda e: (e.total_violation, e.candidate.footprint_m2))


def _merit(ev: Evaluation) -> float:
    """Seed ranking: footprint when feasible, else a large penalty on the violation."""
    return math.log(ev.candidate.footprint_m2) + (0.0 if ev.feasible else 100.0 + 100.0 * ev.total_violation)


def _seed_candidates(space: SearchSpace) -> list[Candidate]:
    """The shape grid at the Table-1 scale (before rescaling onto the ARW target), the spec's damping."""
    spec = space.spec
    q = None if spec.quality_factor is None else float(spec.quality_factor)
    lpf = min(max(1.2 * spec.bandwidth_hz, 0.5 * spec.bandwidth_hz), spec.lpf_max_hz())
    t = SEED_LAYER_M
    out = []
    for sl, bl, bw, gp in itertools.product(SEED_SLENDERNESS, SEED_BODY_LENGTH, SEED_BODY_WIDTH, SEED_GAP):
        out.append(Candidate(layer_thickness_m=t, beam_length_m=sl * t, body_length_m=bl * sl * t,
                             body_width_m=bw * t, gap_m=gp * t, drive_amplitude_fraction=SEED_DRIVE_FRACTION,
                             quality_factor=q, lpf_cutoff_hz=lpf, v_dc_v=0.0))
    return out


def _rescale(c: Candidate, s: float, space: SearchSpace) -> Candidate:
    """``c`` with every length times ``s`` (clipped into the box through the cube) and the bias rule."""
    scaled = c.replace(layer_thickness_m=c.layer_thickness_m * s, beam_length_m=c.beam_length_m * s,
                       body_length_m=c.body_length_m * s, body_width_m=c.body_width_m * s, gap_m=c.gap_m * s)
    return space.candidate(space.u_of(scaled.replace(v_dc_v=1.0)))


def _seeds(book: _Book) -> list[np.ndarray]:
    """Evaluate the scaled seeds; return their cube points, best first."""
    space = book.space
    scored = []
    for c in _seed_candidates(space):
        if book.exhausted:
            break
        u0 = space.u_of(space.candidate(space.u_of(c.replace(v_dc_v=1.0))))
        ev0 = book(u0)
        n0 = ev0.figures.get("arw_rad_s_rthz")
        if n0 is None:
            scored.append((_merit(ev0), u0))
            continue
        s = math.sqrt(n0 / (0.97 * space.spec.arw_rad_s_rthz))  # N ~ s^-2, 3 % reserve
        u1 = np.clip(space.u_of(_rescale(c, s, space)), 0.0, 1.0)
        ev1 = book(u1)
        scored += [(_merit(ev0), u0), (_merit(ev1), u1)]
    scored.sort(key=lambda x: x[0])
    return [u for _, u in scored]


def _cobyla(book: _Book, u0, objective, constraint_names, maxiter: int, rhobeg: float = 0.15) -> None:
    """COBYLA from ``u0``: minimise ``objective(ev)`` subject to ``-violation <= 0`` of ``constraint_names``."""
    from scipy.optimize import minimize

    n = len(u0)
    budget = max(0, book.max_evals - len(book.history))
    if budget < n + 2:
        return

    def fun(u):
        return objective(book(u))

    def cons(u):
        ev = book(u)
        return np.array([-ev.violations[k] for k in constraint_names])

    minimize(fun, np.clip(u0, 0.0, 1.0), method="COBYLA", constraints=[{"type": "ineq", "fun": cons}],
             bounds=[(0.0, 1.0)] * n, options={"maxiter": min(maxiter, budget), "rhobeg": rhobeg, "tol": 1e-3})


def _describe(name: str, ev: Evaluation, spec: DesignSpec, limits: FabricationLimits) -> tuple[str, float, float]:
    """(text, required, achieved) of requirement ``name`` at ``ev``, in the CLI's units."""
    f = ev.figures
    if name == "arw" and "arw_rad_s_rthz" in f:
        a = f["arw_rad_s_rthz"] / RAD_S_RTHZ_PER_DEG_RT_H
        return (f"ARW {a:.4g} deg/sqrt(h) at best vs {spec.arw_deg_rt_h:.4g} required "
                f"({a / spec.arw_deg_rt_h:.3g}x too high)", spec.arw_deg_rt_h, a)
    if name == "bandwidth" and "bandwidth_hz" in f:
        return (f"bandwidth {f['bandwidth_hz']:.4g} Hz at best vs {spec.bandwidth_hz:.4g} Hz required "
                f"({spec.bandwidth_hz / f['bandwidth_hz']:.3g}x too low)", spec.bandwidth_hz, f["bandwidth_hz"])
    if name == "range" and "rate_limit_rad_s" in f:
        r = math.degrees(f["rate_limit_rad_s"])
        return (f"rate limit {r:.4g} deg/s at best vs +-{math.degrees(spec.range_rad_s):.4g} deg/s required "
                f"(set by {f['rate_limit_set_by']})", math.degrees(spec.range_rad_s), r)
    v = ev.violations.get(name, float("nan"))
    return (f"{CONSTRAINTS.get(name, name)}: violated by {math.exp(v) - 1:.3g} (relative) at best", 0.0, v)


#: evaluations of the diagnosis run (on top of ``max_evals``)
DIAGNOSE_EVALS = 150
#: the other requirements count as met in the diagnosis within this violation (0.1 %)
DIAGNOSE_TOL = 1e-3


def _diagnose(book: _Book) -> Infeasible:
    """The binding requirement of an infeasible spec, pushed as far as the others allow."""
    space, spec, lim = book.space, book.space.spec, book.space.limits
    worst = book.least_violating()
    name, _ = worst.worst()
    others = [k for k in CONSTRAINTS if k != name]
    u_best = space.u_of(worst.candidate)
    book.max_evals += DIAGNOSE_EVALS  # a last, bounded run on the binding requirement alone
    _cobyla(book, u_best, lambda ev: ev.violations[name], others, maxiter=DIAGNOSE_EVALS)
    ok = [e for e in book.history if all(e.violations[k] <= DIAGNOSE_TOL for k in others) and e.error is None]
    best = min(ok, key=lambda e: e.violations[name]) if ok else worst
    text, req, ach = _describe(name, best, spec, lim)
    active = space.at_bounds(space.u_of(best.candidate))
    active += [k for k in ("slenderness", "rigid_body", "trench_aspect", "pull_in", "v_ac", "linearity", "peaking",
                           "bandwidth", "range") if k != name and -0.02 <= best.violations.get(k, -1) <= 1e-9]
    q = f"the physical damping at {spec.package_pressure_pa:g} Pa" if spec.quality_factor is None else \
        f"Q = {spec.quality_factor:g} fixed"
    f = best.figures
    noise = ""
    if "arw_rad_s_rthz" in f:
        noise = (f"; ARW there {f['arw_rad_s_rthz'] / RAD_S_RTHZ_PER_DEG_RT_H:.3g} deg/sqrt(h) = thermomechanical "
                 f"{f['arw_thermomechanical_rad_s_rthz'] / RAD_S_RTHZ_PER_DEG_RT_H:.3g} (+) pickoff "
                 f"{f['arw_pickoff_rad_s_rthz'] / RAD_S_RTHZ_PER_DEG_RT_H:.3g}")
    if best.violations[name] <= 0 < best.total_violation:  # met where the others only nearly are
        other = max(others, key=lambda k: best.violations[k])
        text = (f"{name} can be met ({text.split(' at best')[0]}) but then {other} misses by "
                f"{math.exp(best.violations[other]) - 1:.2g} (relative)")
        name = other
    msg = (f"infeasible: {name} is binding — {text}, with {q} and the other requirements met (to 0.1 %) within "
           f"the fabrication limits" + (f"; active: {', '.join(active)}" if active else "") + noise)
    return Infeasible(msg, name, best, req, ach)


def design(spec: DesignSpec, limits: FabricationLimits = LIMITS, *, max_evals: int = 900,
           n_refine: int = 4, refine_iter: int = 150) -> DesignResult:
    """Smallest device of the paper's topology meeting ``spec`` within ``limits``.

    Parameters
    ----------
    spec : DesignSpec
        ARW (rad/s/sqrt(Hz)), bandwidth (Hz), range (rad/s), Q / package.
    limits : FabricationLimits
    max_evals : int
        Emulator evaluations at most (~25 ms each) for the seeds and the refinement.
    n_refine : int
        Seeds refined by COBYLA.
    refine_iter : int
        COBYLA iterations per refined seed at most.

    Returns
    -------
    DesignResult

    Raises
    ------
    Infeasible
        No candidate met every requirement; the message names the binding one and by how much.
    UserError
        The spec contradicts the package (``quality_factor`` above its Q cap) or the output rate.
    """
    t0 = time.perf_counter()
    if spec.quality_factor is not None and spec.quality_factor > limits.q_max(spec.vacuum):
        pkg = "vacuum" if spec.vacuum else "air (add --vacuum for a vacuum package)"
        raise UserError(f"--q {spec.quality_factor:g}: above the Q cap {limits.q_max(spec.vacuum):g} of {pkg}")
    if spec.bandwidth_hz > spec.lpf_max_hz():
        raise Infeasible(f"infeasible: bandwidth is binding — {spec.bandwidth_hz:g} Hz needs a rate filter above "
                         f"45 % of the {spec.output_rate_hz:g} Hz output rate ({spec.lpf_max_hz():g} Hz); "
                         "raise the output rate", "bandwidth", None, spec.bandwidth_hz, spec.lpf_max_hz())
    space = SearchSpace(spec, limits)
    book = _Book(space, max_evals)
    seeds = _seeds(book)
    footprint = lambda ev: math.log(ev.candidate.footprint_m2)  # noqa: E731
    for u0 in seeds[:n_refine]:
        _cobyla(book, u0, footprint, list(CONSTRAINTS), maxiter=refine_iter)
    start = book.best_feasible() or book.least_violating()
    _cobyla(book, space.u_of(start.candidate), footprint, list(CONSTRAINTS), maxiter=refine_iter, rhobeg=0.04)
    res = _verified_result(book, t0)
    if res is not None:
        return res
    diag = _diagnose(book)
    if diag.best is not None and diag.best.total_violation <= REPAIR_MAX_VIOLATION:
        # the diagnosis ended next to the feasible set (every requirement within 0.1 %): one more
        # constrained run from there usually crosses into it
        book.max_evals += REPAIR_EVALS
        _cobyla(book, space.u_of(diag.best.candidate), footprint, list(CONSTRAINTS), maxiter=REPAIR_EVALS,
                rhobeg=0.02)
        res = _verified_result(book, t0)
        if res is not None:
            return res
    raise diag


#: evaluations of the repair run from a nearly feasible diagnosis point
REPAIR_EVALS = 300
#: total violation (sum of log ratios) below which the diagnosis point counts as nearly feasible
REPAIR_MAX_VIOLATION = 0.01


def _verified_result(book: _Book, t0: float) -> DesignResult | None:
    """The smallest feasible candidate so far that also passes the exact preset configuration."""
    spec, limits = book.space.spec, book.space.limits
    ok = sorted((e for e in book.history if e.feasible), key=lambda e: e.candidate.footprint_m2)
    for ev in ok[:VERIFY_TRIES]:
        c = rounded(ev.candidate, limits)
        fig = verified_figures(c, spec, limits)
        if fig is not None:
            return DesignResult(c, evaluate(c, spec, limits), spec, limits, len(book.history),
                                time.perf_counter() - t0, fig, book.history)
    return None


def _round_sig(x: float, digits: int) -> float:
    return float(f"{x:.{digits - 1}e}")


def rounded(c: Candidate, limits: FabricationLimits = LIMITS) -> Candidate:
    """``c`` as it would be drawn and set: lengths on a 10 nm mask grid, a fixed Q to 3 digits, LPF to 0.01 Hz,
    drive fraction to 1e-4, and the bias rule again (to 0.01 V)."""
    def grid(x):
        return float(f"{round(x / 1e-8) * 1e-8:.10g}")

    r = c.replace(layer_thickness_m=grid(c.layer_thickness_m), beam_length_m=grid(c.beam_length_m),
                  body_length_m=grid(c.body_length_m), body_width_m=grid(c.body_width_m), gap_m=grid(c.gap_m),
                  quality_factor=None if c.quality_factor is None else _round_sig(c.quality_factor, 3),
                  lpf_cutoff_hz=round(c.lpf_cutoff_hz, 2),
                  drive_amplitude_fraction=round(c.drive_amplitude_fraction, 4))
    return r.replace(v_dc_v=round(bias_rule_v(r.device(), limits), 2))


#: feasible candidates (smallest first) checked with the exact preset configuration before giving up
VERIFY_TRIES = 5


def verified_figures(c: Candidate, spec: DesignSpec, limits: FabricationLimits = LIMITS) -> dict | None:
    """Figures of ``c`` from the configuration a preset would give (3 axes, default fidelity, calibrated).

    Returns the scalar figures (SI, axis x) when every requirement holds with the emulator's own
    :meth:`~gyro_sim.emulator.engine.GyroEmulator.bandwidth_hz`; ``None`` otherwise.
    """
    from gyro_sim.emulator.config import EmulatorConfig
    from gyro_sim.emulator.engine import GyroEmulator

    try:
        cfg = EmulatorConfig.make(device=c.device(), temperature_k=spec.temperature_k,
                                  **c.emulator_overrides(spec, limits))
        emu = GyroEmulator(cfg, seed=0)
    except ValueError:
        return None
    return check_figures(emu.figures(), spec, limits)


def check_figures(fig: dict, spec: DesignSpec, limits: FabricationLimits = LIMITS) -> dict | None:
    """Axis-x scalars of an emulator ``figures()`` dict if they meet ``spec``, else ``None``."""
    out = scalar_figures(fig)
    ok = (out["arw_physical_rad_s_rthz"] <= spec.arw_rad_s_rthz and out["bandwidth_hz"] >= spec.bandwidth_hz
          and out["rate_limit_rad_s"] >= spec.range_rad_s and out["measurement_range_rad_s"] >= spec.range_rad_s
          and out["pull_in_margin"] >= limits.pull_in_margin_min
          and out["amplitude_gap_ratio"] <= limits.linearity_limit_fraction and not fig["nonlinear_flag"])
    return out if ok else None


def table1_candidate() -> Candidate:
    """The paper's Table-1 device at the emulator's default operating point, as a :class:`Candidate`."""
    d = DeviceParams()
    return Candidate(layer_thickness_m=d.beam_thickness_m, beam_length_m=d.beam_length_m,
                     body_length_m=d.body_length_m, body_width_m=d.body_width_m, gap_m=d.gap_m,
                     drive_amplitude_fraction=0.05, quality_factor=200.0, lpf_cutoff_hz=50.0, v_dc_v=10.0)
