"""Thin rclpy layer over the pure gyro_sim core. Physics never lives here.

The node process runs small matrix products (tens of rows) on a real-time thread: OpenBLAS's
worker threads only add wake-ups and busy-waiting on a 2-core robot computer, so the node runs
BLAS single-threaded unless the user says otherwise (``OPENBLAS_NUM_THREADS`` set before start).
This must happen before numpy is first imported, hence here.
"""
import os as _os

_os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
