"""``gyro-sim simulate``: headless emulator runs to MCAP (faster than real time).

Rates at this edge: ``--amplitude-deg-s`` (deg/s); CSV tables and MCAP inputs
are in rad/s (ROS convention). Frequencies in Hz, durations in s.

Before any emulation the command checks ``--out`` (a writable file path),
``--params`` and the profile input (readable, well-formed: file, line and
column of a syntax error), the topic, and the run's size
(:func:`gyro_sim.runs.simulate.check_run_limits`: at most
:data:`gyro_sim.runs.simulate.MAX_OUTPUT_SAMPLES` output samples and an MCAP that
fits on the disk). The run itself is streamed in one-second blocks: memory
does not grow with ``--duration``.
"""
from __future__ import annotations

import math
from pathlib import Path

from gyro_sim.validation import UserError


def _profile(args, amp_rad_s: float):
    """The rate profile of ``--profile`` (generated per block; inputs read and checked here)."""
    from gyro_sim.runs.profiles import BUILTIN, builtin_profile, csv_profile, mcap_profile

    prof = args.profile
    if prof.lower().endswith(".csv"):
        return csv_profile(prof, args.rate_hz, args.axes, args.duration)
    if prof.lower().endswith(".mcap"):
        return mcap_profile(prof, args.rate_hz, args.axes, args.topic, args.duration)
    if prof in BUILTIN:
        if args.duration is None:
            raise UserError("--duration is required for built-in profiles")
        return builtin_profile(prof, args.duration, args.rate_hz, args.axes, amp_rad_s, args.freq_hz,
                               args.f_start_hz, args.f_stop_hz, args.segment_s)
    raise UserError(f"unknown profile {prof!r} (choose {', '.join(BUILTIN)}, a .csv table or a .mcap run)")


def _config(args):
    """EmulatorConfig from the options (validated by the core: one line naming the field).

    The base is ``--device`` (a preset name or file, :mod:`gyro_sim.design.presets`), else the
    Table-1 defaults; ``--params`` replaces the device geometry; every option given wins.
    """
    from gyro_sim.design.presets import emulator_config
    from gyro_sim.emulator import EmulatorConfig
    from gyro_sim.physics.params import DeviceParams

    base = emulator_config(args.device) if args.device else EmulatorConfig()
    changes = dict(n_axes=args.axes, output_rate_hz=args.rate_hz, axis_mismatch_fraction=args.mismatch,
                   allow_nonlinear=args.allow_nonlinear, fidelity=args.fidelity, noise=args.noise)
    if args.params:
        changes["device"] = DeviceParams.from_file(args.params)
    for value, field in ((args.vdc, "v_dc_v"), (args.q, "quality_factor"), (args.drive, "drive_mode"),
                         (args.model, "model"), (args.temperature_k, "temperature_k"), (args.vac, "v_ac_v"),
                         (args.drive_fraction, "drive_amplitude_fraction"), (args.lpf_hz, "lpf_cutoff_hz")):
        if value is not None:
            changes[field] = value
    if args.q is not None:  # a typed-in Q is the constant-Q model, also over a physically damped preset
        changes["damping_model"] = "constant_q"
    if args.arw is not None:
        changes["angle_random_walk_rad_s_rthz"] = math.radians(args.arw) / 60.0  # deg/sqrt(h) -> rad/s/sqrt(Hz)
    if args.bias_instability_deg_h is not None:
        changes["bias_instability_rad_s"] = math.radians(args.bias_instability_deg_h) / 3600.0
    return apply_settings(base.replace(**changes), args.set)


def _setting_value(name: str, value):
    """A ``--set`` value for the field ``name``: ``true``/``false`` and ``none`` as such, 0/1 for bools."""
    from gyro_sim.emulator import EmulatorConfig, ReadoutConfig
    from gyro_sim.emulator.errors import ErrorModelConfig

    if isinstance(value, str):
        low = value.strip().lower()
        if low in ("true", "false"):
            return low == "true"
        if low == "none":
            return None
        return value.strip()
    for cls in (EmulatorConfig, ReadoutConfig, ErrorModelConfig):
        f = cls.__dataclass_fields__.get(name)
        if f is not None and f.type in ("bool", bool) and value in (0.0, 1.0):
            return bool(value)
    return value


def apply_settings(cfg, items):
    """``cfg`` with every ``--set NAME=VALUE`` applied, by the names and aliases of ``gyro-sim sweep --set``
    (:func:`gyro_sim.analysis.sweep.parse_fixed`): EmulatorConfig, readout and error-model fields and
    ``device.<field>``; integer fields rounded as the sweep does. Later items win."""
    if not items:
        return cfg
    from gyro_sim.analysis.sweep import parse_fixed

    changes, dev = {}, {}
    for text in items:
        try:
            name, value = parse_fixed(text)
        except UserError as exc:  # the sweep's message names its own option
            raise UserError(str(exc).replace("--param ", "--set ", 1)) from None
        if name == "excitation_ratio":
            raise UserError(f"--set {text!r}: excitation_ratio is a sweep axis; set drive_frequency_hz (Hz)")
        if name == "n_axes":
            raise UserError(f"--set {text!r}: use --axes")
        if name.startswith("device."):
            dev[name[7:]] = value
        else:
            changes[name] = _setting_value(name, value)
    for k in ("lpf_order", "bias_instability_poles_per_decade", "mid_rate_factor", "fir_taps_per_interval"):
        if isinstance(changes.get(k), float):
            changes[k] = int(round(changes[k]))
    if dev:
        cfg = cfg.replace(device=cfg.device.replace(**dev))
    return cfg.replace(**changes)


def _environment(args, n_steps: int):
    """The run's environment: the CSV profile's named columns and ``--temperature-ramp`` (None: none)."""
    from gyro_sim.runs.environment_profile import csv_environment, parse_ramp, temperature_ramp

    env = csv_environment(args.profile, n_steps, args.rate_hz) if args.profile.lower().endswith(".csv") else None
    if args.temperature_ramp:
        if env is not None and env.has_temperature:
            raise UserError(f"--temperature-ramp and the temperature column of {args.profile}: choose one")
        ramp = temperature_ramp(*parse_ramp(args.temperature_ramp), n_steps, args.rate_hz)
        env = ramp.merged(env)
    return env


def cmd_simulate(args) -> int:
    """Check everything up front (paths, inputs, limits), then stream the run to MCAP."""
    from gyro_sim.cli.app import check_output_file
    from gyro_sim.runs.simulate import check_run_limits, run_to_mcap

    if not (math.isfinite(args.rate_hz) and args.rate_hz > 0):
        raise UserError(f"--rate-hz {args.rate_hz!r}: must be a finite number > 0")
    if args.axes not in (1, 3):
        raise UserError(f"--axes {args.axes!r}: must be 1 or 3")
    prof = args.profile
    out = Path(args.out) if args.out else Path("recordings") / f"sim_{Path(prof).stem}_seed{args.seed}.mcap"
    check_output_file(out, "--out", suffix=".mcap")
    cfg = _config(args)
    amp = math.radians(args.amplitude_deg_s)
    omega = _profile(args, amp)
    env = _environment(args, omega.n_steps)
    check_run_limits(omega.n_steps, args.rate_hz, out)
    meta = {"profile": prof, "profile_amplitude_rad_s": amp, "set": list(args.set),
            "temperature_ramp_k": args.temperature_ramp}
    summary = run_to_mcap(cfg, omega, out, seed=args.seed, frame_id=args.frame_id, progress=not args.quiet,
                          extra_metadata=meta, environment=env)
    print(f"wrote {summary.path}: {summary.n_steps} samples x {args.axes} axes, {summary.sim_s:.1f} s simulated "
          f"in {summary.wall_s:.1f} s ({summary.speed:.1f}x real time)")
    return 0


def register(sub) -> None:
    """Add the ``simulate`` sub-command to the ``argparse`` sub-parsers ``sub``."""
    p = sub.add_parser("simulate", help="headless emulator run to MCAP (faster than real time)")
    p.add_argument("--profile", default="step",
                   help="step | ramp | sine | chirp | zero | demo | TABLE.csv (t_s, wx, wy, wz in rad/s; optional "
                        "named columns temperature_k in K and ax, ay, az in m/s^2) | RUN.mcap")
    p.add_argument("--topic", help="topic to read rates from when --profile is an MCAP (Imu or Vector3Stamped)")
    p.add_argument("--duration", type=float, help="simulated duration (s); default the input's length")
    p.add_argument("--rate-hz", type=float, default=400.0, help="output rate (Hz), default 400")
    p.add_argument("--axes", type=int, default=3, help="1 (x) or 3 (x, y, z)")
    p.add_argument("--seed", type=int, default=0, help="one seed reproduces the run bit for bit")
    p.add_argument("--out", help="output MCAP (default recordings/sim_<profile>_seed<N>.mcap)")
    p.add_argument("--amplitude-deg-s", type=float, default=30.0, help="profile amplitude (deg/s), default 30")
    p.add_argument("--freq-hz", type=float, default=2.0, help="sine frequency (Hz)")
    p.add_argument("--f-start-hz", type=float, default=0.5, help="chirp start (Hz)")
    p.add_argument("--f-stop-hz", type=float, default=150.0, help="chirp stop (Hz)")
    p.add_argument("--segment-s", type=float, default=2.0, help="step segment length (s)")
    p.add_argument("--device", metavar="NAME|FILE",
                   help="device preset (paper_air, paper_vacuum, consumer_1deg_rt_h, tactical_0p1deg_rt_h) or a "
                        "preset file from `gyro-sim design`; default the Table-1 device in air")
    p.add_argument("--params", help="device parameter file (.yaml/.toml/.json, SI); replaces the geometry")
    p.add_argument("--noise", default="physical", choices=("physical", "off", "ieee_only"),
                   help="physical: every source (default); off: no random source, deterministic and "
                        "seed-independent; ieee_only: the physics noise off, the IEEE-952 terms on")
    p.add_argument("--vdc", type=float, help="DC bias (V); default 10, or the preset's")
    p.add_argument("--vac", type=float, help="AC drive (V); default derived from --drive-fraction")
    p.add_argument("--drive-fraction", type=float, help="drive amplitude / gap (default 0.05, or the preset's)")
    p.add_argument("--q", type=float, help="constant quality factor of both modes (default 200, or the preset's "
                                           "damping: a physical preset's Q comes from its package pressure)")
    p.add_argument("--drive", help="open_loop (default) | closed_loop (PLL + AGC)")
    p.add_argument("--model", help="lumped (default) | distributed electrostatics")
    p.add_argument("--temperature-k", type=float, help="temperature (K), default 300")
    p.add_argument("--mismatch", type=float, default=0.0, help="per-axis fabrication mismatch (relative std)")
    p.add_argument("--lpf-hz", type=float, help="rate low-pass cutoff (Hz), default 50 (or the preset's)")
    p.add_argument("--arw", type=float, help="extra configured ARW (deg/sqrt(h))")
    p.add_argument("--bias-instability-deg-h", type=float, help="configured bias instability (deg/h)")
    p.add_argument("--allow-nonlinear", action="store_true", help="force an operating point beyond the linearity limit")
    p.add_argument("--fidelity", default="output", choices=("output", "carrier", "reference", "envelope"),
                   help="output: exact, one step per output period (default); carrier (= reference): every "
                        "internal sample; envelope: per-interval baseband")
    p.add_argument("--set", action="append", default=[], metavar="NAME=VALUE",
                   help="any device (device.<field>), emulator, readout or error-model field, by the names and "
                        "aliases of `gyro-sim sweep --set` (repeatable; SI values), e.g. "
                        "device.cross_section_skew_rad=1.745e-4, demod_phase_error_rad=1e-3, "
                        "feedthrough_capacitance_f=1e-15, vibration_m_s2=0.5, thermal_time_constant_s=30")
    p.add_argument("--temperature-ramp", metavar="K0:K1",
                   help="ambient temperature ramp over the run (K), e.g. 233.15:358.15 (-40..85 degC); a CSV "
                        "profile may instead carry a temperature_k column (and ax, ay, az in m/s^2)")
    p.add_argument("--frame-id", default="imu_link")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=cmd_simulate)
