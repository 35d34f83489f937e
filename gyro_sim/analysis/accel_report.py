"""The accelerometer part of ``gyro-sim analyze``: a run whose Imu carries a known linear acceleration.

Present when every sample's ``linear_acceleration_covariance[0] >= 0`` (REP-145: ``-1`` = no
estimate; a gyro_sim node with ``accel_model`` other than ``none``, or a real IMU). Per axis, in
m/s^2:

* ``mean_m_s2``: the mean specific force read (REP-103: about +9.81 on the up axis at rest).
* With a truth per sample (``<ns>/gyro_sim/linear_acceleration``: the node records the truth of
  each sample at its grid time, in the order of the samples), the error ``e = measured - truth``
  is paired by order when the counts agree (as the rate's reference, so receive-time stamps pair
  too), else by equal stamps: ``bias_m_s2 = mean(e)`` (the error at the run's conditions) with its
  standard error from :data:`N_BLOCKS` block means (``sd(block means) / sqrt(N_BLOCKS)``: the slow
  terms are in it). ``e`` is then fitted by least squares as ``c + sum_k M_k f_k`` over the truth
  axes ``k`` that vary (the scale factor on its own axis, misalignment and cross-axis sensitivity on
  the others: their deterministic part), reported as ``offset_m_s2`` and ``per_truth`` (``M_k``)
  with standard errors ``sqrt(phi s^2 [(X^T X)^-1]_kk)``: the OLS formula for white residuals
  (variance ``s^2``), inflated by the residual's correlation ``phi = max(1, m var(block means) /
  s^2)`` over :data:`N_BLOCKS` blocks of ``m`` samples (1 for white noise; the flicker and the
  random walk raise it). A block-clustered sandwich would be wrong here: a truth that changes
  once puts all of a regressor's variation into one or two clusters. The noise figures below are
  those of the residual (of the mean-removed measured value without a truth);
  ``residual_sd_m_s2`` is its standard deviation.
* ``published_sd_m_s2``: ``sqrt`` of the mean published variance (the covariance diagonal), to be
  compared with ``residual_sd_m_s2``.
* ``vrw_m_s2_rthz``: velocity random walk read from the overlapping Allan deviation at
  ``tau = VRW_TAU_SAMPLES / fs`` (white region), ``N = sigma_A(tau) sqrt(tau)``, with its 68 %
  chi-squared interval (:func:`gyro_sim.analysis.allan.overlapping_adev`, white-noise EDF). Rate-
  mode quantisation is white too (``q^2 / (12 fs)`` adds to ``N^2``), so it is compared with
  ``vrw_published_m_s2_rthz = sqrt(published variance / fs)`` (IEEE 1293: ``sigma^2 = N^2 fs``).
"""
from __future__ import annotations

import numpy as np

__all__ = ["accel_section", "render_accel_markdown", "N_BLOCKS", "VRW_TAU_SAMPLES"]

#: blocks of the bias's standard error
N_BLOCKS = 10
#: averaging time of the VRW reading, in samples
VRW_TAU_SAMPLES = 10
_AX = "xyz"


def _truth(data) -> np.ndarray | None:
    """The truth per sample (n, 3) m/s^2, or None (module doc)."""
    from gyro_sim import mcap as rec
    from gyro_sim.analysis.loading import namespaced_topic

    topic = namespaced_topic(data.topics, rec.TOPIC_LINEAR_ACCELERATION, data.imu_topic)
    if topic is None:
        return None
    try:
        arr = rec.read_vector3_arrays(data.path, topic, skip_bad_chunks=True, warn=False)
    except (LookupError, ValueError):
        return None
    t = np.asarray(arr["t_ns"], dtype=np.int64)
    v = np.asarray(arr["xyz"], dtype=float)[np.argsort(t, kind="stable")]
    t = np.sort(t, kind="stable")
    if t.size == data.n:
        return v
    stamps = data.t0_ns + np.round(data.t_s * 1e9).astype(np.int64)
    idx = np.minimum(np.searchsorted(t, stamps), max(t.size - 1, 0))
    return v[idx] if t.size and np.all(t[idx] == stamps) else None


def _ols(y: np.ndarray, X: np.ndarray, blocks: np.ndarray):
    """OLS coefficients and their covariance ``phi s^2 (X^T X)^-1`` (module doc)."""
    xtx_inv = np.linalg.pinv(X.T @ X)
    beta = xtx_inv @ (X.T @ y)
    r = y - X @ beta
    s2 = float(r.var(ddof=X.shape[1])) if r.size > X.shape[1] else 0.0
    counts = np.bincount(blocks)
    means = np.bincount(blocks, weights=r) / counts
    phi = max(1.0, float(np.mean(counts)) * float(means.var(ddof=1)) / s2) if s2 > 0 else 1.0
    return beta, phi * s2 * xtx_inv


def accel_section(data) -> dict | None:
    """The accelerometer figures of a loaded run (module doc), or None when it carries no acceleration."""
    from gyro_sim.analysis.allan import overlapping_adev

    a = data.linear_acceleration
    if a is None or data.n < 4 * VRW_TAU_SAMPLES:
        return None
    cov = data.linear_acceleration_covariance
    truth = _truth(data)
    e = a - truth if truth is not None else a
    fs = data.fs_hz
    blocks = np.arange(data.n) * N_BLOCKS // data.n
    varying = [k for k in range(3) if truth is not None and np.ptp(truth[:, k]) > 0]
    X = np.column_stack([np.ones(data.n)] + [truth[:, k] for k in varying])
    fits = [_ols(e[:, j], X, blocks) for j in range(3)]
    resid = np.column_stack([e[:, j] - X @ fits[j][0] for j in range(3)])
    ad = overlapping_adev(resid, fs, taus=np.array([VRW_TAU_SAMPLES / fs]))
    root_tau = np.sqrt(ad.taus_s[0])
    out = {"truth": truth is not None, "samples": int(data.n), "vrw_tau_s": float(ad.taus_s[0]), "axes": {}}
    n_blk = (data.n // N_BLOCKS) * N_BLOCKS
    for j in range(3):
        var = float(np.mean(cov[:, 4 * j]))
        row = {"mean_m_s2": float(a[:, j].mean()), "residual_sd_m_s2": float(resid[:, j].std(ddof=1)),
               "published_sd_m_s2": float(np.sqrt(var)),
               "vrw_m_s2_rthz": float(ad.adev[0, j] * root_tau),
               "vrw_ci_m_s2_rthz": [float(ad.ci_low[0, j] * root_tau), float(ad.ci_high[0, j] * root_tau)],
               "vrw_published_m_s2_rthz": float(np.sqrt(var / fs))}
        if truth is not None:
            means = e[:n_blk, j].reshape(N_BLOCKS, -1).mean(axis=1)
            row["bias_m_s2"] = float(e[:, j].mean())
            row["bias_se_m_s2"] = float(means.std(ddof=1) / np.sqrt(N_BLOCKS))
            beta, bcov = fits[j]
            se = np.sqrt(np.maximum(np.diag(bcov), 0.0))
            row["offset_m_s2"], row["offset_se_m_s2"] = float(beta[0]), float(se[0])
            row["per_truth"] = {_AX[k]: {"value": float(beta[1 + i]), "se": float(se[1 + i])}
                                for i, k in enumerate(varying)}
        out["axes"][_AX[j]] = row
    return out


def render_accel_markdown(sec: dict) -> list:
    """The report.md lines of :func:`accel_section`."""
    L = ["", "## Accelerometer", "",
         f"{sec['samples']} samples; " + ("error against the recorded truth per sample" if sec["truth"]
                                         else "no truth recorded: figures of the measured value") + ".", "",
         "| axis | mean (m/s²) | bias (m/s²) | residual sd (m/s²) | published sd (m/s²) | "
         f"VRW at {sec['vrw_tau_s'] * 1e3:.3g} ms (m/s²/√Hz, 68 %) | VRW from covariance |",
         "|---|---|---|---|---|---|---|"]
    for ax, r in sec["axes"].items():
        bias = f"{r['bias_m_s2']:.4g} ± {r['bias_se_m_s2']:.2g}" if "bias_m_s2" in r else "-"
        lo, hi = r["vrw_ci_m_s2_rthz"]
        L.append(f"| {ax} | {r['mean_m_s2']:.5g} | {bias} | {r['residual_sd_m_s2']:.4g} | {r['published_sd_m_s2']:.4g} "
                 f"| {r['vrw_m_s2_rthz']:.4g} [{lo:.3g}, {hi:.3g}] | {r['vrw_published_m_s2_rthz']:.4g} |")
    return L
