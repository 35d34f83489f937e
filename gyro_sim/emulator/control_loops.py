r"""The run-time control loops of :class:`~gyro_sim.emulator.engine.GyroEmulator`: automatic mode matching
(:mod:`gyro_sim.emulator.mode_matching`) and quadrature nulling (:mod:`gyro_sim.emulator.quadrature_nulling`).

Both loops act on the operating point -- the sense bias and the electrodes' cross-stiffness are
coefficients of the mechanics, not inputs -- so they run as the temperature path does
(:mod:`gyro_sim.emulator.environment`): every ``loop_update_periods`` output periods (``N``, the update
window, counted from the emulator start, so one-period calls and batches see the same windows) the
loops read the window means of the demodulated rate and quadrature channels (before the IEEE-952
error model, as a chip's loops see them), update their commands, and the operating point is rebuilt
-- both integrators, state continuous (:meth:`RealDevice._rebuild
<gyro_sim.emulator.real_device.RealDevice._rebuild>`) -- when a command has moved by more than its
quantum from the built one (``mode_match_tol_hz``, ``quadrature_tol_rad_s``). Between rebuilds the
period maps are exact as ever; the output-rate and carrier paths run the same windows, read the same
channels and swap to the same models at the same period, so noise-free they agree to 1e-9 of full
scale (tested). Each axis has its own loops (its own device). The models of an operating point
are the environment's (temperature, acceleration) with the loops' actuators applied on top
(:meth:`ControlLoops.actuate`).

With mode matching on, its pilot (:mod:`gyro_sim.emulator.mode_matching`) alternates the quadrature
electrodes' cross-stiffness window by window (a rebuild at every window's end) and both loops update
at the end of each pilot pair (``2 N`` periods) from the two windows' means, each over the window's
second half (the first carries the switching transient through the sense mode and the rate filter).

Speculative batches (cost only; the outputs are those of the windows). Without the pilot, whole
windows run as one batch of the integrator (:attr:`ControlLoops.SPEC_WINDOWS_MIN` to
:attr:`ControlLoops.SPEC_WINDOWS`, ``sqrt(2 c G)`` for a running mean ``G`` of the windows between the commands'
moves: :meth:`ControlLoops._spec_done`) and the loops are updated after it window by window from its outputs; at
the first window whose update rebuilds, the batch is cut there: the closed-loop drive's integrator takes its state
at the cut from the batch's own record (:meth:`ClosedLoopIntegrator.cut_last_batch
<gyro_sim.emulator.closed_loop.ClosedLoopIntegrator.cut_last_batch>`); the others have their state, noise stream
and step count of the batch start restored and run the periods up to that window again -- the same inputs and
draws, so the same outputs as window by window -- before the rebuild. With the pilot and the closed-loop drive's
two-pass stepping, whole pairs run on the two pilot points' series (recorded as they were installed at the current
commands), switched window by window inside one batch (:func:`~gyro_sim.emulator.closed_loop_fast.run_two_pass`'s
schedule; the two points differ in their cross-stiffness only: no static offset, force per volt or noise moves
between them), cut at the first window whose commands move. Noise-free, a pilot run
equals the window-by-window one to 2e-17 rad/s and the carrier path to 1e-9 of full scale (tested).

Both loops together: the quadrature electrodes in common mode (:func:`electrodes_for`; the constant softening
built into the emulator's models from the start, :func:`soften_models`), the nulling first, reading the
pilot-referenced quadrature while the tuning's split is large (:meth:`ControlLoops._pilot_referenced`), and the
tuning once the nulling has locked (or saturated) (:mod:`gyro_sim.emulator.quadrature_nulling`).

Lock times (``lock_time_s``) are the end of the first window in which each loop's lock condition
holds (``|split estimate| < mode_match_lock_hz``; ``|quadrature| < quadrature_lock_tol_rad_s``).
"""
from __future__ import annotations

import numpy as np

from gyro_sim.emulator.closed_loop_fast import SpeculationAbort
from gyro_sim.emulator.mode_matching import ModeMatchingLoop, retuned
from gyro_sim.emulator.quadrature_nulling import QuadratureNullingLoop
from gyro_sim.physics.dynamics import DRIVE, SENSE
from gyro_sim.physics.quadrature_electrodes import QuadratureElectrodes, with_cross_correction

__all__ = ["ControlLoops", "electrodes_for", "soften_models", "PILOT_REF_MIN_TAN"]


#: the nulling reads the pilot-referenced quadrature only while the tuning's design slope predicts
#: ``|tan(delta)|`` above this: below, the plain Q reads ``cos^2(delta) > 0.92`` of the coupling (an integral
#: loop's gain within 8 %) and the division by the pilot's noisy difference is not worth it (Q = 200 in air:
#: the 8.5 Hz start split is tan(delta) = 0.1, never referenced)
PILOT_REF_MIN_TAN = 0.3


def electrodes_for(cfg, device) -> QuadratureElectrodes:
    """The quadrature electrodes of ``device`` with ``cfg``'s common-mode bias resolved: ``quadrature_common_bias_v``,
    or (None) ``V_max / sqrt(2)`` with both loops on, else one pair at a time
    (:mod:`gyro_sim.physics.quadrature_electrodes`)."""
    v_c = cfg.quadrature_common_bias_v
    if v_c is None:
        both = cfg.mode_matching == "auto" and cfg.quadrature_nulling == "on"
        v_c = cfg.quadrature_voltage_limit_v / np.sqrt(2.0) if both else 0.0
    return QuadratureElectrodes.for_device(device, cfg.quadrature_electrode_area_m2, cfg.quadrature_voltage_limit_v,
                                           float(v_c))


def soften_models(cfg, devices, models) -> list:
    """``models`` with the quadrature electrodes' constant common-mode softening (unchanged with one pair at a
    time): the emulator's construction models, before its drive and readout are designed on them. A softening
    beyond a plane's stiffness is refused naming ``quadrature_common_bias_v``."""
    out = []
    for d, m in zip(devices, models, strict=True):
        el = electrodes_for(cfg, d)
        el.check_softening(m)
        out.append(with_cross_correction(m, 0.0, el.softening_n_m))
    return out


class ControlLoops:
    """The loops of one emulator (module docstring); built after its readout constants, before its integrator."""

    def __init__(self, emu):
        cfg = emu.config
        self.emu = emu
        if cfg.loop_update_periods is None:  # >= 16 periods and 8 sense time constants 2 Q_s / w
            tau_s = float(np.max(2 * emu.q_sense / emu.w_drive_nominal))
            self.n = max(16, int(np.ceil(8 * tau_s / cfg.dt_s)))
        else:
            self.n = int(cfg.loop_update_periods)
        window = self.n * cfg.dt_s
        a = emu.n_axes
        self.mm = [None] * a
        self.qn = [None] * a
        #: per axis: the quadrature electrodes and their common-mode softening (N/m, None: one pair at a time)
        self.electrodes = [electrodes_for(cfg, d) for d in emu.devices]
        self.softening = [el.softening_n_m for el in self.electrodes]
        for i, m in enumerate(emu.models):
            w = float(emu.w_drive_nominal[i])
            if cfg.mode_matching == "auto":  # from the bare build (retuned rebuilds the plane), then softened
                self.mm[i] = ModeMatchingLoop(emu._real.base_models[i], w, cfg, window, self.softening[i])
                self.mm[i].design_readout(emu, i, nulled=cfg.quadrature_nulling == "on")
            if cfg.quadrature_nulling == "on":
                self.qn[i] = QuadratureNullingLoop(m, w, self.electrodes[i], cfg,
                                                   2 * window if self.mm[i] is not None else window)
        self.pilot = any(x is not None for x in self.mm)
        #: with the pilot, the first half of each window (its switching transient) is not averaged
        self.n_skip = self.n // 2 if self.pilot else 0
        #: the window means of the pilot's + window (I, Q), per axis
        self._plus = None
        self._moved = False
        self.count = 0
        self.sum_i = np.zeros(a)
        self.sum_q = np.zeros(a)
        self.rebuilds = 0
        self._actuated = {}
        self._pilot_pts = {}  # (commands, pilot sign) -> the installed series seen there
        self.lock_time_s = {"mode_matching": [None] * a, "quadrature_nulling": [None] * a}

    def actuate(self, i: int, model):
        """``model`` (axis ``i``'s at the environment's operating point) with the built sense bias and
        cross-stiffness correction."""
        k_q = 0.0
        v = self.mm[i].v_built if self.mm[i] is not None else None
        if self.mm[i] is not None:
            k_q = self.mm[i].k_pilot * self.pilot_sign()
        if self.qn[i] is not None:
            k_q += self.qn[i].k_built
        key = (i, id(model), v, k_q)  # the pilot's two points come back every pair: kept (with their model)
        got = self._actuated.get(key)
        if got is None or got[0] is not model:
            out = with_cross_correction(model if v is None else retuned(model, self.mm[i].plane, v), k_q,
                                        self.softening[i])
            if len(self._actuated) > 8 * self.emu.n_axes:
                self._actuated.clear()
            got = self._actuated[key] = (model, out)
        return got[1]

    def pilot_sign(self) -> float:
        """The pilot's sign in the current window: + in even windows, - in odd ones."""
        return 1.0 if (self.count // self.n) % 2 == 0 else -1.0

    #: update windows per speculative batch, at most and at first (module docstring: the length follows the windows
    #: between the commands' moves)
    SPEC_WINDOWS = 256
    SPEC_WINDOWS_MIN = 8
    #: a speculative batch's fixed cost in update windows' worth: its points, terms and LPF set-up, ~1 ms against
    #: ~0.1 ms a window of 3 axes with the pilot (a settled 10 s batch as 4 batches or 1: 28.1 / 25.1 ms)
    SPEC_COST_WINDOWS = 10.0
    #: the weight of the latest gap between moves in their running mean
    SPEC_GAP_WEIGHT = 0.25

    #: the next speculative batch's windows (:meth:`_spec_done`)
    _spec_len = SPEC_WINDOWS_MIN
    #: the running mean of the windows between the commands' moves, and the windows since the last
    _gap = float(SPEC_WINDOWS)
    _since = 0
    #: updates whose commands moved (a rebuild of the operating point; the pilot's toggles not counted)
    moves = 0

    def _spec_done(self) -> None:
        """The next speculative batch's windows, ``L = sqrt(2 c G)`` (Young's interval for checkpoints, J. W. Young,
        CACM 17:530, 1974): a batch of ``L`` windows does ``min(X, L)`` windows of work before the first move after
        ``X`` windows (mean ``G``: the running mean of the gaps, at least the windows since the last move) at the
        cost of ``c + L`` (``c``: :attr:`SPEC_COST_WINDOWS`); for ``c << L << G``, ``E[min(X, L)] ~ L - L^2 / 2G``
        and the work per cost is largest at ``L = sqrt(2 c G)``. Between :attr:`SPEC_WINDOWS_MIN` and
        :attr:`SPEC_WINDOWS`, even (pilot pairs)."""
        g = max(self._gap, float(self._since))
        length = int(np.sqrt(2.0 * self.SPEC_COST_WINDOWS * g))
        self._spec_len = min(self.SPEC_WINDOWS, max(self.SPEC_WINDOWS_MIN, length + length % 2))

    def _whole_window_end(self, i_mean, q_mean) -> bool:
        """A whole window of a speculative batch, its channel means given (:meth:`_whole_windows`): the window's end
        without the rebuild; returns whether the update asked for one. Such a batch starts at a window's start,
        where the running sums are zero (each window's end clears them), so these are the means
        :meth:`_window_end` would take: ``(0 + s) / n`` is ``s / n``."""
        self.count += self.n
        return self._update(i_mean, q_mean)

    #: the integrator's state that a speculative batch restores (those it has)
    _STATE = ("s", "x", "tail", "theta", "phase_base", "phase_j", "omega_prev", "f0", "w", "pll_int", "xi",
              "xc")  # xi, xc: FTR's; phase_base, phase_j: the open loop's carrier phase

    def run_physics(self, w: np.ndarray, extra=None, env=None):
        """``GyroEmulator._run_physics`` over ``w`` in update windows, the loops updated at each window's end
        (whole windows in speculative batches where the integrator allows: module docstring).

        ``env``: the environment's ``(temperatures, plane accelerations, tone)`` of the periods, from which
        ``extra`` was made (:meth:`RealDevice._extras <gyro_sim.emulator.real_device.RealDevice._extras>`):
        after a rebuild the rest of ``extra`` is made again, its thermal drift force from the rebuilt model
        (the stiffness the loops moved), as a call per period makes it."""
        emu = self.emu
        integ = emu._out_int
        n = w.shape[0]
        parts = []
        k = 0
        spec = hasattr(integ, "reset_period_state")
        pilot_spec = spec and self.pilot and getattr(integ, "two_pass", False)
        while k < n:
            built = self.rebuilds
            k += self._advance(w, extra, k, parts, spec, pilot_spec)
            if env is not None and self.rebuilds != built and k < n:
                extra[k:] = emu._real._extras(*(None if x is None else x[k:] for x in env))
        if len(parts) == 1:  # one window's part (the node's tick): its arrays as they are
            return parts[0]
        return tuple(np.concatenate([p[j] for p in parts]) for j in range(6))

    def _advance(self, w, extra, k: int, parts: list, spec: bool, pilot_spec: bool) -> int:
        """:meth:`run_physics`' periods from ``k``: a speculative batch where one applies, else the rest of the
        current window. Returns the periods done."""
        emu, integ, n = self.emu, self.emu._out_int, w.shape[0]
        m = min(self.n - self.count % self.n, n - k)
        if spec and not self.pilot and self.count % self.n == 0 and n - k >= 2 * self.n:
            return self._speculate(w, extra, k, parts)
        if pilot_spec and self.count % (2 * self.n) == 0 and n - k >= 4 * self.n:
            done = self._speculate_pilot(w, extra, k, parts)
            if done:
                return done
        part = emu._run_physics(w[k:k + m], None if extra is None else extra[k:k + m])
        # the series this window ran on (from the first rebuild on: the construction's point has no pilot), as at the
        # window's last period (a rented point's series bought inside the window; none is dropped before its end)
        if (pilot_spec and self.rebuilds and (self.count + m) % self.n == 0
                and all(x is not None for x in integ.series)):
            if len(self._pilot_pts) > 16:
                self._pilot_pts.clear()
            self._pilot_pts[(self._cmds(), self.pilot_sign())] = list(integ.series)
        parts.append(part)
        self._window_part(part, m)
        return m

    def _cmds(self) -> tuple:
        """The built commands of every axis (the operating point but the pilot's sign)."""
        return tuple((None if mm is None else mm.v_built, None if qn is None else qn.k_built)
                     for mm, qn in zip(self.mm, self.qn, strict=True))

    def _window_part(self, part, m: int, rebuild: bool = True) -> bool:
        """Account ``m`` periods' channels ``part`` to the current window; at its end, the loops' update and,
        if ``rebuild``, the rebuild it asks for (or the pilot's toggle). Returns whether the update asked
        for one (a command moved)."""
        j0 = self.count % self.n  # the window's index of the part's first period
        skip = max(0, self.n_skip - j0)  # the window's first periods carry the last change's transient
        if m == 1:  # a one-period part (the node's tick): its row is its sum
            if not skip:
                self.sum_i += part[0][0]
                self.sum_q += part[1][0]
        else:
            self.sum_i += part[0][skip:].sum(axis=0)
            self.sum_q += part[1][skip:].sum(axis=0)
        self.count += m
        return self._window_end(rebuild) if self.count % self.n == 0 else False

    def _window_end(self, rebuild: bool) -> bool:
        """A window's end: the loops' update from its sums, and if ``rebuild`` the rebuild it asks for (or the
        pilot's toggle). Returns whether the update asked for one."""
        n_avg = self.n - self.n_skip
        due = self._update(self.sum_i / n_avg, self.sum_q / n_avg)
        if (due or self.pilot) and rebuild:  # the pilot toggles every window
            self._rebuild(toggle=not due)
        self.sum_i[:] = 0.0
        self.sum_q[:] = 0.0
        return due

    def _whole_windows(self, part, windows: int):
        """The means of ``windows`` whole windows of ``part`` (from a window's start), all at once: ``(W, a)``
        for the rate and the quadrature channel, each window's first ``n_skip`` periods left out."""
        n, a = self.n, part[0].shape[1]
        return tuple(p[:windows * n].reshape(windows, n, a)[:, self.n_skip:].sum(axis=1) / (n - self.n_skip)
                     for p in part[:2])

    def _rebuild(self, toggle: bool = False) -> None:
        """The operating point at the loops' built commands; ``toggle``: only the pilot's sign moved (the
        closed-loop drive's integrator takes its other point's models and map functions alone:
        :meth:`RealDevice.toggle <gyro_sim.emulator.real_device.RealDevice.toggle>`)."""
        real = self.emu._real
        if not (toggle and real.toggle()):
            real._rebuild(real.t_built, real.a_built)
        self.rebuilds += 1

    def _snapshot(self):
        """A function restoring the integrator's state, noise stream and step count of now (and a rebuilt
        point's maps serving their exact maps, if the batch switched them to their series: one_period)."""
        emu, integ = self.emu, self.emu._out_int
        snap = {a: np.copy(getattr(integ, a)) for a in self._STATE if hasattr(integ, a)}
        rng = integ.rng.bit_generator.state if integ.rng is not None else None
        steps = emu._steps
        # a rebuilt point's switch from its exact maps to its series (:mod:`gyro_sim.emulator.one_period`)
        ser_max = getattr(integ, "_ser_max", None)
        flags = [(mp, mp.__dict__.get("use_series")) for mp in getattr(integ, "maps", ())]

        def restore():
            for a, v in snap.items():
                setattr(integ, a, v.copy() if v.ndim else v.item())  # phase_j: an int
            if "xi" in snap:  # the FTR integrator's s is a view of its carried state
                integ.s = integ.xi[:, :4]
            if rng is not None:
                integ.rng.bit_generator.state = rng
            emu._steps = steps
            if ser_max is not None and integ._ser_max != ser_max:  # the batch switched: back to the exact maps
                integ._ser_max = ser_max
                for mp, f in flags:
                    if f is None:
                        mp.__dict__.pop("use_series", None)
                    else:
                        mp.use_series = f
                integ._mat_cache = {k: v for k, v in integ._mat_cache.items()
                                    if k == "lpf" or (isinstance(k, tuple) and k[0] == "lpf_pow")}
                integ._one_key = None
                integ._one_ftr = {}
        return restore

    def _speculate(self, w, extra, k: int, parts: list) -> int:
        """Whole windows from period ``k`` in one batch, the loops updated after it window by window; at the
        first window whose update asks for a rebuild the batch is cut there (:meth:`_cut`: the integrator's state
        at the cut from the batch's record; without one, the state and noise stream of its start restored and the
        periods up to the cut run again: the same inputs and draws, the same outputs), then the rebuild. Returns
        the periods done."""
        emu = self.emu
        m = min(self._spec_len, (w.shape[0] - k) // self.n) * self.n
        restore, steps = self._snapshot(), emu._steps
        part = emu._run_physics(w[k:k + m], None if extra is None else extra[k:k + m])
        mi, mq = self._whole_windows(part, m // self.n)
        for j in range(m // self.n):
            if not self._whole_window_end(mi[j], mq[j]):
                continue
            e = (j + 1) * self.n
            self._spec_done()
            if e < m and not self._cut(e, m, steps):  # the model changes after window j: its periods again from
                restore()  # the batch start, then the rebuild
                part = emu._run_physics(w[k:k + e], None if extra is None else extra[k:k + e])
            self._rebuild()
            parts.append(tuple(p[:e] for p in part))
            return e
        self._spec_done()
        parts.append(part)
        return m

    def _speculate_pilot(self, w, extra, k: int, parts: list) -> int:
        """As :meth:`_speculate` with the pilot: whole pairs from a pair's start on the two pilot points'
        series (seen installed at these commands), switched window by window inside one two-pass batch
        (:func:`~gyro_sim.emulator.closed_loop_fast.run_two_pass`'s schedule: the points differ in their
        cross-stiffness only). Returns the periods done (0: not possible here, windows as before)."""
        emu, integ, n = self.emu, self.emu._out_int, self.n
        cmds = self._cmds()
        plus, minus = self._pilot_pts.get((cmds, 1.0)), self._pilot_pts.get((cmds, -1.0))
        if plus is None or minus is None:
            return 0
        wins = 2 * min(self._spec_len // 2, (w.shape[0] - k) // (2 * n))
        sched = [(j * n, plus if j % 2 == 0 else minus) for j in range(wins)]
        restore, steps = self._snapshot(), emu._steps

        def batch(e):
            integ._schedule = sched[:e // n]
            try:
                return emu._run_physics(w[k:k + e], None if extra is None else extra[k:k + e])
            finally:
                integ._schedule = None

        try:
            part = batch(wins * n)
        except SpeculationAbort:  # a period outside the series' reach: windows as before
            restore()
            return 0
        mi, mq = self._whole_windows(part, wins)
        for j in range(wins):
            moved = self._whole_window_end(mi[j], mq[j])
            if not moved and j < wins - 1:
                continue
            self._toggled(j if moved else wins)  # the pilot's toggles inside the batch
            e = (j + 1) * n
            self._spec_done()
            if moved:
                if e < wins * n and not self._cut(e, wins * n, steps):  # the commands move after window j: its
                    restore()  # periods again, then the rebuild
                    part = batch(e)
                self._rebuild()
            parts.append(tuple(p[:e] for p in part))
            return e
        return 0  # not reached

    def _cut(self, e: int, m: int, steps: int) -> bool:
        """A speculative batch of ``m`` periods cut after its first ``e`` without running them again, where the
        integrator can (:meth:`ClosedLoopIntegrator.cut_last_batch
        <gyro_sim.emulator.closed_loop.ClosedLoopIntegrator.cut_last_batch>`: the closed-loop drive's two-pass
        batches): its state at the cut from the batch's own record, the step count and drive figures with it.
        A cut at window ``j`` of 256 re-ran ``j`` windows: the matched and nulled device's settled 10 s batches
        ran 8600 periods for 4000 (``m`` up to :attr:`SPEC_WINDOWS` windows). False: the caller runs them again."""
        emu, integ = self.emu, self.emu._out_int
        cut = getattr(integ, "cut_last_batch", None)
        if cut is None or not cut(e, m):
            return False
        emu._steps = steps + e
        emu._w, emu._f0 = integ.w.copy(), integ.f0.copy()
        return True

    def _toggled(self, windows: int) -> None:
        """Count the pilot toggles a batch made by switching series (the windows' rebuilds)."""
        self.rebuilds += windows
        self.emu._real.rebuilds += windows

    def _update(self, i_mean: np.ndarray, q_mean: np.ndarray) -> bool:
        """The loops at a window's end (with the pilot: a pair's end, from both windows' means). The few numbers
        per axis as Python floats: the same IEEE arithmetic as numpy's on arrays of three, without an array
        operation's overhead for each (a settled 10 s batch makes 250 of these calls)."""
        i_mean, q_mean = i_mean.tolist(), q_mean.tolist()
        self._since += 1  # the windows between moves (_spec_done)
        di = dq = i_avg = None
        if self.pilot:
            if (self.count // self.n) % 2 == 1:  # the + window ended
                self._plus = (i_mean, q_mean)
                return False
            (ip, qp), self._plus = self._plus, None
            di = [a - b for a, b in zip(ip, i_mean, strict=True)]
            dq = [a - b for a, b in zip(qp, q_mean, strict=True)]
            i_avg = [0.5 * (a + b) for a, b in zip(ip, i_mean, strict=True)]
            q_mean = [0.5 * (a + b) for a, b in zip(qp, q_mean, strict=True)]
        emu = self.emu
        t = self.count * emu.config.dt_s
        #: no update during the drive start-up; the tuning also skips a pair that follows its own bias change
        #: (the step's transient through the sense mode and the rate filter reaches into it)
        started = t > emu.startup_s
        settled = started and not self._moved and t > emu.startup_s + 2 * self.n * emu.config.dt_s
        exact = [False] * emu.n_axes
        if self.pilot and settled:
            q_mean, exact = self._pilot_referenced(di, dq, i_avg, q_mean)
        rebuild = moved = False
        lock_mm, lock_qn = self.lock_time_s["mode_matching"], self.lock_time_s["quadrature_nulling"]
        for i in range(emu.n_axes):
            mm, qn = self.mm[i], self.qn[i]
            #: with nulling, the tuning waits for its lock: an uncancelled coupling of ~ a half-bandwidth (the
            #: skew's 1.8 at Q = 1e4) couples the modes and biases the detector (docs/PHYSICS.md)
            if mm is not None and settled and (qn is None or qn.saturated or lock_qn[i] is not None):
                r = mm.update(di[i], dq[i])
                rebuild, moved = rebuild or r, moved or r
                if mm.locked and lock_mm[i] is None:
                    lock_mm[i] = t
            if qn is not None and started:
                rebuild |= qn.update(q_mean[i], exact=exact[i])
                if qn.locked and lock_qn[i] is None:
                    lock_qn[i] = t
        self._moved = moved
        if rebuild:
            self.moves += 1
            self._gap += self.SPEC_GAP_WEIGHT * (self._since - self._gap)
            self._since = 0
        return rebuild

    def _pilot_referenced(self, di, dq, i_avg, q_avg) -> tuple:
        """The nulling loop's quadrature per axis against the pilot while the tuning acquires: the static coupling
        and the pilot reach the readout through the same ``H_ss``, so ``Q_c = dQ_ref F Re(z / dz)`` (``z = I + iQ``
        the pair's mean, ``dz`` the pilot's difference, ``dQ_ref F`` its matched reading; the rate, at 90 deg,
        drops out) reads the coupling's quadrature at any split, where the plain ``Q`` reads ``cos^2 delta`` of
        it and the rest in ``I`` (docs/PHYSICS.md). Tracking (noise) and without the tuning: the plain ``Q``.
        Returns the quadrature (rad/s) and where it is the pilot-referenced one, as lists per axis."""
        out = list(q_avg)
        exact = [False] * len(out)
        for i, mm in enumerate(self.mm):
            if mm is None or mm.tracking or self.qn[i] is None or self.qn[i].tracking:
                continue
            if abs(mm.predicted_tan_delta) < PILOT_REF_MIN_TAN:  # the plain Q reads > 0.92 of it: no noisy ratio
                continue
            dz = complex(di[i], dq[i])
            if dz != 0.0:
                out[i] = mm.dq_ref * mm.win_f * (complex(i_avg[i], q_avg[i]) / dz).real
                exact[i] = True
        return out, exact

    def split_hz(self) -> np.ndarray:
        """The built models' split ``f_sense - f_drive`` (Hz) per axis."""
        return np.array([np.diff(m.natural_frequencies_hz())[0] for m in self.emu.models])

    def status_values(self) -> dict:
        """The loops' state for ``/diagnostics`` (first axis): split, tuning voltage, correction, lock states."""
        m = self.emu.models[0]
        f = m.natural_frequencies_hz()
        out = {"mode_split_hz": f"{f[SENSE] - f[DRIVE]:+.4f}", "loop_rebuilds": str(self.rebuilds)}
        mm, qn = self.mm[0], self.qn[0]
        lt = self.lock_time_s
        if mm is not None:
            out.update({"tuning_voltage_v": f"{mm.v_built:.6f}", "mode_split_estimate_hz": f"{mm.split_est_hz:+.4f}",
                        "mode_match_locked": str(bool(mm.locked)),
                        "mode_match_lock_time_s": "-" if lt["mode_matching"][0] is None else
                        f"{lt['mode_matching'][0]:.4f}"})
        if qn is not None:
            out.update({"quadrature_correction_n_m": f"{qn.k_built:.6g}", "quadrature_voltage_v": f"{qn.voltage_v:.6f}",
                        "quadrature_residual_rad_s": f"{qn.q_mean:.6g}", "quadrature_locked": str(bool(qn.locked)),
                        "quadrature_saturated": str(bool(qn.saturated)),
                        "quadrature_common_bias_v": f"{self.electrodes[0].common_bias_v:.6f}",
                        "quadrature_lock_time_s": "-" if lt["quadrature_nulling"][0] is None else
                        f"{lt['quadrature_nulling'][0]:.4f}"})
        return out
