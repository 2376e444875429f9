"""
Reading rosbag2 bags (MCAP storage) and bare ``.mcap`` files, recovering what a crash left.

``read_bag(path)`` accepts a bag directory (``metadata.yaml`` + ``.mcap``), a directory with
only ``.mcap`` files (warns), or one ``.mcap`` file. It streams the records (no summary
needed), so a file cut short by a crash or a disk full gives every message before the cut and
a warning saying where it stopped, and a corrupt chunk is skipped (the rest is read, and the
warning counts what was lost); a file that is not MCAP at
all, an empty bag or a missing path raise ``BagError`` with the reason. Nothing is dropped
silently: counts that disagree with ``metadata.yaml`` are reported.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from io import BytesIO
from pathlib import Path
from typing import Callable, Mapping

from mcap.data_stream import ReadDataStream
from mcap.opcode import Opcode
from mcap.records import Channel, Chunk, Message, MessageIndex, Schema
from mcap.stream_reader import get_chunk_data_stream, StreamReader
import numpy as np
import yaml

from .chunk_scan import CHANNEL, MESSAGE, MESSAGE_HEADER, scan_chunk, SCHEMA

__all__ = ['BagError', 'BagData', 'TopicData', 'read_bag', 'resolve_topic']

# libyaml's safe loader when PyYAML has it (a bag's metadata.yaml: 40 ms in pure Python)
_YAML_LOADER = getattr(yaml, 'CSafeLoader', yaml.SafeLoader)

ProgressFn = Callable[[int, int], None]


class BagError(ValueError):
    """A bag that cannot be read (what and why in the message)."""


@dataclass
class TopicData:
    """The serialized messages of one topic, in file order, with their log times (ns)."""

    name: str
    msgtype: str
    payloads: list = field(default_factory=list)
    log_times: list = field(default_factory=list)

    @property
    def count(self) -> int:
        """Return the number of messages."""
        return len(self.payloads)

    def log_times_ns(self) -> np.ndarray:
        """Return the log times as an int64 array."""
        return np.asarray(self.log_times, np.int64)


@dataclass
class BagData:
    """Everything read from a bag: topics, warnings, and whether the read was complete."""

    path: Path
    topics: dict = field(default_factory=dict)
    warnings: list = field(default_factory=list)
    complete: bool = True
    metadata: dict | None = None
    skipped: dict = field(default_factory=dict)      # topics present but not asked for

    def listing(self) -> str:
        """Return ``topic (type, n msgs)`` lines of what the bag holds."""
        rows = {t.name: f'  {t.name} ({t.msgtype}, {t.count} msgs)'
                for t in self.topics.values()}
        rows.update({n: f'  {n} ({typ})' for n, typ in self.skipped.items()})
        return '\n'.join(rows[k] for k in sorted(rows)) if rows else '  (no topics)'

    def require(self, wanted: Mapping[str, str]) -> None:
        """Raise ``BagError`` naming missing or mistyped topics (``{topic: type}``)."""
        missing = [t for t in wanted if t not in self.topics]
        wrong = [f'{t} is {self.topics[t].msgtype}, expected {typ}'
                 for t, typ in wanted.items()
                 if t in self.topics and self.topics[t].msgtype != typ]
        msgs = []
        if missing:
            msgs.append('missing topic(s): ' + ', '.join(missing))
        if wrong:
            msgs.append('wrong type: ' + '; '.join(wrong))
        if msgs:
            raise BagError(f'{self.path}: ' + '; '.join(msgs) + '\nthe bag has:\n'
                           + self.listing())


def resolve_topic(name: str) -> str:
    """Return the absolute form of a topic name (bags store absolute names)."""
    return name if name.startswith('/') else '/' + name


def _metadata(path: Path, meta_path: Path, data: BagData) -> list[Path]:
    """Validate ``metadata.yaml``; return the files it lists (inside the bag directory)."""
    try:
        meta = yaml.load(meta_path.read_text(encoding='utf-8'), Loader=_YAML_LOADER)
    except (OSError, UnicodeDecodeError, yaml.YAMLError) as err:
        data.warnings.append(f'{meta_path}: unreadable ({type(err).__name__}: {err}); '
                             f'reading the .mcap files directly')
        return []
    info = meta.get('rosbag2_bagfile_information') if isinstance(meta, dict) else None
    if not isinstance(info, dict):
        data.warnings.append(f'{meta_path}: rosbag2_bagfile_information is '
                             f'{type(info).__name__}, not a mapping; reading the .mcap files '
                             f'directly')
        return []
    storage = info.get('storage_identifier', 'mcap')
    if storage != 'mcap':
        raise BagError(f'{path}: storage {storage!r}; only mcap bags are read')
    counts = info.get('topics_with_message_count', [])
    if not isinstance(counts, list):
        data.warnings.append(f'{meta_path}: topics_with_message_count is '
                             f'{type(counts).__name__}, not a list: the counts are not checked')
        info = {k: v for k, v in info.items() if k != 'topics_with_message_count'}
    data.metadata = info
    rel = info.get('relative_file_paths', [])
    if not isinstance(rel, list) or not all(isinstance(f, str) for f in rel):
        data.warnings.append(f'{meta_path}: relative_file_paths is not a list of file names; '
                             f'reading the .mcap files of the directory')
        return []
    root = path.resolve()
    files = []
    for f in rel:
        full = (path / f).resolve()
        if root not in full.parents:
            raise BagError(f'{path}: metadata.yaml lists {f!r}, outside the bag directory '
                           f'(refused)')
        files.append(path / f)
    return files


def _mcap_files(path: Path, data: BagData) -> list[Path]:
    if not path.exists():
        raise BagError(f'{path}: no such bag (directory or .mcap file)')
    if path.is_file():
        return [path]
    meta_path = path / 'metadata.yaml'
    files: list[Path] = []
    if meta_path.is_file():
        files = _metadata(path, meta_path, data)
        absent = [f for f in files if not f.is_file()]
        if absent:
            data.warnings.append('metadata.yaml lists missing file(s): '
                                 + ', '.join(f.name for f in absent))
            files = [f for f in files if f.is_file()]
    else:
        data.warnings.append(f'{path}: no metadata.yaml; reading the .mcap files directly')
    if not files:
        files = sorted(path.glob('*.mcap'))
    if not files:
        raise BagError(f'{path}: no .mcap file in the bag directory')
    return files


class _RawIndex:
    """A message index record kept as bytes: it is parsed only after a lost chunk."""

    def __init__(self, raw: bytes) -> None:
        self.raw = raw

    def parse(self) -> MessageIndex:
        return MessageIndex.read(ReadDataStream(BytesIO(self.raw)))


class _Reader(StreamReader):
    """
    ``mcap``'s stream reader (chunks emitted whole), message indexes left unparsed.

    Parsing an index costs as much as the messages it indexes, and only a lost chunk's index
    is read (its counts). This overrides ``StreamReader._read_record`` of mcap 1.6.0 (pinned in
    constraints.txt); ``test/bag/test_bag_io.py`` checks the reads against mcap's own reader.
    """

    def _read_record(self, opcode: int, length: int):
        if opcode == Opcode.MESSAGE_INDEX:
            return _RawIndex(self._stream.read(length))
        return super()._read_record(opcode, length)


class _FileReader:
    """
    One ``.mcap`` file, record by record, chunk by chunk.

    A chunk that does not decompress or fails its CRC is skipped with a warning, and reading
    goes on with the next record; the message indexes after it say how many messages it held
    (per topic). A cut or a damaged record header ends the file: what came before is kept.
    """

    def __init__(self, f: Path, data: BagData, topics: set | None) -> None:
        self.f, self.data, self.topics = f, data, topics
        self.schemas: dict[int, str] = {}
        self.channels: dict[int, TopicData | None] = {}
        self.orphans: dict[int, list] = {}          # messages before their channel record
        self.n = 0
        self.lost_chunks: list[tuple[int, str]] = []
        self.lost: dict[int, int] = {}              # channel id -> messages in lost chunks
        self._after_lost = False

    def record(self, rec) -> None:
        if isinstance(rec, Message):
            td = self.channels.get(rec.channel_id)
            if td is not None:
                td.payloads.append(rec.data)
                td.log_times.append(rec.log_time)
            elif rec.channel_id not in self.channels:
                self.orphans.setdefault(rec.channel_id, []).append(rec)
            self.n += 1
        elif isinstance(rec, Schema):
            self.schemas[rec.id] = rec.name
        elif isinstance(rec, Channel):
            if rec.id in self.channels:
                return
            name = self.schemas.get(rec.schema_id, '')
            if self.topics is not None and rec.topic not in self.topics:
                self.channels[rec.id] = None
                self.data.skipped[rec.topic] = name
                self.orphans.pop(rec.id, None)
                return
            td = self.data.topics.get(rec.topic)
            if td is None:
                td = self.data.topics[rec.topic] = TopicData(rec.topic, name)
            self.channels[rec.id] = td
            for m in self.orphans.pop(rec.id, []):
                td.payloads.append(m.data)
                td.log_times.append(m.log_time)

    def chunk(self, rec: Chunk, at: int) -> None:
        try:
            stream, size = get_chunk_data_stream(rec, validate_crc=True)
            buf = stream.read(size)
            op, start, length, channel, log_time, stop = scan_chunk(np.frombuffer(buf, np.uint8))
            if stop != size:
                raise ValueError(f'the record at byte {stop} of the decompressed chunk '
                                 f'({size} bytes) runs past its end')
        except Exception as err:  # noqa: B902 - a damaged chunk is skipped, not fatal
            self.lost_chunks.append((at, f'{type(err).__name__}: {err}'))
            self._after_lost = True
            return
        self._after_lost = False
        # runs of messages in bulk, per channel; schemas and channels in file order between
        others = np.flatnonzero(op != MESSAGE).tolist()
        a = 0
        for j in others + [len(op)]:
            if j > a:
                self._messages(buf, start[a:j], length[a:j], channel[a:j], log_time[a:j])
            if j < len(op):
                body = ReadDataStream(BytesIO(buf[start[j]:start[j] + length[j]]))
                if op[j] == SCHEMA:
                    self.record(Schema.read(body))
                elif op[j] == CHANNEL:
                    self.record(Channel.read(body))
            a = j + 1

    def _messages(self, buf: bytes, start, length, channel, log_time) -> None:
        """Take a run of a chunk's messages (arrays from :func:`scan_chunk`)."""
        first, end = start + MESSAGE_HEADER, start + length
        for cid in np.unique(channel).tolist():
            sel = np.flatnonzero(channel == cid)
            payloads = [buf[a:b] for a, b in zip(first[sel].tolist(), end[sel].tolist())]
            times = log_time[sel].tolist()
            td = self.channels.get(cid)
            if td is not None:
                td.payloads.extend(payloads)
                td.log_times.extend(times)
            elif cid not in self.channels:
                self.orphans.setdefault(cid, []).extend(
                    Message(channel_id=cid, sequence=0, log_time=t, publish_time=t, data=d)
                    for t, d in zip(times, payloads))
            self.n += len(sel)

    def index(self, raw: _RawIndex) -> None:
        if self._after_lost:                        # the index of the chunk just lost
            rec = raw.parse()
            self.lost[rec.channel_id] = self.lost.get(rec.channel_id, 0) + len(rec.records)

    def report(self) -> None:
        data = self.data
        if self.lost_chunks:
            data.complete = False
            per = {}
            for cid, n in self.lost.items():
                td = self.channels.get(cid)
                key = td.name if td is not None else f'channel {cid}'
                per[key] = per.get(key, 0) + n
            where = ', '.join(f'byte {at}' for at, _ in self.lost_chunks[:5])
            what = ', '.join(f'{t}: {n}' for t, n in sorted(per.items())) or 'count unknown'
            data.warnings.append(
                f'{self.f}: {len(self.lost_chunks)} damaged chunk(s) skipped (at {where}; '
                f'{self.lost_chunks[0][1]}); {sum(per.values())} messages lost ({what}); '
                f'everything else was read (imdrive-bag repair writes it as a clean bag)')
        orphaned = sum(len(v) for v in self.orphans.values())
        if orphaned:
            data.complete = False
            data.warnings.append(f'{self.f}: {orphaned} messages on channels whose definition '
                                 f'was lost: dropped')


def _read_file(f: Path, data: BagData, topics: set | None, progress: ProgressFn | None,
               done_bytes: int, total_bytes: int) -> None:
    r = _FileReader(f, data, topics)
    with open(f, 'rb') as fh:
        head = fh.read(8)
        if head[:5] != b'\x89MCAP':
            if len(head) == 0:
                raise BagError(f'{f}: empty file (0 bytes)')
            raise BagError(f'{f}: not an MCAP file (starts with {head[:8]!r})')
        fh.seek(0)
        size = f.stat().st_size
        reader = _Reader(fh, emit_chunks=True, record_size_limit=size)
        before = sum(t.count for t in data.topics.values())
        at = 8
        try:
            for rec in reader.records:
                if isinstance(rec, Chunk):
                    r.chunk(rec, at)
                    if progress is not None:
                        progress(done_bytes + fh.tell(), total_bytes)
                elif isinstance(rec, _RawIndex):
                    r.index(rec)
                else:
                    r.record(rec)
                at = fh.tell()
        except Exception as err:  # noqa: B902 - truncation/corruption: keep what was read
            data.complete = False
            kept = sum(t.count for t in data.topics.values()) - before
            data.warnings.append(
                f'{f}: read stopped at byte {at} of {size} ({type(err).__name__}: '
                f'{str(err) or "cut short"}); recovered {kept} messages of this file before it '
                f'(rewrite a clean bag with imdrive-bag repair)')
        r.report()


def read_bag(path: str | Path, topics: set | None = None,
             progress: ProgressFn | None = None) -> BagData:
    """Read a bag (directory or ``.mcap``); ``topics`` (absolute names) limits what is kept."""
    path = Path(path)
    data = BagData(path)
    files = _mcap_files(path, data)
    total = sum(f.stat().st_size for f in files)
    done = 0
    for f in files:
        _read_file(f, data, topics, progress, done, total)
        done += f.stat().st_size
    if progress is not None:
        progress(total, total)
    _check_counts(data)
    if not data.topics and not data.warnings and not data.skipped:
        raise BagError(f'{path}: the bag holds no messages')
    return data


def _check_counts(data: BagData) -> None:
    if not data.metadata:
        return
    for item in data.metadata.get('topics_with_message_count', []) or []:
        if not isinstance(item, dict):
            continue
        try:
            name = item['topic_metadata']['name']
            want = int(item['message_count'])
        except (KeyError, TypeError, ValueError):
            continue
        td = data.topics.get(name)
        have = td.count if td is not None else None
        if td is not None and have != want:
            data.warnings.append(f'{name}: metadata.yaml says {want} messages, '
                                 f'the file holds {have}')
