r"""The exact period map of a real device, vectorised by matrix powers: every error source of issue 17.

The map is that of :mod:`gyro_sim.emulator.period_map` (read its docstring first): the linear map of
one output period from its inputs to the next mechanical state and the LPF head/tail inputs, with
the carrier phase ``e^{-i theta_k}`` factored out of the readout rows. This module builds the same
map without the interval and sample loops, and with the inputs a real device adds:

* the full 2x2 stiffness of the mechanics (the planes' elastic cross-stiffness ``k_vw`` of a skewed
  section, :mod:`gyro_sim.physics.cross_section`), taken from the model;
* **electrical feedthrough** of the drive voltage into the sense pickoff, ``x_ft = kappa F(t)``: the
  feedthrough charge ``C_ft V_AC cos(theta)`` is read as the displacement ``C_ft V_AC / (V_s dC/dp)``
  and ``V_AC = F_0 / (dF/dV_AC)``, so ``kappa = C_ft / (V_s (dC/dp) dF/dV_AC)`` (m/N) times the drive
  force phasor ``F~``. Like the pickoff noise it enters the mixer directly:
  ``2 Re(kappa F~ e^{i w tau}) e^{-i w tau} = kappa F~ + kappa conj(F~) e^{-2 i w tau}``;
* a **vibration tone**: an acceleration ``Re(V e^{i w_v tau})`` (``V`` its phasor at the period start,
  absolute time) loads the modes with ``b_v Re(V e^{i w_v tau})`` (``b_v = -(int m phi + M phi_c)``
  times the tone axis' component in each plane). It is two more augmented states ``u_v``, rotating at
  ``w_v`` like the force phasors, and two input columns ``(Re V, Im V)``: exact at any frequency;
* the constant-force columns ``f_c`` are general inputs (the centrifugal force on the static point,
  the inertial load of a quasi-static acceleration, the static point's thermal drift).

Construction
------------
With ``X = (s, u_d, u_s, f_c, u_v)`` and the generator ``A_aug`` (block upper triangular: the
phasors and constants do not depend on ``s``), the deterministic inputs evolve as one LTI system over
the whole period (the drive phasor's reset at each interval start equals its rotation, the
deterministic sense phasor is zero), so ``X(tau_j) = E_D^j X_0`` with ``E_D = e^{A_aug D h}`` and
``X_0`` the column selection of the inputs. The noise phasors of interval ``i`` act during it only:
``X(tau_i^+)`` gets ``rot(w tau_i) sigma xi_i`` in ``u``, its state part reaches
``s(tau_{i+1}) = [E_D]_{s,u} rot(w tau_i) sigma xi_i`` and then travels on by
``Phi_D^{j-1-i}`` (``Phi_D = [E_D]_{s,s} = [E_D^{p}]_{s,s}`` for the block triangular generator).
The FIR rows ``W_b = sum_i h_b[i] e^{-i w i h} [e^{A_aug i h}]_{p,:}`` come from the powers of
``E_h = e^{A_aug h}`` by doubling (``log2 D`` products), the interval powers ``E_D^j`` likewise.
Every entry equals :func:`gyro_sim.emulator.period_map.period_maps` to rounding (tested, ~1e-14
relative) at a fraction of the cost: one map in about a millisecond, a whole Cauchy contour of 32
in a few, so that the emulator can rebuild maps when the device's operating point moves.
"""
from __future__ import annotations

import numpy as np

from gyro_sim.emulator.period_map import N_FIXED

__all__ = ["fast_period_maps", "N_TONE", "n_det_columns"]

#: input columns of the vibration tone (Re V, Im V), after the N_FIXED ones
N_TONE = 2


def n_det_columns(tone: bool) -> int:
    """Deterministic input columns of a map built with (or without) the tone states."""
    return N_FIXED + (N_TONE if tone else 0)


def _row_powers(row0: np.ndarray, E: np.ndarray, n: int) -> np.ndarray:
    """``row0 E^i`` for ``i = 0 .. n-1`` (``row0 (N, d)``, ``E (N, d, d)``) by doubling: ``(N, n, d)``."""
    N, d = row0.shape
    out = np.empty((N, n, d), dtype=complex)
    out[:, 0] = row0
    k, Ek = 1, E
    while k < n:
        m = min(k, n - k)
        out[:, k:k + m] = out[:, :m] @ Ek
        k += m
        if k < n:
            Ek = Ek @ Ek
    return out


def _mat_powers(E: np.ndarray, n: int) -> np.ndarray:
    """``E^j`` for ``j = 0 .. n-1`` by doubling: ``(N, n, d, d)``."""
    N, d, _ = E.shape
    out = np.empty((N, n, d, d), dtype=complex)
    out[:, 0] = np.eye(d)
    k, Ek = 1, E
    while k < n:
        m = min(k, n - k)
        out[:, k:k + m] = out[:, :m] @ Ek[:, None]
        k += m
        if k < n:
            Ek = Ek @ Ek
    return out


def _generator(model, om: np.ndarray, w, tone) -> np.ndarray:
    """``A_aug (N, n_a, n_a)``: mechanics with the full 2x2 stiffness, the phasor rotations at ``w (N,)``, constants,
    tone."""
    na = 12 if tone is not None else 10
    N = len(om)
    m = model.mass_kg
    k0 = model.stiffness_bending_n_m + model.stiffness_electrostatic_n_m
    kk = k0[None, :] - (om**2)[:, None] * model.centrifugal_kg[None, :]
    kvw = float(getattr(model, "stiffness_coupling_n_m", 0.0))
    g = 2.0 * model.coriolis_kg * om
    A = np.zeros((N, na, na), dtype=complex)
    A[:, 0, 2] = A[:, 1, 3] = 1.0
    A[:, 2, 0] = -kk[:, 0] / m[0]
    A[:, 3, 1] = -kk[:, 1] / m[1]
    A[:, 2, 1] = -kvw / m[0]
    A[:, 3, 0] = -kvw / m[1]
    A[:, 2, 2] = -model.damping_n_s_m[0] / m[0]
    A[:, 3, 3] = -model.damping_n_s_m[1] / m[1]
    A[:, 2, 3] = -g / m[0]
    A[:, 3, 2] = g / m[1]
    A[:, 2, 4] = A[:, 2, 8] = 1.0 / m[0]  # drive force u_d[0], constant f_c[0]
    A[:, 3, 6] = A[:, 3, 9] = 1.0 / m[1]  # sense force u_s[0], constant f_c[1]
    for j in (4, 6):  # the phasors rotate at each map's own NCO frequency w (N,)
        A[:, j, j + 1], A[:, j + 1, j] = -w, w
    if tone is not None:
        w_v, b_v = tone
        A[:, 10:12, 10:12] = np.array([[0.0, -w_v], [w_v, 0.0]])
        A[:, 2, 10] = b_v[0] / m[0]
        A[:, 3, 10] = b_v[1] / m[1]
    return A


def _expm_balanced(Aug: np.ndarray, model, times) -> list:
    """``e^{A_aug t}`` for each ``t``, through the similarity ``X = S X_b`` that balances the state
    (velocities in units of ``w_0 x``, forces in units of ``k x``, ``w_0``, ``k`` powers of two near the
    drive mode's): ``||A_b t||`` is then ``~ w_0 t`` instead of ``~ (k/m) t`` and the scaling and
    squaring of :func:`scipy.linalg.expm` needs a handful of squarings, not twenty. Powers of two make
    the similarity exact in floating point."""
    na = Aug.shape[1]
    w0 = 2.0 ** np.round(np.log2(np.sqrt(model.stiffness_bending_n_m[0] / model.mass_kg[0])))
    k0 = 2.0 ** np.round(np.log2(model.stiffness_bending_n_m[0]))
    sc = np.ones(na)
    sc[2:4] = w0
    sc[4:10] = k0
    if na > 10:
        sc[10:12] = 2.0 ** np.round(np.log2(k0 / model.mass_kg[0]))  # accelerations in units of w_0^2 x
    Ab = Aug * (1.0 / sc)[None, :, None] * sc[None, None, :]
    return [_expm(Ab * t) * sc[None, :, None] * (1.0 / sc)[None, None, :] for t in times]


#: Taylor order of :func:`_expm` on matrices scaled to ``||X||_inf <= 1/2``: the remainder is
#: ``< 2 (1/2)^17 / 17! ~ 4e-20`` relative
_TAYLOR_ORDER = 16


def _expm(A: np.ndarray) -> np.ndarray:
    """Batched matrix exponential ``(N, d, d)`` by scaling and squaring of the Taylor series.

    One scaling for the whole batch (the largest infinity norm brought to 1/2), Horner's scheme to
    :data:`_TAYLOR_ORDER`, then the squarings: a handful of batched products, against
    :func:`scipy.linalg.expm`'s per-matrix Pade selection (which dominated the cost here). Tested
    against :func:`scipy.linalg.expm` to 1e-14. Batches up to
    :data:`~gyro_sim.emulator.period_map_kernel.MAX_BATCH` take the same algorithm compiled
    (:mod:`gyro_sim.emulator.period_map_kernel`: numpy's per-product overhead was most of their cost).
    """
    from gyro_sim.emulator.period_map_kernel import MAX_BATCH, expm_taylor

    if 0 < A.shape[0] <= MAX_BATCH:
        return expm_taylor(A, _TAYLOR_ORDER)
    norm = float(np.abs(A).sum(axis=-1).max()) if A.size else 0.0
    sq = max(0, int(np.ceil(np.log2(norm / 0.5)))) if norm > 0.5 else 0
    X = A / 2.0**sq
    eye = np.eye(A.shape[-1])
    E = eye + X / _TAYLOR_ORDER
    for k in range(_TAYLOR_ORDER - 1, 0, -1):
        E = eye + (X @ E) / k
    for _ in range(sq):
        E = E @ E
    return E


def _rot(phi) -> np.ndarray:
    c, s = np.cos(phi), np.sin(phi)
    return np.array([[c, -s], [s, c]])


def _scatter(c: np.ndarray, Z: np.ndarray, K: int) -> None:
    """``c[:, j + K - 1 - b] += Z[:, j, b]`` for every interval ``j`` and FIR block ``b``."""
    R = Z.shape[1]
    for b in range(K):
        c[:, K - 1 - b:K - 1 - b + R] += Z[:, :, b]


def fast_period_maps(model, omegas, w_rad_s, h_s: float, D: int, R: int, fir_blocks: np.ndarray, gam: np.ndarray,
                     g_out: np.ndarray, phi_ref_rad: float, sigma_force_n, sigma_pick_m: float, *,
                     feedthrough_m_per_n: float = 0.0, tone=None, noise: bool = True) -> np.ndarray:
    """Exact per-period maps at each rate of ``omegas`` (N,), complex allowed (see module docstring).

    Parameters
    ----------
    model, omegas, w_rad_s, h_s, D, R, fir_blocks, gam, g_out, phi_ref_rad, sigma_force_n, sigma_pick_m
        As :func:`gyro_sim.emulator.period_map.period_maps` (``w_rad_s`` may be complex: the closed
        loop's Cauchy integral in the NCO frequency; and one per rate, ``(N,)``: the maps of ``N``
        ``(Omega, w)`` pairs in one call).
    feedthrough_m_per_n : float
        ``kappa``: the pickoff reads ``kappa`` times the drive force as displacement (m/N).
    tone : (float, array_like (2,)) or None
        ``(w_v, b_v)``: the vibration tone's angular frequency (rad/s) and its force on (drive, sense)
        per unit acceleration (N per m/s^2). ``None``: no tone states or columns.
    noise : bool
        Build the ``6 R`` noise columns (False: the deterministic ones only).

    Returns
    -------
    ndarray (N, 4 + 2 (n_iir + 1), n_det + 6 R [noise])
        Rows and columns as :func:`~gyro_sim.emulator.period_map.period_maps`, with the tone's two
        columns after ``f_c`` when ``tone`` is given (:func:`n_det_columns`).
    """
    om = np.atleast_1d(np.asarray(omegas))
    N = len(om)
    K = fir_blocks.shape[0]
    n_iir = gam.shape[1]
    w = np.array(np.broadcast_to(w_rad_s, (N,)), dtype=complex if np.iscomplexobj(w_rad_s) else float)
    h = float(h_s)
    n_det = n_det_columns(tone is not None)
    n_in = n_det + (6 * R if noise else 0)
    Aug = _generator(model, om, w, tone)
    na = Aug.shape[1]
    E_h, E_D = _expm_balanced(Aug, model, (h, h * D))
    e_p = np.zeros((N, na), dtype=complex)
    e_p[:, 1] = 1.0  # sense displacement
    P = _row_powers(e_p, E_h, D)  # (N, D, na)
    ph = np.exp(-1j * w[:, None] * h * np.arange(D))  # (N, D)
    W = np.matmul(fir_blocks[None] * ph[:, None, :], P)  # (N, K, na): sum_i h_b[i] e^{-i w i h} P[n, i] (BLAS)
    S0 = fir_blocks.sum(axis=1)
    S2 = np.exp(-2j * w[:, None] * h * np.arange(D)) @ fir_blocks.T  # (N, K)
    rot_ref = 2.0 * np.exp(-1j * phi_ref_rad)
    tau_step = w * h * D  # (N,)
    jj = np.arange(R)
    e_j = np.exp(-1j * tau_step[:, None] * jj)  # e^{-i w tau_j}: (N, R)
    e2_j = np.exp(-2j * tau_step[:, None] * jj)
    Y = _mat_powers(E_D, R + 1)  # (N, R + 1, na, na)
    sel = [0, 1, 2, 3, 4, 5, 8, 9] + ([10, 11] if tone is not None else [])  # X_0 of the deterministic inputs
    c = np.zeros((N, R + K - 1, n_in), dtype=complex)
    # deterministic: X(tau_j) = E_D^j X_0, read by every FIR block
    Xd = Y[:, :R][:, :, :, sel]  # (N, R, na, n_det)
    Z = np.matmul(W[:, None], Xd) * (rot_ref * e_j)[:, :, None, None]  # (N, R, K, n_det): W X(tau_j)
    # feedthrough: the pickoff reads kappa F~ (columns Re F~, Im F~), carrier-free like the pickoff noise
    if feedthrough_m_per_n:
        ft = np.zeros(n_det, dtype=complex)
        ft[4], ft[5] = feedthrough_m_per_n, 1j * feedthrough_m_per_n
        Z += 0.5 * rot_ref * (S0[None, None, :, None] * ft + S2[:, None, :, None] * e2_j[:, :, None, None]
                              * np.conj(ft))
    _scatter(c[:, :, :n_det], Z, K)
    out = np.empty((N, 4 + 2 * (n_iir + 1), n_in), dtype=complex)
    out[:, 0:4, :n_det] = Y[:, R][:, 0:4][:, :, sel]
    if noise:
        _noise_columns(c, out, Y, W, E_D, R, K, n_det, tau_step, rot_ref, e_j, e2_j, S0, S2,
                       sigma_force_n, sigma_pick_m)
    # the LPF head and tail projections (products, not einsums: BLAS, a third of a single map's cost before)
    out[:, 4:4 + n_iir] = np.matmul(gam.T, c[:, :R])
    out[:, 4 + n_iir] = np.matmul(g_out, c[:, :R])
    t0 = 4 + n_iir + 1
    out[:, t0:t0 + n_iir] = np.matmul(gam[:K - 1].T, c[:, R:])
    out[:, t0 + n_iir] = np.matmul(g_out[:K - 1], c[:, R:])
    return out


def _noise_columns(c, out, Y, W, E_D, R, K, n_det, tau_step, rot_ref, e_j, e2_j, S0, S2, sigma_force_n,
                   sigma_pick_m):
    """The ``6 R`` noise columns of ``c`` (FIR outputs) and of ``out[:, 0:4]`` (the period-end state); compiled up
    to :data:`~gyro_sim.emulator.period_map_kernel.MAX_BATCH` maps
    (:func:`~gyro_sim.emulator.period_map_kernel.noise_columns`: the same terms)."""
    from gyro_sim.emulator.period_map_kernel import MAX_BATCH, noise_columns

    N = c.shape[0]
    sig_d, sig_s = (float(x) for x in np.asarray(sigma_force_n, dtype=float))
    if N <= MAX_BATCH:
        noise_columns(c, out, Y, W, E_D, R, K, n_det, tau_step, rot_ref, e_j, e2_j, S0, S2, sig_d, sig_s,
                      float(sigma_pick_m))
        return
    rots = np.moveaxis(_rot(tau_step[:, None] * np.arange(R)), (0, 1), (2, 3))  # (N, R, 2, 2): rot(w tau_i)
    # u-part of X(tau_i^+) for interval i's drive (re, im) and sense (re, im) normals: (N, R, 4 u, 4 cols)
    U = np.zeros((N, R, 4, 4), dtype=complex)
    U[:, :, 0:2, 0:2] = sig_d * rots
    U[:, :, 2:4, 2:4] = sig_s * rots
    Ph = Y[:, :R, 0:4, 0:4]  # Phi_D^p, p = 0 .. R-1
    S = np.einsum("nsu,niuc->nisc", E_D[:, 0:4, 4:8], U)  # s(tau_{i+1}) per interval i: (N, R, 4, 4)
    # s part at tau_j (j > i): Phi_D^{j-1-i} S_i
    lag = np.arange(R)[:, None] - 1 - np.arange(R)[None, :]  # j - 1 - i
    T = np.zeros((N, R, R, 4, 4), dtype=complex)
    jj, ii = np.nonzero(lag >= 0)
    T[:, jj, ii] = np.matmul(Ph[:, lag[jj, ii]], S[:, ii])  # (matmul, not einsum: 4x faster, the same sums)
    Zs = np.matmul(W[:, None, :, 0:4], T.reshape(N, R * R, 4, 4)).reshape(N, R, R, -1, 4).transpose(0, 1, 3, 2, 4)
    Zs = np.ascontiguousarray(Zs)  # (N, R j, K, R i, 4): sum_k W[n, b, k] T[n, j, i, k, c]
    Zs += np.einsum("nbk,nikc->nbic", W[:, :, 4:8], U)[:, None] * np.eye(R)[None, :, None, :, None]  # own interval
    Zs *= (rot_ref * e_j)[:, :, None, None, None]
    cols = np.empty((R, 4), dtype=int)  # noise columns: drive (re, im) x R, then sense (re, im) x R
    cols[:, 0], cols[:, 1] = n_det + 2 * np.arange(R), n_det + 2 * np.arange(R) + 1
    cols[:, 2], cols[:, 3] = cols[:, 0] + 2 * R, cols[:, 1] + 2 * R
    Zf = np.zeros((N, R, K, c.shape[2]), dtype=complex)
    Zf[:, :, :, cols.ravel()] = Zs.reshape(N, R, K, 4 * R)
    # pickoff noise of interval j: n~ + conj(n~) e^{-2 i w tau}, in its own interval only
    pk_re = 0.5 * rot_ref * sigma_pick_m * (S0[None, None, :] + S2[:, None, :] * e2_j[:, :, None])  # (N, R, K)
    pk_im = 0.5j * rot_ref * sigma_pick_m * (S0[None, None, :] - S2[:, None, :] * e2_j[:, :, None])
    for j in range(R):
        Zf[:, j, :, n_det + 4 * R + 2 * j] += pk_re[:, j]
        Zf[:, j, :, n_det + 4 * R + 2 * j + 1] += pk_im[:, j]
    _scatter(c, Zf, K)
    send = np.einsum("nisk,nikc->nisc", Ph[:, R - 1 - np.arange(R)], S)  # Phi_D^{R-1-i} S_i: (N, R, 4, 4)
    out[:, 0:4, cols.ravel()] = np.swapaxes(send, 1, 2).reshape(N, 4, 4 * R)
    out[:, 0:4, n_det + 4 * R:] = 0.0  # the pickoff noise does not move the mechanics
