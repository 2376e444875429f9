"""
Reading rosbag2 bags (MCAP storage) and bare ``.mcap`` files, recovering what a crash left.

``read_bag(path)`` accepts a bag directory (``metadata.yaml`` + ``.mcap``), a directory with
only ``.mcap`` files (warns), or one ``.mcap`` file. It streams the records (no summary
needed), so a file cut short by a crash or a disk full, or with a corrupt chunk, gives every
message before the damage and a warning saying where it stopped; a file that is not MCAP at
all, an empty bag or a missing path raise ``BagError`` with the reason. Nothing is dropped
silently: counts that disagree with ``metadata.yaml`` are reported.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable, Mapping

from mcap.records import Channel, Message, Schema
from mcap.stream_reader import StreamReader
import numpy as np
import yaml

__all__ = ['BagError', 'BagData', 'TopicData', 'read_bag', 'resolve_topic']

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


def _mcap_files(path: Path, data: BagData) -> list[Path]:
    if not path.exists():
        raise BagError(f'{path}: no such bag (directory or .mcap file)')
    if path.is_file():
        return [path]
    meta_path = path / 'metadata.yaml'
    files: list[Path] = []
    if meta_path.is_file():
        try:
            meta = yaml.safe_load(meta_path.read_text())
            info = meta['rosbag2_bagfile_information']
            data.metadata = info
            storage = info.get('storage_identifier', 'mcap')
            if storage != 'mcap':
                raise BagError(f'{path}: storage {storage!r}; only mcap bags are read')
            files = [path / f for f in info.get('relative_file_paths', [])]
        except BagError:
            raise
        except Exception as err:  # noqa: B902 - any YAML/shape problem is reported, not fatal
            data.warnings.append(f'{meta_path}: unreadable ({type(err).__name__}: {err}); '
                                 f'reading the .mcap files directly')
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


def _read_file(f: Path, data: BagData, topics: set | None, progress: ProgressFn | None,
               done_bytes: int, total_bytes: int) -> None:
    schemas: dict[int, str] = {}
    channels: dict[int, TopicData | None] = {}
    n = 0
    with open(f, 'rb') as fh:
        head = fh.read(8)
        if head[:5] != b'\x89MCAP':
            if len(head) == 0:
                raise BagError(f'{f}: empty file (0 bytes)')
            raise BagError(f'{f}: not an MCAP file (starts with {head[:8]!r})')
        fh.seek(0)
        reader = StreamReader(fh, validate_crcs=True)
        try:
            for rec in reader.records:
                if isinstance(rec, Message):
                    td = channels.get(rec.channel_id)
                    if td is not None:
                        td.payloads.append(rec.data)
                        td.log_times.append(rec.log_time)
                    elif rec.channel_id not in channels:
                        raise BagError(f'{f}: message on unknown channel {rec.channel_id}')
                    n += 1
                    if progress is not None and n % 50000 == 0:
                        progress(done_bytes + fh.tell(), total_bytes)
                elif isinstance(rec, Schema):
                    schemas[rec.id] = rec.name
                elif isinstance(rec, Channel):
                    name = schemas.get(rec.schema_id, '')
                    if topics is not None and rec.topic not in topics:
                        channels[rec.id] = None
                        data.skipped[rec.topic] = name
                        continue
                    td = data.topics.get(rec.topic)
                    if td is None:
                        td = data.topics[rec.topic] = TopicData(rec.topic, name)
                    channels[rec.id] = td
        except BagError:
            raise
        except Exception as err:  # noqa: B902 - truncation/corruption: keep what was read
            data.complete = False
            kept = sum(t.count for t in data.topics.values())
            data.warnings.append(
                f'{f}: read stopped at byte {fh.tell()} of {f.stat().st_size} '
                f'({type(err).__name__}: {err}); recovered {kept} messages before it '
                f'(rewrite a clean bag with imdrive-bag repair)')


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
    if not data.topics and not data.warnings:
        raise BagError(f'{path}: the bag holds no messages')
    return data


def _check_counts(data: BagData) -> None:
    if not data.metadata:
        return
    for item in data.metadata.get('topics_with_message_count', []) or []:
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
