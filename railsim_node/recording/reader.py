"""Reading MCAP recordings: ours, `ros2 bag record`'s, complete or cut short by a crash.

`Recording(path)` checks the file once (clear `RecordingReadError` for a file that is not MCAP,
empty, or holds nothing readable), then gives its topics (type, QoS, schema), metadata records
(``railsim``: scenario YAML and version; ``rosbag2``) and messages in log-time order. A complete
file is read through its summary and indexes (`mcap.reader.SeekingReader`); a truncated one (no
footer, e.g. after SIGKILL) is scanned record by record up to the last complete, CRC-valid chunk."""

from __future__ import annotations

import heapq
import io
import struct
from dataclasses import dataclass, field
from pathlib import Path
from typing import Iterable, Iterator

from mcap.data_stream import ReadDataStream
from mcap.exceptions import McapError
from mcap.opcode import Opcode
from mcap.reader import SeekingReader
from mcap.records import Attachment, Channel, Chunk, Header, Message, Metadata, Schema
from mcap.stream_reader import breakup_chunk

from ..errors import RailsimError
from . import schemas
from .qos import parse_offered_qos

MAGIC = b"\x89MCAP0\r\n"
RAILSIM_METADATA = "railsim"


class RecordingReadError(RailsimError, RuntimeError):
    """A file that cannot be read as a recording; the message is one line for the user."""


@dataclass
class TopicInfo:
    topic: str
    type_name: str               # "pkg/msg/Type" (schema name)
    encoding: str                # message encoding ("cdr")
    schema_encoding: str         # "ros2msg", "ros2idl", ...
    definition: str              # schema data
    qos_yaml: str                # channel metadata "offered_qos_profiles" (may be "")
    type_hash: str
    channel_ids: list[int] = field(default_factory=list)

    @property
    def qos_profiles(self):
        return parse_offered_qos(self.qos_yaml)


@dataclass
class RawMessage:
    topic: str
    log_time: int
    publish_time: int
    data: bytes
    sequence: int = 0


def _type_name(schema: Schema | None, channel: Channel) -> str:
    if schema is None or not schema.name:
        return ""
    try:
        pkg, name = schemas.split_type(schema.name)
    except schemas.SchemaError:
        return schema.name
    return f"{pkg}/msg/{name}"


class _Scan:
    """Record-by-record scan that stops quietly at the first incomplete or corrupt record."""

    def __init__(self, path: Path):
        self.header: Header | None = None
        self.schemas: dict[int, Schema] = {}
        self.channels: dict[int, Channel] = {}
        self.metadata: list[Metadata] = []
        self.attachments: list[Attachment] = []
        self.complete = False
        self.stopped_at: int | None = None   # byte offset where reading stopped (truncated files)
        self.reason = ""
        self.path = path

    def records(self, with_messages: bool) -> Iterator[Message]:
        with open(self.path, "rb") as f:
            if f.read(len(MAGIC)) != MAGIC:
                raise RecordingReadError(f"{self.path}: not an MCAP file")
            while True:
                start = f.tell()
                head = f.read(9)
                if len(head) == 0:
                    self._stop(start, "file ends without a footer")
                    return
                if len(head) < 9:
                    self._stop(start, "file ends inside a record header")
                    return
                opcode, length = struct.unpack("<BQ", head)
                body = f.read(length)
                if len(body) < length:
                    self._stop(start, f"record ({Opcode(opcode).name if opcode in Opcode._value2member_map_ else opcode}) cut short")
                    return
                try:
                    yield from self._handle(opcode, body, with_messages)
                except _Truncated as exc:
                    self._stop(start, str(exc))
                    return
                if opcode == Opcode.FOOTER:
                    self.complete = True
                    return

    def _stop(self, offset: int, reason: str) -> None:
        self.stopped_at = offset
        self.reason = reason

    def _handle(self, opcode: int, body: bytes, with_messages: bool) -> Iterator[Message]:
        stream = ReadDataStream(io.BytesIO(body))
        try:
            if opcode == Opcode.HEADER:
                self.header = Header.read(stream)
            elif opcode == Opcode.SCHEMA:
                self._schema(Schema.read(stream))
            elif opcode == Opcode.CHANNEL:
                self._channel(Channel.read(stream))
            elif opcode == Opcode.METADATA:
                self.metadata.append(Metadata.read(stream))
            elif opcode == Opcode.ATTACHMENT:
                self.attachments.append(Attachment.read(stream))
            elif opcode == Opcode.MESSAGE:
                msg = Message.read(stream, len(body))
                if with_messages:
                    yield msg
            elif opcode == Opcode.CHUNK:
                chunk = Chunk.read(stream)
                try:
                    inner = breakup_chunk(chunk, validate_crc=True)
                except Exception as exc:  # corrupt or partial chunk: stop here
                    raise _Truncated(f"chunk unreadable ({type(exc).__name__})") from None
                for rec in inner:
                    if isinstance(rec, Schema):
                        self._schema(rec)
                    elif isinstance(rec, Channel):
                        self._channel(rec)
                    elif isinstance(rec, Message) and with_messages:
                        yield rec
        except (McapError, struct.error, UnicodeDecodeError, ValueError) as exc:
            raise _Truncated(f"record unreadable ({type(exc).__name__})") from None

    def _schema(self, s: Schema) -> None:
        self.schemas.setdefault(s.id, s)

    def _channel(self, c: Channel) -> None:
        self.channels.setdefault(c.id, c)


class _Truncated(Exception):
    pass


class Recording:
    """One MCAP file opened for reading (see the module docstring)."""

    def __init__(self, path: str | Path):
        self.path = Path(path)
        if not self.path.is_file():
            raise RecordingReadError(f"{self.path}: no such file")
        with open(self.path, "rb") as f:
            if f.read(len(MAGIC)) != MAGIC:
                raise RecordingReadError(f"{self.path}: not an MCAP file (bad magic bytes)")
        self._summary = None
        try:
            with open(self.path, "rb") as f:
                reader = SeekingReader(f)
                self._summary = reader.get_summary()
                self.header = reader.get_header()
                meta = list(reader.iter_metadata()) if self._summary is not None else None
                attachments = list(reader.iter_attachments()) if self._summary is not None else None
        except Exception:
            self._summary = None
            meta = attachments = None
        self.complete = self._summary is not None
        if self.complete:
            sch, chans, self.metadata_records = self._summary.schemas, self._summary.channels, meta
            self.attachments = attachments
            self.truncated_reason = ""
            self.message_count = self._summary.statistics.message_count if self._summary.statistics else None
        else:
            scan = _Scan(self.path)
            count = sum(1 for _ in scan.records(with_messages=True))
            if scan.header is None:
                raise RecordingReadError(f"{self.path}: truncated MCAP file with no readable header ({scan.reason})")
            self.header = scan.header
            if not scan.channels:
                raise RecordingReadError(f"{self.path}: truncated MCAP file with no readable topics ({scan.reason})")
            sch, chans, self.metadata_records = scan.schemas, scan.channels, scan.metadata
            self.attachments = scan.attachments
            self.truncated_reason = scan.reason if not scan.complete else "no summary section"
            self.message_count = count
        self.topics: dict[str, TopicInfo] = {}
        self._channel_topic: dict[int, str] = {}
        for cid, ch in sorted(chans.items()):
            schema = sch.get(ch.schema_id)
            info = self.topics.get(ch.topic)
            if info is None:
                info = self.topics[ch.topic] = TopicInfo(
                    topic=ch.topic, type_name=_type_name(schema, ch), encoding=ch.message_encoding,
                    schema_encoding=schema.encoding if schema else "",
                    definition=schema.data.decode("utf-8", "replace") if schema else "",
                    qos_yaml=ch.metadata.get("offered_qos_profiles", ""),
                    type_hash=ch.metadata.get("topic_type_hash", ""))
            info.channel_ids.append(cid)
            self._channel_topic[cid] = ch.topic

    # -- metadata -----------------------------------------------------------------------------
    @property
    def metadata(self) -> dict[str, dict[str, str]]:
        out: dict[str, dict[str, str]] = {}
        for rec in self.metadata_records:
            out.setdefault(rec.name, {}).update(rec.metadata)
        return out

    @property
    def scenario_yaml(self) -> str | None:
        return self.metadata.get(RAILSIM_METADATA, {}).get("scenario_yaml")

    @property
    def railsim_version(self) -> str | None:
        return self.metadata.get(RAILSIM_METADATA, {}).get("railsim_version")

    @property
    def time_range_ns(self) -> tuple[int, int] | None:
        if self.complete and self._summary.statistics and self._summary.statistics.message_count:
            st = self._summary.statistics
            return st.message_start_time, st.message_end_time
        first = last = None
        for m in self.messages():
            first = m.log_time if first is None else min(first, m.log_time)
            last = m.log_time if last is None else max(last, m.log_time)
        return None if first is None else (first, last)

    # -- messages -----------------------------------------------------------------------------
    def messages(self, topics: Iterable[str] | None = None, start_ns: int | None = None,
                 end_ns: int | None = None) -> Iterator[RawMessage]:
        """Messages with start_ns <= log_time < end_ns, in log-time order (ties: file order)."""
        wanted = set(topics) if topics is not None else None
        if self.complete:
            with open(self.path, "rb") as f:
                reader = SeekingReader(f)
                for _schema, channel, msg in reader.iter_messages(
                        topics=list(wanted) if wanted is not None else None,
                        starting_at=start_ns, ending_before=end_ns, log_time_order=True):
                    yield RawMessage(channel.topic, msg.log_time, msg.publish_time, msg.data, msg.sequence)
            return
        scan = _Scan(self.path)
        raw = (m for m in scan.records(with_messages=True))
        # file order is log-time order within our files; merge per channel to be safe for others
        def keyed():
            for i, m in enumerate(raw):
                topic = self._channel_topic.get(m.channel_id)
                if topic is None or (wanted is not None and topic not in wanted):
                    continue
                if start_ns is not None and m.log_time < start_ns:
                    continue
                if end_ns is not None and m.log_time >= end_ns:
                    continue
                yield (m.log_time, i, RawMessage(topic, m.log_time, m.publish_time, m.data, m.sequence))
        for _t, _i, m in _sorted_window(keyed()):
            yield m


def _sorted_window(items: Iterator[tuple], window: int = 4096) -> Iterator[tuple]:
    """Sort an almost-sorted stream with a bounded heap (exact when disorder < window items)."""
    heap: list = []
    for item in items:
        heapq.heappush(heap, item)
        if len(heap) > window:
            yield heapq.heappop(heap)
    while heap:
        yield heapq.heappop(heap)


def open_recording(path: str | Path) -> Recording:
    return Recording(path)


def scenario_from_recording(path: str | Path, overrides: Iterable[str] = ()):
    """The Scenario stored in a railsim recording (``railsim`` metadata record), with overrides.
    Errors are `ParameterError` (one line, exit code 2 from the CLI)."""
    from ..sim import ParameterError, scenario_from_data
    from ..sim.scenario import yaml_load

    try:
        rec = Recording(path)
    except RecordingReadError as exc:
        raise ParameterError(f"--from-recording: {exc}") from None
    text = rec.scenario_yaml
    if text is None:
        raise ParameterError(f"--from-recording: {path} holds no railsim scenario (not recorded by railsim?)")
    return scenario_from_data(yaml_load(text), overrides)
