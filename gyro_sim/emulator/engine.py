r"""The gyroscope emulator, :class:`GyroEmulator`: models, drive, noise, integrator, readout, error model.

The default integrator steps once per output period (:mod:`gyro_sim.emulator.output_rate`,
:mod:`gyro_sim.emulator.closed_loop`); the carrier-resolved reference path is
:mod:`gyro_sim.emulator.carrier`. Both run the chain below.

Signal chain per sensing axis (one physical device each, vectorised over axes)::

    true rate --(held per period)--> 2-DOF drive/sense dynamics, exact modal solution
      ^ drive force F0 cos(theta) + thermomechanical force noise (both modes)
    sense displacement p(t) + pickoff noise --> mixer (I, Q) --> FIR decimator
      --> Butterworth LPF --> sample at period end --> x scale factor --> IEEE-952 error
      model (bias, ARW, ..., misalignment, range, quantisation) --> published rate

Conventions
-----------
* Right-hand rule about each sensing axis: a positive rate about +x makes the
  drive velocity ``+z`` produce a Coriolis force ``+y`` on the sense mode; the
  rate channel reference is in phase with that response, so a positive input
  gives a positive output.
* The rate is **held** over each output period (zero-order hold), the period
  boundary applying the exact impulse of the Euler (dOmega/dt) terms.
* ``t_s`` of a sample is the end of its period, relative to emulator start.

Noise
-----
Thermomechanical force noise has one-sided PSD ``S_F = 4 k_B T c`` on each
mode (``c = omega M / Q``). Only its content within +-f_mid/2 of the drive
frequency survives the demodulator (the FIR rejects the rest), so it is
synthesised there, carrier-resolved, as ``Re[(n_I + i n_Q) e^{i theta}]`` with
``n_I, n_Q`` held for one mid-rate interval and variance ``S_F f_mid`` each
(two-sided baseband PSD ``S_F`` each, which reproduces the one-sided ``S_F``
around the carrier). The pickoff noise is built the same way from its
displacement-equivalent density ``C_n / (dC/dp)``. The rate-equivalent
angle random walk (IEEE 952 ``N``, ``sigma_Allan(tau) = N / sqrt(tau)``) is
then ``N^2 = S_F / (2 gamma_c w a_d)^2 + n_x^2 / (2 gamma_c w a_d |H_ss|)^2``.
"""
from __future__ import annotations

import math

import numpy as np

from gyro_sim.emulator import dsp
from gyro_sim.emulator.blas_threads import single_blas_thread
from gyro_sim.emulator.carrier import CarrierPath
from gyro_sim.emulator.closed_loop import ClosedLoopIntegrator
from gyro_sim.emulator.config import EmulatorConfig
from gyro_sim.emulator.discretization import discretize
from gyro_sim.emulator.domain import rate_domain_rad_s
from gyro_sim.emulator.figures import compute_figures, sense_sidebands
from gyro_sim.emulator.output import EmulatorOutput, _OnePeriodOutput
from gyro_sim.emulator.output_rate import OutputRateIntegrator
from gyro_sim.emulator.readout import Demodulator
from gyro_sim.emulator.real_device import RealDevice
from gyro_sim.physics.damping import physical_operating_point
from gyro_sim.physics.dynamics import DRIVE, SENSE, GyroModel, OperatingPoint, build_model
from gyro_sim.physics.params import BOLTZMANN_J_K
from gyro_sim.validation import ParameterError, PullInError

__all__ = ["GyroEmulator", "EmulatorOutput"]

_AXES = "xyz"


class GyroEmulator(CarrierPath):
    """Emulator of ``n_axes`` gyroscope devices: the output-rate integrator by default, the carrier path as reference.

    Parameters
    ----------
    config : EmulatorConfig
    seed : int or numpy.random.SeedSequence
        One seed reproduces a run bit for bit. Independent child streams are
        spawned for: axis fabrication mismatch, thermomechanical noise (drive,
        sense), pickoff noise, and the IEEE-952 error model.
    """

    #: the run-time control loops (:mod:`gyro_sim.emulator.control_loops`), or None
    _loops = None

    def __init__(self, config: EmulatorConfig | None = None, seed=0, _calibrate: bool = True):
        self.config = cfg = config or EmulatorConfig()
        self.seed_sequence = seed if isinstance(seed, np.random.SeedSequence) else np.random.SeedSequence(seed)
        ss_mis, ss_td, ss_ts, ss_pk, ss_err = self.seed_sequence.spawn(5)
        self._rng_drive_noise = np.random.default_rng(ss_td)
        self._rng_sense_noise = np.random.default_rng(ss_ts)
        self._rng_pickoff = np.random.default_rng(ss_pk)
        a = self.n_axes = cfg.n_axes
        self.dt_s = cfg.dt_s

        # --- per-axis devices (optional fabrication mismatch) and models
        rng_mis = np.random.default_rng(ss_mis)
        self.devices = []
        for _ in range(a):
            d = cfg.device.at_temperature(cfg.temperature_k) if cfg.temperature_k > 0 else cfg.device  # at T
            if cfg.axis_mismatch_fraction > 0 and cfg.noise != "off":  # a seeded draw: off means off
                ew, et = rng_mis.normal(0.0, cfg.axis_mismatch_fraction, 2)
                d = d.replace(beam_width_m=d.beam_width_m * (1 + ew), beam_thickness_m=d.beam_thickness_m * (1 + et))
            self.devices.append(d)
        q = cfg.quality_factor
        self._op0 = OperatingPoint(v_dc_drive_v=cfg.drive_bias_v, v_dc_sense_v=cfg.sense_bias_v, v_ac_v=0.0,
                                   q_drive=q, q_sense=q, model=cfg.model)
        try:
            self._build_models(cfg)
        except PullInError as exc:  # named by the field that set that plane's bias (v_dc_v or its own)
            field = cfg.bias_field(getattr(exc, "plane", "drive"))
            raise PullInError(field, getattr(cfg, field), exc.reason) from None
        self.q_drive = np.array([m.op.q_drive for m in self.models])  # per axis (quality_factor, or physical)
        self.q_sense = np.array([m.op.q_sense for m in self.models])
        self.w_drive_resonance = np.array([m.natural_frequencies_rad_s()[DRIVE] for m in self.models])
        if cfg.drive_frequency_hz is not None:
            self.w_drive_nominal = np.full(a, 2 * np.pi * cfg.drive_frequency_hz)
        else:
            self.w_drive_nominal = self.w_drive_resonance.copy()
        self._slow = int(np.argmax(self.q_drive / self.w_drive_nominal))  # axis of the longest drive time constant

        # --- sampling: fs = f_out * R * D with at least samples_per_cycle per drive cycle
        ro = cfg.readout
        R = self.R = int(ro.mid_rate_factor)
        f_drive_max = float(self.w_drive_nominal.max() / (2 * np.pi)) * 1.01
        D = self.D = int(math.ceil(ro.samples_per_cycle * f_drive_max / (R * cfg.output_rate_hz)))
        self.h_s = cfg.dt_s / (R * D)
        self.fs_internal_hz = 1.0 / self.h_s
        self.f_mid_hz = R * cfg.output_rate_hz
        if ro.lpf_cutoff_hz >= self.f_mid_hz / 8:
            raise ParameterError("lpf_cutoff_hz", ro.lpf_cutoff_hz, f"must be < f_mid/8 = {self.f_mid_hz / 8:g} Hz")
        self.demod = Demodulator(a, D, R, int(ro.fir_taps_per_interval), self.fs_internal_hz, ro.lpf_order,
                                 ro.lpf_cutoff_hz)
        self._kD = np.arange(R * D).reshape(R, D) * self.h_s  # sample times within a period

        self._derive_noise_intensities(cfg)

        # --- drive electronics
        self._closed = cfg.drive_mode == "closed_loop"
        #: drive start-up time (s): 12 drive time constants 2Q/w (+0.1 s for the PLL/AGC to lock)
        self.startup_s = 12 * 2 * float(self.q_drive[self._slow]) / float(self.w_drive_nominal[self._slow]) + (
            0.1 if self._closed else 0.0
        )
        self._envelope = cfg.fidelity == "envelope"
        #: integrator actually used: the output-rate one is open loop only (the NCO frequency is fixed)
        self.fidelity = "carrier" if cfg.fidelity == "reference" else cfg.fidelity
        self._out_int = None
        self.reset_state()
        self._derive_readout_constants()
        #: the real device's errors: phase error, feedthrough, tone, the environment (issue 17)
        self._real = RealDevice(self)
        #: run-time mode matching / quadrature nulling (issue 18), or None
        self._loops = None
        if cfg.mode_matching != "off" or cfg.quadrature_nulling != "off":
            from gyro_sim.emulator.control_loops import ControlLoops

            self._loops = ControlLoops(self)
        self.nonlinear = self._check_linearity()
        self._derive_rate_domain()
        #: force-to-rebalance sense (:mod:`gyro_sim.emulator.ftr_sense`), or None (open-loop sense)
        self._ftr = None
        if cfg.sense_mode == "force_rebalance":
            from gyro_sim.emulator.ftr_sense import ForceRebalance

            self._ftr = ForceRebalance(self)
        self._out_int = self._build_output_integrator() if self.fidelity == "output" else None
        if self._loops is not None:  # the loops move the operating point: the environment's path
            self._real._enable_env()
        #: largest ``|omega|`` (rad/s) at which a new rate costs about what a held one does: the
        #: output-rate series serves rates up to here; beyond, each new rate needs exact period
        #: maps (milliseconds). Infinite for the other fidelities (their cost does not jump).
        self.fast_rate_limit_rad_s = (math.inf if self._out_int is None or self._closed
                                      else float(min(mp.series.max_rate_rad_s for mp in self._out_int.maps)))

        # --- error model (IEEE 952 terms) on the demodulated rate
        from gyro_sim.emulator.errors import ImuErrorModel

        self.error_model = ImuErrorModel(cfg.effective_errors(), n_axes=a, seed=ss_err, fs_hz=cfg.output_rate_hz)

        self._clip_only = self.error_model.clip_only
        self._f_drive_hz = self._w / (2 * np.pi)
        self._inv_w = 1.0 / self._w
        self.calibration = self._startup_calibration() if _calibrate else None

    def _derive_noise_intensities(self, cfg: EmulatorConfig) -> None:
        """Per-axis noise intensities: thermomechanical force PSD ``4 kT c`` (N^2/Hz per plane) and the
        pickoff's equivalent displacement noise (m/sqrt(Hz)), and their per-interval sigmas at ``f_mid``."""
        kT = BOLTZMANN_J_K * cfg.temperature_k
        damp = np.array([m.damping_n_s_m for m in self.models])  # (a, 2)
        on = cfg.thermomechanical_noise and cfg.physics_noise
        self.force_psd_n2_hz = 4.0 * kT * damp if on else np.zeros_like(damp)
        self._force_sigma = np.sqrt(self.force_psd_n2_hz * self.f_mid_hz)  # per quadrature, per interval
        dcdp = np.array([d.permittivity_f_m * d.electrode_area_m2 / (d.gap_m - m.statics[SENSE].com_m) ** 2
                         for d, m in zip(self.devices, self.models, strict=True)])  # F/m
        self.pickoff_dc_dp_f_m = dcdp
        self.pickoff_noise_m_rthz = (cfg.readout.pickoff_noise_f_rthz if cfg.physics_noise else 0.0) / dcdp
        self._pick_sigma = self.pickoff_noise_m_rthz * np.sqrt(self.f_mid_hz)
        self._noisy_force = bool(np.any(self._force_sigma))
        self._noisy_pickoff = bool(np.any(self._pick_sigma))

    def _build_models(self, cfg: EmulatorConfig) -> None:
        """Per-axis damping, V_AC and models at the operating point ``self._op0`` (each plane at its own bias)."""
        a = self.n_axes
        #: per axis (OperatingPoint with each plane's Q, (drive, sense) PlaneDamping) with damping_model='physical'
        self.damping = None if cfg.damping_model == "constant_q" else [physical_operating_point(
            d, self._op0, cfg.temperature_k, cfg.package_pressure_pa, cfg.anchor_q) for d in self.devices]
        ops0 = [self._op0] * a if self.damping is None else [o for o, _ in self.damping]
        # first pass without V_AC to find the drive force per volt, then the consistent V_AC
        models0 = [build_model(d, o) for d, o in zip(self.devices, ops0, strict=True)]
        gap = cfg.device.gap_m
        self.drive_target_m = cfg.drive_amplitude_fraction * gap
        wd0 = np.array([m.natural_frequencies_rad_s()[DRIVE] for m in models0])
        if cfg.v_ac_v is None:
            h_dd = np.array([abs(discretize(m, 0.0, 1e-6, 1, 1).receptance(w)[DRIVE, DRIVE])
                             for m, w in zip(models0, wd0, strict=True)])
            f0_needed = self.drive_target_m / h_dd
            v_ac = float(np.mean(f0_needed / np.array([m.drive_force_per_vac_n_v for m in models0])))
        else:
            v_ac = float(cfg.v_ac_v)
        self.v_ac_v = v_ac
        self.models: list[GyroModel] = [build_model(d, o.replace(v_ac_v=v_ac))
                                        for d, o in zip(self.devices, ops0, strict=True)]
        #: the models without the quadrature electrodes' common-mode softening (the environment's base)
        self._models_bare = self.models
        if cfg.mode_matching != "off" or cfg.quadrature_nulling != "off":
            from gyro_sim.emulator.control_loops import soften_models

            self.models = soften_models(cfg, self.devices, self.models)

    # ------------------------------------------------------------------ setup
    def reset_state(self):
        a = self.n_axes
        self.time_s = 0.0
        self._steps = 0
        self._z = np.zeros((a, 2), dtype=complex)
        self._theta = np.zeros(a)
        self._omega_prev = np.zeros(a)
        self._w = self.w_drive_nominal + (2 * np.pi * self.config.pll_start_offset_hz if self._closed else 0.0)
        self._f0 = np.array([m.drive_force_amplitude_n(self.v_ac_v) for m in self.models])
        self._f0_nominal = self._f0.copy()
        self._pll_int = np.zeros(a)
        self._M = np.array([m.M for m in self.models])
        self._cf_xs = np.array([m.centrifugal_kg * m.static_offset_m for m in self.models])  # (a, 2)
        self._xs = np.array([m.static_offset_m for m in self.models])
        self._coriolis = np.array([m.coriolis_kg for m in self.models])
        self._euler = np.array([-(1.0 / m.mass_kg)[:, None] * m.euler_kg for m in self.models])
        self._cur_stack = self._discretize_axes(np.zeros(a), np.arange(a))  # (a, ...) current per axis
        self._bcast = {}
        self._vp_last = self._cur_stack["Vp"].copy()
        self._ftr_state = None  # the FTR carrier reference's state (lazily, :mod:`gyro_sim.emulator.ftr_carrier`)
        self._disc0 = [discretize(m, 0.0, self.h_s, self.D, self.R) for m in self.models]
        self._disc = self._disc0
        self._jR1 = np.arange(self.R + 1, dtype=float)
        self._w_start = self._w.copy()
        self._k_pll = self.config.pll_lock_rate_1_s / (2 * self.q_drive / self.w_drive_nominal)
        if hasattr(self, "demod"):
            self.demod.reset()
        if getattr(self, "_out_int", None) is not None:
            self._out_int.reset()

    #: keep the carrier-rate sense signal of the last batch in ``last_samples`` (tests, debugging)
    keep_samples = False
    #: the force-to-rebalance sense (:mod:`gyro_sim.emulator.ftr_sense`), or None
    _ftr = None

    def state(self) -> np.ndarray:
        """Real dynamic state ``(q, p, q', p')`` per axis (m, m/s), measured from the static equilibrium."""
        if self._out_int is not None:
            return self._out_int.s.copy()
        return 2.0 * np.einsum("aij,aj->ai", self._vp_last, self._z).real

    def _derive_readout_constants(self):
        """Reference phase and scale factor from the model at the operating point (Omega = 0)."""
        a = self.n_axes
        self.phi_ref = np.zeros(a)
        self.drive_phase_model = np.zeros(a)
        self.h_ss_abs = np.zeros(a)
        self.scale_factor_model = np.zeros(a)
        for i, m in enumerate(self.models):
            w = self.w_drive_nominal[i]
            H = self._disc[i].receptance(w)
            phi_q = np.angle(H[DRIVE, DRIVE])  # drive displacement phase w.r.t. force
            phi_s = np.angle(H[SENSE, SENSE])  # sense path phase (force -> displacement)
            if self._closed:
                phi_q = -np.pi / 2  # the PLL holds the drive at resonance
            self.drive_phase_model[i] = phi_q
            self.phi_ref[i] = phi_q + np.pi / 2 + phi_s
            self.h_ss_abs[i] = abs(H[SENSE, SENSE])
            amp = self.drive_target_m if self._closed else abs(H[DRIVE, DRIVE]) * self._f0_nominal[i]
            self.scale_factor_model[i] = 1.0 / (2 * m.coriolis_kg * w * amp * self.h_ss_abs[i])
        self._ref_rot = np.exp(1j * self.phi_ref)
        self.scale_factor = self.scale_factor_model.copy()

    def _check_linearity(self) -> bool:
        cfg = self.config
        gap = cfg.device.gap_m
        a_d = np.array(
            [
                abs(self._disc[i].receptance(self.w_drive_nominal[i])[DRIVE, DRIVE]) * self._f0_nominal[i]
                for i in range(self.n_axes)
            ]
        )
        if self._closed:
            a_d = np.full(self.n_axes, self.drive_target_m)
        self.drive_amplitude_m = a_d
        rng = cfg.errors.measurement_range_rad_s or 35.0
        self.sense_amplitude_full_scale_m = rng / self.scale_factor_model
        ratio = float(max(a_d.max(), self.sense_amplitude_full_scale_m.max()) / gap)
        self.amplitude_gap_ratio = ratio
        if ratio > cfg.linearity_limit_fraction:
            msg = (
                f"drive amplitude {a_d.max() * 1e9:.1f} nm (V_AC = {self.v_ac_v:.4g} V) is "
                f"{ratio:.3g} of the {gap * 1e6:g} um gap, beyond the linearity limit "
                f"{cfg.linearity_limit_fraction:g}; lower v_ac_v / drive_amplitude_fraction or set allow_nonlinear"
            )
            if not cfg.allow_nonlinear:
                raise ParameterError(
                    "v_ac_v" if cfg.v_ac_v is not None else "drive_amplitude_fraction",
                    cfg.v_ac_v if cfg.v_ac_v is not None else cfg.drive_amplitude_fraction,
                    msg,
                )
            return True
        return False

    def _build_output_integrator(self):
        """The output-rate integrator (:mod:`~gyro_sim.emulator.output_rate`, closed loop:
        :mod:`~gyro_sim.emulator.closed_loop`) on this emulator's models, readout and noise."""
        cfg = self.config
        rho = max(4.0 * (cfg.errors.measurement_range_rad_s or 35.0), 100.0)  # the series serve |Omega| <= rho/2
        rng = self._rng_sense_noise if (self._noisy_force or self._noisy_pickoff) else None
        if self._ftr is not None:
            return self._ftr.output_integrator(self, rho, rng)
        if self._closed:
            off = abs(2 * np.pi * cfg.pll_start_offset_hz)
            loop = {
                "w_start": self._w_start.copy(),
                "k_pll": self._k_pll,
                "f0_start": self._f0_nominal.copy(),
                "target_m": self.drive_target_m,
                "agc_gain": cfg.agc_gain,
                "lock_phase_rad": cfg.lock_phase_tol_rad,
                "lock_amplitude_fraction": cfg.lock_amplitude_tol_fraction,
            }
            return ClosedLoopIntegrator(
                self.models,
                self.w_drive_nominal,
                self.h_s,
                self.D,
                self.R,
                self.demod,
                self.phi_ref,
                self._force_sigma,
                self._pick_sigma,
                loop=loop,
                rho_rad_s=rho,
                rho_w_rad_s=2.5 * max(off, 2 * np.pi * 5.0),
                rng=rng,
                **self._real.integrator_kwargs(True, rho, 2.5 * max(off, 2 * np.pi * 5.0)),
            )
        return OutputRateIntegrator(
            self.models,
            self.w_drive_nominal,
            self._f0_nominal,
            self.h_s,
            self.D,
            self.R,
            self.demod,
            self.phi_ref,
            self._force_sigma,
            self._pick_sigma,
            rho_rad_s=rho,
            rng=rng,
            **self._real.integrator_kwargs(False, rho),
        )

    def _derive_rate_domain(self):
        """Per-axis validity domain ``|Omega| <= rate_limit_rad_s`` (:mod:`gyro_sim.emulator.domain`)."""
        target = self.drive_target_m if self._closed else None
        doms = [
            rate_domain_rad_s(
                m,
                float(self.w_drive_nominal[i]),
                float(self._f0_nominal[i]),
                self.config.device.gap_m,
                self.config.linearity_limit_fraction,
                target,
            )
            for i, m in enumerate(self.models)
        ]
        self.rate_limit_rad_s = np.array([d["rate_limit_rad_s"] for d in doms])
        self.rate_stability_limit_rad_s = np.array([d["stability_limit_rad_s"] for d in doms])
        self.rate_limit_set_by = [d["limited_by"] for d in doms]

    def _startup_calibration(self, rate_rad_s: float = 1.0, settle_s: float | None = None):
        """Noise-free +-rate runs of a clone; returns measured/model scale-factor ratio per axis.

        The clone runs until the drive (time constant ``2 Q / w``), the sense mode and the rate filter
        have settled: ``max(0.2 s, 12 * 2Q/w + 20 / (2 pi f_lpf))`` by default.
        """
        if settle_s is None:
            tau_d = 2 * float(self.q_drive[self._slow]) / float(self.w_drive_nominal[self._slow])
            settle_s = max(0.2, 12 * tau_d + 20 / (2 * np.pi * self.config.readout.lpf_cutoff_hz))
        clone = GyroEmulator.__new__(GyroEmulator)
        clone.__dict__.update({k: v for k, v in self.__dict__.items() if k not in ("demod", "error_model")})
        if self._out_int is not None:
            clone._out_int = self._out_int.clone_noise_free()
        clone.demod = Demodulator(
            self.n_axes,
            self.D,
            self.R,
            self.demod.K,
            self.fs_internal_hz,
            self.config.readout.lpf_order,
            self.config.readout.lpf_cutoff_hz,
        )
        clone._noisy_force = clone._noisy_pickoff = False
        n = int(math.ceil(settle_s / self.dt_s))
        res = {}
        for sgn in (+1, -1):
            clone.reset_state()
            clone.demod.reset()
            w = np.full((n, self.n_axes), sgn * rate_rad_s)
            out = clone._run_physics(w)
            res[sgn] = out[0][-max(1, n // 5) :].mean(axis=0)  # rate_i in model scale
        measured_gain = (res[+1] - res[-1]) / (2 * rate_rad_s)
        return {
            "rate_rad_s": rate_rad_s,
            "settle_s": settle_s,
            "gain_ratio": measured_gain,
            "offset_rad_s": (res[+1] + res[-1]) / 2,
        }

    # -------------------------------------------------------------- stepping
    def run(self, omega_rad_s, temperature_k=None, acceleration_m_s2=None) -> EmulatorOutput:
        """Advance by ``len(omega_rad_s)`` output periods with the given held true rates.

        Parameters
        ----------
        omega_rad_s : array_like (n_steps, n_axes) or (n_axes,)
            True body rate about each sensing axis (rad/s), held over each period.
        temperature_k : float or array_like (n_steps,), optional
            Ambient temperature of each period (K); the device follows it through
            ``thermal_time_constant_s`` and the operating point is rebuilt within ``temperature_tol_k``
            (:mod:`gyro_sim.emulator.environment`). None: the last one given (initially ``temperature_k``
            of the configuration).
        acceleration_m_s2 : array_like (n_steps, 3) or (3,), optional
            Body-frame specific force of each period (m/s^2, what an accelerometer reads). None: the
            last one given (initially 0). Either argument given once makes every later call go
            through the environment.

        Returns
        -------
        EmulatorOutput
            Per period: sample times (s), the published rate and its pre-error-model
            value (rad/s), quadrature (rad/s), drive amplitude (m), phase (rad),
            frequency (Hz), lock and saturation flags.

        Examples
        --------
        Noise-free, one axis, 1 rad/s held for 1 s at 400 Hz: the start-up calibration
        makes the scale factor exact, so the settled output reads the input.

        >>> import numpy as np
        >>> cfg = EmulatorConfig.make(n_axes=1, thermomechanical_noise=False, pickoff_noise_f_rthz=0.0)
        >>> emu = GyroEmulator(cfg, seed=1)
        >>> out = emu.run(np.full((400, 1), 1.0))
        >>> float(out.t_s[-1]), round(float(out.rate_rad_s[-1, 0]), 4)
        (1.0, 1.0)

        Raises
        ------
        ValueError
            If any rate is NaN or infinite, or outside the validity domain
            ``|omega| <= rate_limit_rad_s`` of its axis (:mod:`gyro_sim.emulator.domain`);
            the state is left untouched.
        """
        if np.ndim(omega_rad_s) == 2 and len(omega_rad_s) > dsp.RECUR_BUDGET:
            dsp.batch_run()  # a batch run: scipy's C recursions (the node's calls are shorter, :mod:`.dsp`)
        with single_blas_thread():
            if self._real.wants(temperature_k, acceleration_m_s2):  # a vibration tone, or an environment
                return self._real.run(omega_rad_s, temperature_k, acceleration_m_s2)
            return self._run(omega_rad_s)

    def _run(self, omega_rad_s) -> EmulatorOutput:
        """:meth:`run` itself (inside :func:`~gyro_sim.emulator.blas_threads.single_blas_thread`)."""
        w = np.asarray(omega_rad_s, dtype=float)
        if (
            self._out_int is not None
            and not self._closed
            and w.shape == (1, self.n_axes)
            and self._clip_only
            and (np.abs(w[0]) <= self.rate_limit_rad_s).all()
        ):
            return self._run_one(w)  # the node's per-period call: same equations, fewer steps
        w = self._validated(w)
        return self._assemble(w, self._run_physics(w))

    def _validated(self, omega_rad_s) -> np.ndarray:
        """The rates as ``(n_steps, n_axes)``; ``ValueError`` (state untouched) as :meth:`run` says."""
        w = np.asarray(omega_rad_s, dtype=float)
        if w.ndim == 2 and w.shape[1] == self.n_axes and (np.abs(w) <= self.rate_limit_rad_s).all():
            return w  # finite (NaN fails the comparison) and within the domain: the checks below would pass
        if w.ndim == 1:
            w = w.reshape(1, -1) if w.size == self.n_axes else w.reshape(-1, 1)
        if w.ndim != 2 or w.shape[1] != self.n_axes:
            raise ValueError(f"omega_rad_s: expected shape (n_steps, {self.n_axes}), got {np.shape(omega_rad_s)}")
        bad = ~np.isfinite(w)
        if bad.any():
            k, ax = np.argwhere(bad)[0]
            raise ValueError(
                f"omega_rad_s[{k}, axis {_AXES[ax]}] = {w[k, ax]!r} is not finite; rejected, state unchanged"
            )
        over = np.abs(w) > self.rate_limit_rad_s[None, :]
        if over.any():
            k, ax = np.argwhere(over)[0]
            raise ValueError(
                f"omega_rad_s[{k}, axis {_AXES[ax]}] = {w[k, ax]:.6g} rad/s is outside the model's validity domain "
                f"|omega| <= {self.rate_limit_rad_s[ax]:.6g} rad/s (set by {self.rate_limit_set_by[ax]}); "
                "rejected, state unchanged"
            )
        return w

    def _assemble(self, w: np.ndarray, physics) -> EmulatorOutput:
        """The output of the periods ``w`` from the integrator's channels (error model applied, time advanced)."""
        rate_i, quad, amp, phase, freq, locked = physics
        n = w.shape[0]
        t = self.time_s + self.dt_s * np.arange(1, n + 1)
        published, saturated = self.error_model.apply_with_flags(rate_i, self.config.output_rate_hz)
        self.time_s = self.time_s + n * self.dt_s
        return EmulatorOutput(
            t_s=t,
            rate_rad_s=published,
            rate_i_rad_s=rate_i,
            quadrature_rad_s=quad,
            drive_amplitude_m=amp,
            drive_phase_rad=phase,
            drive_frequency_hz=freq,
            locked=locked,
            saturated=saturated,
            true_rate_rad_s=w.copy(),
            nonlinear=self.nonlinear,
        )

    #: output periods advanced together (bounds the carrier-rate arrays to ~10 MB)
    BATCH_STEPS = 64

    def _run_physics(self, w: np.ndarray, extra=None):
        """The integrator's channels over ``w``; ``extra (n, a, n_x)``: the real device's per-period inputs."""
        n, a = w.shape
        if self._out_int is not None:
            return self._run_output_rate(w, extra)
        if self._ftr is not None:
            return self._ftr.carrier.run(self, w, extra)
        out = np.empty((6, n, a))
        smax = 1 if self._closed else self.BATCH_STEPS  # the drive loops feed back every period
        for s0 in range(0, n, smax):
            s1 = min(n, s0 + smax)
            if extra is not None:  # constant forces, then the tone's phasor (Re, Im)
                self._env_cur = {"fc": extra[s0:s1, :, :2],
                                 "tone": extra[s0:s1, :, 2] + 1j * extra[s0:s1, :, 3] if extra.shape[2] > 2 else None}
            self._run_batch(w[s0:s1], out[:, s0:s1])
        self._env_cur = None
        rate_i, quad, amp, phase, freq, locked = out
        return rate_i, quad, amp, phase, freq, locked.astype(bool)

    def _run_one(self, w: np.ndarray) -> EmulatorOutput:
        """One period, output-rate fidelity, clip-only error model (validated by the caller).

        The drive pickoff figures (amplitude, phase, lock flag) and the quadrature are derived
        from the period-end state only when read (:class:`_OnePeriodOutput`).
        """
        bb, s_end, th_end = self._out_int.run(w)
        rate_i = self.scale_factor * bb.real
        published, saturated = self.error_model.clip(rate_i)
        self._steps += 1
        self.time_s = t = self.time_s + self.dt_s
        out = _OnePeriodOutput.__new__(_OnePeriodOutput)
        d = out.__dict__
        d["t_s"], d["rate_rad_s"], d["rate_i_rad_s"], d["saturated"] = np.array([t]), published, rate_i, saturated
        d["true_rate_rad_s"], d["nonlinear"], d["drive_frequency_hz"] = w.copy(), self.nonlinear, self._f_drive_hz[None]
        d["_bb"], d["_s_end"], d["_th_end"], d["_emu"] = bb, s_end[0], th_end[0], self
        return out

    #: output periods per call of the output-rate integrator: its work arrays (~0.7 MB for 3 axes) stay in cache
    OUTPUT_BATCH_STEPS = 1024

    def _run_output_rate(self, w: np.ndarray, extra=None):
        """Output-rate fidelity: exact period maps (:mod:`gyro_sim.emulator.output_rate`)."""
        n, a = w.shape
        if self._closed:
            bb, s_end, th_end, w_used, locked = self._out_int.run(w, extra)
            self._steps += n
            self._w, self._f0 = self._out_int.w.copy(), self._out_int.f0.copy()
            return self._channels(bb, s_end, th_end, w_used) + (w_used / (2 * np.pi), locked)
        if n == 1:  # a real device's tick: one period's rows (numpy's 1-D operations, ~5 us less than on (1, a))
            bb, s_end, th_end = self._out_int.run(w, extra)
            rate_i, quad, amp, phase = (x[None] for x in self._channels(bb[0], s_end[0], th_end[0], self._w))
        elif n <= self.OUTPUT_BATCH_STEPS:  # one call of the integrator
            rate_i, quad, amp, phase = self._channels(*self._out_int.run(w, extra), self._w)
        else:
            rate_i, quad, amp, phase = (np.empty((n, a)) for _ in range(4))
            for s0 in range(0, n, self.OUTPUT_BATCH_STEPS):
                s1 = min(n, s0 + self.OUTPUT_BATCH_STEPS)
                rate_i[s0:s1], quad[s0:s1], amp[s0:s1], phase[s0:s1] = self._channels(
                    *self._out_int.run(w[s0:s1], None if extra is None else extra[s0:s1]), self._w)
        self._steps += n
        freq = np.empty((n, a))
        freq[:] = self._w / (2 * np.pi)  # (np.broadcast_to and a copy took ~10 us of a ~150 us tick)
        locked = np.abs(amp / self.drive_amplitude_m - 1) < self.config.lock_amplitude_tol_fraction
        return rate_i, quad, amp, phase, freq, locked

    def _channels(self, bb, s_end, th_end, w_nco):
        """The in-phase and quadrature rate channels (rad/s) of the integrator's LPF outputs ``bb (n, a)`` and the
        drive pickoff's envelope amplitude (m) and phase (rad) from the period-end states ``s_end (n, a, 4)`` and
        carrier phases ``th_end (n, a)`` at the NCO frequencies ``w_nco`` (rad/s; ``(n, a)`` or ``(a,)``); one period's
        rows ``(a,)``, ``(a, 4)``, ``(a,)`` give ``(a,)``."""
        env = (s_end[..., DRIVE] - 1j * s_end[..., 2 + DRIVE] / w_nco) * np.exp(-1j * th_end)
        return self.scale_factor * bb.real, -self.scale_factor * bb.imag, np.abs(env), np.angle(env)

    # --------------------------------------------------------------- figures
    def rate_noise_density(self) -> dict:
        """Physically derived white rate noise (IEEE 952 N, rad/s/sqrt(Hz)) per axis."""
        cor = np.array([2 * m.coriolis_kg for m in self.models]) * self.w_drive_nominal * self.drive_amplitude_m
        n_thermo = np.sqrt(self.force_psd_n2_hz[:, SENSE]) / cor
        n_pick = self.pickoff_noise_m_rthz / (cor * self.h_ss_abs)
        return {"thermomechanical": n_thermo, "pickoff": n_pick, "total": np.hypot(n_thermo, n_pick)}

    def rate_transfer(self, f_hz) -> np.ndarray:
        """Rate-to-output transfer (complex, per axis) at baseband frequency ``f_hz`` (Hz).

        The Coriolis force of a rate at ``f`` has sidebands at ``w +- 2 pi f``;
        through the sense receptance (normalised at the carrier) and the
        in-phase demodulation this gives ``(h+ + conj(h-)) / 2``, times the
        Butterworth LPF. The FIR is flat (< 1e-4) over this band.
        """
        if self._ftr is not None:  # the force-to-rebalance loop (:mod:`gyro_sim.emulator.ftr_sense`)
            return self._ftr.rate_transfer(self, f_hz)
        hp, hm, hl = sense_sidebands(self, f_hz)
        return 0.5 * (hp + np.conj(hm)) * hl[:, None]

    def figures(self) -> dict:
        """Every configured and derived figure (SI, units in keys). Arrays are per axis (cached)."""
        if getattr(self, "_figures", None) is None:
            self._figures = self._compute_figures()
        return dict(self._figures)

    def _compute_figures(self) -> dict:
        fig = compute_figures(self)
        if self._ftr is not None:
            fig.update(self._ftr.figures(self, fig))
        return fig

    def bandwidth_hz(self) -> np.ndarray:
        """-3 dB bandwidth (Hz) of the rate-to-output transfer, per axis."""
        f = np.linspace(0.01, self.config.output_rate_hz / 2, 20000)
        T = np.abs(self.rate_transfer(f)) / np.abs(self.rate_transfer([0.0]))[0]
        out = np.empty(self.n_axes)
        for i in range(self.n_axes):
            below = np.nonzero(T[:, i] < 1 / np.sqrt(2))[0]
            out[i] = f[below[0]] if len(below) else np.nan
        return out
