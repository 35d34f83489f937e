r"""The force-to-rebalance sense in the emulator: gains per axis, both integrators, figures.

:class:`ForceRebalance` is built by :class:`~gyro_sim.emulator.engine.GyroEmulator` when
``sense_mode='force_rebalance'`` (the loop and its derivation: :mod:`gyro_sim.emulator.force_rebalance`).
It designs each axis' PI gains from the model at the operating point, sets the rate scale factor to
``1 / (2 gamma_c omega_d a_d)`` (rad/s per N), hands the output-rate fidelity its integrator
(:mod:`gyro_sim.emulator.ftr_integrator`) and the carrier fidelity its reference
(:mod:`gyro_sim.emulator.ftr_carrier`), and gives the figures that change with the loop: the rate
transfer and bandwidth, the exact published variance, the gains and the lock time.

With the closed-loop drive the output-rate integrator is :mod:`gyro_sim.emulator.ftr_closed_loop`
(the FTR map at each period's rate and NCO frequency). With the environment, a vibration tone or
quadrature nulling, the operating point moves (:mod:`gyro_sim.emulator.real_device`) and the maps of
each new point are FTR maps (:meth:`ForceRebalance.map_fn`) with the **gains kept as designed at
construction**: they are the chip's digital constants, so a split or Q that moves with temperature
leaves the pole cancellation imperfect, as in the electronics (the integral action still nulls the
sense tone: the scale factor stays ``2 gamma_c omega_d a_d`` at the drive's own amplitude and frequency).
Run-time mode matching is refused with FTR (:mod:`gyro_sim.emulator.config`): its pilot detector reads
the sense response's dependence on the split, which the rebalance force does not have at steady
state -- that independence is what FTR is for; match statically (``v_dc_sense_v`` from
``gyro-sim modes --match``) instead.

The rate transfer (a model figure; the emulated runs are exact) is the first-order loop with its
delay, ``T(s) = omega_c e^{-s T_d} / (s + omega_c e^{-s T_d})``, times the rate LPF.
"""
from __future__ import annotations

import math

import numpy as np

from gyro_sim.emulator.figures import NUMERICAL_FLOOR_FS, sense_sidebands
from gyro_sim.emulator.force_rebalance import check_bandwidth, design_gains, ftr_layout, ftr_period_maps
from gyro_sim.emulator.ftr_carrier import FtrCarrier
from gyro_sim.emulator.ftr_closed_loop import FtrClosedLoopIntegrator
from gyro_sim.emulator.ftr_integrator import FtrIntegrator, published_variance
from gyro_sim.emulator.period_map import RateFrequencySeries
from gyro_sim.validation import ParameterError

__all__ = ["ForceRebalance"]


class ForceRebalance:
    """FTR sense of one emulator (module docstring)."""

    def __init__(self, emu):
        cfg = emu.config
        real = emu._real
        if getattr(emu, "_loops", None) is not None and any(x is not None for x in emu._loops.mm):
            raise ParameterError("mode_matching", cfg.mode_matching, "not with sense_mode='force_rebalance' "
                                 "(the rebalance force does not depend on the split; match statically)")
        self.bandwidth_hz = float(cfg.ftr_bandwidth_hz)
        phase_err = real.phase_error_rad
        self.gains = []
        for i, m in enumerate(emu.models):
            g = design_gains(m, float(emu.w_drive_nominal[i]), float(emu.phi_ref[i]) - phase_err,
                             float(emu.drive_phase_model[i]) + math.pi / 2 + phase_err,
                             float(emu.drive_amplitude_m[i]), self.bandwidth_hz, float(cfg.ftr_integral_ratio),
                             emu.h_s, emu.D, emu.demod.K)
            self.gains.append(g)
        check_bandwidth(self.bandwidth_hz, emu.f_mid_hz, self.gains[0].delay_s)
        self.kappa = real.kappa.copy()
        emu.scale_factor = np.array([1.0 / g.scale_n_per_rad_s for g in self.gains])
        self.carrier = FtrCarrier(self.gains, self.kappa)
        self.emu = emu

    def map_fn(self, i: int, model, force_sigma, pick_sigma: float, kappa: float):
        """``fn(omegas, w=w_nominal)``: the exact FTR period maps of axis ``i``'s ``model`` (an operating
        point the environment or a loop moved to) with the construction's gains, reference and tone."""
        emu = self.emu
        dm = emu.demod
        tone = None if emu._tone is None else (emu._tone[0], emu._tone[1][i])
        fs = np.asarray(force_sigma, dtype=float)

        def fn(omegas, w=float(emu.w_drive_nominal[i])):
            return ftr_period_maps(model, omegas, w, emu.h_s, emu.D, emu.R, dm._h_blocks, dm._Gam_T, dm._out_u,
                                   float(emu.phi_ref[i]), fs, float(pick_sigma), self.gains[i],
                                   feedthrough_m_per_n=float(kappa), tone=tone)
        return fn

    def output_integrator(self, emu, rho_rad_s: float, rng, closed: bool | None = None):
        """The output-rate integrator of ``emu``: :class:`~gyro_sim.emulator.ftr_integrator.FtrIntegrator`
        (open-loop drive) or :class:`~gyro_sim.emulator.ftr_closed_loop.FtrClosedLoopIntegrator`."""
        closed = emu._closed if closed is None else closed
        if not closed:
            return FtrIntegrator(emu.models, emu.w_drive_nominal, emu._f0_nominal, emu.h_s, emu.D, emu.R, emu.demod,
                                 emu.phi_ref, emu._force_sigma, emu._pick_sigma, rho_rad_s, self.gains, self.kappa,
                                 rng=rng, tone=emu._tone)
        cfg = emu.config
        rho_w = 2.5 * max(abs(2 * np.pi * cfg.pll_start_offset_hz), 2 * np.pi * 5.0)
        loop = {"w_start": emu._w_start.copy(), "k_pll": emu._k_pll, "f0_start": emu._f0_nominal.copy(),
                "target_m": emu.drive_target_m, "agc_gain": cfg.agc_gain, "lock_phase_rad": cfg.lock_phase_tol_rad,
                "lock_amplitude_fraction": cfg.lock_amplitude_tol_fraction}
        shared = {}

        def fn_factory(i, m):
            key = (emu._real._dev_keys[i], None if emu._tone is None else tuple(emu._tone[1][i]))
            if key not in shared:
                fn = self.map_fn(i, m, emu._force_sigma[i], emu._pick_sigma[i], self.kappa[i])
                fn2 = (lambda om, w, fn=fn: fn(om, w))
                shared[key] = (fn2, RateFrequencySeries(fn2, float(emu.w_drive_nominal[i]), rho_rad_s, rho_w))
            return shared[key]
        lay = ftr_layout(emu.demod.K, emu.demod._n_iir, emu._tone is not None)
        return FtrClosedLoopIntegrator(emu.models, emu.w_drive_nominal, emu.h_s, emu.D, emu.R, emu.demod, emu.phi_ref,
                                       emu._force_sigma, emu._pick_sigma, loop=loop, rho_rad_s=rho_rad_s,
                                       rho_w_rad_s=rho_w, rng=rng, fn_factory=fn_factory, n_det=lay["n_det"], lay=lay)

    def status_values(self, emu) -> dict:
        """``/diagnostics`` values (strings): the mode, bandwidth, crossover, lock time and lock state (the
        drive's start-up and then the loop's 1 % settling time elapsed)."""
        lock = math.log(100.0) / min(g.omega_c_rad_s for g in self.gains)
        return {"sense_mode": "force_rebalance", "ftr_bandwidth_hz": f"{self.bandwidth_hz:g}",
                "ftr_crossover_hz": f"{min(g.omega_c_rad_s for g in self.gains) / (2 * math.pi):.4g}",
                "ftr_lock_time_s": f"{lock:.4g}", "ftr_locked": str(bool(emu.time_s >= emu.startup_s + lock))}

    def rate_transfer(self, emu, f_hz) -> np.ndarray:
        """Rate-to-output transfer (complex, per axis) at baseband ``f_hz`` (Hz): loop x LPF."""
        f = np.atleast_1d(np.asarray(f_hz, dtype=float))
        _, _, hl = sense_sidebands(emu, f)
        s = 2j * np.pi * f[:, None]
        wc = np.array([g.omega_c_rad_s for g in self.gains])[None]
        td = np.array([g.delay_s for g in self.gains])[None]
        lo = wc * np.exp(-s * td)
        return lo / (s + lo) * hl[:, None]

    def figures(self, emu, fig: dict) -> dict:
        """The figures that the loop changes (merged over :func:`~gyro_sim.emulator.figures.compute_figures`)."""
        integ = emu._out_int if isinstance(emu._out_int, FtrIntegrator) else None
        if integ is None and emu.config.physics_noise:  # at lock, the closed loop's map is the open loop's at w_0
            integ = self.output_integrator(emu, max(4.0 * (emu.config.errors.measurement_range_rad_s or 35.0), 100.0),
                                           None, closed=False)
        if emu.config.physics_noise and integ is not None:
            var_phys = np.array([published_variance(integ.maps[i], integ.lay, emu.demod, float(emu.w_drive_nominal[i]),
                                                    emu.dt_s, float(emu.scale_factor[i])) for i in range(emu.n_axes)])
        else:
            var_phys = np.zeros(emu.n_axes)
        var = var_phys + np.asarray(fig["rate_variance_error_model_rad2_s2"], dtype=float)
        floor = (NUMERICAL_FLOOR_FS * (emu.config.errors.measurement_range_rad_s or emu.rate_limit_rad_s)) ** 2
        wc = np.array([g.omega_c_rad_s for g in self.gains])
        return {
            "sense_mode": "force_rebalance",
            "ftr_bandwidth_hz": self.bandwidth_hz,
            "ftr_crossover_hz": wc / (2 * np.pi),
            "ftr_loop_delay_s": np.array([g.delay_s for g in self.gains]),
            "ftr_kp_abs_n_per_m": np.array([abs(g.kp) for g in self.gains]),
            "ftr_ki_abs_n_per_m_s": np.array([abs(g.ki) for g in self.gains]),
            "ftr_sense_pole_rad_s": np.array([[g.pole_rad_s.real, g.pole_rad_s.imag] for g in self.gains]),
            "ftr_scale_factor_n_per_rad_s": np.array([g.scale_n_per_rad_s for g in self.gains]),
            "ftr_lock_time_s": math.log(100.0) / wc,
            "ftr_sense_residual_time_constant_s": np.array([1.0 / g.pole_rad_s.real for g in self.gains]),
            "scale_factor_rad_s_per_n": emu.scale_factor,
            "rate_variance_physical_rad2_s2": var_phys,
            "rate_variance_rad2_s2": var,
            "published_variance_rad2_s2": np.maximum(var, floor),
        }
