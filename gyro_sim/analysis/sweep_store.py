"""A sweep's results on disk as they arrive: ``results.csv`` appended case by case, and ``--resume``.

Format
------
``OUT/results.csv`` has one row per finished case, written the moment its
batch comes back (rows appended, flushed and ``fsync``-ed per batch) in
completion order; when the sweep ends it is rewritten sorted by case index
(:func:`write_csv`, atomically: a temporary file renamed over it). Columns
(:func:`csv_columns`): ``case``, the swept parameters, ``ok``, the figures of
merit, ``wall_s``, ``mcap``, ``error``, ``fig3_all_within_tolerance`` and
``fig3_points`` (the case's Fig. 3 points as JSON). A parameter whose name is
also a column of its own (``v_ac_v``, ``drive_frequency_hz``, ...) is written
as ``param:<name>``. Floats are written with Python's shortest round-trip
``repr``, so a row read back gives the case's metrics bit for bit; an empty
cell is None.

``OUT/sweep_meta.json``, written before the first case runs, records what
makes the sweep itself: the format, the swept parameter names, the number of
cases, a SHA-256 of every case's index and parameters, and the
:class:`~gyro_sim.analysis.sweep.SweepSettings`.

Resume
------
:meth:`SweepStore.open` with ``resume=True`` refuses a directory whose
``sweep_meta.json`` describes another sweep (different parameters, cases,
sample or settings), reads the rows back, drops a torn last line (the
process killed mid-write) and rewrites the file with the good rows, so the
sweep runs only the cases that are missing: a case is identified by its
index *and* its parameters (each row's parameters must equal those of the
case with its index), and a case present twice keeps its first row. Without
``resume`` a directory holding an unfinished sweep is refused (its cases
would be lost); a finished one is replaced, as before.
"""
from __future__ import annotations

import csv
import dataclasses
import hashlib
import json
import os
from pathlib import Path

from gyro_sim.analysis.sweep import CASE_METRICS, CaseResult, SweepSettings
from gyro_sim.validation import UserError, naming_path

__all__ = ["SweepStore", "csv_columns", "write_csv", "read_csv", "META_NAME", "CSV_NAME", "STORE_FORMAT"]

#: file names inside the output directory
CSV_NAME = "results.csv"
META_NAME = "sweep_meta.json"
#: version of the ``results.csv`` / ``sweep_meta.json`` layout
STORE_FORMAT = 1
#: the figures of merit, in the order of the CSV (then wall_s, mcap, error and the Fig. 3 columns)
_METRIC_COLS = ("scale_factor", "sensitivity_per_rad_s", "sense_amplitude_m_per_rad_s", "nonlinearity_pct_fs",
                "bandwidth_hz", "bandwidth_model_hz", "rise_time_s", "arw_rad_s_rthz", "arw_expected_rad_s_rthz",
                "bias_instability_rad_s", "drive_frequency_hz", "sense_frequency_hz", "freq_ratio", "v_ac_v",
                "fig3_max_rel_dev")
_TAIL_COLS = ("wall_s", "mcap", "error", "fig3_all_within_tolerance", "fig3_points")
_OWN_COLS = {"case", "ok", *_METRIC_COLS, *_TAIL_COLS}
assert set(_METRIC_COLS) | {"fig3_all_within_tolerance", "fig3_points"} == set(CASE_METRICS)


def param_column(name: str) -> str:
    """CSV column of a swept parameter: its name, or ``param:<name>`` when that is a column of its own."""
    return f"param:{name}" if name in _OWN_COLS else name


def csv_columns(params: list) -> list[str]:
    """Header of ``results.csv`` for the swept parameter names ``params`` (see the module doc)."""
    return ["case", *(param_column(p) for p in params), "ok", *_METRIC_COLS, *_TAIL_COLS]


def _fmt(value) -> str:
    """A cell: '' for None, ``repr`` of a float (shortest round trip), else ``str``."""
    if value is None:
        return ""
    if isinstance(value, float):
        return repr(float(value))
    return str(value)


def _cells(row: CaseResult, params: list) -> list[str]:
    m = {k: getattr(row, k) for k in CASE_METRICS} if row.ok else {}
    pts = json.dumps(m["fig3_points"], separators=(",", ":"), default=float) if row.ok else ""
    return [str(row.case), *(_fmt(row.params.get(p)) for p in params), _fmt(bool(row.ok)),
            *(_fmt(m.get(k)) for k in _METRIC_COLS), _fmt(float(row.wall_s)), _fmt(row.mcap), _fmt(row.error),
            _fmt(m.get("fig3_all_within_tolerance")), pts]


def _parse_value(text: str):
    if text == "":
        return None
    if text in ("True", "False"):
        return text == "True"
    try:
        return float(text)
    except ValueError:
        return text


def _parse_row(cells: list, params: list) -> CaseResult:
    """A CaseResult from the cells of one CSV row (ValueError when malformed)."""
    ncol = 3 + len(params) + len(_METRIC_COLS) + len(_TAIL_COLS) - 1
    if len(cells) != ncol:
        raise ValueError(f"{len(cells)} cells, expected {ncol}")
    case = int(cells[0])
    pvals = {p: _parse_value(c) for p, c in zip(params, cells[1:1 + len(params)], strict=True)}
    k = 1 + len(params)
    if cells[k] not in ("True", "False"):
        raise ValueError(f"ok={cells[k]!r}")
    ok = cells[k] == "True"
    mets = dict(zip(_METRIC_COLS, (_parse_value(c) for c in cells[k + 1:k + 1 + len(_METRIC_COLS)]), strict=True))
    wall, mcap, err, within, pts = cells[k + 1 + len(_METRIC_COLS):]
    if not ok:
        return CaseResult(case, pvals, ok=False, error=err or None, wall_s=float(wall))
    return CaseResult(case, pvals, ok=True, error=err or None, wall_s=float(wall), mcap=mcap or None,
                      fig3_all_within_tolerance=_parse_value(within), fig3_points=json.loads(pts), **mets)


def read_csv(path, params: list) -> tuple[list[CaseResult], int]:
    """Rows of a ``results.csv`` (file order) and the number of malformed lines skipped.

    Raises
    ------
    UserError
        The header is not that of a sweep of ``params`` (:func:`csv_columns`).
    """
    rows, bad = [], 0
    with open(path, newline="") as fh:
        reader = csv.reader(fh)
        header = next(reader, None)
        if header != csv_columns(params):
            raise UserError(f"{path}: its columns are not those of this sweep's results.csv "
                            f"(parameters {', '.join(params) or 'none'}); choose another --out")
        for cells in reader:
            try:
                rows.append(_parse_row(cells, params))
            except (ValueError, TypeError, json.JSONDecodeError):
                bad += 1  # a torn line (killed mid-write)
    return rows, bad


def _fsync_dir(directory: Path) -> None:
    try:
        fd = os.open(directory, os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)


def _replace_atomically(path: Path, tmp: Path, write) -> None:
    """``write(fh)`` into ``tmp`` (text), fsync, rename it over ``path``. On any failure (ENOSPC: the
    disk filled) the temporary is removed and ``path`` is left as it was; a failed write names ``path``."""
    try:
        with naming_path(path), open(tmp, "w", newline="") as fh:
            write(fh)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    except BaseException:
        try:
            os.unlink(tmp)
        except OSError:
            pass
        raise
    _fsync_dir(path.parent)


def write_csv(path, rows: list, params: list) -> None:
    """Write ``rows`` (CaseResult) as a complete ``results.csv``, atomically (temporary file, fsync, rename;
    no temporary is left behind when it fails)."""
    path = Path(path)

    def write(fh) -> None:
        w = csv.writer(fh)
        w.writerow(csv_columns(params))
        w.writerows(_cells(r, params) for r in rows)

    _replace_atomically(path, path.with_name(f".{path.name}.{os.getpid()}.tmp"), write)


def _case_digest(cases: list, params: list) -> str:
    h = hashlib.sha256()
    for i, c in enumerate(cases):
        h.update(("\x1f".join([str(i), *(_fmt(c.get(p)) for p in params)]) + "\n").encode())
    return h.hexdigest()


def _meta(cases: list, params: list, settings: SweepSettings) -> dict:
    from gyro_sim.analysis.sweep import SEEDING
    from gyro_sim.jsonable import to_jsonable

    meta = {"format": STORE_FORMAT, "parameters": list(params), "n_cases": len(cases),
            "cases_sha256": _case_digest(cases, params), "settings": to_jsonable(dataclasses.asdict(settings)),
            "seeding": SEEDING}
    return json.loads(json.dumps(meta))  # as it reads back from the file


class SweepStore:
    """``OUT/results.csv`` and ``OUT/sweep_meta.json`` of one sweep (see the module doc).

    Use :meth:`open`; then :attr:`done` holds the cases already on disk (index -> CaseResult),
    :meth:`append` adds finished cases, :meth:`rows` reads every case back in index order.
    """

    def __init__(self, out_dir, cases: list, params: list, done: dict):
        self.out_dir = Path(out_dir)
        self.csv_path = self.out_dir / CSV_NAME
        self.cases = cases
        self.params = list(params)
        self.done = done
        self._fh = None
        self._writer = None

    @classmethod
    def open(cls, out_dir, cases: list, params: list, settings: SweepSettings, resume: bool = False) -> "SweepStore":
        """Start a sweep's store in ``out_dir``, or (``resume``) continue the one there.

        Parameters
        ----------
        out_dir : path-like
            The sweep's output directory (exists and is writable).
        cases : list of dict
            Parameters of every case of the sweep (:func:`~gyro_sim.analysis.sweep.sample_cases`).
        params : list of str
            Swept parameter names.
        settings : SweepSettings
            Recorded in ``sweep_meta.json``; must equal the recorded ones to resume.
        resume : bool
            Keep the cases already in ``results.csv`` (a missing store starts a new sweep).

        Raises
        ------
        UserError
            ``resume`` into another sweep's directory, or no ``resume`` over an unfinished sweep.
        """
        out = Path(out_dir)
        meta_path, csv_path = out / META_NAME, out / CSV_NAME
        meta = _meta(cases, params, settings)
        old = cls._read_meta(meta_path)
        store = cls(out, cases, params, {})
        if resume and old is None and csv_path.exists():
            raise UserError(f"--resume: {csv_path} has no {META_NAME} beside it, so it is not a resumable sweep; "
                            "choose another --out")
        same_but_seeding = old is not None and {k: v for k, v in old.items() if k != "seeding"} == \
            {k: v for k, v in meta.items() if k != "seeding"}
        if resume and same_but_seeding and old.get("seeding") != meta["seeding"]:
            raise UserError(f"--resume: {meta_path} was written with the old seeding scheme "
                            f"({old.get('seeding') or 'SeedSequence(seed + case)'}), whose cases share noise "
                            f"streams with other sweeps' cases; now {meta['seeding']}: start it afresh "
                            "in another --out")
        if resume and old is not None and old != meta:
            raise UserError(f"--resume: {meta_path} describes another sweep ({cls._diff(old, meta)}); "
                            "rerun with the same options, or choose another --out")
        if resume and old is not None and csv_path.exists():
            store.done = store._load_done()  # then rewritten without a torn last line
        elif old is not None and csv_path.exists() and cls._count_rows(csv_path) < old.get("n_cases", 0):
            raise UserError(f"--out {out_dir}: holds an unfinished sweep ({cls._count_rows(csv_path)} of "
                            f"{old.get('n_cases')} cases); add --resume (same options) to continue it, "
                            "or choose another --out")
        else:
            _replace_atomically(meta_path, meta_path.with_name(f".{META_NAME}.tmp"),
                                lambda fh: fh.write(json.dumps(meta, indent=1)))
        write_csv(csv_path, [store.done[i] for i in sorted(store.done)], params)
        return store

    @staticmethod
    def _read_meta(path: Path):
        try:
            return json.loads(path.read_text())
        except FileNotFoundError:
            return None
        except (OSError, ValueError) as exc:
            raise UserError(f"{path}: unreadable ({exc}); choose another --out") from None

    @staticmethod
    def _diff(old: dict, new: dict) -> str:
        what = {"format": "file format", "parameters": "swept parameters", "n_cases": "number of cases",
                "cases_sha256": "case parameters (sample, --seed or values)", "settings": "settings",
                "seeding": "seeding scheme"}
        return "different " + ", ".join(v for k, v in what.items() if old.get(k) != new.get(k))

    @staticmethod
    def _count_rows(path: Path) -> int:
        with open(path, newline="") as fh:
            return max(0, sum(1 for _ in csv.reader(fh)) - 1)

    def _load_done(self) -> dict:
        """Rows already on disk, checked against the cases (index and parameters)."""
        rows, _bad = read_csv(self.csv_path, self.params)
        done = {}
        for r in rows:
            if not 0 <= r.case < len(self.cases):
                raise UserError(f"--resume: {self.csv_path} has case {r.case}, this sweep has {len(self.cases)}")
            want = [_fmt(self.cases[r.case].get(p)) for p in self.params]
            if [_fmt(r.params.get(p)) for p in self.params] != want:
                raise UserError(f"--resume: {self.csv_path} case {r.case} has other parameters than this sweep's "
                                f"case {r.case}; choose another --out")
            if r.case not in done:
                done[r.case] = dataclasses.replace(r, params=dict(self.cases[r.case]))
        return done

    def append(self, rows: list) -> None:
        """Append finished cases to ``results.csv``; flushed and fsync-ed before returning."""
        with naming_path(self.csv_path):
            if self._fh is None:
                self._fh = open(self.csv_path, "a", newline="")
                self._writer = csv.writer(self._fh)
            for r in rows:
                self._writer.writerow(_cells(r, self.params))
                self.done.setdefault(r.case, r)
            self._fh.flush()
            os.fsync(self._fh.fileno())

    def close(self) -> None:
        """Close ``results.csv`` (everything appended is already on disk)."""
        if self._fh is not None:
            self._fh.close()
            self._fh = self._writer = None

    def rows(self) -> list:
        """Every case in ``results.csv``, read back from the file, in index order (first row of a case kept).

        The parameters are those of :attr:`cases`; the metrics those read from the file (bit-exact).
        """
        self.close()
        rows, _bad = read_csv(self.csv_path, self.params)
        seen = {}
        for r in rows:
            seen.setdefault(r.case, dataclasses.replace(r, params=dict(self.cases[r.case])))
        return [seen[i] for i in sorted(seen)]

    def missing(self) -> list[int]:
        """Indices of the cases not yet in the store."""
        return [i for i in range(len(self.cases)) if i not in self.done]
