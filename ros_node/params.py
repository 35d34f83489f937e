"""ROS parameter <-> :class:`gyro_sim.emulator.EmulatorConfig` mapping, as one table.

Every ROS parameter of the ``gyro_sim`` node is one :class:`ParamSpec` row in
:data:`PARAMETERS`. A row either maps onto a (possibly nested, dotted) field of
``EmulatorConfig`` -- then its default is read from the core's own default and
the core's validation (``ValueError`` naming the field) is the rejection reason
of a runtime change -- or it is a node-level setting (``field=None``).

Adding a core field to the node is one line here. Core and node ship together,
so every row's ``field`` exists in ``EmulatorConfig`` (a test checks the table).

This module never imports rclpy at import time; :func:`descriptor` imports
``rcl_interfaces`` lazily.
"""
from __future__ import annotations

import dataclasses
import re
from dataclasses import dataclass
from typing import Any, Callable, Iterable, Mapping, Sequence

_MISSING = object()


@dataclass(frozen=True)
class ParamSpec:
    """One ROS parameter.

    name:        ROS parameter name (dots = YAML nesting, e.g. ``errors.arw``)
    field:       dotted ``EmulatorConfig`` field path, or None for a node-level setting
    type:        float, int, str or bool (the ROS parameter type)
    default:     ROS default; None for a config row = take the core's default
    description: what it is, with units in brackets
    range:       (lo, hi) inclusive, for float/int; None = unbounded
    read_only:   structural: fixed for the lifetime of the node
    choices:     allowed values of a string parameter
    convert:     ROS value -> config value (e.g. a file name -> DeviceParams); :data:`KEEP` = leave
                 the base configuration's field as it is
    yaml_bools:  for a string parameter whose choices YAML 1.1 reads as booleans (``off``):
                 ``{bool: choice}``; the parameter is then declared with dynamic typing and a
                 boolean given on the command line or in a params file reads as that choice
    """

    name: str
    field: str | None
    type: type
    default: Any
    description: str
    range: tuple[float, float] | None = None
    read_only: bool = False
    choices: tuple[str, ...] | None = None
    convert: Callable[[Any], Any] | None = None
    yaml_bools: Mapping[bool, str] | None = None


#: a ``convert`` result meaning "keep the base configuration's value" (e.g. no device file given)
KEEP = object()


def _device_from_file(path: str):
    """``device_params_file`` -> DeviceParams; empty string = keep the base device (the preset's or Table 1)."""
    from gyro_sim.physics.params import DeviceParams  # core module, imported only when used

    if not path:
        return KEEP
    return DeviceParams.from_file(path)


P = ParamSpec
#: The node's parameters. Structural ones are read-only.
PARAMETERS: tuple[ParamSpec, ...] = (
    # --- structure (read-only) ---------------------------------------------------------
    P("rate_hz", "output_rate_hz", float, 400.0,
      "Output rate of /imu = emulator output-sample rate [Hz]", (1.0, 5000.0), read_only=True),
    P("axes", "n_axes", int, 3,
      "Sensitive axes: 3 = x, y, z; 1 = x only (y, z published as 0 with variance 1e6) [-]",
      (1, 3), read_only=True),
    P("seed", None, int, 0,
      "Seed of the noise generator (numpy SeedSequence); a change rebuilds the emulator [-]",
      (0, 2**31 - 1)),
    # --- device and electronics (mapped onto EmulatorConfig) ----------------------------
    P("device_preset", None, str, "",
      "Device preset: a name in share/gyro_sim/devices (paper_air, paper_vacuum, consumer_1deg_rt_h, "
      "tactical_0p1deg_rt_h) or a file written by `gyro-sim design`; it sets the device and its "
      "operating point, which the other parameters then override; empty = the Table-1 device in air [-]",
      read_only=True),
    P("device_params_file", "device", str, "",
      "Device parameter file (YAML/JSON, SI units) read by DeviceParams.from_file; "
      "empty = built-in Table 1 device [path]", convert=_device_from_file),
    P("v_dc", "v_dc_v", float, None,
      "DC bias voltage on both electrodes (unless v_dc_drive / v_dc_sense set one) [V]; must stay below "
      "static pull-in", (0.0, 1000.0)),
    P("v_dc_drive", "v_dc_drive_v", float, 0.0,
      "DC bias of the drive electrode alone [V]; 0 = v_dc; with V_AC^2/2 it must stay below the drive "
      "plane's pull-in", (0.0, 1000.0), convert=lambda v: None if v == 0 else float(v)),
    P("v_dc_sense", "v_dc_sense_v", float, 0.0,
      "DC bias of the sense electrode alone [V]; 0 = v_dc; must stay below the sense plane's pull-in "
      "(a higher sense than drive bias tunes the sense mode down onto the drive: `gyro-sim modes --match`)",
      (0.0, 1000.0), convert=lambda v: None if v == 0 else float(v)),
    P("v_ac", "v_ac_v", float, None,
      "AC drive voltage amplitude [V]; 0 = derived from drive_amplitude_fraction at resonance",
      (0.0, 1000.0), convert=lambda v: None if v == 0 else float(v)),
    P("quality_factor", "quality_factor", float, None,
      "Mechanical quality factor Q of drive and sense modes [-]; > 0 (the core needs > 0.5)", (0.0, 1.0e7)),
    P("drive_mode", "drive_mode", str, None,
      "Drive loop: open_loop (fixed AC at the computed resonance) or closed_loop (PLL + AGC) [-]",
      choices=("open_loop", "closed_loop")),
    # --- run-time loops (issue 18; gyro_sim.emulator.control_loops) ----------------------------
    P("mode_matching", "mode_matching", str, None,
      "Run-time mode matching: off, or auto (a loop raises the stiffer plane's bias until the split is "
      "below 0.1 Hz, from a quadrature pilot; the drive plane needs drive_mode closed_loop) [-]",
      choices=("off", "auto"), yaml_bools={False: "off"}),
    P("quadrature_nulling", "quadrature_nulling", str, None,
      "Run-time quadrature nulling: off, or on (a DC voltage on diagonal electrodes cancels the "
      "cross-coupling) [-]", choices=("off", "on"), yaml_bools={False: "off", True: "on"}),
    # --- force-to-rebalance sense (issue 18; gyro_sim.emulator.force_rebalance) ----------------
    P("sense_mode", "sense_mode", str, None,
      "Sense readout: open_loop (the demodulated pickoff is the rate) or force_rebalance (a PI loop at the "
      "mid rate holds the sense mode at rest; the rebalance force is the rate, scale factor 2 gamma_c w_d a_d "
      "independent of Q and the split; either drive_mode, the environment, quadrature nulling; not with "
      "mode_matching auto) [-]",
      choices=("open_loop", "force_rebalance")),
    P("ftr_bandwidth_hz", "ftr_bandwidth_hz", float, None,
      "Force-to-rebalance loop: closed-loop -3 dB bandwidth; the PI gains follow from it; at most ~200 Hz "
      "at the default 6.4 kHz mid rate, keep it below lpf_cutoff_hz [Hz]", (0.0, 1.0e4)),
    P("drive_amplitude_fraction", "drive_amplitude_fraction", float, None,
      "AGC drive amplitude set-point as a fraction of the electrode gap [-]", (0.0, 1.0)),
    P("temperature_k", "temperature_k", float, None,
      "Device temperature at start (geometry and modulus, thermo-mechanical noise, damping) and, with "
      "temperature_input=param, the ambient: a change moves the ambient, which the device follows through "
      "thermal_time_constant_s, no rebuild [K]", (0.0, 1000.0)),
    # --- real-device errors and environment (issue 17; ros_node.environment) ------------
    P("thermal_time_constant_s", "thermal_time_constant_s", float, None,
      "First-order lag of the device temperature behind the ambient; 0 = the device is at the ambient [s]",
      (0.0, 1.0e6)),
    P("temperature_input", None, str, "param",
      "Ambient temperature: param = the temperature_k parameter; topic = sensor_msgs/Temperature on "
      "temperature (degC) [-]", read_only=True, choices=("param", "topic")),
    P("acceleration_input", None, str, "none",
      "Linear acceleration (specific force, +9.81 up at rest) the device feels: none; imu = the "
      "linear_acceleration of the imu_truth input; accel_cmd = geometry_msgs/Vector3Stamped on accel_cmd [-]",
      read_only=True, choices=("none", "imu", "accel_cmd")),
    P("cross_section_skew_rad", "device.cross_section_skew_rad", float, None,
      "Shear angle of the beam's cross-section: the planes' elastic coupling, quadrature [rad]", (-0.01, 0.01)),
    P("demod_phase_error_rad", "readout.demod_phase_error_rad", float, None,
      "Phase error of the demodulator's I/Q reference: bias Omega_q sin(phi), scale factor cos(phi) [rad]",
      (-1.5707963, 1.5707963)),
    P("feedthrough_capacitance_f", "readout.feedthrough_capacitance_f", float, None,
      "Feedthrough capacitance from the drive electrode to the sense pickoff [F]", (0.0, 1.0e-12)),
    P("vibration_m_s2", "vibration_m_s2", float, None,
      "Amplitude of a vibration tone along vibration_axis (specific force) [m/s^2]", (0.0, 1.0e4)),
    P("vibration_frequency_hz", "vibration_frequency_hz", float, 0.0,
      "Frequency of the vibration tone; 0 = the drive frequency [Hz]", (0.0, 1.0e6),
      convert=lambda v: None if v == 0 else float(v)),
    P("vibration_axis", "vibration_axis", str, None, "Body axis of the vibration tone [-]", choices=("x", "y", "z"),
      yaml_bools={True: "y"}),
    P("lpf_cutoff_hz", "readout.lpf_cutoff_hz", float, None,
      "Demodulator low-pass cut-off = rate bandwidth [Hz]", (0.0, 1.0e5)),
    P("lpf_order", "readout.lpf_order", int, None, "Demodulator low-pass order [-]", (1, 8)),
    P("omega_cache_tol", "omega_cache_tol_rad_s", float, None,
      "Carrier (reference) path only, unused by the default output-rate integrator: rate change that "
      "rebuilds the exact discretisation; below it the difference enters as "
      "first-order Coriolis forcing (second-order error, < 1e-7 rad/s noise-free at 0.05) [rad/s]", (0.0, 10.0)),
    # --- error model (IEEE-952 terms) ---------------------------------------------------
    P("errors.arw", "errors.angle_random_walk_rad_s_rthz", float, None,
      "Extra angle random walk (white rate noise density) on top of the physical noise "
      "[rad/s/sqrt(Hz)]", (0.0, 1.0)),
    P("errors.bias_instability", "errors.bias_instability_rad_s", float, None,
      "Bias instability (flicker floor of the Allan deviation) [rad/s]", (0.0, 1.0)),
    P("errors.rrw", "errors.rate_random_walk_rad_s_rts", float, None,
      "Rate random walk [rad/s/sqrt(s)]", (0.0, 1.0)),
    P("errors.turn_on_bias", "errors.turn_on_bias_sigma_rad_s", float, None,
      "Turn-on bias standard deviation (drawn once per start from the seed) [rad/s]", (0.0, 10.0)),
    P("errors.scale_factor_sigma_ppm", "errors.scale_factor_sigma_ppm", float, None,
      "Scale factor error standard deviation (drawn per axis from the seed) [ppm]", (0.0, 1.0e6)),
    P("errors.range", "errors.measurement_range_rad_s", float, None,
      "Measurement range; beyond it the output saturates [rad/s]", (0.0, 1.0e4)),
    P("errors.quantization", "errors.quantum_rad_s", float, None,
      "Output quantum (0 = none) [rad/s]", (0.0, 1.0)),
    P("noise", "noise", str, None,
      "Noise switch: physical = every source as configured; off = no random source (deterministic, "
      "seed-independent; the covariance then holds the integrator's accuracy floor); ieee_only = "
      "physics noise off, the errors.* IEEE-952 terms on [-]", choices=("physical", "off", "ieee_only"),
      yaml_bools={False: "off"}),
    P("thermomechanical_noise", "thermomechanical_noise", bool, None,
      "Brownian force noise of both modes (4 k_B T c) on or off [-]"),
    # --- accelerometer channel (IEEE-1293 terms; ros_node.accel) ----------------------
    P("accel_model", None, str, "none",
      "linear_acceleration of /imu: none = unknown (covariance[0] = -1, REP-145); passthrough = the truth "
      "specific force of acceleration_input, unchanged; noisy = the truth through the accelerometer error "
      "model (accel.*), with its covariance [-]", read_only=True, choices=("none", "passthrough", "noisy")),
    P("accel.vrw", None, float, 0.0,
      "Accelerometer velocity random walk (white noise density); default the device_preset's grade "
      "[m/s^2/sqrt(Hz)]", (0.0, 1.0), read_only=True),
    P("accel.bias_instability", None, float, 0.0,
      "Accelerometer bias instability (flicker floor of the Allan deviation / 0.664) [m/s^2]", (0.0, 1.0),
      read_only=True),
    P("accel.random_walk", None, float, 0.0, "Accelerometer acceleration random walk [m/s^2/sqrt(s)]",
      (0.0, 1.0), read_only=True),
    P("accel.turn_on_bias", None, float, 0.0,
      "Accelerometer turn-on bias standard deviation (drawn per axis at start from the seed) [m/s^2]",
      (0.0, 10.0), read_only=True),
    P("accel.scale_factor_sigma_ppm", None, float, 0.0,
      "Accelerometer scale-factor error standard deviation (drawn per axis from the seed) [ppm]",
      (0.0, 1.0e6), read_only=True),
    P("accel.misalignment", None, float, 0.0,
      "Accelerometer misalignment: sigma of each off-diagonal axis-matrix element (drawn from the seed) [rad]",
      (0.0, 0.1), read_only=True),
    P("accel.cross_axis", None, float, 0.0,
      "Accelerometer cross-axis sensitivity: sigma of each off-diagonal element (drawn from the seed) [-]",
      (0.0, 0.1), read_only=True),
    P("accel.range", None, float, 0.0,
      "Accelerometer input range, beyond it the output saturates; 0 = no limit [m/s^2]", (0.0, 1.0e4),
      read_only=True),
    P("accel.quantization", None, float, 0.0, "Accelerometer output quantum (LSB; 0 = none) [m/s^2]",
      (0.0, 10.0), read_only=True),
    # --- node: input ------------------------------------------------------------------
    P("frame_id", None, str, "imu_link", "header.frame_id of /imu [-]"),
    P("input_type", None, str, "cmd",
      "Input: cmd = geometry_msgs/Vector3Stamped on angular_rate_cmd; imu = ground-truth "
      "sensor_msgs/Imu (angular_velocity used) on imu_truth [-]",
      read_only=True, choices=("cmd", "imu")),
    P("input_topic", None, str, "",
      "Input topic name; empty = angular_rate_cmd (cmd) or imu_truth (imu) [-]", read_only=True),
    P("input_timeout_s", None, float, 0.5,
      "A command older than this is stale: flagged in /diagnostics and stale_policy applies [s]",
      (0.001, 3600.0)),
    P("stale_policy", None, str, "hold",
      "What a stale command does: hold = keep the last rate; zero = true rate drops to 0 [-]",
      choices=("hold", "zero")),
    P("input_limit_policy", None, str, "clamp",
      "A finite command beyond the model's validity domain (figures rate_limit_rad_s, per axis): "
      "clamp = that axis is clamped to the domain edge (sign kept); reject = the whole command is "
      "dropped and the last valid rate held. Counted in /diagnostics (WARN) either way [-]",
      choices=("clamp", "reject")),
    # --- node: real time, diagnostics, recording --------------------------------------
    P("max_catchup_s", None, float, 0.5,
      "If the node falls further behind than this, skip ahead (dropped samples counted) [s]",
      (0.001, 60.0)),
    P("compute_ahead_s", None, float, 0.00125,
      "Emulate each sample this long before its stamp, from the input received until then, and "
      "publish it at its stamp (at most half a period; 0: emulate and publish at the stamp) [s]",
      (0.0, 0.1), read_only=True),
    P("diagnostics_period_s", None, float, 1.0, "Period of /diagnostics [s]", (0.05, 60.0),
      read_only=True),
    P("record", None, bool, False,
      "Record the run (inputs, /imu, internals, diagnostics, metadata) to an MCAP file [-]",
      read_only=True),
    P("record_dir", None, str, "recordings",
      "Directory of the MCAP recordings (created if missing) [path]", read_only=True),
    P("record_min_free_mb", None, float, 100.0,
      "Stop recording cleanly (file finalised with its summary) when the recording file system has less "
      "free space than this or than 5 % of its size, whichever is smaller; 0 = never [MB]", (0.0, 1.0e7),
      read_only=True),
    P("record_max_duration_s", None, float, 0.0,
      "Split the recording into pieces <base>_<k>.mcap of this long (each complete, with its summary; a "
      "piece rolls over at the first tick past it; no message lost or repeated at a boundary); "
      "0 = one file [s]", (0.0, 1.0e7), read_only=True),
    P("record_max_size_mb", None, float, 0.0,
      "Split the recording into pieces of at most about this size (checked as it is written); 0 = no size "
      "limit [MB]", (0.0, 1.0e7), read_only=True),
    # --- node: sensor timing (see ros_node.timing) ------------------------------------
    P("sample_clock_ppm", None, float, 0.0,
      "Offset of the sensor's sample clock: in node time samples come every 1/(rate_hz (1 + ppm 1e-6)); "
      "the emulator still steps 1/rate_hz of sensor time [ppm]", (-1.0e4, 1.0e4), read_only=True),
    P("stamp_source", None, str, "sample_time",
      "header.stamp of /imu: sample_time = the sample's grid time; receive_time = grid time + latency_s "
      "+ exponential jitter (mean latency_jitter_s), and the message is published at that time [-]",
      read_only=True, choices=("sample_time", "receive_time")),
    P("latency_s", None, float, 0.0,
      "receive_time only: fixed transport latency from the sample to its receive stamp [s]", (0.0, 1.0),
      read_only=True),
    P("latency_jitter_s", None, float, 0.0,
      "receive_time only: mean of the one-sided exponential latency jitter (seeded from seed) [s]",
      (0.0, 1.0), read_only=True),
    P("publish_batch", None, int, 1,
      "Samples per burst (FIFO-reading driver): publish_batch consecutive samples back-to-back every "
      "publish_batch periods, each with its own stamp [-]", (1, 1000), read_only=True),
    P("lifecycle", None, bool, False,
      "Start as a managed (lifecycle) node: unconfigured until configure, /imu only while active [-]",
      read_only=True),
)
del P

#: the accelerometer rows (node-level, ros_node.accel): ROS name -> AccelErrorModelConfig field; their
#: defaults are the device_preset's accelerometer grade (gyro_sim.design.presets.accel_config)
ACCEL_FIELDS: dict[str, str] = {
    "accel.vrw": "velocity_random_walk_m_s2_rthz",
    "accel.bias_instability": "bias_instability_m_s2",
    "accel.random_walk": "acceleration_random_walk_m_s2_rts",
    "accel.turn_on_bias": "turn_on_bias_sigma_m_s2",
    "accel.scale_factor_sigma_ppm": "scale_factor_sigma_ppm",
    "accel.misalignment": "misalignment_sigma_rad",
    "accel.cross_axis": "cross_axis_sigma",
    "accel.range": "measurement_range_m_s2",
    "accel.quantization": "quantum_m_s2",
}


# --- config field paths ---------------------------------------------------------------------
def _get_path(obj, path: str, default=_MISSING):
    for part in path.split("."):
        if not dataclasses.is_dataclass(obj) or part not in {f.name for f in dataclasses.fields(obj)}:
            if default is _MISSING:
                raise AttributeError(path)
            return default
        obj = getattr(obj, part)
    return obj


def _to_ros(spec: ParamSpec, value):
    """A core value -> the ROS parameter value of ``spec``'s type."""
    if spec.type is float:
        return float(value)
    if spec.type is int:
        return int(value)
    if spec.type is bool:
        return bool(value)
    return "" if value is None else str(value)


def default_value(spec: ParamSpec, config, accel=None):
    """ROS default: the table's, else the core config's current field value; an accelerometer row
    (:data:`ACCEL_FIELDS`) takes ``accel``'s (an AccelErrorModelConfig: the preset's grade) when given."""
    if accel is not None and spec.name in ACCEL_FIELDS:
        value = getattr(accel, ACCEL_FIELDS[spec.name])
        return 0.0 if value is None else float(value)  # range None = no limit = 0
    if spec.default is not None or spec.field is None:
        return spec.default
    if spec.convert is not None:  # e.g. device: no ROS-typed core default
        return spec.type()
    return _to_ros(spec, _get_path(config, spec.field))


def normalize(spec: ParamSpec, value):
    """The ROS value as the table means it: a YAML boolean of a ``yaml_bools`` row becomes its choice."""
    if spec.yaml_bools is not None and isinstance(value, bool) and value in spec.yaml_bools:
        return spec.yaml_bools[value]
    return value


def check_value(spec: ParamSpec, value) -> None:
    """Checks the table itself can do (type, range, choices); raises ValueError."""
    if spec.type is float and isinstance(value, int) and not isinstance(value, bool):
        value = float(value)
    if not isinstance(value, spec.type) or (spec.type is int and isinstance(value, bool)):
        raise ValueError(f"{spec.name}={value!r}: must be of type {spec.type.__name__}")
    if spec.type in (float, int):
        if value != value or value in (float("inf"), float("-inf")):
            raise ValueError(f"{spec.name}={value!r}: must be finite")
        if spec.range is not None and not (spec.range[0] <= value <= spec.range[1]):
            unit = unit_of(spec)
            raise ValueError(f"{spec.name}={value!r}{' ' + unit if unit else ''}: must lie in "
                             f"[{spec.range[0]}, {spec.range[1]}]{' ' + unit if unit else ''}")
    if spec.choices is not None and value not in spec.choices:
        raise ValueError(f"{spec.name}={value!r}: must be one of {', '.join(spec.choices)}")


def _replace(obj, **changes):
    if hasattr(obj, "replace"):
        return obj.replace(**changes)
    return dataclasses.replace(obj, **changes)


def _apply_changes(config, changes: Mapping[str, Any]):
    """Apply {dotted path: value} to a frozen dataclass tree, innermost first."""
    top: dict[str, Any] = {}
    nested: dict[str, dict[str, Any]] = {}
    for path, value in changes.items():
        head, _, rest = path.partition(".")
        if rest:
            nested.setdefault(head, {})[rest] = value
        else:
            top[head] = value
    for head, sub in nested.items():
        top[head] = _apply_changes(top.get(head, getattr(config, head)), sub)
    return _replace(config, **top) if top else config


def build_config(values: Mapping[str, Any], base=None, specs: Sequence[ParamSpec] = PARAMETERS):
    """EmulatorConfig from ROS values ``{ros name: value}``; unknown names are ignored.

    Raises ValueError whose message names the ROS parameter and the core's reason.
    """
    if base is None:
        from gyro_sim.emulator import EmulatorConfig

        base = EmulatorConfig()
    by_name = {s.name: s for s in specs}
    changes: dict[str, Any] = {}
    for name, value in values.items():
        spec = by_name.get(name)
        path = None if spec is None else spec.field
        if path is None:
            continue
        value = normalize(spec, value)
        check_value(spec, value)
        if spec.convert is not None:
            try:
                value = spec.convert(value)
            except (OSError, ValueError, KeyError, TypeError) as exc:
                raise ValueError(f"{name}={values[name]!r}: {exc}") from exc
            if value is KEEP:
                continue
        elif spec.type is float:
            value = float(value)
        changes[path] = value
    try:
        return _apply_changes(base, changes)
    except ValueError as exc:
        raise ValueError(user_error_text(exc, values, specs)) from exc


def unit_of(spec: ParamSpec) -> str:
    """The unit in a row's description, in brackets (``[V]`` -> ``V``; ``-`` and ``path`` -> empty):
    the one it ends with, else its first."""
    d = spec.description.rstrip()
    found = re.findall(r"\[([^\[\]]+)\]", d)
    if not found:
        return ""
    u = (found[-1] if d.endswith("]") else found[0]).strip()
    return "" if u in ("-", "path") else u


def user_error_text(exc: ValueError, values: Mapping[str, Any], specs: Sequence[ParamSpec] = PARAMETERS) -> str:
    """:func:`_user_message` of a core error raised for the ROS ``values`` (build or emulator construction)."""
    if any(str(exc).startswith(f"{s.name}=") for s in specs):  # already in the user's terms
        return str(exc)
    ros = _ros_name_of(str(exc), getattr(exc, "field", None), specs)
    return _user_message(exc, ros, values, {s.name: s for s in specs})


def _user_message(exc: ValueError, ros: str | None, values: Mapping[str, Any], by_name) -> str:
    """A core error in the user's terms: the ROS parameter as set, with its unit, and the core's reason.

    ``v_dc_v=40.0: at or beyond pull-in`` becomes ``v_dc=40.0 V: at or beyond pull-in``. An error
    on a field no parameter sets directly (e.g. the V_AC derived from the drive amplitude) names
    the parameter that led to it, then the core's own message.
    """
    reason = getattr(exc, "reason", None)
    if ros is None:
        return str(exc)
    spec = by_name[ros]
    unit = unit_of(spec)
    shown = f"{ros}={values.get(ros)!r}" + (f" {unit}" if unit else "")
    field = getattr(exc, "field", None)
    direct = field is not None and spec.field is not None and field in (spec.field, spec.field.rsplit(".", 1)[-1])
    if reason is not None and direct:
        return f"{shown}: {reason}"
    return f"{shown}: {exc}"


def _ros_name_of(message: str, field, specs) -> str | None:
    """The ROS parameter named by a core error (its ``field`` attribute or message)."""
    for s in specs:
        path = s.field
        if path and field is not None and field in (path, path.rsplit(".", 1)[-1]):
            return s.name
    for s in specs:
        path = s.field
        if path and message.startswith(path.rsplit(".", 1)[-1] + "="):
            return s.name
    return None


def config_values(config, specs: Iterable[ParamSpec] = PARAMETERS) -> dict[str, Any]:
    """{ros name: value} of the config-mapped rows (for metadata and docs)."""
    out = {}
    for s in specs:
        if s.field is not None and s.convert is None:
            out[s.name] = _to_ros(s, _get_path(config, s.field))
    return out


# --- rclpy descriptors (lazy imports) ---------------------------------------------------------
def descriptor(spec: ParamSpec):
    from rcl_interfaces.msg import (
        FloatingPointRange,
        IntegerRange,
        ParameterDescriptor,
        ParameterType,
    )

    ptype = {
        float: ParameterType.PARAMETER_DOUBLE,
        int: ParameterType.PARAMETER_INTEGER,
        str: ParameterType.PARAMETER_STRING,
        bool: ParameterType.PARAMETER_BOOL,
    }[spec.type]
    d = ParameterDescriptor(
        name=spec.name, type=ptype, description=spec.description, read_only=spec.read_only,
        dynamic_typing=spec.yaml_bools is not None,  # `noise:=off` arrives as a YAML boolean
    )
    if spec.range is not None and spec.type is float:
        d.floating_point_range = [
            FloatingPointRange(from_value=float(spec.range[0]), to_value=float(spec.range[1]), step=0.0)
        ]
    elif spec.range is not None and spec.type is int:
        d.integer_range = [
            IntegerRange(from_value=int(spec.range[0]), to_value=int(spec.range[1]), step=1)
        ]
    constraints = []
    if spec.choices:
        constraints.append("one of: " + ", ".join(spec.choices))
    if spec.field:
        constraints.append(f"maps to EmulatorConfig.{spec.field}; validated by the core")
    d.additional_constraints = "; ".join(constraints)
    return d


def markdown_table(specs: Iterable[ParamSpec] = PARAMETERS, config=None) -> str:
    """The parameter table as Markdown (for the README / docs)."""
    rows = ["| parameter | type | default | range / choices | read-only | maps to | description |",
            "| --- | --- | --- | --- | --- | --- | --- |"]
    for s in specs:
        dflt = s.default
        if dflt is None and config is not None and s.field:
            dflt = default_value(s, config)
        rng = (f"[{s.range[0]:g}, {s.range[1]:g}]" if s.range else "") or (
            ", ".join(s.choices) if s.choices else "")
        rows.append(f"| `{s.name}` | {s.type.__name__} | {'' if dflt is None else repr(dflt)} | {rng} | "
                    f"{'yes' if s.read_only else ''} | {s.field or '(node)'} | {s.description} |")
    return "\n".join(rows)


if __name__ == "__main__":  # print the parameter table (Markdown)
    from gyro_sim.emulator import EmulatorConfig

    print(markdown_table(config=EmulatorConfig()))
