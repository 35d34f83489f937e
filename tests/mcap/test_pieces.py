"""A split recording's pieces read as one run (gyro_sim.mcap.pieces), with pieces the project's own writer
makes: what a directory or a glob resolves to, the one-line errors, and a piece holding nothing but the
closing ``/diagnostics`` (it adds nothing to the samples, and the analysis says so)."""
from __future__ import annotations

import numpy as np
import pytest

from gyro_sim import mcap as rec
from gyro_sim.mcap.pieces import merge_pieces, pieces_without, run_pieces
from gyro_sim.validation import UserError

DT = 1_000_000_000 // 400  # 400 Hz


def _piece(d, k, n_imu, base="b", t0=0):
    """Piece ``k`` of run ``base``: ``n_imu`` /imu samples (and their true rate) from ``t0``, then one
    /diagnostics array; ``n_imu = 0`` is a piece with the closing diagnostics only."""
    meta = rec.run_metadata(rec.SOURCE_NODE, run={"piece": {"index": k, "base": base, "split": True}})
    path = d / f"{base}_{k}.mcap"
    with rec.McapRecorder(path, meta) as r:
        if n_imu:
            st = t0 + DT * np.arange(1, n_imu + 1)
            w = np.zeros((n_imu, 3))
            w[n_imu // 2:, 0] = 0.5
            r.write_vector3_stamped_batch(rec.TOPIC_TRUE_RATE, st, w)
            r.write_imu_batch(st, w + 1e-4 * np.random.default_rng(k).standard_normal(w.shape), np.zeros(9))
        r.write_diagnostics(t0 + DT * (n_imu + 1), [{"name": "gyro_sim", "message": "closing"}])
    return path


def test_a_directory_or_glob_is_its_pieces_in_index_order(tmp_path):
    paths = [_piece(tmp_path, k, 10, t0=k * 10 * DT) for k in (2, 0, 1)]
    assert run_pieces(tmp_path) == [paths[1], paths[2], paths[0]]
    assert run_pieces(f"{tmp_path}/b_*.mcap") == [paths[1], paths[2], paths[0]]
    assert run_pieces(paths[0]) == [paths[0]]  # a piece alone is its own file
    paths[2].unlink()
    with pytest.raises(UserError, match="not contiguous: piece 1 missing"):
        run_pieces(tmp_path)


@pytest.mark.parametrize("spec, says", [("empty", "is a directory with no .mcap files (looked for {d}/empty/*.mcap"),
                                        ("empty/b_*.mcap", "the glob matches no file"),
                                        ("nothing", "no such file, directory or glob")])
def test_nothing_to_read_is_one_line_naming_what_was_looked_for(tmp_path, spec, says):
    (tmp_path / "empty").mkdir()
    with pytest.raises(UserError) as e:
        run_pieces(f"{tmp_path}/{spec}")
    assert says.format(d=tmp_path) in str(e.value) and "\n" not in str(e.value)


def test_a_piece_without_imu_adds_nothing_and_is_named(tmp_path):
    """Piece 1 holds only the closing /diagnostics (no /imu channel: read_imu_arrays cannot read it
    alone); the merged run has piece 0's 400 samples, and the analysis names piece 1 in a note."""
    from gyro_sim.analysis.report import analyze

    d = tmp_path / "run"
    d.mkdir()
    _piece(d, 0, 400)
    last = _piece(d, 1, 0, t0=401 * DT)
    with pytest.raises(LookupError):
        rec.read_imu_arrays(last)
    counts: list = []
    merged = merge_pieces(run_pieces(d), tmp_path / "merged.mcap", counts=counts)
    assert len(rec.read_imu_arrays(merged)["t_ns"]) == 400
    assert [c.get(rec.TOPIC_IMU, 0) for c in counts] == [400, 0]
    note = pieces_without(run_pieces(d), counts, rec.TOPIC_IMU)
    assert note == "piece b_1.mcap holds no /imu message (only /diagnostics): it adds nothing to the samples"
    res = analyze(d, reference_topic="none", make_plots=False)
    assert note in res["notes"], res["notes"]
    assert res["file"] == str(d / "b_*.mcap") and res["pieces"] == [str(d / "b_0.mcap"), str(last)]
