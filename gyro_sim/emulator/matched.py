r"""A mode-matched emulator configuration: the static (start-up) electrostatic match of the modes.

:func:`gyro_sim.physics.tuning.match_biases` matches the modes at a given ``V_AC``. In the emulator the
AC amplitude is derived from the drive bias (``V_AC = a* / (|H_dd(omega_d)| dF/dV_AC)``, the drive force
per volt ``2 V_DC,d t^T f`` grows with the drive bias), and with ``mean_square`` the drive plane's static
point holds ``V_AC^2 / 2``: when the drive plane is the one tuned, the match is the fixed point
``V_d = match(V_AC(V_d))``. Its contraction factor is the relative drive softening by ``V_AC^2/2`` per
volt of ``V_d`` times ``dV_AC/dV_d``, ``~(V_AC / V_d)^2 ~ 4e-5`` for the Table-1 device (100 nm drive
at 10 V): two iterations reach ``1e-8`` Hz.

At the match, with the drive at the drive resonance, the open-loop sense/drive ratio is the paper's
matched-mode sensitivity ``2 Omega gamma Q / omega`` (``gamma = gamma_c / M_s``) to first order in
``Omega``: ``|2 gamma_c Omega i omega / (K_s - omega^2 M_s + i omega C_s)| = 2 gamma_c Omega / C_s``.
"""
from __future__ import annotations

from gyro_sim.emulator.config import EmulatorConfig
from gyro_sim.physics.dynamics import OperatingPoint
from gyro_sim.physics.tuning import match_biases

__all__ = ["matched_config"]


def matched_config(cfg: EmulatorConfig, tol_hz: float = 1e-6, max_iter: int = 6, min_pull_in_margin: float = 0.0):
    """``cfg`` with the stiffer plane's bias raised so that the emulated modes match (module docstring).

    Parameters
    ----------
    cfg : EmulatorConfig
        Its biases are the starting point; the first axis's device is matched (identical devices
        unless ``axis_mismatch_fraction``).
    tol_hz : float
        Largest ``|split|`` (Hz) accepted at the fixed point. Default 1e-6.
    max_iter : int
        Fixed-point iterations (each one emulator build). Default 6.
    min_pull_in_margin : float
        Passed to :func:`~gyro_sim.physics.tuning.match_biases`.

    Returns
    -------
    cfg_matched : EmulatorConfig
    split_hz : float
        The emulator's split at ``cfg_matched`` (Hz).

    Raises
    ------
    gyro_sim.physics.tuning.MatchError
        The split cannot be taken out (the reason says why).
    RuntimeError
        No fixed point within ``max_iter`` iterations.
    """
    from gyro_sim.emulator.engine import GyroEmulator

    cur = cfg
    for _ in range(max_iter):
        emu = GyroEmulator(cur, seed=0, _calibrate=False)
        split = float(emu.figures()["mode_split_hz"][0])
        if abs(split) <= tol_hz:
            return cur, split
        m = emu.models[0]
        op = OperatingPoint(v_dc_drive_v=cur.drive_bias_v, v_dc_sense_v=cur.sense_bias_v, v_ac_v=emu.v_ac_v,
                            q_drive=m.op.q_drive, q_sense=m.op.q_sense, model=cur.model)
        got = match_biases(emu.devices[0], op, min_pull_in_margin)
        cur = cur.replace(v_dc_drive_v=got.op.v_dc_drive_v, v_dc_sense_v=got.op.v_dc_sense_v)
    raise RuntimeError(f"matched_config: split {split:+.3g} Hz after {max_iter} iterations (tol {tol_hz:g} Hz)")
