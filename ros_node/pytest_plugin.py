"""pytest plugin ``gyro_sim``: the emulated gyroscope as a fixture in your CI (installed with ``gyro_sim[ros]``).

Registered through the ``pytest11`` entry point, so ``pip install 'gyro_sim[ros]'`` is all it takes.
Without rclpy (the core alone) it registers nothing and pytest runs as usual.

Fixture ``gyro_sim_node``
-------------------------
A factory: ``gyro_sim_node(lockstep=False, namespace=None, wait=True, **params)`` starts the installed node
(``lib/gyro_sim/node``, what ``ros2 run gyro_sim node`` runs) as its own process with the node
parameters ``params`` (names as in ``python -m ros_node.params``; dotted ones as
``**{"errors.arw": 1e-3}``), and returns a handle once the node is ready. Every test gets its own
``ROS_DOMAIN_ID`` (leased from a lock file per domain, so parallel pytest processes on one machine
never share one) and ``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST``: no traffic leaves loopback. The
first node of a test runs in the root namespace (``/imu``), the others in ``/gyro_sim_1``,
``/gyro_sim_2``, ... unless ``namespace=`` says otherwise.

The handle
----------
``command(x, y, z)``
    Command the body rate (rad/s, body frame); the node holds it until the next command.
``stream(profile, rate_hz=None, seconds=None)``
    Stream a profile as commands at ``rate_hz`` (default: the node's rate): an ``(n, 3)`` array
    (rad/s, row ``i`` at ``t = i / rate_hz``) or a callable ``profile(t) -> (x, y, z)`` of the time
    since the stream's start, for ``seconds``. Returns the ``/imu`` samples of the stream.
``imu(seconds=None, n=None)``
    The next ``n`` samples (or ``seconds`` of them) as :class:`ros_node.harness.ImuSamples`: numpy
    arrays ``.stamp_s`` (n,), ``.stamp_ns``, ``.rate_rad_s`` (n, 3), ``.covariance`` (n, 3, 3).
``diagnostics()``
    The node's latest ``/diagnostics`` as ``{status name: {key: value, "_level": 0|1|2, "_message": ...}}``.
``set_params(**values)``
    Run-time parameter change through the node's ``set_parameters`` service (rcl_interfaces
    ``SetParameters``); ``ValueError`` with the node's reason when it refuses (e.g. ``v_dc`` beyond pull-in).
``recording``
    The MCAP path with ``record=True`` (written to the test's temporary directory unless
    ``record_dir`` is given), else None; finalised when the node has stopped (``stop()``).
``figures()``
    The emulator's figures for the node's parameters (ARW, bandwidth, variance...), from the core.
``wait_ready()``
    With ``gyro_sim_node(wait=False)`` the call returns at once and this waits: several nodes start
    in parallel.
``stop()``, ``alive()``, ``pid``, ``log()``, ``name``, ``namespace``, ``domain_id`` (via ``gyro_sim_node.domain_id``).

Teardown sends SIGINT to every node and **fails the test** if one did not exit with status 0 or
logged a Python traceback; a node that dies during the test fails the call that was waiting on it,
with the end of its log. ``gyro_sim_node.domain_id`` and ``gyro_sim_node.env`` (the environment of
the node processes) let the test start its own ROS processes on the same graph.

Lock-step mode
--------------
``gyro_sim_node(lockstep=True, ...)`` runs the node on a clock the fixture owns (``use_sim_time``;
the node's ``/clock``, remapped into its namespace when it has one). Each call then emulates output
periods one at a time: confirm the period's command (below), advance ``/clock`` by exactly one
period, wait for that period's ``/imu``. Nothing depends on the machine's load, only on the seed,
the inputs and the parameters: the samples are those of ``gyro-sim simulate`` with the same
``--seed``, profile and parameters (see "Equivalence" below for how exactly). The price is
speed: a period costs one or two round trips through DDS instead of 2.5 ms of wall time per 400 Hz
sample in real time (measured on a 2-core VM at a load average of ~10: 3-9 ms per period, 12-23
ms with a CPU-burning process on each core as well).

* *Start.* After discovery the fixture publishes ``/clock`` = 1 s and waits until the node confirms
  (through its input acknowledgement, below) that its sample grid started there. No sample is
  emulated yet: the first sample a test gets is the run's first, stamped 1 s + 1/rate_hz (sample
  ``k`` is stamped ``1 s + k / rate_hz``; ``gyro-sim simulate`` stamps it ``k / rate_hz``).
* *Inputs.* The node assigns every input by its receive time on the node clock and holds, over an
  output period, the mean of the input over it (:mod:`ros_node.input_stream`). The command for
  period ``k`` must therefore be taken by the node while its clock still reads the period's start.
  DDS orders messages only within one topic: had the fixture published the command and then the
  clock, a loaded node could handle the clock first and emulate period ``k`` with the old rate.
  So the node offers, with ``use_sim_time`` only, ``~/input_ack`` (:mod:`ros_node.lockstep`): one
  reliable message per input, published by the input callback *after* the input is in the pacer's
  queue. The fixture publishes a command, waits for its acknowledgement (matched by the command's
  ``frame_id``; it also checks the node took it at the period's start, on the same clock reading),
  and only then advances ``/clock``: the next tick sees the command whatever the load. This keeps
  the node change to one callback line, and the real-time path untouched; the alternatives were
  worse (assigning inputs by header stamp would still need a confirmation before the clock moves,
  and a service would bypass the subscription a real stack uses).
* *Streams.* ``stream()`` in lock-step sends one command per output period: the mean of the
  streamed (piecewise-constant) input over that period, computed with the node's own code; at the
  node's rate that is ``profile(k / rate_hz)`` for period ``k``, exactly ``simulate``'s held rate
  (:class:`gyro_sim.runs.profiles.RateProfile`). An unchanged command is not re-sent except every
  ``input_timeout_s / 4`` of sim time, so the node never sees the stream as stale.
* *Seeds.* The node builds ``GyroEmulator(config, seed=seed)`` as ``simulate`` does. A run-time
  parameter change that rebuilds the emulator re-seeds it with a child stream of the seed (the
  node's rule): from then on a run has no ``simulate`` counterpart.
* *Losses.* A lost ``/clock`` or command (best-effort readers) is re-sent each second while waiting;
  a re-sent value is the same, so it changes nothing. A lost ``/imu`` sample cannot be asked for
  again: the test fails after ``--gyro-sim-timeout`` naming the period (one message in flight at a
  time never overflows a queue; not seen in any run). Lock-step needs the ideal sensor timing
  (``sample_clock_ppm=0``, ``stamp_source=sample_time``, ``publish_batch=1``).
* *Equivalence.* ``tests/ros/test_pytest_plugin_lockstep.py`` runs ``gyro-sim simulate`` and the
  lock-step node on the same seed, profile and parameters and compares every ``/imu`` sample: the
  closed-loop device with its physical noise bit for bit, also under a CPU-burning process on every
  core; the open-loop device with the IEEE-952 terms within 1e-13 rad/s (simulate's one-second
  batches and the node's one-period steps order the same sums differently), with its physical
  noise within 1e-12 rad/s too (the carrier phase is one function of the period count in both
  paths); the lock-step run itself gives the same bits on every run, whatever the load.

Real time or lock-step?
-----------------------
Real time tests what a robot sees (latency, jitter, dropped samples, ``/diagnostics`` under load),
but its samples move with the machine's load: assert statistics with margins. Lock-step gives the
same samples on every run, whatever the load: assert exact numbers, bounds from the device's
figures, or equality with a ``gyro-sim simulate`` run.

Options
-------
``--gyro-sim-param NAME=VALUE``
    A node parameter for every node of the session (repeatable; VALUE read as YAML, as
    ``-p NAME:=VALUE`` is); a fixture call's own parameters win.
``--gyro-sim-keep-logs``
    Keep every node's log (in the test's temporary directory, listed at the end of the run); without
    it a node's log is deleted after a clean stop, and its last lines are part of any failure.
``--gyro-sim-timeout SECONDS``
    Longest single wait (a node start, a reply) before the test fails (default 120: a loaded CI
    machine can take tens of seconds to start a node).

Example::

    def test_heading(gyro_sim_node):
        gyro = gyro_sim_node(lockstep=True, seed=1, device_preset="consumer_1deg_rt_h")
        gyro.imu(seconds=0.25)  # power-up: the drive amplitude (and the scale factor) settles in ~25 ms
        s = gyro.stream(lambda t: (0.0, 0.0, math.pi / 4 if t < 2.0 else 0.0), seconds=3.0)
        heading = s.rate_rad_s[:, 2].sum() / gyro.rate_hz
        assert abs(heading - math.pi / 2) < 4 * 2.9e-4 * math.sqrt(3.0)  # 4 sigma of a 1 deg/sqrt(h) ARW
"""
from __future__ import annotations

try:  # the plugin exists only with the ROS layer's dependencies ([ros] extra)
    import rcl_interfaces.srv  # noqa: F401
    import rclpy  # noqa: F401
    import sensor_msgs.msg  # noqa: F401
except Exception:  # noqa: BLE001 - not installed, or a broken install: register nothing
    _ROS = False
else:
    _ROS = True

if _ROS:
    import pytest

    def pytest_addoption(parser):
        group = parser.getgroup("gyro_sim", "gyro_sim node fixture (gyro_sim_node)")
        group.addoption("--gyro-sim-param", action="append", default=[], metavar="NAME=VALUE",
                        help="node parameter for every gyro_sim_node (repeatable; VALUE is YAML)")
        group.addoption("--gyro-sim-keep-logs", action="store_true", default=False,
                        help="keep every gyro_sim node log (listed at the end of the run)")
        group.addoption("--gyro-sim-timeout", type=float, default=120.0, metavar="SECONDS",
                        help="longest single wait on a gyro_sim node before the test fails (default 120)")

    def pytest_configure(config):
        from ros_node.fixture_params import parse_param_option

        params = {}
        for text in config.getoption("--gyro-sim-param") or ():
            try:
                name, value = parse_param_option(text)
            except ValueError as exc:
                raise pytest.UsageError(str(exc)) from None
            params[name] = value
        timeout = config.getoption("--gyro-sim-timeout")
        if not (timeout > 0 and timeout < float("inf")):
            raise pytest.UsageError(f"--gyro-sim-timeout {timeout!r}: must be a number of seconds > 0")
        config._gyro_sim = {"params": params, "kept": []}

    def pytest_terminal_summary(terminalreporter, config):
        kept = getattr(config, "_gyro_sim", {}).get("kept", [])
        if kept:
            terminalreporter.write_sep("-", "gyro_sim node logs kept")
            for p in kept:
                terminalreporter.write_line(str(p))

    class _Factory:
        """``gyro_sim_node(**params)``: starts a node, returns its :class:`ros_node.handle.NodeHandle`."""

        def __init__(self, harness):
            self._harness = harness

        def __call__(self, lockstep: bool = False, namespace: str | None = None, wait: bool = True, **params):
            return self._harness.start(params, lockstep=lockstep, namespace=namespace, ready=wait)

        @property
        def domain_id(self) -> int:
            return self._harness.domain_id

        @property
        def env(self) -> dict:
            return dict(self._harness.env)

        @property
        def nodes(self) -> list:
            return list(self._harness.handles)

    @pytest.fixture
    def gyro_sim_node(request, tmp_path):
        """Factory of gyro_sim nodes under test (see :mod:`ros_node.pytest_plugin`)."""
        from ros_node.harness import Harness

        cfg = request.config
        state = getattr(cfg, "_gyro_sim", {"params": {}, "kept": []})
        harness = Harness(tmp_path / "gyro_sim", defaults=state["params"],
                          timeout_s=cfg.getoption("--gyro-sim-timeout"),
                          keep_logs=cfg.getoption("--gyro-sim-keep-logs"))
        try:
            yield _Factory(harness)
        finally:
            problems = harness.close()
            state["kept"].extend(harness.kept_logs)
        if problems:
            pytest.fail("gyro_sim_node teardown: " + "\n".join(problems), pytrace=False)
