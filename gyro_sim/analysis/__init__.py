"""Offline analysis of gyro_sim / rosbag2 MCAP runs and parameter sweeps of the emulator.

Modules
-------
loading        read an MCAP run (Imu + optional reference), tolerant of truncation/corruption
scale_factor   settled-segment detection, scale factor/bias/nonlinearity/cross-axis/asymmetry fits
allan          overlapping Allan deviation, confidence intervals, IEEE 952 noise terms
dynamics_id    step metrics, frequency response (cross-spectral, step, sine fit), bandwidth, group delay
report         ``analyze``: the whole pipeline, report.md / report.json / PNGs
plots          matplotlib figures
sweep          ``gyro-sim sweep``: parameter sampling, parallel emulator cases, ranking, Fig. 3
sweep_report   the sweep's result files (CSV, JSON, report.md, PNGs)

Rate profiles and synthetic runs live in :mod:`gyro_sim.runs`.
"""
from gyro_sim.analysis.loading import MissingTopicError, RunData, load_run
from gyro_sim.analysis.report import analyze, analyze_data

__all__ = ["analyze", "analyze_data", "load_run", "RunData", "MissingTopicError"]
