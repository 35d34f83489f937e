"""The two-pass readout's compiled contraction (``readout_kernel.contract``) against its numpy expression and the
interpreted kernel, in both row orders, with and without noise terms, scattered to interleaved rows; and its
bounds checks (compiled code has none of its own)."""
from __future__ import annotations

import numpy as np
import pytest

from gyro_sim.emulator.readout_kernel import _contract, contract


def _case(m=37, g=3, td=6, tn=5, rr=10, seed=0):
    rng = np.random.default_rng(seed)
    return (rng.standard_normal((m * g, td, 2 * rr)), rng.standard_normal((m * g, tn, 2 * rr)),
            rng.standard_normal((m, g, td)), rng.standard_normal((m, g, tn)), rng.uniform(0, 2 * np.pi, (m, g)))


def _numpy(Pd, Pn, zd, zn, th, kmajor):
    m, g = th.shape

    def rows(P):  # (m, g, T, 2 rr)
        return P.reshape(m, g, *P.shape[1:]) if kmajor else np.swapaxes(P.reshape(g, m, *P.shape[1:]), 0, 1)
    y = np.einsum("kjt,kjto->kjo", zd, rows(Pd)) + np.einsum("kjt,kjto->kjo", zn, rows(Pn))
    return np.ascontiguousarray(y).view(complex) * np.exp(-1j * th)[:, :, None]


@pytest.mark.parametrize("kmajor", [True, False])
@pytest.mark.parametrize("noise", [True, False])
def test_contract_equals_the_numpy_expression(kmajor, noise):
    """Every row within 1e-13 of its size (the sums' order), written only where ``rows`` and ``axes`` point (the
    pilot's interleaved periods, two of three axes); the interpreted kernel gives the same numbers."""
    Pd, Pn, zd, zn, th = _case()
    if not noise:
        Pn, zn = Pn[:, :0], zn[:, :, :0]
    m, g = th.shape
    rows = np.arange(m, dtype=np.intp) * 3 + 1
    R = np.full((3 * m + 2, 4, 10), np.nan + 0j)
    contract(Pd, Pn, zd, zn, th, rows, np.array([0, 2, 3], dtype=np.intp), kmajor, R)
    want = _numpy(Pd, Pn, zd, zn, th, kmajor)
    got = R[rows][:, [0, 2, 3]]
    assert np.abs(got - want).max() < 1e-13 * np.abs(want).max()
    assert np.isnan(R[0]).all() and np.isnan(R[rows][:, 1]).all()  # nothing written elsewhere
    R2 = np.zeros_like(R)
    _contract.py_func(Pd, Pn, zd, zn, th, rows, np.array([0, 2, 3], dtype=np.intp), kmajor, R2, np.empty(20))
    np.testing.assert_allclose(R2[rows][:, [0, 2, 3]], got, rtol=0, atol=1e-14 * np.abs(want).max())


def test_contract_refuses_short_arrays_by_name():
    Pd, Pn, zd, zn, th = _case(m=8)
    R = np.zeros((8, 3, 10), dtype=complex)
    ok = (Pd, Pn, zd, zn, th, np.arange(8, dtype=np.intp), np.arange(3, dtype=np.intp), True, R)
    contract(*ok)
    for k, bad, name in ((0, Pd[:-1], "Pd"), (1, Pn[:, :, :-1], "Pn"), (2, zd[:, :, :-1], "zd"), (3, zn[:-1], "zn"),
                         (5, np.arange(7, dtype=np.intp), "rows"), (6, np.arange(2, dtype=np.intp), "axes"),
                         (5, np.arange(1, 9, dtype=np.intp), "rows span"), (6, np.array([0, 1, 3]), "axes span")):
        args = list(ok)
        args[k] = bad
        with pytest.raises(ValueError, match=name):
            contract(*args)
