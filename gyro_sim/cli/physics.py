"""``gyro-sim modes | static | sensitivity``: the physics core at the command line.

Units at this edge: volts, Hz (natural frequencies, spin with ``--omega-hz``),
deg/s (``--omega-deg-s``, rates of the sensitivity map), kelvin (``--temperature-k``:
the device at that temperature, :meth:`~gyro_sim.physics.params.DeviceParams.at_temperature`),
pascal (``--pressure-pa``, the package pressure of ``modes --damping physical`` and of
``damping``). Everything is converted to SI before it reaches the core.

Limits (checked before any computation): ``static --points`` at most
:data:`MAX_BRANCH_POINTS`; ``sensitivity --n-rate x --n-freq`` at most
:data:`MAX_MAP_CELLS` cells; either also within
:data:`gyro_sim.validation.MEMORY_FRACTION` of the available memory. ``--csv`` and
``--png`` must be writable file paths and ``--params`` a readable file;
these are checked first too.
"""
from __future__ import annotations

import argparse
import csv
import json
import math
import sys

from gyro_sim.cli.app import check_output_file
from gyro_sim.physics.params import DeviceParams
from gyro_sim.validation import PullInError, ResourceLimitError, UserError, check_memory

# the physics modules (scipy) are imported inside the commands: `gyro-sim` starts fast and reports
# argument and file errors without loading them

#: most samples along a static branch (``static --points``): ~40 s per spin rate with the distributed model
MAX_BRANCH_POINTS = 1_000_000
#: most cells of a sensitivity map (``--n-rate x --n-freq``): its JSON and CSV hold every cell
MAX_MAP_CELLS = 10_000_000
#: memory per branch point (the branch arrays, their JSON lists and the CSV rows, three spin rates)
_BRANCH_POINT_BYTES = 3 * 600
#: memory per map cell (float64 temporaries of the broadcast, then a Python float in the JSON list)
_MAP_CELL_BYTES = 120
#: most pressures of ``damping --points`` (one emulator build each, ~30 ms)
MAX_PRESSURE_POINTS = 2000


def _common(p):
    p.add_argument(
        "--params", metavar="FILE", help="device parameter file (.yaml/.toml/.json, SI units); default Table 1"
    )
    p.add_argument(
        "--model", default="lumped", help="electrostatic model: lumped (Eq. 10-11) | distributed (Eq. 12-13)"
    )
    p.add_argument("--basis", default="exact", help="Galerkin basis: exact (tip-body modes) | cantilever (paper)")
    p.add_argument("--vdc", type=float, default=10.0, help="DC bias on drive and sense electrodes (V), default 10")
    p.add_argument("--vac", type=float, default=3.0, help="AC drive amplitude (V), default 3")
    p.add_argument("--q", type=float, default=200.0, help="quality factor of both modes (>0), default 200")
    p.add_argument(
        "--bias-convention",
        default="mean_square",
        help="drive static point from V_DC^2 + V_AC^2/2 (mean_square, default) or V_DC^2 (dc_only, paper)",
    )
    g = p.add_mutually_exclusive_group()
    g.add_argument("--omega-hz", type=float, help="spin rate in revolutions per second (Hz)")
    g.add_argument("--omega-deg-s", type=float, help="spin rate in deg/s")
    p.add_argument("--temperature-k", type=float, metavar="T",
                   help="device temperature (K): E and every length by the linear laws (TCE, alpha); "
                        "default the device's reference temperature (300 K)")
    p.add_argument("--json", action="store_true", help="machine-readable JSON on stdout (units in key names)")
    p.add_argument("--png", metavar="FILE", help="write the plot (PNG)")
    p.add_argument("--csv", metavar="FILE", help="write the data (CSV)")


#: ``gyro_sim.physics.damping.DEFAULT_ANCHOR_Q`` (tested equal), not imported: ``--help`` needs no numpy
DEFAULT_ANCHOR_Q = 1.0e5


def _damping_options(p, pressure_help: str):
    p.add_argument("--pressure-pa", type=float, default=101325.0, help=pressure_help)
    p.add_argument("--anchor-q", type=float, default=DEFAULT_ANCHOR_Q,
                   help=f"anchor-loss floor of the physical damping, default {DEFAULT_ANCHOR_Q:g}")


def _check_damping(args) -> None:
    for opt, v, lo in (("--pressure-pa", args.pressure_pa, 0.0), ("--anchor-q", args.anchor_q, 0.5)):
        if not (math.isfinite(v) and v > lo):
            raise UserError(f"{opt} {v!r}: must be a finite number > {lo:g}")


def _omega_rad_s(args, default=0.0) -> float:
    if args.omega_hz is not None:
        return 2 * math.pi * args.omega_hz
    if args.omega_deg_s is not None:
        return math.radians(args.omega_deg_s)
    return default


def _check_choice(name, value, choices):
    if value not in choices:
        raise UserError(f"unknown {name} {value!r} (choose from {', '.join(choices)})")


def _check_outputs(args) -> None:
    """``--csv`` and ``--png`` are writable file paths (checked before the computation)."""
    for option in ("csv", "png"):
        if getattr(args, option, None):
            check_output_file(getattr(args, option), f"--{option}", suffix=f".{option}")


def _device(args) -> DeviceParams:
    """The device of ``--params`` (Table 1 without it); also checks the output paths first."""
    _check_outputs(args)
    params = DeviceParams.from_file(args.params) if args.params else DeviceParams()
    t = getattr(args, "temperature_k", None)
    if t is None:
        return params
    if not (math.isfinite(t) and t > 0):
        raise UserError(f"--temperature-k {t!r}: must be a finite temperature > 0 K")
    try:
        return params.at_temperature(t)
    except ValueError as exc:
        raise UserError(f"--temperature-k {t!r}: {getattr(exc, 'reason', exc)}") from None


def _op(args, omega=0.0):
    """The OperatingPoint of the options (validated)."""
    from gyro_sim.physics.dynamics import OperatingPoint

    _check_choice("--model", args.model, ("lumped", "distributed"))
    _check_choice("--basis", args.basis, ("exact", "cantilever"))
    _check_choice("--bias-convention", args.bias_convention, ("mean_square", "dc_only"))
    if not args.q > 0:
        raise UserError(f"--q {args.q!r}: quality factor must be > 0")
    biases = {}
    for opt, name in (("--vdc-drive", "vdc_drive"), ("--vdc-sense", "vdc_sense")):
        v = getattr(args, name, None)
        if v is not None and not (math.isfinite(v) and v >= 0):
            raise UserError(f"{opt} {v!r}: must be a finite bias >= 0 V")
        biases[name] = args.vdc if v is None else v
    return OperatingPoint(
        v_dc_drive_v=biases["vdc_drive"],
        v_dc_sense_v=biases["vdc_sense"],
        v_ac_v=args.vac,
        q_drive=args.q,
        q_sense=args.q,
        omega_op_rad_s=omega,
        model=args.model,
        basis=args.basis,
        bias_convention=args.bias_convention,
    )


def _build(params, op):
    """build_model with pull-in stated in the user's terms (--vdc, --vac), not as the internal V^2 equivalent."""
    from gyro_sim.physics.dynamics import build_model

    try:
        return build_model(params, op)
    except PullInError as exc:
        sense = "sense plane" in exc.reason
        opt = "--vdc-sense" if sense else "--vdc-drive"
        if op.v_dc_drive_v == op.v_dc_sense_v:
            opt = "--vdc"
        eff = math.sqrt(op.drive_bias_v2)
        extra = "" if sense or not (op.bias_convention == "mean_square" and op.v_ac_v) else \
            f" (drive bias with V_AC^2/2: {eff:.4g} V)"
        v = op.v_dc_sense_v if sense else op.v_dc_drive_v
        raise UserError(f"{opt} {v:g} V{extra}: {exc.reason}") from None


def _emit(args, payload: dict, table: str):
    if args.json:
        json.dump(payload, sys.stdout, indent=2)
        sys.stdout.write("\n")
    else:
        sys.stdout.write(table)


# ------------------------------------------------------------------ modes
def cmd_modes(args) -> int:
    """``gyro-sim modes``: natural frequencies (Hz) of drive and sense, unbiased, biased and spinning; exit 0."""
    params = _device(args)  # file errors before the physics modules load
    from gyro_sim.physics.dynamics import DRIVE, SENSE, build_model
    from gyro_sim.physics.modes import eigenvalues_beta_l, natural_frequency_hz, plane_tip_body

    omega = _omega_rad_s(args)
    op = _op(args, omega)
    match = _match(args, params, op) if args.match else None
    if match is not None:
        op = match.op
    model = _build(params, op)
    planes = _plane_q(args, model)
    model = _build(params, op.replace(q_drive=planes["drive"]["q_total"], q_sense=planes["sense"]["q_total"]))
    op = model.op
    other = build_model(
        params, op.replace(bias_convention="dc_only" if op.bias_convention == "mean_square" else "mean_square")
    )
    fn = model.natural_frequencies_hz(omega)
    eig = model.eigenfrequencies_hz(omega)
    rest = {pl: natural_frequency_hz(params, pl, 1, "exact") for pl in ("drive", "sense")}
    unbiased = build_model(params, op.replace(v_dc_drive_v=0.0, v_dc_sense_v=0.0, v_ac_v=0.0)).natural_frequencies_hz(
        0.0
    )
    beta = {pl: float(eigenvalues_beta_l(plane_tip_body(params, pl, args.basis), 1)[0]) for pl in ("drive", "sense")}
    payload = {
        "basis": args.basis,
        "model": args.model,
        "v_dc_v": args.vdc,
        "v_dc_drive_v": op.v_dc_drive_v,
        "v_dc_sense_v": op.v_dc_sense_v,
        "match": None if match is None else match.as_dict(),
        "v_ac_v": args.vac,
        "omega_rad_s": omega,
        "bias_convention": op.bias_convention,
        "unbiased_drive_frequency_hz": rest["drive"],
        "unbiased_sense_frequency_hz": rest["sense"],
        "galerkin_unbiased_drive_frequency_hz": float(unbiased[DRIVE]),
        "galerkin_unbiased_sense_frequency_hz": float(unbiased[SENSE]),
        "beta1_l_drive": beta["drive"],
        "beta1_l_sense": beta["sense"],
        "drive_natural_frequency_hz": float(fn[DRIVE]),
        "sense_natural_frequency_hz": float(fn[SENSE]),
        "mismatch_hz": float(fn[SENSE] - fn[DRIVE]),
        "rotating_frame_eigenfrequencies_hz": eig.tolist(),
        "drive_natural_frequency_other_convention_hz": float(other.natural_frequencies_hz(omega)[DRIVE]),
        "coriolis_gamma": model.gamma,
        "drive_pull_in_margin": model.summary()["drive_pull_in_margin"],
        "sense_pull_in_margin": model.summary()["sense_pull_in_margin"],
        "temperature_k": params.reference_temperature_k,  # at_temperature moved the device to --temperature-k
        "damping_model": args.damping,
        "package_pressure_pa": args.pressure_pa if args.damping == "physical" else None,
        **planes,
    }
    table = (
        f"gyro-sim modes  (basis={args.basis}, model={args.model}, V_DC drive {op.v_dc_drive_v:.9g} V, "
        f"sense {op.v_dc_sense_v:.9g} V, V_AC={args.vac:g} V, "
        f"Omega={omega:g} rad/s, static point: {op.bias_convention})\n"
        f"  {'':34s}{'drive (w, J22)':>16s}{'sense (v, J33)':>16s}\n"
        f"  {'beta1 L':34s}{beta['drive']:16.7f}{beta['sense']:16.7f}\n"
        f"  {'exact first frequency, 0 V (Hz)':34s}{rest['drive']:16.3f}{rest['sense']:16.3f}\n"
        f"  {'Galerkin (' + args.basis + '), 0 V (Hz)':34s}{unbiased[DRIVE]:16.3f}{unbiased[SENSE]:16.3f}\n"
        f"  {'biased natural frequency (Hz)':34s}{fn[DRIVE]:16.3f}{fn[SENSE]:16.3f}\n"
        f"  {'modal mass (kg)':34s}{model.mass_kg[DRIVE]:16.5e}{model.mass_kg[SENSE]:16.5e}\n"
        f"  {'electrostatic stiffness (N/m)':34s}{model.stiffness_electrostatic_n_m[DRIVE]:16.5f}"
        f"{model.stiffness_electrostatic_n_m[SENSE]:16.5f}\n"
        f"  sense - drive mismatch: {fn[SENSE] - fn[DRIVE]:.3f} Hz\n"
        f"  rotating-frame eigenfrequencies: {eig[0]:.3f} Hz, {eig[1]:.3f} Hz\n"
        f"  drive frequency with the other static-point convention ({other.op.bias_convention}): "
        f"{other.natural_frequencies_hz(omega)[DRIVE]:.3f} Hz\n"
        f"  Coriolis coupling gamma = {model.gamma:.6f}\n"
        + _match_line(match)
        + _q_table(args, planes, params.reference_temperature_k)
    )
    _emit(args, payload, table)
    _modes_files(args, params, model, rest, (float(fn[DRIVE]), float(fn[SENSE])))
    return 0


def _match(args, params, op):
    """``--match``: the biases that match the modes from ``op`` (one-line UserError when they cannot)."""
    from gyro_sim.physics.tuning import MatchError, match_biases

    _build(params, op)  # the starting point is below pull-in
    try:
        return match_biases(params, op, args.match_margin)
    except MatchError as exc:
        raise UserError(f"--match from --vdc-drive {op.v_dc_drive_v:g} V --vdc-sense {op.v_dc_sense_v:g} V: "
                        f"{exc.reason}") from None


def _modes_files(args, params, model, rest: dict, biased: tuple) -> None:
    """``--csv`` (unbiased and biased frequencies) and ``--png`` (the mode shapes) of ``gyro-sim modes``."""
    if args.csv:
        with open(args.csv, "w", newline="") as fh:
            w = csv.writer(fh)
            w.writerow(["quantity", "drive", "sense"])
            w.writerow(["unbiased_frequency_hz", rest["drive"], rest["sense"]])
            w.writerow(["biased_frequency_hz", *biased])
    if args.png:
        import numpy as np

        from gyro_sim.physics.plots import plt

        fig, ax = plt.subplots(figsize=(6, 4), dpi=120)
        x = np.linspace(0, params.beam_length_m, 200)
        for s, lab in zip(model.shapes, ("drive psi", "sense phi"), strict=False):
            ax.plot(x * 1e6, s(x), label=lab)
        ax.set_xlabel("x (um)")
        ax.set_ylabel("mode shape (unit centre-of-mass displacement)")
        ax.legend()
        fig.tight_layout()
        fig.savefig(args.png)


def _match_line(match) -> str:
    """The ``--match`` row of the ``modes`` table."""
    if match is None:
        return ""
    if match.tuned_plane == "none":
        return f"  --match: already matched ({match.start_split_hz:+.3g} Hz), no bias changed\n"
    return (f"  --match: {match.tuned_plane} bias raised to {getattr(match.op, f'v_dc_{match.tuned_plane}_v'):.9g} V "
            f"(split {match.start_split_hz:+.6g} Hz -> {match.split_hz:+.3g} Hz; pull-in margin "
            f"{match.pull_in_margin:.4f})\n")


def _plane_q(args, model) -> dict:
    """``{"drive": {...}, "sense": {...}}``: each plane's Q per mechanism and in total (``--damping``)."""
    from gyro_sim.physics.damping import MECHANISM_KEYS, PLANE_NAMES, plane_damping

    _check_choice("--damping", args.damping, ("constant_q", "physical"))
    if args.damping == "constant_q":
        return {pl: {**{k: None for k in MECHANISM_KEYS}, "q_total": float(args.q)} for pl in PLANE_NAMES}
    _check_damping(args)
    t_k = model.params.reference_temperature_k
    return {pd.plane: pd.figures() for pd in plane_damping(model, t_k, args.pressure_pa, args.anchor_q)}


def _q_table(args, planes: dict, t_k: float) -> str:
    """The damping rows of the ``modes`` table."""
    d, s = planes["drive"], planes["sense"]
    if args.damping == "constant_q":
        return f"  quality factor (constant, --q): {d['q_total']:g} both planes\n"
    rows = [("Q squeeze film", "q_squeeze_film", ".5g"), ("Q thermoelastic (Zener)", "q_thermoelastic", ".5g"),
            ("Q anchor (floor)", "q_anchor", ".5g"), ("Q total", "q_total", ".5g"),
            ("squeeze number", "squeeze_number", ".3e"), ("Knudsen number", "knudsen_number", ".4g"),
            ("film spring (N/m)", "squeeze_film_stiffness_n_m", ".3e")]
    head = f"  damping (physical: air at {args.pressure_pa:g} Pa, {t_k:g} K)\n"
    return head + "".join(f"  {lab:34s}{format(d[k], fmt):>16s}{format(s[k], fmt):>16s}\n" for lab, k, fmt in rows)


# ----------------------------------------------------------------- static
def cmd_static(args) -> int:
    """``gyro-sim static``: static deflection (um) vs V_DC and pull-in (V), Fig. 2; exit 0."""
    params = _device(args)
    if args.points < 4:
        raise UserError(f"--points {args.points}: need >= 4 samples along the two branches")
    if args.points > MAX_BRANCH_POINTS:
        raise ResourceLimitError(
            f"--points {args.points}: at most {MAX_BRANCH_POINTS} samples per branch; ask for fewer"
        )
    check_memory(args.points * _BRANCH_POINT_BYTES, f"--points {args.points}", "ask for fewer points")
    _op(args)  # validates --model, --basis, --q
    from gyro_sim.physics.statics import equilibrium, pull_in, trace_branch

    omegas = (
        [_omega_rad_s(args)]
        if (args.omega_hz is not None or args.omega_deg_s is not None)
        else [0.0, 2 * math.pi * 100, 2 * math.pi * 1000]
    )
    branches = [trace_branch(params, args.model, args.plane, w, n_points=args.points) for w in omegas]
    other_model = "distributed" if args.model == "lumped" else "lumped"
    other = pull_in(params, other_model, args.plane, omegas[0])
    rows = []
    for w in omegas:
        try:
            st = equilibrium(params, args.vdc, args.model, args.plane, w)
        except PullInError:  # stable at the first spin but not at a higher one
            st = None
        rows.append((w, st))
    if rows[0][1] is None:
        v_pi = branches[0].pull_in_v
        raise UserError(f"--vdc {args.vdc:g} V is at or beyond pull-in ({v_pi:.4f} V, {args.model} model)")
    payload = {
        "model": args.model,
        "plane": args.plane,
        "temperature_k": params.reference_temperature_k,
        "parallel_plate_pull_in_v": params.parallel_plate_pull_in_v(),
        f"pull_in_{other_model}_v": other[0],
        "cases": [
            {
                "omega_rad_s": w,
                "omega_hz": w / (2 * math.pi),
                "pull_in_v": b.pull_in_v,
                "pull_in_far_end_m": b.pull_in_far_end_m,
                "pull_in_com_m": b.pull_in_com_m,
                "at_v_dc": None
                if st is None
                else {
                    "v_dc_v": args.vdc,
                    "far_end_m": st.far_end_m,
                    "com_m": st.com_m,
                    "beam_end_m": st.beam_end_m,
                    "slope_rad": st.theta_rad,
                    "pull_in_margin": st.pull_in_margin,
                },
                "branch": b.as_dict(),
            }
            for (w, st), b in zip(rows, branches, strict=False)
        ],
    }
    lines = [
        f"gyro-sim static  ({args.model} model, {args.plane} plane; parallel-plate estimate "
        f"{params.parallel_plate_pull_in_v():.4f} V; {other_model} model pull-in {other[0]:.4f} V)\n",
        f"  {'Omega (Hz)':>11s} {'V_pi (V)':>10s} {'far end @pi (um)':>17s} "
        f"{'far end (um)':>13s} {'c.o.m. (um)':>12s} {'beam end (um)':>14s}   at V_DC={args.vdc:g} V\n",
    ]
    for (w, st), b in zip(rows, branches, strict=False):
        at = (
            f"{st.far_end_m * 1e6:13.6f} {st.com_m * 1e6:12.6f} {st.beam_end_m * 1e6:14.6f}"
            if st is not None
            else f"{'beyond pull-in at this spin':>41s}"
        )
        lines.append(f"  {w / (2 * math.pi):11.1f} {b.pull_in_v:10.4f} {b.pull_in_far_end_m * 1e6:17.5f} {at}\n")
    _emit(args, payload, "".join(lines))
    if args.csv:
        with open(args.csv, "w", newline="") as fh:
            wr = csv.writer(fh)
            wr.writerow(["omega_hz", "model", "v_dc_v", "far_end_m", "com_m", "beam_end_m", "stable"])
            for b in branches:
                for i in range(len(b.v_dc_v)):
                    wr.writerow(
                        [
                            b.omega_rad_s / (2 * math.pi),
                            b.model,
                            b.v_dc_v[i],
                            b.far_end_m[i],
                            b.com_m[i],
                            b.beam_end_m[i],
                            int(b.stable[i]),
                        ]
                    )
    if args.png:
        from gyro_sim.physics.plots import plot_static_branches

        plot_static_branches(branches, args.png)
    return 0


# ------------------------------------------------------------ sensitivity
def cmd_sensitivity(args) -> int:
    """``gyro-sim sensitivity``: sense/drive ratio vs rate (deg/s) and excitation frequency (Fig. 3); exit 0."""
    params = _device(args)
    op = _op(args)
    if not (0 < args.freq_min < args.freq_max):
        raise UserError(f"--freq-min {args.freq_min} / --freq-max {args.freq_max}: need 0 < min < max")
    if args.n_rate < 2 or args.n_freq < 2:
        raise UserError(f"--n-rate {args.n_rate} / --n-freq {args.n_freq}: both must be >= 2")
    cells = args.n_rate * args.n_freq
    what = f"--n-rate {args.n_rate} x --n-freq {args.n_freq} ({cells:.3g} cells)"
    if cells > MAX_MAP_CELLS:
        raise ResourceLimitError(f"{what}: at most {MAX_MAP_CELLS:.0e} cells; lower --n-rate or --n-freq")
    check_memory(cells * _MAP_CELL_BYTES, what, "lower --n-rate or --n-freq")
    import numpy as np

    from gyro_sim.physics.sensitivity import sensitivity_map

    model = _build(params, op)
    rate = np.radians(np.linspace(0.0, args.rate_max_deg_s, args.n_rate))
    fr = np.linspace(args.freq_min, args.freq_max, args.n_freq)
    smap = sensitivity_map(model, rate, fr)
    i_max = np.unravel_index(np.argmax(smap.ratio), smap.ratio.shape)
    payload = {"model": args.model, "v_dc_v": args.vdc, "v_ac_v": args.vac, "q": args.q, **smap.as_dict()}
    ws = 2 * math.pi * smap.sense_frequency_hz
    pick = [0, args.n_rate // 4, args.n_rate // 2, args.n_rate - 1]
    j1 = int(np.argmin(np.abs(fr - 1.0)))
    lines = [
        f"gyro-sim sensitivity  (Q={args.q:g}, V_DC={args.vdc:g} V, V_AC={args.vac:g} V, "
        f"f_sense={smap.sense_frequency_hz:.3f} Hz, "
        f"gamma={model.gamma:.5f})\n",
        f"  {'rate (deg/s)':>13s} {'ratio @ w/ws=' + format(fr[j1], '.4f'):>20s} "
        f"{'2 Omega gamma Q / w':>20s} {'max over w':>12s}\n",
    ]
    for i in pick:
        W = rate[i]
        lines.append(
            f"  {np.degrees(W):13.1f} {smap.ratio[i, j1]:20.6g} {2 * W * model.gamma * args.q / ws:20.6g} "
            f"{smap.ratio[i].max():12.6g}\n"
        )
    lines.append(
        f"  peak {smap.ratio[i_max]:.5g} at {smap.rate_deg_s[i_max[0]]:.0f} deg/s, w/ws = {fr[i_max[1]]:.5f}\n"
    )
    _emit(args, payload, "".join(lines))
    if args.csv:
        with open(args.csv, "w", newline="") as fh:
            wr = csv.writer(fh)
            wr.writerow(["rate_deg_s", "normalized_excitation_frequency", "sense_over_drive_ratio"])
            for i in range(len(rate)):
                for j in range(len(fr)):
                    wr.writerow([smap.rate_deg_s[i], fr[j], smap.ratio[i, j]])
    if args.png:
        from gyro_sim.physics.plots import plot_sensitivity_map

        plot_sensitivity_map(smap, args.png)
    return 0


# ---------------------------------------------------------------- damping
def cmd_damping(args) -> int:
    """``gyro-sim damping``: Q per mechanism and the physical ARW against package pressure (Pa); exit 0."""
    params = _device(args)
    _check_damping(args)
    lo, hi = args.pressure_min_pa, args.pressure_max_pa
    if not (math.isfinite(lo) and math.isfinite(hi) and 0 < lo < hi):
        raise UserError(f"--pressure-min-pa {lo!r} / --pressure-max-pa {hi!r}: need finite 0 < min < max (Pa)")
    if not 2 <= args.points <= MAX_PRESSURE_POINTS:
        raise UserError(f"--points {args.points}: must be within 2 .. {MAX_PRESSURE_POINTS}")
    if not (math.isfinite(args.vdc) and args.vdc > 0):
        raise UserError(f"--vdc {args.vdc!r}: must be a finite bias > 0 V")
    import numpy as np

    from gyro_sim.emulator.config import EmulatorConfig
    from gyro_sim.emulator.pressure_sweep import DEG_RT_H_PER_RAD_S_RTHZ as K
    from gyro_sim.emulator.pressure_sweep import pressure_sweep
    from gyro_sim.jsonable import to_jsonable

    t_k = params.reference_temperature_k
    cfg = EmulatorConfig.make(device=params, v_dc_v=args.vdc, temperature_k=t_k, anchor_q=args.anchor_q)
    try:
        sw = pressure_sweep(cfg, np.logspace(math.log10(lo), math.log10(hi), args.points))
    except PullInError as exc:
        raise UserError(f"--vdc {args.vdc:g} V: {exc.reason}") from None
    payload = to_jsonable({"temperature_k": t_k, "v_dc_v": args.vdc, "anchor_q": args.anchor_q, **sw})
    cols = ("pressure (Pa)", "Q squeeze", "Q thermoel.", "Q anchor", "Q sense", "Q drive", "ARW", "thermo.",
            "pickoff")
    lines = [f"gyro-sim damping  (air, {t_k:g} K, V_DC = {args.vdc:g} V; ARW in deg/sqrt(h); constant "
             f"Q = {sw['constant_q']:g} gives ARW {sw['arw_constant_q_rad_s_rthz'] * K:.4g})\n",
             "  " + " ".join(f"{c:>13s}" for c in cols) + "\n"]
    rows = []
    for j, p in enumerate(sw["pressure_pa"]):
        se = sw["sense"]
        row = (p, se["q_squeeze_film"][j], se["q_thermoelastic"][j], se["q_anchor"][j], se["q_total"][j],
               sw["drive"]["q_total"][j], sw["arw_physical_rad_s_rthz"][j] * K,
               sw["arw_thermomechanical_rad_s_rthz"][j] * K, sw["arw_pickoff_rad_s_rthz"][j] * K)
        rows.append(row)
        lines.append("  " + " ".join(f"{v:13.5g}" for v in row) + "\n")
    _emit(args, payload, "".join(lines))
    if args.csv:
        with open(args.csv, "w", newline="") as fh:
            wr = csv.writer(fh)
            wr.writerow(["pressure_pa", "q_squeeze_film_sense", "q_thermoelastic_sense", "q_anchor", "q_total_sense",
                         "q_total_drive", "arw_physical_deg_rt_h", "arw_thermomechanical_deg_rt_h",
                         "arw_pickoff_deg_rt_h"])
            wr.writerows(rows)
    if args.png:
        from gyro_sim.physics.plots import plot_damping_vs_pressure

        plot_damping_vs_pressure(sw, args.png)
    return 0


def register(sub) -> None:
    """Add the ``modes``, ``static``, ``sensitivity`` and ``damping`` sub-commands to the sub-parsers ``sub``."""
    p = sub.add_parser("modes", help="natural frequencies of drive and sense (Hz), biased and spinning")
    _common(p)
    p.add_argument("--vdc-drive", type=float, metavar="V", help="DC bias on the drive electrode (V), default --vdc")
    p.add_argument("--vdc-sense", type=float, metavar="V", help="DC bias on the sense electrode (V), default --vdc")
    p.add_argument("--match", action="store_true",
                   help="solve for the biases that match the modes from the given ones: the stiffer plane's bias "
                        "is raised (electrostatic tuning only softens), or say why it cannot")
    p.add_argument("--match-margin", type=float, default=0.0, metavar="F",
                   help="--match: smallest pull-in margin 1 - V/V_pi of the tuned plane, default 0 (any stable bias)")
    p.add_argument("--damping", default="constant_q",
                   help="constant_q (--q, default) | physical (squeeze film + thermoelastic + anchor, per plane)")
    _damping_options(p, "package (air) pressure for --damping physical (Pa), default 101325")
    p.set_defaults(func=cmd_modes)

    p = sub.add_parser("static", help="static deflection and pull-in, stable and unstable branches (Fig. 2)")
    _common(p)
    p.add_argument("--plane", default="sense", choices=("sense", "drive"), help="bending plane (default sense)")
    p.add_argument("--points", type=int, default=300, help="samples along the branch curve")
    p.set_defaults(func=cmd_static)

    p = sub.add_parser("sensitivity", help="sense/drive amplitude ratio vs rate and excitation frequency (Fig. 3)")
    _common(p)
    p.add_argument("--rate-max-deg-s", type=float, default=36000.0, help="top of the rate axis (deg/s), default 36000")
    p.add_argument("--n-rate", type=int, default=200, help="rate samples (default 200)")
    p.add_argument("--n-freq", type=int, default=200, help="excitation-frequency samples (default 200)")
    p.add_argument("--freq-min", type=float, default=0.98, help="lowest normalised excitation frequency (default 0.98)")
    p.add_argument(
        "--freq-max", type=float, default=1.02, help="highest normalised excitation frequency (default 1.02)"
    )
    p.set_defaults(func=cmd_sensitivity)

    p = sub.add_parser("damping", help="Q per mechanism (squeeze film, thermoelastic, anchor) and ARW vs package "
                                       "pressure")
    p.add_argument("--params", metavar="FILE",
                   help="device parameter file (.yaml/.toml/.json, SI units); default Table 1")
    p.add_argument("--vdc", type=float, default=10.0, help="DC bias on drive and sense (V), default 10")
    p.add_argument("--temperature-k", type=float, metavar="T",
                   help="device and gas temperature (K), default the device's reference temperature (300 K)")
    _damping_options(p, argparse.SUPPRESS)
    p.add_argument("--pressure-min-pa", type=float, default=1e-2, help="lowest pressure (Pa), default 1e-2")
    p.add_argument("--pressure-max-pa", type=float, default=1e5, help="highest pressure (Pa), default 1e5")
    p.add_argument("--points", type=int, default=36, help="pressures, log-spaced (default 36)")
    p.add_argument("--json", action="store_true", help="machine-readable JSON on stdout (units in key names)")
    p.add_argument("--png", metavar="FILE", help="write the plot (PNG)")
    p.add_argument("--csv", metavar="FILE", help="write the data (CSV)")
    p.set_defaults(func=cmd_damping)
