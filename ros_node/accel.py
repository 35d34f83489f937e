"""The node's accelerometer channel: ``linear_acceleration`` of ``/imu`` (``accel_model``).

* ``none`` (default): as before, unknown (``linear_acceleration_covariance[0] = -1``, REP-145).
* ``passthrough``: the truth specific force, unchanged. Its covariance diagonal is the variance of
  double-precision rounding at 1 g, ``spacing(g)^2 / 12`` (about 2.6e-31 (m/s^2)^2): known and
  essentially exact (an all-zero covariance would mean "unknown" to a sensor_msgs/Imu consumer).
* ``noisy``: the truth through :class:`gyro_sim.emulator.errors.AccelErrorModel` (IEEE Std 1293:
  velocity random walk, bias instability, acceleration random walk, turn-on bias, scale factor,
  misalignment and cross-axis sensitivity, range, quantisation; the equations are in
  :mod:`gyro_sim.emulator.errors.accel`), the same error-model code as the gyro's IEEE-952 terms.
  The terms are the ``accel.*`` parameters, whose defaults are the ``device_preset``'s accelerometer
  grade (:data:`gyro_sim.design.presets.ACCEL_GRADES`; all off without a preset). The covariance
  diagonal is the model's stationary per-sample variance ``N^2 fs + B^2 sum w_i + q^2 / 12``
  (:meth:`~gyro_sim.emulator.errors.AccelErrorModel.sample_variance_m2_s4`), like the gyro's.

The truth is the specific force the node already takes for the gyro's g-sensitivity
(``acceleration_input``, :mod:`ros_node.environment`): the ``linear_acceleration`` of the
``imu_truth`` input (``input_type:=imu``) or ``accel_cmd``; so ``accel_model`` other than ``none``
needs one of them. REP-103 body frame (x forward, y left, z up): at rest on the ground it reads
``+9.81`` on z, which comes out on z. The truth of each output period is the environment's hold:
the mean of the input over the period, which conserves the velocity change as the rate's hold
conserves the angle (:meth:`NodeEnvironment.period_accel <ros_node.environment.NodeEnvironment.period_accel>`;
the latest value for the whole tick until the pacer hands the environment its periods).

Seeding: the model's streams come from ``SeedSequence(seed, spawn_key=(ACCEL_STREAM,))``
(:func:`gyro_sim.emulator.errors.accel.accel_seed`), never the gyro emulator's: one node seed
reproduces the run bit for bit. The accelerometer is built once per configuration (its parameters
are read-only); a later ``seed`` change rebuilds the gyro, not it.

Recording: the recorded ``/imu`` carries the published ``linear_acceleration`` and its covariance,
and ``<ns>/gyro_sim/linear_acceleration`` the truth per sample at the grid times (the internals'
stamps), so ``gyro-sim analyze`` can compare the two.
"""
from __future__ import annotations

import numpy as np

from ros_node import params as P

__all__ = ["NodeAccelerometer", "accel_base", "publish_with_accel", "PASSTHROUGH_VARIANCE_M2_S4"]

#: variance of double rounding at 1 g ((m/s^2)^2): the passthrough channel's covariance diagonal
PASSTHROUGH_VARIANCE_M2_S4 = float(np.spacing(9.80665)) ** 2 / 12.0
_FIELD_TO_ROS = {f: name for name, f in P.ACCEL_FIELDS.items()}


def accel_base(device_preset: str):
    """The accelerometer configuration the ``accel.*`` parameters start from: the preset's, else all off."""
    from gyro_sim.emulator.errors.accel import AccelErrorModelConfig

    if not device_preset:
        return AccelErrorModelConfig()
    from gyro_sim.design.presets import accel_config

    try:
        return accel_config(device_preset)
    except (OSError, ValueError) as exc:
        raise ValueError(f"device_preset={device_preset!r}: {exc}") from None


def _config(values: dict, base, specs):
    """The AccelErrorModelConfig of the ``accel.*`` values; ValueError naming the ROS parameter and unit."""
    from gyro_sim.validation import ParameterError

    changes = {}
    for name, field in P.ACCEL_FIELDS.items():
        v = float(values[name])
        changes[field] = None if field == "measurement_range_m_s2" and v == 0 else v
    try:
        return base.replace(**changes)
    except ParameterError as exc:
        name = _FIELD_TO_ROS.get(exc.field)
        if name is None:
            raise
        spec = next(s for s in specs if s.name == name)
        unit = P.unit_of(spec)
        raise ValueError(f"{name}={values[name]!r}{' ' + unit if unit else ''}: {exc.reason}") from None


class NodeAccelerometer:
    """The accelerometer of one node configuration (module docstring).

    Parameters
    ----------
    node : GyroSimNode
        Reads the truth from ``node._env.accel`` (m/s^2) at each tick.
    values : dict
        The node's parameter values.
    base : AccelErrorModelConfig
        :func:`accel_base` of the preset.
    specs : sequence of ParamSpec
        The parameter table (units for messages).

    Raises
    ------
    ValueError
        ``accel_model`` other than ``none`` without an acceleration input, or an invalid ``accel.*``
        value: one line naming the ROS parameter and its unit.
    """

    def __init__(self, node, values: dict, base, specs=P.PARAMETERS):
        self.node = node
        self.kind = values.get("accel_model", "none")
        self.enabled = self.kind != "none"
        self.model = None
        self.failures = 0  # model calls that raised (counted, logged; /imu goes on)
        self.fs_hz = float(values["rate_hz"])
        if not self.enabled:
            self.variance_m2_s4 = None
            return
        self.source = source = values.get("acceleration_input", "none")
        if source == "none" or (source == "imu" and values.get("input_type") != "imu"):
            raise ValueError(f"accel_model={self.kind!r}: needs the truth specific force: acceleration_input:=imu "
                             "(with input_type:=imu) or acceleration_input:=accel_cmd"
                             + (f" (acceleration_input={source!r})" if source != "none" else ""))
        if self.kind == "passthrough":
            self.variance_m2_s4 = np.full(3, PASSTHROUGH_VARIANCE_M2_S4)
            return
        from gyro_sim.emulator.errors.accel import AccelErrorModel, accel_seed

        self.config = _config(values, base, specs)
        self.model = AccelErrorModel(self.config, 3, seed=accel_seed(values["seed"]), fs_hz=self.fs_hz)
        self.variance_m2_s4 = self.model.sample_variance_m2_s4(self.fs_hz)

    def covariance(self) -> list:
        """``linear_acceleration_covariance`` (row-major 3x3, (m/s^2)^2): diagonal, or ``[-1, 0, ...]``."""
        if self.variance_m2_s4 is None:
            return [-1.0] + [0.0] * 8
        v = self.variance_m2_s4
        return [float(v[0]), 0.0, 0.0, 0.0, float(v[1]), 0.0, 0.0, 0.0, float(v[2])]

    def status(self, name: str, hw: str):
        """The ``<node>: accelerometer`` entry of /diagnostics: the model, its truth source, the latest truth,
        the published standard deviation per axis, failures (WARN if any)."""
        from diagnostic_msgs.msg import DiagnosticStatus

        from ros_node.diagnostics import kv

        st = DiagnosticStatus(name=name, hardware_id=hw)
        sd = np.sqrt(self.variance_m2_s4)
        st.values = [kv("accel_model", self.kind), kv("truth", self.source),
                     kv("truth [m/s^2]", "{:.6g} {:.6g} {:.6g}".format(*self.node._env.accel)),
                     kv("published sd [m/s^2]", "{:.4g} {:.4g} {:.4g}".format(*sd)),
                     kv("model failures", self.failures)]
        st.level = bytes([1 if self.failures else 0])
        st.message = f"{self.failures} model failures" if self.failures else "ok"
        return st

    def measure(self, n: int):
        """``(measured rows, truth rows)`` for the next ``n`` output periods (lists of 3, m/s^2), or None."""
        if not self.enabled:
            return None
        rows = self.node._env.period_accel(n)  # (n, 3): each period's mean (ros_node.environment)
        truth = rows.tolist()
        if self.model is None:  # passthrough
            return truth, truth
        try:
            meas = self.model.apply(np.asarray(rows, dtype=float), self.fs_hz).tolist()
        except Exception as exc:  # noqa: BLE001 - never stops /imu (the environment keeps the truth finite)
            self.failures += 1
            self.node.get_logger().error(f"accelerometer model failed ({exc!r}): the truth published for "
                                         f"{n} samples ({self.failures} failures so far)", throttle_duration_sec=2.0)
            meas = truth
        return meas, truth


def publish_with_accel(msg, publish, stamps, rates, acc) -> None:
    """The node's ``/imu`` loop with the accelerometer: one message per ``(stamp_ns, rate row, measured
    acceleration row)``, back to back (``msg``: the node's Imu template; ``acc``: :meth:`NodeAccelerometer.measure`)."""
    st, av, la = msg.header.stamp, msg.angular_velocity, msg.linear_acceleration
    for s, r, a in zip(stamps, rates, acc[0], strict=True):
        st.sec, st.nanosec = divmod(s, 1_000_000_000)
        av.x, av.y, av.z = r
        la.x, la.y, la.z = a
        publish(msg)
