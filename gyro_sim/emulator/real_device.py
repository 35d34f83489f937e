r"""The real device's errors in the emulator: wiring them into both integrators, and running with an environment.

Each error comes from the physics (derivations in the modules named):

* **quadrature**: a skewed cross-section's elastic cross-stiffness ``k_vw`` in the model's 2x2 ``K``
  (:mod:`gyro_sim.physics.cross_section`); both integrators take the full ``K``;
* **demodulation phase error** ``phi`` (``readout.demod_phase_error_rad``): the electronics' I/Q
  reference sits at ``phi_I + phi`` while the scale factor and reference were designed for ``phi_I``.
  The baseband ``2 gamma_c w a_d |H_ss| (Omega + i Omega_q)`` read through ``e^{-i phi}`` gives the
  rate channel ``Omega cos(phi) + Omega_q sin(phi)``: a bias ``Omega_q sin(phi)`` and a scale factor
  ``cos(phi)`` (:mod:`gyro_sim.emulator.error_sources`);
* **electrical feedthrough** ``C_ft`` (``readout.feedthrough_capacitance_f``): the drive voltage
  ``V_AC cos(theta)`` puts the charge ``C_ft V_AC cos(theta)`` on the sense node, which the charge
  amplifier reads as ``V_s (dC/dp) p``: the equivalent sense displacement ``x_ft = C_ft V_AC / (V_s
  dC/dp)``, in phase with the drive voltage (the DC part of the drive voltage moves no charge through
  an AC-coupled amplifier). With ``V_AC = F_0 / (dF/dV_AC)`` it is ``kappa F~``,
  ``kappa = C_ft / (V_s (dC/dp) dF/dV_AC)`` (m/N): linear in the drive force, so the AGC's force in
  closed loop carries it (:mod:`gyro_sim.emulator.period_map_fast`, :mod:`gyro_sim.emulator.carrier`);
* **temperature** and **linear acceleration**, the environment: the operating point at the device
  temperature and the quasi-static specific force (:mod:`gyro_sim.emulator.operating_point`), rebuilt
  within stated tolerances with the state continuous, and per period the inertial load and the
  static point's drift (:mod:`gyro_sim.emulator.environment`); a **vibration tone** as two more
  exact inputs of every period.

Every error defaults to zero; with none configured and no environment given to ``run`` the emulator
takes exactly today's code paths (tested bit for bit). With a static error (skew, phase error,
feedthrough, tone) the output-rate integrator's maps come from :func:`fast_period_maps
<gyro_sim.emulator.period_map_fast.fast_period_maps>`. Once the environment is active, each
``run`` is cut at the periods where the operating point is rebuilt; both integrators are handed the
same per-period inputs (constant forces, the tone's phasor) and swap to the same operating point at
the same period, so noise-free they agree to 1e-9 of full scale with every error on (tested).
The readout electronics (reference phase, scale factor) stay as calibrated at construction: a
temperature or g-load that moves the device moves its bias and scale factor.
"""
from __future__ import annotations

import math

import numpy as np

from gyro_sim.emulator.axis_maps import AxisMaps, grid_noise_basis, real_form
from gyro_sim.emulator.environment import ThermalLag, ToneClock, plane_accelerations, rebuild_points, tone_planes
from gyro_sim.emulator.epochs import Epoch, held_epochs
from gyro_sim.emulator.operating_point import OperatingPointTable, accelerated_model
from gyro_sim.emulator.period_map import RateFrequencySeries, RateSeries
from gyro_sim.emulator.period_map_fast import fast_period_maps, n_det_columns
from gyro_sim.emulator.series_cache import SeriesCache, model_key
from gyro_sim.emulator.thermal_maps import ThermalAxisMaps, ThermalMapTable
from gyro_sim.physics.damping import physical_operating_point
from gyro_sim.physics.dynamics import SENSE, build_model
from gyro_sim.physics.params import BOLTZMANN_J_K

__all__ = ["RealDevice", "LazyAxisMaps"]


class LazyAxisMaps(AxisMaps):
    """:class:`~gyro_sim.emulator.axis_maps.AxisMaps` of an operating point the environment or the control
    loops moved to: the exact map of a held rate at once (one fast map), the Taylor series only when a
    changing rate needs it. The noise rank is the construction device's (the draws per period stay fixed).

    The noise basis ``P`` is one function of the operating point, whatever path asks first: the leading
    ``noise_rank`` right singular vectors of the row-normalised noise columns of the exact maps at the
    :attr:`NOISE_GRID` rates of ``[-rho/2, rho/2]`` (:func:`~gyro_sim.emulator.axis_maps.grid_noise_basis`;
    one call of the map function, no series). A held rate's factor is ``G(Omega) P`` of its exact map,
    the series' coefficients ``G_n P``: the two agree to rounding, so a period draws the same noise from
    ``eta`` in a batch (series) and in a one-period call (exact map, before the series exists). Before,
    a held rate took the eigen-decomposition of its own covariance until the series was built and the
    series' basis after: the same ``eta``, another factor, another noise, depending on how the calls
    were split (0.3 rad/s after a rebuild). Beyond the series (``|Omega| > rho/2``) the factor is the
    exact covariance's eigen-decomposition at that rate, as :class:`AxisMaps`'.
    """

    #: rates of the exact maps that fix the noise basis (``-rho/2, 0, rho/2``): the noise columns vary little
    #: over the series range, and at off-grid rates every covariance entry is reproduced to 4e-11 of
    #: ``sigma_i sigma_j`` (the default device and Q ~ 9e4 at 0.1 Pa; the construction's 41-rate basis 3.5e-11)
    NOISE_GRID = 3

    def __init__(self, fn, rho_rad_s: float, n_det: int, noise_rank: int, n_rows: int):
        self.fn = fn
        self._rho = float(rho_rad_s)
        self.n_det = int(n_det)
        self._rank = int(noise_rank)
        self.n_rows = int(n_rows)
        self._exact, self._noise, self._gemm = {}, {}, {}
        self._noise_exact = {}  # the exact maps' factors (before the switch to the series)
        self._series = None
        self._P = None

    @property
    def series(self):
        if self._series is None:
            self._series = RateSeries(self.fn, self._rho)
        return self._series

    @property
    def noise_rank(self) -> int:
        return self._rank

    def noise_basis(self) -> np.ndarray:
        """``P (6 R, noise_rank)`` from the exact maps at the grid rates (class docstring), cached."""
        if self._P is None:
            grid = np.linspace(-0.5 * self._rho, 0.5 * self._rho, self.NOISE_GRID)  # the middle rate is 0
            G = real_form(self.fn(grid)[:, :, self.n_det:])
            self._P = grid_noise_basis(G, G[self.NOISE_GRID // 2], self._rank)
        return self._P

    def _basis(self):
        got = getattr(self, "_basis_cache", None)
        if got is None:
            P = self.noise_basis()
            got = self._basis_cache = (P, real_form(self.series.coef[:, :, self.n_det:]) @ P)
        return got

    #: set by the integrator at the first rate change since the rebuild (:mod:`gyro_sim.emulator.one_period`,
    #: "Rebuilt operating points"): the series serves from then on, the exact maps before
    use_series = False

    @property
    def serves_exact(self) -> bool:
        return not self.use_series

    def at(self, om: float) -> np.ndarray:
        return AxisMaps.at(self, om) if self.use_series else self.exact(om)

    def noise_factor(self, om: float) -> np.ndarray:
        if self.use_series:  # the series' factor on the same basis (eigen beyond the series)
            return AxisMaps.noise_factor(self, om)
        L = self._noise_exact.get(om)
        if L is None:
            if len(self._noise_exact) > 64:
                self._noise_exact.clear()
            if abs(om) <= 0.5 * self._rho:  # the series' range: the exact map's noise on the fixed basis
                L = real_form(self.exact(om)[:, self.n_det:]) @ self.noise_basis()
            else:
                L = self._eigen_factor(om)
            self._noise_exact[om] = L
        return L


class RealDevice:
    """The real-device errors of one :class:`~gyro_sim.emulator.engine.GyroEmulator` (module docstring).

    Built by the emulator after its readout constants: it offsets the I/Q reference by the phase error
    and hands the carrier path its feedthrough and tone; :meth:`integrator_kwargs` gives the
    output-rate integrators their maps; :meth:`run` steps the emulator through an environment.
    """

    def __init__(self, emu):
        self.emu = emu
        cfg = emu.config
        ro = cfg.readout
        a = emu.n_axes
        self.phase_error_rad = float(ro.demod_phase_error_rad)
        self.c_ft_f = float(ro.feedthrough_capacitance_f)
        self.base_models = list(getattr(emu, "_models_bare", emu.models))
        self.tone = None
        if cfg.vibration_m_s2 > 0:
            f_v = cfg.vibration_frequency_hz if cfg.vibration_frequency_hz is not None else \
                float(emu.w_drive_nominal[0]) / (2 * np.pi)
            unit = tone_planes(cfg.vibration_axis, a)  # (a, 2): the tone axis' share in each plane
            b_v = -np.array([m.inertial_coupling_kg for m in emu.models]) * unit  # force per m/s^2 (inertial)
            self.tone = (2 * np.pi * f_v, b_v)
            self.tone_clock = ToneClock(cfg.vibration_m_s2, f_v, cfg.vibration_phase_rad, cfg.dt_s)
        skew = any(m.stiffness_coupling_n_m for m in emu.models)
        #: the maps come from the fast builder (an error that today's maps do not carry)
        self.static = bool(skew or self.phase_error_rad or self.c_ft_f or self.tone is not None)
        self.n_x = 4 if self.tone is not None else 0
        self.env_on = self.tone is not None
        self.thermal = ThermalLag(cfg.temperature_k, cfg.thermal_time_constant_s, cfg.dt_s)
        self.accel = np.zeros(3)
        self.t_built = float(cfg.temperature_k)
        self.a_built = np.zeros((a, 2))
        self._tables = {}
        self._map_tables = {}
        self._dev_keys = [repr(d) for d in emu.devices]  # like devices share tables and maps
        self._drift = None  # (a, 2) static point's drift force per kelvin at the operating point
        self.rebuilds = 0
        self._series_cache = SeriesCache()  # the closed loop's operating points seen twice
        self._lazy_maps = {}  # the open loop's exact-map operating points, by model (_open_maps)
        self._closed_points = {}  # the closed loop's map functions and points, by model (_closed_point)
        #: a tick's inputs at the built point, by the identities of the held planes, the built planes and the models
        #: they were made for (:meth:`_extras`: the inertial load of the planes' offset only, ~10 us a tick otherwise;
        #: the objects are replaced, never changed in place, when they move; each entry holds them, so that no other
        #: object can have their ids while it is kept)
        self._extras_held = {}
        self.kappa = np.array([self.kappa_m_per_n(m) for m in emu.models])
        if self.phase_error_rad:
            emu.phi_ref = emu.phi_ref + self.phase_error_rad
            emu._ref_rot = np.exp(1j * emu.phi_ref)
        emu._ft_kappa = self.kappa.copy() if self.c_ft_f else None
        emu._tone = None if self.tone is None else (self.tone[0], self.tone[1].copy())

    # ---------------------------------------------------------------- device terms
    def kappa_m_per_n(self, model) -> float:
        """Feedthrough ``kappa = C_ft / (V_s (dC/dp) dF/dV_AC)`` (m/N) of a model (module docstring)."""
        if not self.c_ft_f:
            return 0.0
        p = model.params
        dcdp = p.permittivity_f_m * p.electrode_area_m2 / (p.gap_m - model.static_offset_m[SENSE]) ** 2
        return self.c_ft_f / (model.op.v_dc_sense_v * dcdp * model.drive_force_per_vac_n_v)

    def sigmas(self, model, temperature_k: float) -> tuple:
        """Force-noise (drive, sense) and pickoff-noise phasor sigmas of a model at ``temperature_k``."""
        emu, cfg = self.emu, self.emu.config
        on = cfg.thermomechanical_noise and cfg.physics_noise
        psd = 4.0 * BOLTZMANN_J_K * temperature_k * model.damping_n_s_m if on else np.zeros(2)
        p = model.params
        dcdp = p.permittivity_f_m * p.electrode_area_m2 / (p.gap_m - model.static_offset_m[SENSE]) ** 2
        pick = (cfg.readout.pickoff_noise_f_rthz if cfg.physics_noise else 0.0) / dcdp
        return np.sqrt(psd * emu.f_mid_hz), pick * math.sqrt(emu.f_mid_hz)

    def _map_fn(self, i: int, model, force_sigma, pick_sigma, noise: bool = True):
        emu = self.emu
        if getattr(emu, "_ftr", None) is not None:  # force-to-rebalance: its maps, the construction's gains
            return emu._ftr.map_fn(i, model, force_sigma, pick_sigma, self.kappa_m_per_n(model))
        dm = emu.demod
        tone = None if self.tone is None else (self.tone[0], self.tone[1][i])
        kappa = self.kappa_m_per_n(model)

        def fn(omegas, w=float(emu.w_drive_nominal[i])):
            return fast_period_maps(model, omegas, w, emu.h_s, emu.D, emu.R, dm._h_blocks, dm._Gam_T, dm._out_u,
                                    float(emu.phi_ref[i]), force_sigma, float(pick_sigma),
                                    feedthrough_m_per_n=kappa, tone=tone, noise=noise)
        return fn

    def _tone_key(self, i: int):
        return None if self.tone is None else tuple(self.tone[1][i])

    def integrator_kwargs(self, closed: bool, rho_rad_s: float, rho_w_rad_s: float | None = None) -> dict:
        """Keyword arguments of the output-rate integrators for the static errors (empty without any)."""
        if not self.static:
            return {}
        emu = self.emu
        n_det = n_det_columns(self.tone is not None)
        shared = {}

        def key(i, m):  # like axes (same device, same share of the tone) share their maps
            return self._dev_keys[i], self._tone_key(i), float(emu.w_drive_nominal[i])

        if closed:
            def fn_factory(i, m):
                k = key(i, m)
                if k not in shared:
                    fn = self._map_fn(i, m, emu._force_sigma[i], emu._pick_sigma[i])
                    fn2 = (lambda om, w, fn=fn: fn(om, w))
                    shared[k] = (fn2, RateFrequencySeries(fn2, float(emu.w_drive_nominal[i]), rho_rad_s, rho_w_rad_s))
                return shared[k]
            return {"fn_factory": fn_factory, "n_det": n_det}

        def maps_factory(i, m):
            k = key(i, m)
            if k not in shared:
                mp = AxisMaps(self._map_fn(i, m, emu._force_sigma[i], emu._pick_sigma[i]), rho_rad_s)
                mp.n_det = n_det
                shared[k] = mp
            return shared[k]
        return {"maps_factory": maps_factory, "n_x": self.n_x}

    # ---------------------------------------------------------------- environment
    def wants(self, temperature_k, acceleration_m_s2) -> bool:
        """Whether a ``run`` goes through the environment (a tone, or an environment given now or before)."""
        return self.env_on or temperature_k is not None or acceleration_m_s2 is not None

    def _enable_env(self) -> None:
        """First environment: the integrator takes the per-period constant forces from now on."""
        self.env_on = True
        if self.n_x == 0:
            self.n_x = 2
            integ = self.emu._out_int
            if integ is not None and hasattr(integ, "_reset_one"):  # open loop: the extra inputs' layout
                integ.n_x = 2
                integ._mat_cache = {}
                integ._ser_cache = {}
                integ._one_key = None
                integ._one_v = np.zeros((integ.n_axes, integ._one_v.shape[1] + 2, 1))

    @staticmethod
    def _per_period(value, n: int, hold, name: str, width: int | None = None) -> np.ndarray:
        """``value`` as one row per period (``None``: ``hold``), checked finite."""
        if value is None:
            v = np.asarray(hold, dtype=float)
            return np.broadcast_to(v, (n,) + v.shape).copy()
        v = np.asarray(value, dtype=float)
        if width is None:
            v = np.broadcast_to(v.reshape(-1) if v.size == n else v, (n,)).astype(float)
        else:
            v = np.broadcast_to(v, (n, width)).astype(float) if v.ndim < 2 or v.shape[0] == n else None
            if v is None:
                raise ValueError(f"{name}: expected shape (n_steps, {width}) or ({width},), got {np.shape(value)}")
        if not np.isfinite(v).all():
            k = int(np.argwhere(~np.isfinite(v))[0][0])
            raise ValueError(f"{name}[{k}] is not finite; rejected, state unchanged")
        return v

    def run(self, omega_rad_s, temperature_k=None, acceleration_m_s2=None):
        """``GyroEmulator.run`` through the environment: the ambient temperature (K) and the body-frame
        specific force (m/s^2) of each period (held, like the rate; ``None`` holds the last), the tone."""
        emu = self.emu
        if temperature_k is None and acceleration_m_s2 is None and self.env_on and np.shape(omega_rad_s)[:1] == (1,):
            out = self._run_one(omega_rad_s)
            if out is not None:
                return out
        w = emu._validated(omega_rad_s)
        n, a = w.shape
        amb = self._per_period(temperature_k, n, self.thermal.ambient_k, "temperature_k")
        if np.any(amb <= 0):
            raise ValueError(f"temperature_k: {float(amb.min())!r} K is not > 0; rejected, state unchanged")
        acc = self._per_period(acceleration_m_s2, n, self.accel, "acceleration_m_s2", 3)
        self._enable_env()
        temps = self.thermal.advance(amb)
        planes = plane_accelerations(acc, a)
        self.accel = acc[-1].copy()
        tone = self.tone_clock.advance(n) if self.tone is not None else None
        cfg = emu.config
        points = rebuild_points(temps, planes, self.t_built, self.a_built, cfg.temperature_tol_k,
                                cfg.acceleration_tol_m_s2)
        if points and self._epochs_ok(w):  # a held rate through rebuilds: one band solve per batch
            phys = self._run_held_epochs(w, temps, planes, tone, points)
            out = emu._assemble(w, phys)
            out.device_temperature_k = temps
            return out
        bounds = [0] + points + [n]
        parts = []
        for j, (k0, k1) in enumerate(zip(bounds[:-1], bounds[1:], strict=True)):
            if j > 0:
                self._rebuild(float(temps[k0]), planes[k0])
            if k1 > k0:
                env = (temps[k0:k1], planes[k0:k1], None if tone is None else tone[k0:k1])
                extra = self._extras(*env)
                loops = getattr(emu, "_loops", None)
                parts.append(emu._run_physics(w[k0:k1], extra) if loops is None else
                             loops.run_physics(w[k0:k1], extra, env))
        phys = tuple(np.concatenate([p[j] for p in parts]) for j in range(6))
        out = emu._assemble(w, phys)
        out.device_temperature_k = temps
        return out

    def _run_one(self, omega_rad_s):
        """:meth:`run` for one period at the held environment (the node's tick with the loops on): the same steps,
        the thermal lag and the rebuild test on scalars; None (nothing moved) where the period starts with a
        rebuild (the general path makes it)."""
        emu, th, cfg = self.emu, self.thermal, self.emu.config
        w = emu._validated(omega_rad_s)
        held = self._held
        if held is None or held[0] is not self.accel or held[2] is not self.a_built:
            planes = plane_accelerations(self.accel[None], emu.n_axes)  # the held specific force's planes (1, a, 2)
            moved = bool(np.any(np.abs(planes[0] - self.a_built) > cfg.acceleration_tol_m_s2))
            held = self._held = (self.accel, planes, self.a_built, moved)  # both replaced, never changed in place
        planes = held[1]
        t0 = th.ambient_k if th.tau_s == 0.0 else th.device_k  # the period's start temperature (advance's first)
        if held[3] or abs(t0 - float(self.t_built)) > cfg.temperature_tol_k:
            return None
        temps = th.advance_one()
        env = (temps, planes, self.tone_clock.advance(1) if self.tone is not None else None)
        extra = self._extras(*env)
        loops = getattr(emu, "_loops", None)
        out = emu._assemble(w, emu._run_physics(w, extra) if loops is None else loops.run_physics(w, extra, env))
        out.device_temperature_k = temps
        return out

    #: the held specific force, its planes, the built planes and whether they differ beyond the tolerance
    #: (:meth:`_run_one`)
    _held = None

    def _extras(self, temps, planes, tone) -> np.ndarray:
        """The per-period inputs ``(m, a, n_x)``: the constant forces (the inertial load of the acceleration
        change, the static point's thermal drift), then the tone's phasor."""
        m, a = len(temps), self.emu.n_axes
        at_built = m == 1 and tone is None and temps[0] == self.t_built
        if at_built:  # a tick at the built point: no drift force
            models = tuple(self.emu.models)
            held = self._extras_held.get((id(planes), id(self.a_built)) + tuple(map(id, models)))
            if held is not None:  # the entry holds its objects alive: no other object has their ids
                return held[3].copy()
        x = np.zeros((m, a, self.n_x))
        x[:, :, 0:2] = -self._inertial()[None] * (planes - self.a_built[None])
        dT = temps - self.t_built
        if np.any(dT):
            x[:, :, 0:2] += dT[:, None, None] * self._drift_force()[None]
        if tone is not None:
            x[:, :, 2] = tone.real[:, None]
            x[:, :, 3] = tone.imag[:, None]
        elif at_built:
            if len(self._extras_held) >= 4:  # the pilot's two points, a move's two new ones
                self._extras_held.clear()
            self._extras_held[(id(planes), id(self.a_built)) + tuple(map(id, models))] = (planes, self.a_built,
                                                                                          models, x.copy())
        return x

    def _inertial(self) -> np.ndarray:
        return np.array([m.inertial_coupling_kg for m in self.emu.models])

    def _table(self, i: int) -> OperatingPointTable:
        key = self._dev_keys[i]
        tab = self._tables.get(key)
        if tab is None:
            tab = self._tables[key] = OperatingPointTable(lambda T, i=i: self.exact_model(i, T),
                                                          float(self.emu.devices[i].reference_temperature_k))
        return tab

    def _drift_force(self) -> np.ndarray:
        """``K_0 dx_s/dT`` per axis (N/K) at the operating point: the constant force that moves the linear
        model's equilibrium with the true static point (its derivative by +-0.5 K on the table)."""
        if self._drift is None:
            out = np.empty((self.emu.n_axes, 2))
            dx_dev = {}
            for i, m in enumerate(self.emu.models):
                key = self._dev_keys[i]
                if key not in dx_dev:
                    tab = self._table(i)
                    dx_dev[key] = tab.scalars(self.t_built + 0.5)[0][14:16] - tab.scalars(self.t_built - 0.5)[0][14:16]
                dxs = dx_dev[key]
                k = m.stiffness_bending_n_m + m.stiffness_electrostatic_n_m
                K0 = np.array([[k[0], m.stiffness_coupling_n_m], [m.stiffness_coupling_n_m, k[1]]])
                out[i] = K0 @ dxs
            self._drift = out
        return self._drift

    def _drift_of(self, i: int, m, T: float) -> np.ndarray:
        """``K_0 dx_s/dT`` (N/K) of axis ``i``'s model ``m`` at ``T`` (as :meth:`_drift_force`)."""
        tab = self._table(i)
        dxs = tab.scalars(T + 0.5)[0][14:16] - tab.scalars(T - 0.5)[0][14:16]
        k = m.stiffness_bending_n_m + m.stiffness_electrostatic_n_m
        kvw = m.stiffness_coupling_n_m
        return np.array([[k[0], kvw], [kvw, k[1]]]) @ dxs

    def _models_at(self, T: float, planes: np.ndarray) -> list:
        emu = self.emu
        out, at_t = [], {}
        for i in range(emu.n_axes):
            if T == float(emu.config.temperature_k):
                out.append(accelerated_model(self.base_models[i], planes[i]))
                continue
            key = self._dev_keys[i]
            if key not in at_t:  # like devices: one interpolation at T, then each axis' own g-shift
                at_t[key] = self._table(i).model(T)
            out.append(self._table(i).accelerate(at_t[key], T, planes[i]))
        if getattr(emu, "_loops", None) is not None:  # the loops' actuators on the environment's operating point
            out = [emu._loops.actuate(i, m) for i, m in enumerate(out)]
        return out

    def exact_model(self, i: int, temperature_k: float):
        """The exact model of axis ``i``'s device at ``temperature_k`` (K), at the emulator's electrical
        operating point and damping model (as the emulator builds its models at construction)."""
        emu, cfg = self.emu, self.emu.config
        base = emu.devices[i]
        d = base.at_temperature(temperature_k)
        op0 = emu._op0
        if getattr(cfg, "damping_model", "constant_q") == "physical":
            op0, _ = physical_operating_point(d, op0, temperature_k, cfg.package_pressure_pa, cfg.anchor_q)
        return build_model(d, op0.replace(v_ac_v=emu.v_ac_v))

    # ---------------------------------------------------------------- rebuilds
    def _op_data(self, old: list, T: float, planes: np.ndarray) -> tuple:
        """The models at ``(T, planes)``, the state's re-reference ``dxs (a, 2)`` from ``old``, the ratio of
        the drive force per volt ``fpv (a,)`` and the noise sigmas there."""
        new = self._models_at(T, planes)
        dxs = np.array([o.static_offset_m - m.static_offset_m for o, m in zip(old, new, strict=True)])
        fpv = np.array([m.drive_force_per_vac_n_v / o.drive_force_per_vac_n_v for o, m in zip(old, new, strict=True)])
        sig = [self.sigmas(m, T) for m in new]
        return new, dxs, fpv, np.array([x[0] for x in sig]), np.array([x[1] for x in sig])

    def _rebuild(self, T: float, planes: np.ndarray) -> None:
        """Move both integrators to the operating point at ``(T, planes)``, the state continuous."""
        emu = self.emu
        new, dxs, fpv, force_sigma, pick_sigma = self._op_data(list(emu.models), T, planes)
        emu.models = new
        emu._f0 = emu._f0 * fpv  # the drive voltage is continuous, its force per volt moves
        emu._force_sigma, emu._pick_sigma = force_sigma, pick_sigma
        if self.c_ft_f:
            emu._ft_kappa = np.array([self.kappa_m_per_n(m) for m in new])
        integ = emu._out_int
        if integ is None:
            self._swap_carrier(dxs)
        elif hasattr(integ, "maps"):
            self._swap_open(integ, planes, T, dxs, fpv, force_sigma, pick_sigma)
        else:
            self._swap_closed(integ, dxs, fpv, force_sigma, pick_sigma)
        if planes is not self.a_built:  # a loop's rebuild keeps the built planes' object (the ticks' memos key on it)
            self.a_built = np.array(planes, dtype=float)
        self.t_built = float(T)
        self._drift = None
        self.rebuilds += 1

    def toggle(self) -> bool:
        """The loops' pilot toggle at the built environment (:meth:`ControlLoops._rebuild
        <gyro_sim.emulator.control_loops.ControlLoops._rebuild>`): the models there with the actuators' new pilot
        sign, their map functions and points installed in the closed-loop drive's integrator, and nothing else.
        The pilot's two points differ in their cross-stiffness only (:mod:`~gyro_sim.emulator.control_loops`: no
        static offset, force per volt, damping or noise sigma moves), so the full rebuild's re-reference (zero),
        force-per-volt ratio (one), sigmas and device terms are the installed ones (tested: equal to the full
        rebuild bit for bit); ~20 us against its ~75. False, nothing done, without that integrator."""
        emu = self.emu
        integ = emu._out_int
        if integ is None or hasattr(integ, "maps") or not getattr(integ, "two_pass", False):
            return False
        emu.models = self._models_at(self.t_built, self.a_built)
        self._install_points(integ, emu._force_sigma, emu._pick_sigma)
        integ.models = list(emu.models)
        self._drift = None
        self.rebuilds += 1
        return True

    def _device_terms(self, integ) -> None:
        ms = self.emu.models
        integ.models = list(ms)
        integ._euler = np.array([-(1.0 / m.mass_kg)[:, None] * m.euler_kg for m in ms])
        integ._xs = np.array([m.static_offset_m for m in ms])
        integ._cfxs = np.array([m.centrifugal_kg * m.static_offset_m for m in ms])

    def _swap_open(self, integ, planes, T, dxs, fpv, force_sigma, pick_sigma) -> None:
        self._install_open(integ, self._open_maps(integ, planes, T, force_sigma, pick_sigma), fpv, force_sigma,
                           pick_sigma)
        integ.s[:, :2] += dxs

    def _open_maps(self, integ, planes, T, force_sigma, pick_sigma) -> list:
        """The open-loop integrator's maps per axis at ``(T, planes)`` (a temperature window's, or exact)."""
        emu = self.emu
        rank, n_rows = integ._r_noise, integ.maps[0].n_rows
        rho = getattr(integ.maps[0], "_rho", None) or integ.maps[0].series.rho_rad_s  # not building a series
        ftr = getattr(emu, "_ftr", None) is not None  # FTR: its maps' own input columns
        n_det = integ.lay["n_det"] if ftr else n_det_columns(self.tone is not None)
        thermal = T != float(emu.config.temperature_k) and getattr(emu, "_loops", None) is None
        shared = {}
        maps = []
        for i, m in enumerate(emu.models):
            if thermal:  # the models are the device's at (T, planes): like axes share the window's maps
                key = (self._dev_keys[i], self._tone_key(i), tuple(planes[i]))
                if key not in shared:
                    shared[key] = ThermalAxisMaps(self._map_table(integ, i, planes[i]), T, n_det, rank, n_rows)
                maps.append(shared[key])
                continue
            # the exact maps of the axis' own model (the loops move each axis' commands): keyed by everything they
            # depend on, and kept over rebuilds (an axis whose model did not move keeps its maps)
            key = model_key(m, *map(float, force_sigma[i]), float(pick_sigma[i]), float(emu.phi_ref[i]),
                            float(emu.w_drive_nominal[i]), self._tone_key(i), float(self.kappa_m_per_n(m)),
                            bool(integ.noisy), repr(emu._ftr.gains[i]) if ftr else None)
            mp = shared.get(key)
            if mp is None:
                mp = self._lazy_maps.get(key)
            if mp is None:
                fn = self._map_fn(i, m, force_sigma[i], pick_sigma[i], noise=integ.noisy)
                mp = LazyAxisMaps(fn, rho, n_det, rank, n_rows)
                if len(self._lazy_maps) >= 4 * emu.n_axes:
                    self._lazy_maps.clear()
                self._lazy_maps[key] = mp
            maps.append(shared.setdefault(key, mp))
        return maps

    def _map_table(self, integ, i: int, planes_i) -> ThermalMapTable:
        """Axis ``i``'s temperature windows at the plane accelerations ``planes_i`` (shared by like axes)."""
        key = (self._dev_keys[i], self._tone_key(i), tuple(np.asarray(planes_i, dtype=float)))
        tab = self._map_tables.get(key)
        if tab is None:
            rank = integ._r_noise
            rho = getattr(integ.maps[0], "_rho", None) or integ.maps[0].series.rho_rad_s
            a_i, noisy = key[2], integ.noisy
            tab = self._map_tables[key] = ThermalMapTable(
                lambda t, i=i, a=a_i, nz=noisy: self._axis_map_fn(i, t, np.array(a), nz), rho, rank, noisy)
        return tab

    def _install_open(self, integ, maps, fpv, force_sigma, pick_sigma) -> None:
        """Hand the open-loop integrator the operating point's maps and terms (the models are the emulator's)."""
        integ.maps = maps
        self._device_terms(integ)
        integ.force_sigma, integ.pick_sigma = force_sigma, pick_sigma
        integ.f0 = integ.f0 * fpv
        integ._mat_cache = {k: v for k, v in integ._mat_cache.items()  # the LPF's own terms stay
                            if k == "lpf" or (isinstance(k, tuple) and k[0] == "lpf_pow")}
        integ._one_key = None
        integ._one_ftr = {}  # FTR's one-period factors
        integ._ser_cache = {}
        integ._ser_max = -1.0  # held rates from the exact map; the series from the first rate change on

    def _axis_map_fn(self, i: int, T: float, planes, noisy: bool):
        """The period-map function of axis ``i``'s device at ``(T, planes)`` (a temperature window's node)
        and its operating point's terms: static point (2), drive force per volt, centrifugal ``S x_s`` (2),
        the drift force per kelvin ``K_0 dx_s/dT`` (2)."""
        m = self._models_at(T, np.broadcast_to(planes, (self.emu.n_axes, 2)))[i]
        fs, ps = self.sigmas(m, T)
        terms = np.concatenate([m.static_offset_m, [m.drive_force_per_vac_n_v], m.centrifugal_kg * m.static_offset_m,
                                self._drift_of(i, m, T)])
        return self._map_fn(i, m, fs, ps, noise=noisy), terms

    def _swap_closed(self, integ, dxs, fpv, force_sigma, pick_sigma) -> None:
        self._install_points(integ, force_sigma, pick_sigma)
        integ.two_pass = True
        self._device_terms(integ)
        integ.f0 = integ.f0 * fpv
        integ.s[:, :2] += dxs

    def _install_points(self, integ, force_sigma, pick_sigma) -> None:
        """The closed-loop integrator's map functions and points at the emulator's models; each axis serves exact maps
        per period until its point has been rented long enough for its series (:class:`SeriesCache`)."""
        for i, m in enumerate(self.emu.models):
            integ._fns[i], integ.point[i] = self._closed_point(integ, i, m, force_sigma[i], pick_sigma[i])
            integ.series[i] = None

    def _closed_point(self, integ, i: int, m, force_sigma, pick_sigma) -> tuple:
        """Axis ``i``'s period-map function at model ``m`` and its point ``(cache, key, function, drive natural
        frequency)`` for the closed-loop integrator; kept by the model's identity and the numbers besides it (the
        pilot's two points come back every update pair: their key's bytes and eigenvalues not made again)."""
        emu = self.emu
        args = (i, float(force_sigma[0]), float(force_sigma[1]), float(pick_sigma), float(emu.phi_ref[i]),
                self._tone_key(i), bool(integ.noisy))
        got = self._closed_points.get(id(m))
        if got is not None and got[1] == args:  # the entry holds its model alive: no other object has its id
            return got[2]
        fn = self._map_fn(i, m, force_sigma, pick_sigma, noise=integ.noisy)
        fn2 = (lambda om, w, fn=fn: fn(om, w))
        fn2.vector_w = getattr(emu, "_ftr", None) is None  # fast_period_maps: one NCO frequency per rate
        key = model_key(m, *args[1:5], args[5], float(self.kappa_m_per_n(m)), args[6])
        out = (fn2, (self._series_cache, key, fn2, float(m.natural_frequencies_rad_s()[0])))
        if len(self._closed_points) >= 8 * emu.n_axes:
            self._closed_points.clear()
        self._closed_points[id(m)] = (m, args, out)  # the model held: its id not reused while kept
        return out

    def _swap_carrier(self, dxs) -> None:
        emu = self.emu
        s = 2.0 * np.einsum("aij,aj->ai", emu._vp_last, emu._z).real
        s[:, :2] += dxs
        ms = emu.models
        emu._M = np.array([m.M for m in ms])
        emu._cf_xs = np.array([m.centrifugal_kg * m.static_offset_m for m in ms])
        emu._xs = np.array([m.static_offset_m for m in ms])
        emu._coriolis = np.array([m.coriolis_kg for m in ms])
        emu._euler = np.array([-(1.0 / m.mass_kg)[:, None] * m.euler_kg for m in ms])
        emu._cur_stack = emu._discretize_axes(emu._cur_stack["omega"].copy(), np.arange(emu.n_axes))
        emu._bcast = {}
        emu._vp_last = emu._cur_stack["Vp"].copy()
        emu._z = np.einsum("aij,aj->ai", emu._cur_stack["Wp"], s)
        if getattr(emu, "_ftr", None) is not None:  # the FTR reference keeps its own state
            emu._ftr.carrier.rebuilt(emu, dxs)

    def status_values(self) -> dict:
        """The device's state for ``/diagnostics``: temperature, both natural frequencies and Q (first axis)."""
        m = self.emu.models[0]
        f = m.natural_frequencies_hz()
        return {"device_temperature_k": f"{self.thermal.device_k:.3f}",
                "ambient_temperature_k": f"{self.thermal.ambient_k:.3f}",
                "drive_natural_frequency_hz": f"{f[0]:.4f}", "sense_natural_frequency_hz": f"{f[1]:.4f}",
                "q_drive": f"{m.op.q_drive:.4g}", "q_sense": f"{m.op.q_sense:.4g}",
                "operating_point_rebuilds": str(self.rebuilds)}

    # ---------------------------------------------------------------- figures
    def figures(self) -> dict:
        """The real device's figures (:mod:`gyro_sim.emulator.error_sources`)."""
        from gyro_sim.emulator.error_sources import error_figures

        return error_figures(self)

    # ---------------------------------------------------------------- held rate through rebuilds
    def _epochs_ok(self, w: np.ndarray) -> bool:
        integ = self.emu._out_int
        return (integ is not None and hasattr(integ, "maps") and integ._xi_source is None and w.shape[0] > 1
                and getattr(self.emu, "_loops", None) is None and getattr(self.emu, "_ftr", None) is None
                and bool(np.all(w == w[0])))

    #: periods per batch of the held-rate epochs path (as the engine's output-rate batches)
    EPOCH_BATCH = 1024

    def _run_held_epochs(self, w, temps, planes, tone, points):
        """The call's periods at their held rate through every rebuild, in batches of one band solve each
        (:mod:`gyro_sim.emulator.epochs`); the integrator ends at the last operating point."""
        emu, integ = self.emu, self.emu._out_int
        n, a = w.shape
        om = w[0].copy()
        if integ._series_switch(w[:1]) == 0:  # a rate step at the start: the current point's series (one_period)
            integ._switch_to_series()
        bounds = np.array([0] + points + [n])
        T_e = np.concatenate([[self.t_built], temps[points]])  # each epoch's operating point
        A_e = np.concatenate([self.a_built[None], planes[points]])
        epochs = self._epoch_terms(integ, om, T_e, A_e)
        if epochs is None:  # an operating point at the construction temperature: one epoch at a time
            return self._epochs_one_by_one(integ, om, w, temps, planes, tone, bounds)
        M, L, xs, fpv, cfxs, drift = epochs
        f0 = integ.f0[None] * fpv / fpv[0]  # the drive voltage is fixed, its force per volt moves
        eidx = np.repeat(np.arange(len(T_e)), np.diff(bounds))
        extra = np.zeros((n, a, self.n_x))
        extra[:, :, 0:2] = -self._inertial()[None] * (planes - A_e[eidx]) + (temps - T_e[eidx])[:, None, None] \
            * drift[eidx]
        if tone is not None:
            extra[:, :, 2], extra[:, :, 3] = tone.real[:, None], tone.imag[:, None]
        delta = np.concatenate([np.zeros((1, a, 2)), xs[:-1] - xs[1:]])
        eps = [Epoch(int(bounds[e]), int(bounds[e + 1]), M[e], None if L is None else L[e], delta[e], f0[e],
                     cfxs[e], xs[e]) for e in range(len(T_e)) if bounds[e + 1] > bounds[e] or e == 0]
        phys = self._held_batches(integ, om, extra, eps)
        new, _, _, fs, ps = self._op_data(list(emu.models), float(T_e[-1]), A_e[-1])
        emu.models = new
        self.t_built, self.a_built, self._drift = float(T_e[-1]), np.array(A_e[-1], dtype=float), None
        self.rebuilds += len(points)
        self._install_open(integ, self._open_maps(integ, A_e[-1], float(T_e[-1]), fs, ps), f0[-1] / integ.f0, fs, ps)
        self._finish_emu(f0[-1], fs, ps)
        return phys

    def _epoch_terms(self, integ, om, T_e, A_e):
        """Per epoch ``(M, L, xs, fpv, cfxs, drift)`` (leading axis the epoch): the current operating point's
        from the integrator, every rebuilt one's interpolated on its temperature window (None if one is at
        the construction temperature, whose maps are exact ones)."""
        emu = self.emu
        if np.any(T_e[1:] == float(emu.config.temperature_k)):
            return None
        a, E = emu.n_axes, len(T_e)
        M0, L0 = self._epoch_maps(integ, integ.maps, om)
        M = np.empty((E,) + M0.shape, dtype=complex)
        L = None if L0 is None else np.empty((E,) + L0.shape)
        M[0] = M0
        if L is not None:
            L[0] = L0
        xs, fpv, cfxs, drift = (np.empty((E, a, 2)), np.empty((E, a)), np.empty((E, a, 2)), np.empty((E, a, 2)))
        ms = emu.models
        xs[0] = [m.static_offset_m for m in ms]
        fpv[0] = [m.drive_force_per_vac_n_v for m in ms]
        cfxs[0] = [m.centrifugal_kg * m.static_offset_m for m in ms]
        drift[0] = self._drift_force()
        n_det = integ.maps[0].n_det
        for key in {tuple(x.ravel()) for x in A_e[1:]}:
            sel = 1 + np.nonzero([tuple(x.ravel()) == key for x in A_e[1:]])[0]
            for i in range(a):
                tab = self._map_table(integ, i, A_e[sel[0]][i])
                Mi, Li = tab.held_many(T_e[sel], float(om[i]), n_det)
                M[sel, i] = Mi[:, :, :n_det]
                if L is not None:
                    L[sel, i] = Li
                t = tab.terms_many(T_e[sel])
                xs[sel, i], fpv[sel, i], cfxs[sel, i], drift[sel, i] = t[:, 0:2], t[:, 2], t[:, 3:5], t[:, 5:7]
        return M, L, xs, fpv, cfxs, drift

    def _held_batches(self, integ, om, extra, epochs):
        """:func:`~gyro_sim.emulator.epochs.held_epochs` over batches of :attr:`EPOCH_BATCH` periods, and the
        channels as the engine's output-rate path returns them."""
        emu = self.emu
        n, a = extra.shape[:2]
        parts = []
        for c0 in range(0, n, self.EPOCH_BATCH):
            c1 = min(n, c0 + self.EPOCH_BATCH)
            part = [Epoch(max(e.k0, c0) - c0, min(e.k1, c1) - c0, e.M, e.L,
                          e.delta if e.k0 >= c0 else np.zeros_like(e.delta), e.f0, e.cfxs, e.xs, e.prep)
                    for e in epochs if e.k1 > c0 and e.k0 < c1]
            parts.append(held_epochs(integ, om, extra[c0:c1], part))
        bb, s_end, th_end = (np.concatenate([p[j] for p in parts]) for j in range(3))
        emu._steps += n
        env = (s_end[..., 0] - 1j * s_end[..., 2] / emu._w[None, :]) * np.exp(-1j * th_end)
        amp = np.abs(env)
        locked = np.abs(amp / emu.drive_amplitude_m[None, :] - 1) < emu.config.lock_amplitude_tol_fraction
        return (emu.scale_factor[None, :] * bb.real, -emu.scale_factor[None, :] * bb.imag, amp, np.angle(env),
                np.broadcast_to(emu._w / (2 * np.pi), (n, a)).copy(), locked)

    def _finish_emu(self, f0, fs, ps) -> None:
        emu = self.emu
        emu._f0 = np.array(f0, dtype=float)
        emu._force_sigma, emu._pick_sigma = fs, ps
        if self.c_ft_f:
            emu._ft_kappa = np.array([self.kappa_m_per_n(m) for m in emu.models])

    def _epochs_one_by_one(self, integ, om, w, temps, planes, tone, bounds):
        """As :meth:`_run_held_epochs`, with each epoch's operating point built on its own."""
        emu = self.emu
        n, a = w.shape
        models, maps = list(emu.models), list(integ.maps)
        f0 = integ.f0.copy()
        sig = (integ.force_sigma, integ.pick_sigma)
        epochs, extra = [], np.empty((n, a, self.n_x))
        for j, (k0, k1) in enumerate(zip(bounds[:-1], bounds[1:], strict=True)):
            delta = np.zeros((a, 2))
            if j > 0:
                T = float(temps[k0])
                models, delta, fpv, fs, ps = self._op_data(models, T, planes[k0])
                f0 = f0 * fpv
                sig = (fs, ps)
                emu.models = models  # the maps, the extras' drift and inertial terms are the epoch's
                maps = self._open_maps(integ, planes[k0], T, fs, ps)
                self.t_built, self.a_built, self._drift = T, np.array(planes[k0], dtype=float), None
                self.rebuilds += 1
            M, L = self._epoch_maps(integ, maps, om)
            xs = np.array([m.static_offset_m for m in models])
            extra[k0:k1] = self._extras(temps[k0:k1], planes[k0:k1], None if tone is None else tone[k0:k1])
            epochs.append(Epoch(int(k0), int(k1), M, L, delta, f0.copy(),
                                np.array([m.centrifugal_kg for m in models]) * xs, xs))
        phys = self._held_batches(integ, om, extra, epochs)
        self._install_open(integ, maps, f0 / integ.f0, *sig)
        self._finish_emu(f0, *sig)
        return phys

    def _epoch_maps(self, integ, maps, om) -> tuple:
        """Each axis's map (deterministic columns) and noise factor at the held rates ``om`` from ``maps``."""
        n_det = maps[0].n_det
        M = np.stack([mp.at(float(om[i]))[:, :n_det] for i, mp in enumerate(maps)])
        L = None
        if integ.noisy:
            r = integ._r_noise
            Ls = []
            for i, mp in enumerate(maps):
                Li = mp.noise_factor(float(om[i]))
                Ls.append(Li if Li.shape[1] == r else np.concatenate([np.zeros((Li.shape[0], r - Li.shape[1])), Li],
                                                                     axis=1))
            L = np.stack(Ls)
        return M, L
