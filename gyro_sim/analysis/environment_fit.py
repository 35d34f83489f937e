r"""Bias and scale factor against temperature, and the bias's g-sensitivity, from a recording.

When a run carries the device temperature (``/gyro_sim/temperature``, ``x`` = device K) or the
linear acceleration (``/gyro_sim/linear_acceleration``, m/s^2; under a namespace
``/robot1/gyro_sim/...``, found as the accelerometer report finds it:
:func:`gyro_sim.analysis.loading.namespaced_topic`), each axis's settled samples are
fitted, by linear least squares, to

.. math::

    y_i = b_0 + b_T \Delta T_i + (s_0 + s_T \Delta T_i)\,\Omega_i + \mathbf g \cdot \mathbf a_i + e_i ,

``Delta T = T - T_mean`` (K), ``Omega`` the reference rate (rad/s), ``a`` the acceleration. The
bias's temperature coefficient is ``b_T`` (rad/s/K), the scale factor's ``s_T / s_0`` (1/K), the
g-sensitivity ``g`` (rad/s per m/s^2). Only samples at least ``margin_s`` (the analysis's settling
margin) after the last change of the reference are used, so no transient enters.

Uncertainty
-----------
The residuals are correlated over the rate filter's time (~10 ms), so the ordinary least-squares
covariance would be too small. The covariance is the block-clustered sandwich
``(X^T X)^-1 (sum_b g_b g_b^T) (X^T X)^-1`` with ``g_b = sum_{i in b} x_i e_i`` over blocks of
``block_s`` (100 ms, long against the correlation time): consistent for any correlation shorter
than a block. Intervals are 95 % (1.96 sigma; hundreds of blocks). A column is fitted only where
its regressor varies (temperature spread > 0.05 K, acceleration spread > 0.05 m/s^2, rate spread
> 1e-3 rad/s); otherwise its figure reads "not resolved (no variation)".
"""
from __future__ import annotations

import numpy as np

__all__ = ["environment_fit", "Z95"]

#: two-sided 95 % normal quantile
Z95 = 1.959963984540054
_AX = "xyz"


def _series(path, topic):
    from gyro_sim import mcap as rec

    if topic is None:
        return None
    try:
        a = rec.read_vector3_arrays(path, topic, warn=False)
    except Exception:  # noqa: BLE001 - absent or unreadable: no such input
        return None
    t = np.asarray(a["t_ns"], dtype=np.int64)
    return (t, np.asarray(a["xyz"], dtype=float)) if len(t) else None


def _settled(ref: np.ndarray, fs_hz: float, margin_s: float) -> np.ndarray:
    """Samples at least ``margin_s`` after the last change of the reference (and where it is known)."""
    ok = np.isfinite(ref)
    idx = np.arange(len(ref))
    changed = np.r_[True, ref[1:] != ref[:-1]]
    last = np.maximum.accumulate(np.where(changed, idx, 0))
    return ok & ((idx - last) >= int(np.ceil(margin_s * fs_hz)))


def _fit(y, X, blocks):
    """OLS coefficients and their block-clustered sandwich covariance."""
    xtx_inv = np.linalg.pinv(X.T @ X)
    beta = xtx_inv @ (X.T @ y)
    e = y - X @ beta
    g = np.zeros((blocks.max() + 1, X.shape[1]))
    np.add.at(g, blocks, X * e[:, None])
    return beta, xtx_inv @ (g.T @ g) @ xtx_inv


def environment_fit(data, margin_s: float, block_s: float = 0.1) -> dict | None:
    """The temperature and acceleration part of the report, or None when the run carries neither.

    Parameters
    ----------
    data : RunData
        The loaded run (its ``reference`` is needed for the scale factor's coefficient).
    margin_s : float
        Settling margin (s) after each reference change.
    block_s : float
        Block length of the clustered covariance (s).
    """
    from gyro_sim import mcap as rec
    from gyro_sim.analysis.loading import namespaced_topic

    temp, acc = (_series(data.path, namespaced_topic(data.topics, want, data.imu_topic))
                 for want in (rec.TOPIC_TEMPERATURE, rec.TOPIC_LINEAR_ACCELERATION))
    if temp is None and acc is None:
        return None
    t_ns = data.t0_ns + np.round(data.t_s * 1e9).astype(np.int64)
    T = np.interp(t_ns, temp[0], temp[1][:, 0]) if temp is not None else None
    A = np.stack([np.interp(t_ns, acc[0], acc[1][:, j]) for j in range(3)], 1) if acc is not None else None
    blocks_all = (data.t_s // block_s).astype(int)
    out = {"temperature_range_k": None if T is None else [float(T.min()), float(T.max())],
           "block_s": block_s, "margin_s": margin_s, "axes": {}}
    for i in data.axes:
        ref = data.reference[:, i] if data.reference is not None else np.zeros(len(data.t_s))
        sel = _settled(ref, data.fs_hz, margin_s)
        y, w = data.rate[sel, i], ref[sel]
        cols, names = [np.ones(len(y))], ["bias"]
        dT = None
        if T is not None and np.ptp(T[sel]) > 0.05:
            dT = T[sel] - T[sel].mean()
            cols.append(dT)
            names.append("bias_tc")
        if np.ptp(w) > 1e-3:
            cols.append(w)
            names.append("sf")
            if dT is not None:
                cols.append(w * dT)
                names.append("sf_t")
        if A is not None:
            for j in range(3):
                if np.ptp(A[sel, j]) > 0.05:
                    cols.append(A[sel, j])
                    names.append(f"g_{_AX[j]}")
        ax = {"samples": int(len(y)), "temperature_mean_k": None if dT is None else float(T[sel].mean())}
        if len(y) < 10 * len(cols):
            ax["note"] = "too few settled samples"
            out["axes"][_AX[i]] = ax
            continue
        blocks = np.unique(blocks_all[sel], return_inverse=True)[1]
        beta, cov = _fit(y, np.stack(cols, 1), blocks)
        sig = np.sqrt(np.maximum(np.diag(cov), 0.0))
        k = {n: j for j, n in enumerate(names)}
        no = "not resolved (no variation)"
        ax["bias_tc_rad_s_per_k"] = ([float(beta[k["bias_tc"]]), float(Z95 * sig[k["bias_tc"]])]
                                     if "bias_tc" in k else no)
        if "sf_t" in k:  # relative coefficient s_T / s_0 and its first-order error
            s0, sT = beta[k["sf"]], beta[k["sf_t"]]
            rel = sT / s0
            var = (sig[k["sf_t"]] / s0) ** 2 + (sT * sig[k["sf"]] / s0**2) ** 2
            ax["scale_factor_tc_per_k"] = [float(rel), float(Z95 * np.sqrt(var))]
        else:
            ax["scale_factor_tc_per_k"] = no
        ax["g_sensitivity_rad_s_per_m_s2"] = {
            _AX[j]: ([float(beta[k[f"g_{_AX[j]}"]]), float(Z95 * sig[k[f"g_{_AX[j]}"]])] if f"g_{_AX[j]}" in k else no)
            for j in range(3)} if A is not None else no
        if dT is not None:
            ax["_bins"] = _bins(y, w, T[sel], blocks, "sf" in k)
        out["axes"][_AX[i]] = ax
    out["_plot"] = {a: v.pop("_bins") for a, v in out["axes"].items() if "_bins" in v}
    return out


def _bins(y, w, T, blocks, with_sf: bool, n_bins: int = 8) -> list:
    """Bias and scale factor per temperature bin (equal counts): ``[T_mid, b, 95 %, s, 95 %]`` rows."""
    rows = []
    edges = np.quantile(T, np.linspace(0, 1, n_bins + 1))
    for lo, hi in zip(edges[:-1], edges[1:], strict=True):
        m = (T >= lo) & (T <= hi)
        if m.sum() < 50:
            continue
        X = np.stack([np.ones(m.sum()), w[m]], 1) if with_sf else np.ones((m.sum(), 1))
        beta, cov = _fit(y[m], X, np.unique(blocks[m], return_inverse=True)[1])
        sig = np.sqrt(np.maximum(np.diag(cov), 0.0))
        rows.append([float(T[m].mean()), float(beta[0]), float(Z95 * sig[0]),
                     float(beta[1]) if with_sf else None, float(Z95 * sig[1]) if with_sf else None])
    return rows
