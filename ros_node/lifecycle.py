"""``lifecycle:=true``: the gyro_sim node as a ROS 2 managed (lifecycle) node.

The node starts *unconfigured* with its parameters declared and table-checked (type, range,
choices: a bad value is still a one-line error at start, exit 2). It is driven through the
standard ``lifecycle_msgs`` services (``<node>/change_state``, ``<node>/get_state``, ...), e.g.
``ros2 lifecycle set /gyro_sim configure``:

* **configure** (unconfigured -> inactive) builds and validates the emulator (the core's checks,
  e.g. ``v_dc`` at or beyond pull-in), creates the publishers, the input subscription and the
  recording, and starts the pacer: the sample grid (time base) starts here. A failure returns
  FAILURE: the node stays *unconfigured*, the reason is logged (ERROR, so also on ``/rosout``) and
  whatever was half-built is released; fix the parameter (``ros2 param set``) and configure again.
* **activate** (inactive -> active): ``/imu`` (and ``/diagnostics``) are published.
* **deactivate** (active -> inactive): publishing stops, the grid runs on. Samples whose grid time
  falls while inactive are not emulated (the emulator pauses: its sensor time stands still) and
  not published; they are counted as ``skipped while inactive`` in /diagnostics. There is no burst
  of catch-up samples on re-activate: the first sample after it is the next grid point, on the
  same grid as before. Samples still queued by the output stage (receive_time, bursts) are dropped
  and counted the same way.
* **cleanup** (inactive -> unconfigured) stops the pacer, finalises the recording and releases the
  emulator, publishers and subscription; a later configure starts afresh (new grid, new file).
* **shutdown** (from any primary state -> finalized) does what cleanup does when configured. The
  process stays up (the services still answer ``finalized``) until SIGINT/SIGTERM; a signal ends
  the process cleanly in any state.
* An exception inside a transition leads to ErrorProcessing; :meth:`on_error` releases everything
  and returns SUCCESS (-> unconfigured).

Parameter changes while unconfigured are only table-checked and stored; configure validates them.
While inactive or active they are applied as in the plain node.

The class: :func:`managed_node_class` of :class:`ros_node.node.GyroSimNode` (what
``gyro-sim-node`` runs with ``lifecycle:=true``) is ``ManagedGyroSimNode(ManagedNodeMixin,
GyroSimNode, LifecycleNode)``. This module never imports :mod:`ros_node.node` (the node module
imports it, when it needs the managed class): the two read one way.
"""
from __future__ import annotations

import functools

from rclpy.lifecycle import LifecycleNode, LifecycleState, TransitionCallbackReturn

__all__ = ["ManagedNodeMixin", "managed_node_class"]


@functools.lru_cache(maxsize=None)
def managed_node_class(node_class: type) -> type:
    """``ManagedGyroSimNode``: ``node_class`` (:class:`ros_node.node.GyroSimNode`) as a managed node."""
    return type("ManagedGyroSimNode", (ManagedNodeMixin, node_class, LifecycleNode),
                {"__doc__": f":class:`{node_class.__module__}.{node_class.__name__}` with the managed-node "
                            "state machine (:mod:`ros_node.lifecycle`).", "__module__": __name__})


class ManagedNodeMixin:
    """The managed-node state machine of the gyro_sim node (see module doc); placed before the node class."""

    MANAGED = True
    _active = False  # publishing (the active state)

    # ---------------------------------------------------------------- transitions
    def on_configure(self, state: LifecycleState) -> TransitionCallbackReturn:
        self._active = False
        try:
            self._setup()
        except Exception as exc:  # noqa: BLE001 - any reason is reported, the node stays unconfigured
            reason = " ".join(str(exc).split()) or repr(exc)
            self.get_logger().error(f"configure failed, staying unconfigured: {reason}")
            self._teardown()
            return TransitionCallbackReturn.FAILURE
        self.get_logger().info("configured (inactive): sample grid running, nothing published until activate")
        return TransitionCallbackReturn.SUCCESS

    def on_activate(self, state: LifecycleState) -> TransitionCallbackReturn:
        with self._lock:
            self._active = True
        self.get_logger().info(f"activated: publishing on '{self.resolve_topic_name('imu')}'")
        return TransitionCallbackReturn.SUCCESS

    def on_deactivate(self, state: LifecycleState) -> TransitionCallbackReturn:
        with self._lock:
            self._active = False
            if self._stage is not None:
                self.counters["skipped_inactive"] += self._stage.drop_all()
        self.get_logger().info("deactivated: not publishing; the sample grid runs on")
        return TransitionCallbackReturn.SUCCESS

    def on_cleanup(self, state: LifecycleState) -> TransitionCallbackReturn:
        self._release_all()
        self.get_logger().info("cleaned up (unconfigured): emulator, publishers and recording released")
        return TransitionCallbackReturn.SUCCESS

    def on_shutdown(self, state: LifecycleState) -> TransitionCallbackReturn:
        self._release_all()
        self.get_logger().info(f"shut down from {state.label} (finalized)")
        return TransitionCallbackReturn.SUCCESS

    def on_error(self, state: LifecycleState) -> TransitionCallbackReturn:
        self.get_logger().error(f"error during a transition from {state.label}: released everything")
        self._release_all()
        return TransitionCallbackReturn.SUCCESS

    def _release_all(self) -> None:
        with self._lock:
            self._active = False
        self._teardown()

    # ---------------------------------------------------------------- gating
    def _tick_impl(self) -> None:
        if self._active:
            return super()._tick_impl()
        # inactive: keep the time base, skip (and count) the samples that fall due
        now = self._now_ns()
        if now <= 0 or self._restart_grid_if_needed(now):
            return
        self._input.restart()  # inputs keep coming: the newest is the held rate, none pile up
        k_last = self._last_due(now)
        if k_last > self._k:
            self.counters["skipped_inactive"] += k_last - self._k
            self._k = k_last
        return None

    def _publish_diagnostics(self) -> None:
        if self._active:  # an inactive managed node publishes nothing
            super()._publish_diagnostics()
