"""Load an MCAP run for analysis: IMU rate, optional reference rate, what was lost.

Works on any MCAP with a ``sensor_msgs/msg/Imu`` topic (files of
:mod:`gyro_sim.mcap`, rosbag2 recordings of a real IMU, ...), through the
tolerant streaming readers of :mod:`gyro_sim.mcap`: a truncated or
corrupted file is read as far as it is readable (corrupt chunks are skipped)
and :attr:`RunData.notes` says what was lost.

Time base
---------
Samples are ordered by header stamp (log time when the stamps are all equal,
e.g. zero). The sample rate is ``1 / median(diff(t))``. Gaps longer than
1.5 periods (dropped messages, a skipped chunk) are reported; the noise
analysis uses the longest gap-free stretch.

Memory
------
A run is analysed in memory. Before reading, the number of IMU samples
(from the file's summary statistics, else ``file size / 100 B``) times
:data:`ANALYSIS_BYTES_PER_SAMPLE` must fit in
:data:`gyro_sim.validation.MEMORY_FRACTION` of the available memory
(:class:`gyro_sim.validation.ResourceLimitError` otherwise).

Reference alignment
-------------------
A reference topic (``geometry_msgs/msg/Vector3Stamped``: the commanded rate
``/angular_rate_cmd`` or the emulator's ``/gyro_sim/true_rate``) is aligned to
the IMU samples by zero-order hold: each IMU sample gets the last reference
value stamped at or before it. When the reference carries one message per
IMU sample with the same stamps (``/gyro_sim/true_rate``: the rate held over
the output period ending at the stamp), the pairing is exact and
:attr:`RunData.reference_per_sample` is True.

Sample grid (receive-time stamps)
---------------------------------
A node with ``stamp_source:=receive_time`` stamps ``/imu`` with ``grid(k) + latency``
but its internals (``/gyro_sim/true_rate``) with the sample's grid time ``grid(k)``,
one message each, in the same order (the node's stamp-source timing). Aligning those by
stamp would pair sample ``k`` with the truth of ``k + floor(latency / dt)`` and
measure a step from the IMU's own (late) stamps, so a step's delay would look
shorter by the latency (all of it below one period). When the reference has as
many messages as the IMU and every reference stamp lies at or before its IMU
stamp by less than :data:`_MAX_LATENCY_S`, with the offsets not all zero, the
two are paired by order instead (the sample grid): the reference is per sample,
and :attr:`RunData.reference_sample_t_s` holds each sample's grid time, from
which the step instants are taken (:func:`gyro_sim.analysis.dynamics_id.step_events`),
so the reported delay = the response's stamp - the step's grid time includes
the latency. A note gives the mean stamp offset.
"""
from __future__ import annotations

import os
from dataclasses import dataclass, field

import numpy as np

from gyro_sim import mcap as rec
from gyro_sim.analysis.timing import load_timing_input
from gyro_sim.validation import UserError, check_memory

__all__ = ["RunData", "MissingTopicError", "load_run", "emulator_run_data", "choose_imu_topic",
           "choose_reference_topic", "namespaced_topic", "REFERENCE_TOPICS", "longest_uniform_stretch",
           "ANALYSIS_BYTES_PER_SAMPLE"]

#: peak memory of ``gyro-sim analyze`` per IMU sample (bytes), 1.5x the measured ~400 B (peak RSS over
#: 1.44 M samples, 3 axes, with a per-sample reference, plots off)
ANALYSIS_BYTES_PER_SAMPLE = 600
#: compressed bytes per IMU sample assumed for a file without summary statistics (gyro_sim files: ~200 B)
_FILE_BYTES_PER_SAMPLE_MIN = 100

#: reference topics tried in order when none is given
REFERENCE_TOPICS = (rec.TOPIC_TRUE_RATE, rec.TOPIC_ANGULAR_RATE_CMD)
_AXES = "xyz"
#: largest stamp offset (s) of a per-sample reference paired by order (receive-time stamps)
_MAX_LATENCY_S = 1.0


class MissingTopicError(UserError):
    """The file lacks the required topic; the message lists the topics it has (one line)."""


@dataclass
class RunData:
    """One run, as arrays (SI).

    Attributes
    ----------
    path : str
    imu_topic : str
    t_s : (n,) float
        Sample times (s) from the first sample.
    t0_ns : int
        Stamp of the first sample (ns).
    rate : (n, 3) float
        Measured rate (rad/s).
    fs_hz : float
        Sample rate from the median period.
    axes : list of int
        Axes carrying data (an axis that is identically zero, e.g. y, z of a
        one-axis emulator, is left out).
    reference_topic : str or None
    reference : (n, 3) float or None
        Reference rate aligned to the samples (NaN before its first message).
    reference_per_sample : bool
        The reference has one message per sample with equal stamps.
    reference_t_s : (m,) float or None
        Reference message times (s, same origin as ``t_s``).
    reference_values : (m, 3) float or None
    reference_sample_t_s : (n,) float or None
        Grid time (s, same origin as ``t_s``) of each sample's reference when the reference is
        paired by order with IMU stamps later than it (receive-time stamps; module doc); else None
        (the sample times are ``t_s``).
    linear_acceleration : (n, 3) float or None
        The samples' ``linear_acceleration`` (m/s^2) when the Imu carries one (its covariance[0] >= 0,
        REP-145), else None.
    linear_acceleration_covariance : (n, 9) float or None
        Its row-major covariance ((m/s^2)^2).
    complete : bool
        The file was read completely (clean close, nothing lost).
    notes : list of str
        Human-readable remarks: what was lost, gaps, topic choices.
    read_report : dict
        The :class:`gyro_sim.mcap.ReadReport` of the IMU read, as a dict.
    topics : dict
        ``{topic: msgtype}`` of the file.
    metadata : dict
        The gyro_sim run description, when present.
    gaps : list of (float, float)
        (start time, duration) of each gap (s).
    timing : gyro_sim.analysis.timing.TimingInput or None
        Stamps and log times for the timing section (latency, sample-clock offset).
    """

    path: str
    imu_topic: str
    t_s: np.ndarray
    t0_ns: int
    rate: np.ndarray
    fs_hz: float
    axes: list
    reference_topic: str | None = None
    reference: np.ndarray | None = None
    reference_per_sample: bool = False
    reference_t_s: np.ndarray | None = None
    reference_values: np.ndarray | None = None
    reference_sample_t_s: np.ndarray | None = None
    linear_acceleration: np.ndarray | None = None
    linear_acceleration_covariance: np.ndarray | None = None
    complete: bool = True
    notes: list = field(default_factory=list)
    read_report: dict = field(default_factory=dict)
    topics: dict = field(default_factory=dict)
    metadata: dict = field(default_factory=dict)
    gaps: list = field(default_factory=list)
    timing: object = None

    @property
    def n(self) -> int:
        return int(self.t_s.shape[0])

    @property
    def duration_s(self) -> float:
        return float(self.n / self.fs_hz) if self.n else 0.0

    @property
    def dt_s(self) -> float:
        return 1.0 / self.fs_hz


def _topics_line(topics: dict) -> str:
    if not topics:
        return "none (the file is empty or ends before its first channel)"
    return ", ".join(f"{t} ({ty})" for t, ty in sorted(topics.items()))


def choose_imu_topic(topics: dict, requested: str | None, path: str) -> tuple[str, str | None]:
    """The IMU topic to analyse and an optional note; raises :class:`MissingTopicError`."""
    imus = sorted(t for t, ty in topics.items() if ty.replace("/msg/", "/") == "sensor_msgs/Imu")
    if requested:
        if requested in topics and requested in imus:
            return requested, None
        if requested in topics:
            raise MissingTopicError(f"{path}: topic {requested} carries {topics[requested]}, not sensor_msgs/msg/Imu; "
                                    f"topics in the file: {_topics_line(topics)}")
        raise MissingTopicError(f"{path}: no topic {requested}; topics in the file: {_topics_line(topics)}")
    if rec.TOPIC_IMU in imus:
        return rec.TOPIC_IMU, None
    if len(imus) == 1:
        return imus[0], f"IMU topic {imus[0]} (the only sensor_msgs/msg/Imu topic; /imu absent)"
    if not imus:
        raise MissingTopicError(f"{path}: no sensor_msgs/msg/Imu topic; topics in the file: {_topics_line(topics)}")
    raise MissingTopicError(f"{path}: several Imu topics ({', '.join(imus)}), choose one with --imu-topic")


def choose_reference_topic(topics: dict, requested: str | None, path: str) -> str | None:
    """The reference topic (None: no reference). ``requested='none'`` disables it."""
    v3 = {t for t, ty in topics.items() if ty.replace("/msg/", "/") == "geometry_msgs/Vector3Stamped"}
    if requested is not None:
        if requested.lower() == "none":
            return None
        if requested not in v3:
            what = f"carries {topics[requested]}, not geometry_msgs/msg/Vector3Stamped" if requested in topics \
                else "is absent"
            raise MissingTopicError(f"{path}: reference topic {requested} {what}; topics in the file: "
                                    f"{_topics_line(topics)}")
        return requested
    for t in REFERENCE_TOPICS:
        if t in v3:
            return t
    for t in REFERENCE_TOPICS:  # a namespaced node's recording: /robot1/gyro_sim/true_rate, if only one
        under = sorted(x for x in v3 if x.endswith(t))
        if len(under) == 1:
            return under[0]
    return None


def namespaced_topic(topics, want: str, imu_topic: str | None = None) -> str | None:
    """The recorded name of the gyro_sim topic ``want`` (e.g. ``/gyro_sim/linear_acceleration``), or None.

    A node under a namespace records its topics fully resolved (``/robot1/gyro_sim/...``), so, in order:
    the topic in the namespace of ``imu_topic`` (``/robot1`` for ``/robot1/imu``); ``want`` itself; the
    only topic ending in ``want`` (several: not guessed, None).

    Parameters
    ----------
    topics : iterable of str
        The file's topics (e.g. the keys of :attr:`RunData.topics`).
    want : str
        The topic as a root node records it (starts with ``/``).
    imu_topic : str, optional
        The analysed Imu topic; its namespace is tried first.
    """
    topics = set(topics)
    if imu_topic and imu_topic.endswith(rec.TOPIC_IMU):
        ns = imu_topic[:-len(rec.TOPIC_IMU)]
        if ns + want in topics:
            return ns + want
    if want in topics:
        return want
    under = sorted(t for t in topics if t.endswith(want))
    return under[0] if len(under) == 1 else None


def _report_dict(r: rec.ReadReport) -> dict:
    return {"complete": r.complete, "footer_present": r.footer_present, "summary_present": r.summary_present,
            "error": r.error, "error_offset": r.error_offset, "file_size": r.file_size,
            "bytes_recovered": r.bytes_recovered, "bytes_lost": r.bytes_lost,
            "messages_recovered": r.messages_recovered, "messages_expected": r.messages_expected,
            "messages_lost": r.messages_lost, "chunks_recovered": r.chunks_recovered,
            "chunks_skipped": r.chunks_skipped, "skipped": [list(s) for s in r.skipped],
            "topic_counts": dict(r.topic_counts), "description": r.describe()}


def _times(arr: dict) -> np.ndarray:
    t = np.asarray(arr["t_ns"], dtype=np.int64)
    if t.size and np.all(t == t[0]) and t.size > 1:  # stamps unset: use the log (receive) time
        t = np.asarray(arr["log_time_ns"], dtype=np.int64)
    return t


def longest_uniform_stretch(t_s: np.ndarray, fs_hz: float, tol: float = 0.5) -> slice:
    """Slice of the longest run without gaps (period deviation > ``tol`` periods)."""
    if t_s.size < 2:
        return slice(0, t_s.size)
    bad = np.flatnonzero(np.abs(np.diff(t_s) * fs_hz - 1.0) > tol)
    edges = np.concatenate([[0], bad + 1, [t_s.size]])
    k = int(np.argmax(np.diff(edges)))
    return slice(int(edges[k]), int(edges[k + 1]))


def _check_run_memory(path: str, topic: str) -> None:
    """Refuse a run whose analysis would not fit in memory (see module doc), before reading it."""
    from gyro_sim.runs.profiles import mcap_topic_message_counts

    counts = mcap_topic_message_counts(path)
    if counts is not None and topic in counts:
        n, how = counts[topic], "samples"
    else:
        n, how = os.path.getsize(path) // _FILE_BYTES_PER_SAMPLE_MIN, "samples (estimated from the file size)"
    check_memory(n * ANALYSIS_BYTES_PER_SAMPLE, f"analysing {path} ({n:.3g} {topic} {how})",
                 "analyse a shorter recording (cut it first)")


def _attach_reference(data: RunData, path: str, ref_topic: str, t_ns: np.ndarray, w: np.ndarray, t0: int,
                      notes: list) -> None:
    """Read the reference topic and align it to the IMU samples (zero-order hold; see module doc)."""
    try:
        ref = rec.read_vector3_arrays(path, ref_topic, skip_bad_chunks=True, warn=False)
    except (LookupError, ValueError) as exc:
        notes.append(f"reference {ref_topic} unreadable ({exc}); reference-based figures skipped")
        ref = None
    if ref is not None and len(ref["t_ns"]):
        rt = _times(ref)
        rv = np.asarray(ref["xyz"], dtype=float)
        o = np.argsort(rt, kind="stable")
        rt, rv = rt[o], rv[o]
        if _paired_by_grid(rt, t_ns):
            lat = (t_ns - rt) * 1e-9
            notes.append(f"reference {ref_topic} paired with the samples by order (the sample grid): the IMU "
                         f"stamps lie {lat.mean() * 1e3:.4g} ms (mean; {lat.min() * 1e3:.4g} to {lat.max() * 1e3:.4g}) "
                         "after the samples' grid times (receive-time stamps); step delays include it")
            data.reference_topic, data.reference, data.reference_per_sample = ref_topic, rv.copy(), True
            data.reference_t_s = data.reference_sample_t_s = (rt - t0) * 1e-9
            data.reference_values = rv
            return
        same = rt.size == t_ns.size and np.array_equal(rt, t_ns)
        if not same and rt.size >= t_ns.size:
            # per-sample reference with extra messages (e.g. the IMU lost a few): match stamps exactly
            idx = np.searchsorted(rt, t_ns)
            idx = np.minimum(idx, rt.size - 1)
            same = bool(np.all(rt[idx] == t_ns)) and rt.size <= 1.05 * t_ns.size
        idx = np.searchsorted(rt, t_ns, side="right") - 1
        aligned = np.full_like(w, np.nan)
        ok = idx >= 0
        aligned[ok] = rv[idx[ok]]
        data.reference_topic = ref_topic
        data.reference = aligned
        data.reference_per_sample = bool(same)
        data.reference_t_s = (rt - t0) * 1e-9
        data.reference_values = rv
    elif ref is not None:
        notes.append(f"reference {ref_topic} has no messages; reference-based figures skipped")


def _paired_by_grid(rt: np.ndarray, t_ns: np.ndarray) -> bool:
    """One reference stamp per IMU sample, each at or before it by less than :data:`_MAX_LATENCY_S`, not
    all equal: the per-sample internals of a receive-time run (module doc, Sample grid)."""
    if rt.size != t_ns.size or rt.size < 2:
        return False
    d = t_ns - rt
    return bool(np.all(d >= 0) and np.any(d > 0) and d.max() < _MAX_LATENCY_S * 1e9)


def load_run(path, imu_topic: str | None = None, reference_topic: str | None = None) -> RunData:
    """Read a run for analysis (see module doc).

    Parameters
    ----------
    path : str or os.PathLike
    imu_topic : str, optional
        Default ``/imu``, else the file's only Imu topic.
    reference_topic : str, optional
        Default the first of :data:`REFERENCE_TOPICS` present; ``"none"`` for none.

    Raises
    ------
    MissingTopicError
        No (or no such) Imu topic, or the requested reference is absent.
    UserError
        Unreadable file, or no sample recovered.
    """
    path = os.fspath(path)
    if os.path.isdir(path):
        raise UserError(f"{path}: is a directory, expected an MCAP file")
    if not os.path.isfile(path):
        raise UserError(f"{path}: no such file")
    topics = rec.list_topics(path)  # InputFileError (a UserError): one line naming the file
    notes: list[str] = []
    topic, note = choose_imu_topic(topics, imu_topic, path)
    if note:
        notes.append(note)
    ref_topic = choose_reference_topic(topics, reference_topic, path)
    _check_run_memory(path, topic)

    report = rec.ReadReport()
    try:
        imu = rec.read_imu_arrays(path, topic, report=report, skip_bad_chunks=True, warn=False)
    except LookupError:
        raise MissingTopicError(f"{path}: no readable {topic} messages; topics in the file: "
                                f"{_topics_line(topics)}") from None
    t_ns = _times(imu)
    w = np.asarray(imu["angular_velocity"], dtype=float)
    src = np.arange(t_ns.size)  # the file-order index of each kept sample (for the other Imu fields)
    finite = np.all(np.isfinite(w), axis=1)
    if not finite.all():
        notes.append(f"{int((~finite).sum())} samples with non-finite rate dropped")
        t_ns, w, src = t_ns[finite], w[finite], src[finite]
    order = np.argsort(t_ns, kind="stable")
    if np.any(order != np.arange(order.size)):
        notes.append("samples were out of stamp order; sorted")
        t_ns, w, src = t_ns[order], w[order], src[order]
    if t_ns.size > 1:
        keep = np.concatenate([[True], np.diff(t_ns) > 0])
        if not keep.all():
            notes.append(f"{int((~keep).sum())} samples with duplicate stamps dropped")
            t_ns, w, src = t_ns[keep], w[keep], src[keep]
    if t_ns.size < 4:
        raise UserError(f"{path}: only {t_ns.size} readable samples on {topic} ({report.describe()})")
    t0 = int(t_ns[0])
    t_s = (t_ns - t0) * 1e-9
    fs = 1.0 / float(np.median(np.diff(t_s)))

    rd = _report_dict(report)
    complete = bool(report.complete)
    if not complete:
        span = f"{t_s[-1]:.3f} s"
        lost = report.messages_lost
        lost_txt = f"{lost} messages lost (all topics)" if lost is not None else "loss beyond the readable end unknown"
        notes.append(f"INCOMPLETE FILE: analysed the readable part, {t_ns.size} {topic} samples over {span}; "
                     f"{lost_txt}; {report.bytes_lost if report.bytes_lost is not None else '?'} bytes unread"
                     + (f", {report.chunks_skipped} corrupt chunk(s) skipped" if report.chunks_skipped else "")
                     + f"; reader: {report.error or 'summary missing'}")
    gaps = []
    if t_s.size > 1:
        d = np.diff(t_s)
        for i in np.flatnonzero(d > 1.5 / fs):
            gaps.append((float(t_s[i]), float(d[i])))
        if gaps:
            miss = sum(int(round(g[1] * fs)) - 1 for g in gaps)
            notes.append(f"{len(gaps)} gap(s) in the samples, about {miss} samples missing "
                         f"(longest {max(g[1] for g in gaps):.3f} s at t = "
                         f"{max(gaps, key=lambda g: g[1])[0]:.3f} s); noise analysis uses the longest gap-free stretch")

    axes = [i for i in range(3) if np.any(w[:, i] != 0.0)]
    if not axes:
        axes = [0]
        notes.append("all rates are exactly zero")

    data = RunData(path=path, imu_topic=topic, t_s=t_s, t0_ns=t0, rate=w, fs_hz=fs, axes=axes, complete=complete,
                   notes=notes, read_report=rd, topics=topics, gaps=gaps)
    lac = imu.get("linear_acceleration_covariance")
    if lac is not None and lac.shape[0] and np.all(lac[src, 0] >= 0):  # a known acceleration (REP-145: -1)
        data.linear_acceleration = np.asarray(imu["linear_acceleration"], dtype=float)[src]
        data.linear_acceleration_covariance = np.asarray(lac, dtype=float)[src]
    try:
        data.metadata = rec.read_metadata(path)
    except Exception:  # noqa: BLE001 - foreign files have none
        data.metadata = {}
    data.timing = load_timing_input(path, topics, imu, data.metadata, notes)

    if ref_topic is not None:
        _attach_reference(data, path, ref_topic, t_ns, w, t0, notes)
    return data


def emulator_run_data(out, config, figures: dict, path: str = "<emulator>") -> RunData:
    """An :class:`~gyro_sim.emulator.output.EmulatorOutput` as a :class:`RunData` in memory: ``/imu`` and its
    per-sample ``/gyro_sim/true_rate``, padded to three axes, with the run's metadata (``config``,
    ``figures``: the device's settling time and noise for the scale-factor segments)."""
    def pad(a):
        return np.concatenate([a, np.zeros((a.shape[0], 3 - a.shape[1]))], axis=1) if a.shape[1] < 3 else a

    return RunData(path=path, imu_topic=rec.TOPIC_IMU, t_s=out.t_s - out.t_s[0], t0_ns=0, rate=pad(out.rate_rad_s),
                   fs_hz=config.output_rate_hz, axes=list(range(config.n_axes)), reference_topic=rec.TOPIC_TRUE_RATE,
                   reference=pad(out.true_rate_rad_s), reference_per_sample=True,
                   metadata=rec.run_metadata(rec.SOURCE_SYNTH, config=config, figures=figures))
