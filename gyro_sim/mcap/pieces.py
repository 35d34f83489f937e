"""A run recorded in pieces (``<base>_<k>.mcap``) read as one run: find, order, check, merge.

The node splits a long recording (``record_max_duration_s``, ``record_max_size_mb``) into
complete MCAP files ``<base>_<k>.mcap``, ``k = 0, 1, ...``, each with the run description in its
metadata and ``run.piece = {index, base, split}`` (written by the node's recorder). An item (one tick's
samples, one input) lies in exactly one piece, so the pieces in index order are the run.

:func:`run_pieces` turns what a user gives ``gyro-sim analyze`` / ``gyro-sim replay`` into the
ordered files of one run:

* a file: itself (a piece alone is analysed as its own file);
* a directory: its ``*.mcap`` files; a glob (``rec/gyro_sim_*_?.mcap``): its matches (a directory
  without a ``*.mcap`` file, or a glob that matches nothing, is a one-line error saying what was
  looked for);
* several files must be pieces of one run: every file carries ``run.piece``, all with one
  ``base``, indices ``0 .. n-1`` each once (contiguous). Anything else is one
  :class:`~gyro_sim.validation.UserError` line naming what is wrong (a missing index, two runs,
  a file without piece metadata).

:func:`merge_pieces` copies the pieces' messages, channels and schemas into one MCAP (the first
piece's metadata records, plus ``gyro_sim_pieces`` naming the files), so every reader of a single
file (the analysis, the timing and environment sections) reads the whole run unchanged.
"""
from __future__ import annotations

import glob
import os
from pathlib import Path

from gyro_sim.validation import UserError

__all__ = ["run_pieces", "merge_pieces", "pieces_without", "PIECES_METADATA_NAME"]

#: metadata record of a merged run: ``count`` and ``files`` (comma separated) of its pieces
PIECES_METADATA_NAME = "gyro_sim_pieces"
_GLOB = set("*?[")


def _piece_of(path: Path) -> dict | None:
    from gyro_sim.mcap.reader import read_metadata

    try:
        piece = (read_metadata(path).get("run") or {}).get("piece")
    except (LookupError, OSError, ValueError):
        return None
    return piece if isinstance(piece, dict) and "index" in piece and "base" in piece else None


def run_pieces(spec) -> list[Path]:
    """The ordered files of the run ``spec`` names (a file, a directory or a glob; module docstring).

    Raises
    ------
    UserError
        Nothing matches; files that are not the contiguous pieces of one run (one line).
    """
    text = os.fspath(spec)
    p = Path(text)
    if p.is_file():
        return [p]
    if p.is_dir():
        looked_for = os.path.join(text, "*.mcap")
        files, what = sorted(f for f in p.glob("*.mcap") if f.is_file()), f"{text} (a directory)"
        if not files:
            raise UserError(f"{text}: is a directory with no .mcap files (looked for {looked_for}, the pieces "
                            "<base>_<k>.mcap of a split recording); give an MCAP file, or a directory or glob "
                            "of a run's pieces")
    elif _GLOB & set(text):
        files, what = sorted(Path(f) for f in glob.glob(text) if os.path.isfile(f)), f"{text!r} (a glob)"
        if not files:
            raise UserError(f"{text!r}: the glob matches no file; give an MCAP file, or a directory or glob "
                            "of a split recording's pieces <base>_<k>.mcap")
    else:
        raise UserError(f"{text}: no such file, directory or glob")
    if len(files) == 1:
        return files
    pieces = {}
    for f in files:
        piece = _piece_of(f)
        if piece is None:
            raise UserError(f"{what}: {f.name} is not a piece of a split recording (no run.piece metadata); "
                            "give one file, or the pieces of one run")
        pieces[f] = piece
    bases = sorted({str(v["base"]) for v in pieces.values()})
    if len(bases) > 1:
        raise UserError(f"{what}: pieces of {len(bases)} runs ({', '.join(bases)}); give a glob of one, "
                        f"e.g. {bases[0]}_*.mcap")
    by_index: dict[int, Path] = {}
    for f, v in pieces.items():
        k = int(v["index"])
        if k in by_index:
            raise UserError(f"{what}: piece {k} of {bases[0]} twice ({by_index[k].name}, {f.name})")
        by_index[k] = f
    missing = [k for k in range(max(by_index) + 1) if k not in by_index]
    if missing:
        have = ", ".join(str(k) for k in sorted(by_index))
        raise UserError(f"{what}: run {bases[0]} is not contiguous: piece {missing[0]} missing "
                        f"(have {have}); a run's pieces are <base>_0.mcap, <base>_1.mcap, ...")
    return [by_index[k] for k in sorted(by_index)]


def _metadata_records(path: Path) -> list:
    from mcap.records import Metadata
    from mcap.stream_reader import StreamReader

    out = []
    try:
        with open(path, "rb") as f:
            for record in StreamReader(f, emit_chunks=True).records:
                if isinstance(record, Metadata):
                    out.append(record)
    except Exception:  # noqa: BLE001 - a cut piece: the records before the cut
        pass
    return out


def merge_pieces(pieces, out_path, counts: list | None = None) -> Path:
    """Write the messages of ``pieces`` (in order) into one MCAP ``out_path``; returns its path.

    Channels are keyed by (topic, schema name, encoding, metadata) and declared once; each piece is read
    with the tolerant reader (a cut last piece gives what it holds). A piece without a topic (a last
    piece holding only the closing ``/diagnostics``) simply adds nothing to it. With ``counts`` (a
    list), one ``{topic: messages}`` dict per piece is appended to it, so a caller can say which
    pieces contributed nothing to a topic (:func:`pieces_without`).
    """
    from mcap.writer import CompressionType, Writer

    from gyro_sim.mcap.reader import read_serialized

    out_path = Path(out_path)
    with open(out_path, "wb") as fh:
        w = Writer(fh, compression=CompressionType.NONE)
        w.start(profile="ros2", library="gyro_sim merge_pieces")
        for md in _metadata_records(Path(pieces[0])):
            w.add_metadata(md.name, dict(md.metadata))
        w.add_metadata(PIECES_METADATA_NAME, {"count": str(len(pieces)),
                                              "files": ",".join(Path(p).name for p in pieces)})
        schemas: dict = {}
        channels: dict = {}
        for path in pieces:
            seen: dict[str, int] = {}
            if counts is not None:
                counts.append(seen)
            for m in read_serialized(path, warn=False):
                seen[m.topic] = seen.get(m.topic, 0) + 1
                s = m.schema
                skey = None if s is None else (s.name, s.encoding, bytes(s.data))
                if skey not in schemas:
                    schemas[skey] = 0 if s is None else w.register_schema(s.name, s.encoding, bytes(s.data))
                ch = m.channel
                ckey = (ch.topic, skey, ch.message_encoding, tuple(sorted(ch.metadata.items())))
                if ckey not in channels:
                    channels[ckey] = w.register_channel(ch.topic, ch.message_encoding, schemas[skey],
                                                        dict(ch.metadata))
                w.add_message(channels[ckey], m.log_time_ns, bytes(m.data), m.publish_time_ns)
        w.finish()
    return out_path


def pieces_without(pieces, counts, topic: str) -> str | None:
    """A note naming the pieces with no ``topic`` message (``counts`` of :func:`merge_pieces`), or None.

    E.g. ``"piece b_3.mcap holds no /imu message (only /diagnostics): it adds nothing to the samples"``.
    """
    empty = [(Path(p).name, c) for p, c in zip(pieces, counts, strict=True) if not c.get(topic)]
    if not empty:
        return None
    names = ", ".join(name for name, _ in empty)
    held = sorted({t for _, c in empty for t in c})
    what = f"only {', '.join(held)}" if held else "no message"
    return (f"piece{'s' if len(empty) > 1 else ''} {names} hold{'' if len(empty) > 1 else 's'} no {topic} message "
            f"({what}): {'they add' if len(empty) > 1 else 'it adds'} nothing to the samples")
