"""``gyro-sim design``: a device of the paper's topology from an ARW / bandwidth / range spec.

Units at this edge: ``--arw-deg-rt-h`` in deg/sqrt(h), ``--bandwidth-hz`` and
``--output-rate-hz`` in Hz, ``--range-deg-s`` in deg/s, ``--pressure-pa`` in Pa;
everything is SI inside (:mod:`gyro_sim.design`). The damping is physical
(:mod:`gyro_sim.physics.damping`) at the package pressure: 1 atm by default,
``--vacuum`` for 1 Pa, ``--pressure-pa`` for any; ``--q`` fixes a constant Q instead.
The preset's ``accelerometer:`` section is ``--accel-grade``'s (``none``: no section); without
it, rewriting an existing preset keeps the section that preset has (its grade and field overrides,
:func:`gyro_sim.design.presets.accelerometer_section_of`), and a new preset has none.
The search, the fabrication limits and the preset format are documented in :mod:`gyro_sim.design.search`,
:mod:`gyro_sim.design.limits` and :mod:`gyro_sim.design.presets`.

Exit codes: 0 a design was written; 1 the spec is infeasible within the
limits (one stderr line ``gyro-sim design: infeasible: ...`` naming the
binding requirement and by how much); 2 a bad argument or path (one line,
before any search).
"""
from __future__ import annotations

import json
import math
import shlex
import sys

from gyro_sim.validation import UserError

__all__ = ["register", "cmd_design", "command_line"]

#: emulator evaluations at most (the search stops there)
MAX_EVALS_LIMIT = 20000


def _check(args) -> None:
    for opt, value in (("--arw-deg-rt-h", args.arw_deg_rt_h), ("--bandwidth-hz", args.bandwidth_hz),
                       ("--range-deg-s", args.range_deg_s), ("--output-rate-hz", args.output_rate_hz)):
        if not (math.isfinite(value) and value > 0):
            raise UserError(f"{opt} {value!r}: must be a finite number > 0")
    if args.q is not None and not (math.isfinite(args.q) and args.q > 0.5):
        raise UserError(f"--q {args.q!r}: quality factor must be a finite number > 0.5 (underdamped modes)")
    if args.pressure_pa is not None:
        if not (math.isfinite(args.pressure_pa) and args.pressure_pa > 0):
            raise UserError(f"--pressure-pa {args.pressure_pa!r}: must be a finite pressure > 0 Pa")
        if args.vacuum:
            raise UserError(f"--pressure-pa {args.pressure_pa:g} with --vacuum: --vacuum is --pressure-pa 1; give one")
        if args.q is not None:
            raise UserError(f"--pressure-pa {args.pressure_pa:g} with --q {args.q:g}: a fixed Q ignores the pressure; "
                            "give one")
    if args.output_rate_hz > 20000:
        raise UserError(f"--output-rate-hz {args.output_rate_hz!r}: at most 20000 Hz")
    if not 50 <= args.max_evals <= MAX_EVALS_LIMIT:
        raise UserError(f"--max-evals {args.max_evals}: must be within 50 .. {MAX_EVALS_LIMIT}")


def _accelerometer(args, out) -> dict | None:
    """The ``accelerometer:`` section to write (module docstring); checked before any search.

    Raises
    ------
    UserError
        An unknown ``--accel-grade``, or a rewritten preset whose section is invalid (one line).
    """
    from gyro_sim.design.presets import ACCEL_GRADES, accelerometer_section_of
    from gyro_sim.validation import ParameterError

    grade = args.accel_grade
    if grade is not None:
        if grade == "none":
            return None
        if grade not in ACCEL_GRADES:
            raise UserError(f"--accel-grade {grade}: must be one of {', '.join(ACCEL_GRADES)}, or none")
        return {"grade": grade}
    try:
        return accelerometer_section_of(out)
    except ParameterError as exc:
        raise UserError(f"--out {args.out}: the preset it rewrites has an invalid accelerometer: section, which "
                        f"would be kept ({exc}); fix it, or give --accel-grade") from None


def command_line(args, accelerometer: dict | None = None) -> str:
    """The canonical command that reproduces this design (recorded in the preset's header); an
    ``accelerometer`` section that is a grade alone is recorded as ``--accel-grade``."""
    parts = ["gyro-sim", "design", "--arw-deg-rt-h", f"{args.arw_deg_rt_h:g}", "--bandwidth-hz",
             f"{args.bandwidth_hz:g}", "--range-deg-s", f"{args.range_deg_s:g}"]
    if args.q is not None:
        parts += ["--q", f"{args.q:g}"]
    if args.vacuum:
        parts.append("--vacuum")
    if args.pressure_pa is not None:
        parts += ["--pressure-pa", f"{args.pressure_pa:g}"]
    if args.output_rate_hz != 400.0:
        parts += ["--output-rate-hz", f"{args.output_rate_hz:g}"]
    if args.max_evals != DEFAULT_MAX_EVALS:
        parts += ["--max-evals", str(args.max_evals)]
    if accelerometer is not None and set(accelerometer) == {"grade"}:
        parts += ["--accel-grade", str(accelerometer["grade"])]
    parts += ["--out", str(args.out)]
    return shlex.join(parts)


def _table(res, out, fig: dict) -> str:
    """The human-readable report: requirements vs achieved with margins, dimensions, operating point."""
    from gyro_sim.design.candidate import RAD_S_RTHZ_PER_DEG_RT_H as K

    spec, c, lim = res.spec, res.candidate, res.limits
    arw = fig["arw_physical_rad_s_rthz"] / K
    rows = [("ARW (deg/sqrt(h))", f"<= {spec.arw_deg_rt_h:.4g}", f"{arw:.4g}", f"{1 - arw / spec.arw_deg_rt_h:+.1%}"),
            ("bandwidth -3 dB (Hz)", f">= {spec.bandwidth_hz:.4g}", f"{fig['bandwidth_hz']:.4g}",
             f"{fig['bandwidth_hz'] / spec.bandwidth_hz - 1:+.1%}"),
            ("range: rate limit (deg/s)", f"+-{math.degrees(spec.range_rad_s):.4g}",
             f"{math.degrees(fig['rate_limit_rad_s']):.4g}", f"{fig['rate_limit_rad_s'] / spec.range_rad_s:.3g}x"),
            ("pull-in margin 1-V/V_pi", f">= {lim.pull_in_margin_min:.2f}", f"{fig['pull_in_margin']:.3f}",
             f"{fig['pull_in_margin'] - lim.pull_in_margin_min:+.3f}"),
            ("amplitude / gap", f"<= {lim.linearity_limit_fraction:g}", f"{fig['amplitude_gap_ratio']:.4g}",
             f"{1 - fig['amplitude_gap_ratio'] / lim.linearity_limit_fraction:+.1%}")]
    lines = [f"gyro-sim design: wrote {out} ({res.n_evaluations} emulator evaluations, {res.wall_s:.1f} s)\n",
             f"  {'requirement':26s} {'required':>12s} {'achieved':>12s} {'margin':>10s}\n"]
    lines += [f"  {a:26s} {b:>12s} {c_:>12s} {d:>10s}\n" for a, b, c_, d in rows]
    um = 1e6
    lines += [
        f"  ARW parts: thermomechanical {fig['arw_thermomechanical_rad_s_rthz'] / K:.4g}, pickoff "
        f"{fig['arw_pickoff_rad_s_rthz'] / K:.4g} deg/sqrt(h); rate limit set by {fig['rate_limit_set_by']}\n",
        f"  device: layer t = {c.layer_thickness_m * um:.4g} um (beam {c.layer_thickness_m * um:.4g} x "
        f"{c.layer_thickness_m * um:.4g} um, L = {c.beam_length_m * um:.5g} um), body {c.body_length_m * um:.4g} x "
        f"{c.body_width_m * um:.4g} x {c.layer_thickness_m * um:.4g} um, gap {c.gap_m * um:.4g} um, footprint "
        f"{c.footprint_m2 * 1e6:.4g} mm^2\n",
        _q_line(spec, fig),
        f"  operating point: V_DC = "
        f"{fig['v_dc_v']:.4g} V (pull-in {fig['pull_in_v']:.4g} V), V_AC = {fig['v_ac_v']:.4g} V, drive "
        f"{fig['drive_amplitude_m'] * 1e9:.4g} nm at {fig['drive_frequency_hz']:.6g} Hz, mode split "
        f"{fig['mode_split_hz']:+.4g} Hz, LPF {fig['lpf_cutoff_hz']:.4g} Hz\n"]
    return "".join(lines)


def _q_line(spec, fig: dict) -> str:
    """The damping line of the report: each plane's Q and, when physical, its mechanisms."""
    d, s = fig["drive"], fig["sense"]
    if not spec.physical_damping:
        return f"  damping: Q = {spec.quality_factor:.4g} fixed (--q), both planes\n"
    return (f"  damping (physical, air at {spec.package_pressure_pa:g} Pa): Q drive {d['q_total']:.4g}, sense "
            f"{s['q_total']:.4g} = squeeze film {s['q_squeeze_film']:.4g} (+) thermoelastic "
            f"{s['q_thermoelastic']:.4g} (+) anchor {s['q_anchor']:.4g}\n")


def cmd_design(args) -> int:
    """Run ``gyro-sim design``: check the options and paths, search, verify, write the preset.

    Returns
    -------
    int
        0 written, 1 infeasible (one line on stderr).
    """
    from gyro_sim.cli.app import check_output_file

    _check(args)
    out = check_output_file(args.out, "--out", suffix=".yaml")
    if out.suffix.lower() not in (".yaml", ".yml"):
        raise UserError(f"--out {args.out}: a device preset is a .yaml file")
    params_out = check_output_file(args.params_out, "--params-out", suffix=".yaml") if args.params_out else None
    accelerometer = _accelerometer(args, out)

    from gyro_sim.design.candidate import RAD_S_RTHZ_PER_DEG_RT_H, DesignSpec
    from gyro_sim.design.presets import write_preset
    from gyro_sim.design.record import design_section
    from gyro_sim.design.search import Infeasible, design

    spec = DesignSpec(arw_rad_s_rthz=args.arw_deg_rt_h * RAD_S_RTHZ_PER_DEG_RT_H, bandwidth_hz=args.bandwidth_hz,
                      range_rad_s=math.radians(args.range_deg_s), quality_factor=args.q, vacuum=args.vacuum,
                      output_rate_hz=args.output_rate_hz, pressure_pa=args.pressure_pa)
    try:
        res = design(spec, max_evals=args.max_evals)
    except Infeasible as exc:
        print(f"gyro-sim design: {exc}", file=sys.stderr)
        return 1
    fig = res.figures
    overrides = res.candidate.emulator_overrides(spec, res.limits)
    cmd = command_line(args, accelerometer)
    section = design_section(fig, spec, res.candidate, res.limits,
                             search={"emulator_evaluations": res.n_evaluations, "command": cmd})
    pkg = f"package at {spec.package_pressure_pa:g} Pa" if spec.physical_damping else f"fixed Q = {args.q:g}"
    header = (f"gyro_sim device preset designed by `gyro-sim design` for {args.arw_deg_rt_h:g} deg/sqrt(h), "
              f"{args.bandwidth_hz:g} Hz, +-{args.range_deg_s:g} deg/s ({pkg}).\n"
              "Read it with gyro_sim.design.presets.load_device / emulator_config.\n"
              f"generated by: {cmd}")
    write_preset(out, res.candidate.device(), overrides, section, header=header, accelerometer=accelerometer)
    if params_out is not None:
        res.candidate.device().save(params_out)
    if args.json:
        payload = {"out": str(out), "command": cmd, "device": res.candidate.device().to_dict(),
                   "emulator": overrides, "accelerometer": accelerometer, "figures": fig, "design": section}
        json.dump(payload, sys.stdout, indent=2, default=float)
        sys.stdout.write("\n")
    else:
        sys.stdout.write(_table(res, out, fig))
    return 0


#: default --max-evals
DEFAULT_MAX_EVALS = 900


def register(sub) -> None:
    """Add the ``design`` sub-command to the ``argparse`` sub-parsers ``sub``."""
    p = sub.add_parser("design", help="size a device of the paper's topology for an ARW / bandwidth / range spec")
    p.add_argument("--arw-deg-rt-h", type=float, required=True,
                   help="largest angle random walk (deg/sqrt(h)): thermomechanical + pickoff noise")
    p.add_argument("--bandwidth-hz", type=float, required=True, help="smallest -3 dB rate bandwidth (Hz)")
    p.add_argument("--range-deg-s", type=float, required=True, help="measurement range +-R (deg/s)")
    p.add_argument("--pressure-pa", type=float,
                   help="package (air) pressure for the physical damping (Pa), default 101325 (1 atm)")
    p.add_argument("--vacuum", action="store_true",
                   help="vacuum package: --pressure-pa 1 (with --q: the fixed Q may go up to 1e4 instead of 200)")
    p.add_argument("--q", type=float,
                   help="fix a constant quality factor instead of the physical damping (old model)")
    p.add_argument("--output-rate-hz", type=float, default=400.0, help="output rate of the part (Hz), default 400")
    p.add_argument("--max-evals", type=int, default=DEFAULT_MAX_EVALS,
                   help=f"emulator evaluations at most (~25 ms each), default {DEFAULT_MAX_EVALS}")
    p.add_argument("--out", required=True, help="device preset to write (.yaml: device, emulator, design)")
    p.add_argument("--params-out", help="also write the bare device (DeviceParams) file that --params reads")
    p.add_argument("--accel-grade", default=None,
                   help="accelerometer: section of the preset: consumer, industrial, tactical or none (default: "
                        "keep the section of the preset --out rewrites; a new preset has none)")
    p.add_argument("--json", action="store_true", help="machine-readable JSON on stdout (SI, units in key names)")
    p.set_defaults(func=cmd_design)
