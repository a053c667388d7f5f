"""ROS 2 MCAP datasets: one writer and one reader used by everything downstream.

Files use MCAP profile ``ros2``, ``ros2msg`` schemas, CDR messages and zstd chunks,
so ``ros2 bag``, Foxglove and rosbags read them. Transitions are on topic
``/transition`` (``std_msgs/Float64MultiArray`` as sim_node publishes them, or the
half-size ``std_msgs/Float32MultiArray`` the collector writes; layout in :mod:`ssrl_core.data`).
Metadata record ``ssrl.dataset`` describes the data (family, task, quality, collector
settings); record ``ssrl.summary``, written on close, holds the transition count so a
reader can prove that nothing is missing.
"""

from __future__ import annotations

import json
import os
import secrets
import struct
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any, BinaryIO, Iterator

import numpy as np
from mcap.exceptions import EndOfFile, McapError
from mcap.records import Channel, Footer, Message, Metadata, Schema
from mcap.stream_reader import StreamReader
from mcap.writer import CompressionType, Writer
from mcap_ros2.decoder import DecoderFactory
from zstandard import ZstdError

from ssrl_core.data import Transition, TransitionArrays, layout_sizes, pack_transition, unpack_transition
from ssrl_core.msgdefs import msgdef
from ssrl_core.tasks import FAMILY_DIMS, TaskSequence

TRANSITION_TOPIC = "/transition"
TRANSITION_TYPE = "std_msgs/msg/Float64MultiArray"
TRANSITION_TYPE_F32 = "std_msgs/msg/Float32MultiArray"
TRANSITION_TYPES = (TRANSITION_TYPE, TRANSITION_TYPE_F32)
"""Message types a transition may be stored as (standard ``std_msgs`` arrays)."""
DATASET_METADATA = "ssrl.dataset"
SUMMARY_METADATA = "ssrl.summary"
FORMAT_VERSION = "1"


class BagError(ValueError):
    """A dataset file that cannot be read whole (a ValueError: bad input, reported in one line).

    Attributes:
        path: the file.
        recovered: the transitions read before the problem, in file order.
    """

    def __init__(self, path: str | Path, reason: str, recovered: list[Transition]):
        self.path = Path(path)
        self.reason = reason
        self.recovered = recovered
        kept = f" ({len(recovered)} transitions recovered before it)" if recovered else ""
        super().__init__(f"{self.path}: {reason}{kept}")


def encode_float64_multiarray(layout: list[tuple[str, int]], data: np.ndarray, dtype: str = "<f8") -> bytes:
    """CDR (little-endian, ROS 2) bytes of a ``std_msgs/Float64MultiArray`` (``Float32MultiArray``
    with ``dtype="<f4"``)."""
    out = bytearray(b"\x00\x01\x00\x00")

    def align(n: int) -> None:
        out.extend(b"\x00" * ((-(len(out) - 4)) % n))

    out += struct.pack("<I", len(layout))
    for label, size in layout:
        align(4)
        raw = label.encode() + b"\x00"
        out += struct.pack("<I", len(raw)) + raw
        align(4)
        out += struct.pack("<II", size, size)
    align(4)
    out += struct.pack("<I", 0)  # data_offset
    values = np.ascontiguousarray(data, dtype=dtype)
    out += struct.pack("<I", values.size)
    align(values.itemsize)
    out += values.tobytes()
    return bytes(out)


class BagWriter:
    """Writes a ROS 2 MCAP file atomically: into a ``.part`` file of its own, moved into place on :meth:`close`.

    The target is never replaced unless ``overwrite``: a file already there is refused at
    the start, and one that appears while recording is left alone (the recording stays in
    its ``.part`` file, and the error names it). An exclusive lock on ``<path>.lock`` keeps
    a second writer of the same path out.

    Args:
        path: the ``.mcap`` file to create.
        metadata: string values of the ``ssrl.dataset`` record.
        chunk_size: bytes per zstd chunk.
        overwrite: replace an existing ``path``.

    Raises:
        ValueError: ``path`` exists (without ``overwrite``), another writer holds its
            lock, or its folder cannot be created or written.
    """

    def __init__(self, path: str | Path, metadata: dict[str, str], chunk_size: int = 1 << 20, overwrite: bool = False):
        self.path = Path(path)
        self.overwrite = overwrite
        if self.path.exists() and not overwrite:
            raise ValueError(f"{self.path} already exists; choose another name or allow overwriting")
        try:
            self.path.parent.mkdir(parents=True, exist_ok=True)
            self._lock = _exclusive_lock(self.path.with_name(self.path.name + ".lock"))
            self._tmp = self.path.with_name(f"{self.path.name}.{os.getpid()}-{secrets.token_hex(3)}.part")
            self._file: BinaryIO = open(self._tmp, "wb")
        except OSError as exc:
            raise ValueError(f"cannot write {self.path}: {exc.strerror or exc}") from None
        self._writer = Writer(self._file, chunk_size=chunk_size, compression=CompressionType.ZSTD)
        self._writer.start(profile="ros2", library="ssrl")
        self._writer.add_metadata(DATASET_METADATA, {"format_version": FORMAT_VERSION, **metadata})
        self._schemas: dict[str, int] = {}
        self._channels: dict[str, int] = {}
        self._sequence: dict[str, int] = {}
        self._layouts: dict[tuple[int, int], list[tuple[str, int]]] = {}
        self.n_transitions = 0
        self.n_messages = 0
        self._closed = False

    @property
    def part(self) -> Path:
        """The unfinished file this writer writes to."""
        return self._tmp

    def channel(self, topic: str, type_name: str) -> int:
        """Channel id of ``topic`` with type ``type_name``, registered on first use."""
        if topic not in self._channels:
            if type_name not in self._schemas:
                self._schemas[type_name] = self._writer.register_schema(
                    name=type_name, encoding="ros2msg", data=msgdef(type_name).encode()
                )
            self._channels[topic] = self._writer.register_channel(
                topic=topic, message_encoding="cdr", schema_id=self._schemas[type_name]
            )
            self._sequence[topic] = 0
        return self._channels[topic]

    def write_raw(self, topic: str, type_name: str, cdr: bytes, log_time_ns: int, publish_time_ns: int | None = None) -> None:
        """Write one already CDR-serialised message."""
        channel = self.channel(topic, type_name)
        self._writer.add_message(
            channel_id=channel,
            log_time=int(log_time_ns),
            publish_time=int(log_time_ns if publish_time_ns is None else publish_time_ns),
            data=cdr,
            sequence=self._sequence[topic],
        )
        self._sequence[topic] += 1
        self.n_messages += 1
        if topic == TRANSITION_TOPIC:
            self.n_transitions += 1

    def write_transition(self, t: Transition, log_time_ns: int, float32: bool = False) -> None:
        """Write one transition on ``/transition`` (as ``Float32MultiArray`` when ``float32``)."""
        dims = (t.obs.size, t.action.size)
        layout = self._layouts.setdefault(dims, layout_sizes(*dims))
        type_name, dtype = (TRANSITION_TYPE_F32, "<f4") if float32 else (TRANSITION_TYPE, "<f8")
        self.write_raw(TRANSITION_TOPIC, type_name, encode_float64_multiarray(layout, pack_transition(t), dtype), log_time_ns)

    def flush(self) -> None:
        """Finish the chunk in progress and hand it to the OS, so that a crash loses nothing before it."""
        self._writer.flush()

    def close(self, summary: dict[str, Any] | None = None, dataset: dict[str, str] | None = None) -> Path:
        """Write the summary record (and late ``dataset`` metadata), finish the file, move it into place."""
        if self._closed:
            return self.path
        if dataset:
            self._writer.add_metadata(DATASET_METADATA, {"format_version": FORMAT_VERSION, **dataset})
        record = {"n_transitions": str(self.n_transitions), "n_messages": str(self.n_messages)}
        record.update({k: v if isinstance(v, str) else json.dumps(v) for k, v in (summary or {}).items()})
        self._writer.add_metadata(SUMMARY_METADATA, record)
        self._writer.finish()
        self._file.close()
        self._closed = True
        return self._publish()

    def salvage(self, dataset: dict[str, str] | None = None) -> Path:
        """After a failed write (disk full): keep every complete chunk as a readable file at ``path``.

        The unfinished tail is cut off (which frees the space the closing records need)
        and the file is finished in place; see :func:`ssrl_core.repair.finish_in_place`.

        Raises:
            ValueError: not even the closing records fit; the ``.part`` file is kept
                for ``ssrl repair``.
        """
        from ssrl_core.repair import finish_in_place

        if self._closed:
            return self.path
        try:
            self._file.close()
        except OSError:
            pass  # what the OS could not take is cut off below
        self._closed = True
        try:
            finish_in_place(self._tmp, dataset or {})
        except OSError as exc:
            raise ValueError(f"could not finish {self._tmp} ({exc.strerror or exc}); "
                             f"run `ssrl repair {self._tmp}` once there is space") from None
        return self._publish()

    def _publish(self) -> Path:
        """Move the finished ``.part`` into place without replacing a file unless ``overwrite``."""
        try:
            if self.overwrite:
                os.replace(self._tmp, self.path)
            else:
                os.link(self._tmp, self.path)
                self._tmp.unlink()
        except FileExistsError:
            raise ValueError(f"{self.path} appeared while recording; the recording is kept as {self._tmp}") from None
        finally:
            self._release()
        return self.path

    def abort(self) -> None:
        """Drop the unfinished file."""
        if not self._closed:
            self._file.close()
            self._tmp.unlink(missing_ok=True)
            self._closed = True
            self._release()

    def _release(self) -> None:
        lock, self._lock = self._lock, None
        if lock is not None:
            Path(lock.name).unlink(missing_ok=True)  # still held: no other writer is inside
            lock.close()


def _exclusive_lock(path: Path) -> BinaryIO:
    """Hold an exclusive ``flock`` on ``path`` (kept while the returned file is open)."""
    import fcntl

    f = open(path, "a+b")
    try:
        fcntl.flock(f.fileno(), fcntl.LOCK_EX | fcntl.LOCK_NB)
    except BlockingIOError:
        f.close()
        raise ValueError(f"another writer is recording to {path.with_suffix('')} (it holds {path})") from None
    return f


@dataclass
class BagInfo:
    """What the metadata of a dataset file says."""

    dataset: dict[str, str] = field(default_factory=dict)
    summary: dict[str, str] = field(default_factory=dict)
    path: Path | None = None

    def json(self, key: str, default: Any = None) -> Any:
        """A ``ssrl.dataset`` value decoded from JSON; ValueError naming the file and key when it is not JSON."""
        if key not in self.dataset:
            return default
        try:
            return json.loads(self.dataset[key])
        except json.JSONDecodeError as exc:
            raise ValueError(f"{self.path}: metadata {key!r} is not valid JSON ({exc})") from None


class _Scan:
    """Linear scan of one file with CRC checks; collects metadata while it goes."""

    def __init__(self, path: Path):
        self.path = path
        self.info = BagInfo(path=path)
        self.footer_seen = False
        self._schemas: dict[int, Schema] = {}
        self._channels: dict[int, Channel] = {}
        self._decoders: dict[int, Any] = {}
        self._factory = DecoderFactory()

    def messages(self, stream: BinaryIO, topic: str) -> Iterator[tuple[Message, Any]]:
        for record in StreamReader(stream, skip_magic=False, emit_chunks=False, validate_crcs=True).records:
            if isinstance(record, Schema):
                self._schemas[record.id] = record
            elif isinstance(record, Channel):
                self._channels[record.id] = record
            elif isinstance(record, Metadata):
                if record.name == DATASET_METADATA:
                    self.info.dataset.update(record.metadata)
                elif record.name == SUMMARY_METADATA:
                    self.info.summary = dict(record.metadata)
            elif isinstance(record, Footer):
                self.footer_seen = True
            elif isinstance(record, Message):
                channel = self._channels.get(record.channel_id)
                if channel is None:
                    raise ValueError(f"message on unknown channel {record.channel_id}")
                if channel.topic != topic:
                    continue
                yield record, self._decoder(channel)(record.data)

    def _decoder(self, channel: Channel) -> Any:
        if channel.id not in self._decoders:
            schema = self._schemas.get(channel.schema_id)
            if schema is None or schema.name not in TRANSITION_TYPES:
                found = None if schema is None else schema.name
                raise ValueError(f"topic {channel.topic} has type {found}, expected one of {', '.join(TRANSITION_TYPES)}")
            self._decoders[channel.id] = self._factory.decoder_for(channel.message_encoding, schema)
        return self._decoders[channel.id]


MCAP_MAGIC = b"\x89MCAP0\r\n"
READ_ERRORS = (McapError, ValueError, struct.error, EOFError, OSError, IndexError, KeyError, TypeError, AttributeError,
               UnicodeDecodeError, OverflowError, MemoryError, ZstdError)
"""What a damaged file can make the MCAP, zstd and CDR decoders raise; each becomes a :class:`BagError`."""


def _diagnose(path: Path, exc: Exception) -> str:
    """Say whether a read failure comes from another kind of file, a cut-off file or damaged content."""
    try:
        with open(path, "rb") as f:
            head = f.read(64)
    except OSError as err:
        return f"cannot read the file: {err.strerror or err}"
    if not head:
        return "empty file"
    if not head.startswith(MCAP_MAGIC):
        try:
            text = head.decode("utf-8")
        except UnicodeDecodeError as err:  # a character cut at byte 64 still counts as text
            text = head[: err.start].decode("utf-8") if err.start >= len(head) - 3 else None
        if text is not None and all(c.isprintable() or c in "\r\n\t" for c in text):
            return f"not an MCAP file but text, starting {text.splitlines()[0][:40]!r}" if text.strip() else \
                "not an MCAP file but blank text"
        return "not an MCAP file (it does not start with the MCAP magic)"
    try:
        with open(path, "rb") as f:
            f.seek(max(0, path.stat().st_size - len(MCAP_MAGIC)))
            whole = f.read() == MCAP_MAGIC
    except OSError:
        whole = False
    if isinstance(exc, EndOfFile) or not whole:
        return "truncated file: it ends before the MCAP footer (`ssrl repair` keeps its complete chunks)"
    return f"corrupt file: {type(exc).__name__}: {exc}"


def iter_transitions(path: str | Path, topic: str = TRANSITION_TOPIC) -> Iterator[Transition]:
    """Yield every transition of a dataset file, in order, checking that none is missing.

    Checks: valid MCAP with CRCs, well-formed transitions of one (obs, action) size,
    consecutive ``step`` within each episode, the closing summary present and its
    transition count equal to what was read. A recording that spans a sim_node restart
    (episode ids that begin again at 0) is whole: an episode id that comes back at step 0
    starts new episodes, whose ids are moved past every id seen before.

    Raises:
        BagError: the file is missing, truncated, corrupt or inconsistent; the error
            names the file, the problem and holds the transitions recovered before it.
    """
    return _transitions(Path(path), topic, _Scan(Path(path)))


def _transitions(path: Path, topic: str, scan: _Scan) -> Iterator[Transition]:
    """The checks of :func:`iter_transitions`; ``scan`` collects the metadata on the way."""
    recovered: list[Transition] = []
    if not path.is_file():
        raise BagError(path, "no such file", recovered)
    last: dict[int, int] = {}
    seen_episodes: set[int] = set()
    shift = 0
    dims: tuple[int, int] | None = None
    try:
        with open(path, "rb") as stream:
            for record, msg in scan.messages(stream, topic):
                layout = [(d.label, d.size) for d in msg.layout.dim]
                try:
                    t = unpack_transition(layout, msg.data)
                except ValueError as exc:
                    raise ValueError(f"message {record.sequence} on {topic}: {exc}") from None
                if dims is None:
                    dims = (t.obs.size, t.action.size)
                elif (t.obs.size, t.action.size) != dims:
                    raise ValueError(f"message {record.sequence}: (obs, action) sizes {(t.obs.size, t.action.size)} differ from {dims}")
                if shift:
                    t = replace(t, episode=t.episode + shift)
                if t.step == 0 and t.episode in seen_episodes:
                    # sim_node restarted and counts episodes from 0 again: new episodes, with ids past all seen
                    extra = max(seen_episodes) + 1 - t.episode
                    shift += extra
                    t = replace(t, episode=t.episode + extra)
                if t.episode in last:
                    if t.step != last[t.episode] + 1:
                        raise ValueError(f"episode {t.episode} jumps from step {last[t.episode]} to {t.step}: transitions missing")
                elif t.episode in seen_episodes:
                    raise ValueError(f"episode {t.episode} resumes at step {t.step} after another episode began")
                seen_episodes.add(t.episode)
                last = {t.episode: t.step}
                recovered.append(t)
                yield t
    except BagError:
        raise
    except READ_ERRORS as exc:
        raise BagError(path, _diagnose(path, exc), recovered) from None
    if not scan.footer_seen or not scan.info.summary:
        raise BagError(path, "truncated file: the closing summary record is missing", recovered)
    expected = int(scan.info.summary.get("n_transitions", -1))
    if expected != len(recovered):
        raise BagError(path, f"summary records {expected} transitions but the file holds {len(recovered)}", recovered)


def read_info(path: str | Path) -> BagInfo:
    """Metadata records of a file, read by one linear scan."""
    path = Path(path)
    scan = _Scan(path)
    try:
        with open(path, "rb") as stream:
            for _ in scan.messages(stream, topic="\0none"):
                pass
    except READ_ERRORS as exc:
        raise BagError(path, _diagnose(path, exc), []) from None
    return scan.info


def read_transitions(path: str | Path) -> tuple[TransitionArrays, BagInfo]:
    """All transitions of a file as arrays, with its metadata (see :func:`iter_transitions`)."""
    path = Path(path)
    scan = _Scan(path)
    items = list(_transitions(path, TRANSITION_TOPIC, scan))  # one pass yields transitions and metadata
    if not items:
        raise BagError(path, "the file holds no transitions", [])
    return TransitionArrays.stack(items), scan.info


def is_complete(path: str | Path) -> bool:
    """True when ``path`` is a whole dataset file (used to resume collection)."""
    try:
        for _ in iter_transitions(path):
            pass
    except BagError:
        return False
    return True


def folder_family(folder: str | Path) -> str:
    """The task family a data folder's ``task-0.mcap`` records (ValueError naming the file when it cannot say)."""
    path = Path(folder) / "task-0.mcap"
    if not Path(folder).is_dir():
        raise ValueError(f"{folder}: no such data folder")
    if not path.exists():
        raise ValueError(f"{folder}: no task-0.mcap, so its task family is unknown")
    family = read_info(path).dataset.get("family")
    if family is None:
        raise ValueError(f"{path} does not record its task family (metadata 'family')")
    return family


def load_task_folder(folder: str | Path) -> tuple[TaskSequence, list[TransitionArrays]]:
    """Read ``task-<i>.mcap`` of one family and quality (e.g. ``bags/cheetah-vel/mr``).

    Returns the task sequence recorded in the files and each task's transitions, in
    task order. Raises ValueError when files are missing or disagree on the sequence.
    """
    folder = Path(folder)
    if not folder.is_dir():
        raise ValueError(f"{folder}: no such data folder")
    found = list(folder.glob("task-*.mcap"))
    bad = [p.name for p in found if not p.stem.split("-", 1)[1].isdigit()]
    if bad:
        raise ValueError(f"{folder}: file names must be task-<i>.mcap with an integer i; found {', '.join(sorted(bad))}")
    files = sorted(found, key=lambda p: int(p.stem.split("-")[1]))
    if not files:
        raise ValueError(f"{folder} holds no task-<i>.mcap files")
    sequences, data = [], []
    for path in files:
        arrays, info = read_transitions(path)
        if "sequence" not in info.dataset:
            raise ValueError(f"{path} does not record its task sequence (metadata 'sequence')")
        try:
            sequences.append(TaskSequence.from_dict(info.json("sequence")))
        except (ValueError, KeyError, TypeError) as exc:
            raise ValueError(f"{path}: metadata 'sequence' is not a task sequence ({exc})") from None
        data.append(arrays)
    if any(s != sequences[0] for s in sequences):
        raise ValueError(f"the files in {folder} come from different task sequences")
    seq = sequences[0]
    indices = [int(p.stem.split("-")[1]) for p in files]
    if indices != list(range(len(files))) or len(files) > len(seq):
        raise ValueError(f"{folder} must hold task-0 .. task-{len(seq) - 1}; found {[p.name for p in files]}")
    want = FAMILY_DIMS[seq.family]
    for i, arrays in enumerate(data):
        if (arrays.obs.shape[1], arrays.actions.shape[1]) != want:
            raise ValueError(f"{files[i]} holds {arrays.obs.shape[1]}/{arrays.actions.shape[1]}-dim observations/actions; "
                             f"its sequence is {seq.family}, which has {want[0]}/{want[1]}")
        if set(arrays.task.tolist()) != {i}:
            raise ValueError(f"{files[i]} holds transitions of tasks {sorted(set(arrays.task.tolist()))}, expected {i}")
    return TaskSequence(seq.family, seq.seed, seq.tasks[: len(files)]), data
