"""Turning an unfinished or cut-off dataset file into a valid one of its complete chunks.

What ``ros2 bag reindex`` does for rosbag2: the file is read record by record with CRC
checks; everything up to the last whole chunk (with its message indexes) is kept, the
rest is cut off, and the closing records are appended: the ``ssrl.dataset`` metadata,
an ``ssrl.summary`` record with the transition count of what was kept (so the reader's
completeness check holds), ``DataEnd`` and the ``Footer`` (no summary section; readers
scan the file, as they do for any MCAP without one). Used by the recorder when a write
fails (disk full) and by ``ssrl repair``.
"""

from __future__ import annotations

import os
import shutil
import struct
from dataclasses import dataclass, field, replace
from pathlib import Path

from mcap.data_stream import RecordBuilder
from mcap.exceptions import EndOfFile
from mcap.records import Channel, Chunk, DataEnd, Footer, Message, Metadata
from mcap.stream_reader import StreamReader, breakup_chunk

from ssrl_core.bag import DATASET_METADATA, FORMAT_VERSION, MCAP_MAGIC, READ_ERRORS, SUMMARY_METADATA, TRANSITION_TOPIC


@dataclass
class Scan:
    """How much of a file is whole."""

    good_bytes: int
    """Length of the prefix made of complete, CRC-valid records."""
    n_transitions: int
    """Transitions in that prefix."""
    n_messages: int
    dataset: dict[str, str]
    """The ``ssrl.dataset`` metadata found in it."""
    finished: bool
    """The file already ends with a valid footer and an ``ssrl.summary`` record."""
    problem: str
    """What stopped the scan ("" when the file is finished)."""
    chunk_starts: list[tuple[int, int, int]] = field(default_factory=list)
    """(offset, transitions, messages) where each whole chunk begins: the shorter valid prefixes."""


def scan(path: str | Path) -> Scan:
    """Read ``path`` record by record and find the end of its last complete chunk."""
    topics: dict[int, str] = {}
    dataset: dict[str, str] = {}
    good = n_trans = n_msgs = 0
    starts: list[tuple[int, int, int]] = []
    summary_seen = footer_seen = data_ended = False
    problem = ""
    with open(path, "rb") as f:
        try:
            for record in StreamReader(f, skip_magic=False, emit_chunks=True, validate_crcs=True).records:
                footer_seen = footer_seen or isinstance(record, Footer)
                data_ended = data_ended or isinstance(record, DataEnd)
                if data_ended:
                    continue  # the summary section is never kept
                if isinstance(record, Channel):
                    topics[record.id] = record.topic
                elif isinstance(record, Metadata):
                    if record.name == DATASET_METADATA:
                        dataset.update(record.metadata)
                    summary_seen = summary_seen or record.name == SUMMARY_METADATA
                elif isinstance(record, Chunk):
                    starts.append((good, n_trans, n_msgs))
                    inner = breakup_chunk(record, validate_crc=True)
                    for r in inner:
                        if isinstance(r, Channel):
                            topics[r.id] = r.topic
                    msgs = [r for r in inner if isinstance(r, Message)]
                    n_msgs += len(msgs)
                    n_trans += sum(topics.get(m.channel_id) == TRANSITION_TOPIC for m in msgs)
                elif isinstance(record, Message):
                    n_msgs += 1
                    n_trans += topics.get(record.channel_id) == TRANSITION_TOPIC
                good = f.tell()  # every whole, CRC-valid record extends the part that is kept
        except (EndOfFile, struct.error):
            problem = f"cut off after byte {good} of {Path(path).stat().st_size} inside a record"
        except READ_ERRORS as exc:
            problem = f"damaged record after byte {good}: {type(exc).__name__}: {exc}"
    if good == 0:
        problem = problem or "no MCAP records"
    finished = footer_seen and summary_seen and not problem
    return Scan(good, n_trans, n_msgs, dataset, finished, "" if finished else problem or "no footer", starts)


def finish_in_place(path: str | Path, dataset: dict[str, str], note: str = "recording ended by a write error") -> Scan:
    """Cut ``path`` after its last complete chunk and append the closing records.

    When the closing records do not fit (the disk is still full, or the file at its size
    limit), the last whole chunk is given up to make room, and so on: the file keeps as
    many complete chunks as leave room to finish it.

    Raises:
        OSError: the closing records could not be written even after the first chunk.
        ValueError: the file holds no MCAP records at all.
    """
    found = scan(path)
    if found.good_bytes == 0:
        raise ValueError(f"{path}: {found.problem}; nothing to keep")
    prefixes = [(found.good_bytes, found.n_transitions, found.n_messages)] + [
        s for s in reversed(found.chunk_starts) if 0 < s[0] < found.good_bytes]
    for good, n_trans, n_msgs in prefixes[:-1]:
        try:
            return _close_at(path, found, dataset, note, good, n_trans, n_msgs)
        except OSError:
            continue  # give this chunk up to make room
    return _close_at(path, found, dataset, note, *prefixes[-1])


def _close_at(path: str | Path, found: Scan, dataset: dict[str, str], note: str, good: int, n_trans: int,
              n_msgs: int) -> Scan:
    """Cut ``path`` at byte ``good`` and append the closing records of what is left."""
    builder = RecordBuilder()
    Metadata(name=DATASET_METADATA, metadata={"format_version": FORMAT_VERSION, **found.dataset, **dataset}).write(builder)
    Metadata(name=SUMMARY_METADATA, metadata={"n_transitions": str(n_trans), "n_messages": str(n_msgs),
                                              "repaired": note}).write(builder)
    DataEnd(data_section_crc=0).write(builder)
    Footer(summary_start=0, summary_offset_start=0, summary_crc=0).write(builder)
    with open(path, "r+b") as f:
        f.truncate(good)
        f.seek(good)
        f.write(builder.end() + MCAP_MAGIC)
        f.flush()
    return replace(found, good_bytes=good, n_transitions=n_trans, n_messages=n_msgs)


def repair(path: str | Path, out: str | Path | None = None) -> tuple[Path, Scan]:
    """Write a valid copy of an unfinished (``.part``) or cut-off file; the original is kept.

    ``out`` defaults to ``X.mcap`` for ``X.mcap.<writer>.part`` and to ``X.repaired.mcap``
    for ``X.mcap``. An existing ``out`` is never replaced.

    Raises:
        ValueError: ``out`` exists, or ``path`` has nothing to keep, or is already whole.
    """
    path = Path(path)
    if not path.is_file():
        raise ValueError(f"{path}: no such file")
    if out is None:
        name = path.name
        out = path.with_name(name.split(".mcap.")[0] + ".mcap") if ".mcap." in name and name.endswith(".part") \
            else path.with_name(path.stem + ".repaired.mcap")
    out = Path(out)
    if out.exists():
        raise ValueError(f"{out} already exists; pass another output")
    found = scan(path)
    if found.finished:
        raise ValueError(f"{path} is already a finished file; nothing to repair")
    if found.good_bytes == 0:
        raise ValueError(f"{path}: {found.problem}; nothing to keep")
    tmp = out.with_name(out.name + ".repair.part")
    with open(path, "rb") as src, open(tmp, "wb") as dst:
        shutil.copyfileobj(src, dst)
    try:
        finish_in_place(tmp, {}, note=f"repaired from {path.name}: {found.problem}")
        os.link(tmp, out)
    except FileExistsError:
        raise ValueError(f"{out} appeared while repairing; pass another output") from None
    finally:
        tmp.unlink(missing_ok=True)
    return out, found
