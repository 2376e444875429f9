"""
Writing rosbag2 bag directories with MCAP storage, as ``ros2 bag record -s mcap`` lays them out.

``DIR/metadata.yaml`` (rosbag2 format version 9) and ``DIR/<name>_0.mcap`` holding ``ros2msg``
schemas, ``cdr`` channels (channel metadata ``offered_qos_profiles`` and ``topic_type_hash``)
and the serialized messages, in chunks. ``flush()`` closes the chunk in progress and flushes
the file: after a crash the bag is readable up to the last flushed chunk (``reader`` recovers
it and warns), and ``metadata.yaml`` is refreshed with the counts on disk; ``close()`` writes
the final one.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
import struct
from typing import Sequence

from mcap.writer import CompressionType, Writer
import yaml

from .msgdefs import message_definition, type_hash
from ..wire.topics import QosSpec

__all__ = ['BagWriter', 'QosSpec', 'RELIABLE_KEEP_LAST', 'BagExistsError']


class BagExistsError(ValueError):
    """The output bag directory exists and is not empty."""


RELIABLE_KEEP_LAST = QosSpec()


@dataclass
class _Topic:
    name: str
    msgtype: str
    channel_id: int
    qos: QosSpec
    count: int = 0
    type_hash: str = ''
    extra: dict = field(default_factory=dict)


# A valid end of an MCAP file without a summary: DataEnd (crc 0), Footer (no summary), magic.
# Readers that need an end (rosbags, ros2 bag) scan the data section when the summary is 0.
_TAIL = (struct.pack('<BQI', 0x0F, 4, 0) + struct.pack('<BQQQI', 0x02, 20, 0, 0, 0)
         + b'\x89MCAP0\r\n')


class _TailedFile:
    """
    The MCAP file, kept ending in a valid ``_TAIL`` after every write of the writer.

    The mcap writer writes a chunk (and its indexes) at a time; before each write the tail is
    cut off, after it a new one is appended. A recording killed at any moment but during a
    write leaves a file that every MCAP reader opens, holding every chunk written.
    """

    def __init__(self, f) -> None:
        self.f = f
        self.tail_at: int | None = None
        self.tailing = True

    def write(self, data) -> int:
        if self.tail_at is not None:
            self.f.seek(self.tail_at)
            self.f.truncate()
            self.tail_at = None
        n = self.f.write(data)
        if self.tailing:
            self.tail_at = self.f.tell()
            self.f.write(_TAIL)
        return n

    def tell(self) -> int:
        return self.tail_at if self.tail_at is not None else self.f.tell()

    def flush(self) -> None:
        self.f.flush()

    def close(self) -> None:
        self.f.close()


class BagWriter:
    """
    One rosbag2 bag directory with a single MCAP file.

    ``add_topic(name, type, qos)`` then ``write(name, cdr_bytes, log_time_ns)``; ``close()``
    writes the summary and ``metadata.yaml``. Usable as a context manager.
    """

    def __init__(self, path: str | Path, chunk_size: int = 1 << 20,
                 compression: str = 'lz4', overwrite: bool = False) -> None:
        self.path = Path(path)
        if self.path.exists() and any(self.path.iterdir()) and not overwrite:
            raise BagExistsError(f'bag directory {self.path} exists and is not empty '
                                 f'(choose another or remove it)')
        self.path.mkdir(parents=True, exist_ok=True)
        for old in self.path.glob('*.mcap'):
            old.unlink()
        self.file_name = f'{self.path.name}_0.mcap'
        self._f = _TailedFile(open(self.path / self.file_name, 'wb'))
        comp = {'lz4': CompressionType.LZ4, 'zstd': CompressionType.ZSTD,
                'none': CompressionType.NONE}
        if compression not in comp:
            raise ValueError(f'compression must be lz4, zstd or none, got {compression!r}')
        self._w = Writer(self._f, chunk_size=chunk_size, compression=comp[compression])
        self._w.start(profile='ros2', library='imdrive_sensorless')
        self.topics: dict[str, _Topic] = {}
        self._schemas: dict[str, int] = {}
        self.t_min: int | None = None
        self.t_max: int | None = None
        self.custom_data: dict[str, str] = {}
        self.closed = False

    def add_topic(self, name: str, msgtype: str, qos: QosSpec = RELIABLE_KEEP_LAST) -> None:
        """Register a topic (idempotent for the same type; another type is an error)."""
        if name in self.topics:
            if self.topics[name].msgtype != msgtype:
                raise ValueError(f'topic {name} already registered as '
                                 f'{self.topics[name].msgtype}, not {msgtype}')
            return
        if msgtype not in self._schemas:
            self._schemas[msgtype] = self._w.register_schema(
                name=msgtype, encoding='ros2msg',
                data=message_definition(msgtype).encode())
        h = type_hash(msgtype)
        qos_yaml = yaml.safe_dump([qos.as_dict()], sort_keys=False)
        cid = self._w.register_channel(topic=name, message_encoding='cdr',
                                       schema_id=self._schemas[msgtype],
                                       metadata={'offered_qos_profiles': qos_yaml,
                                                 'topic_type_hash': h})
        self.topics[name] = _Topic(name, msgtype, cid, qos, type_hash=h)

    def write(self, name: str, data: bytes, log_time_ns: int,
              publish_time_ns: int | None = None) -> None:
        """Append one serialized message of a registered topic."""
        t = self.topics[name]
        self._w.add_message(channel_id=t.channel_id, log_time=int(log_time_ns), data=data,
                            publish_time=int(log_time_ns if publish_time_ns is None
                                             else publish_time_ns), sequence=t.count)
        t.count += 1
        lt = int(log_time_ns)
        self.t_min = lt if self.t_min is None or lt < self.t_min else self.t_min
        self.t_max = lt if self.t_max is None or lt > self.t_max else self.t_max

    def write_many(self, name: str, payloads: Sequence[bytes], log_times_ns) -> None:
        """Append many serialized messages of one topic."""
        for data, t in zip(payloads, log_times_ns):
            self.write(name, data, int(t))

    def flush(self) -> None:
        """
        Close the chunk in progress, flush the file and refresh ``metadata.yaml``.

        After a crash the bag is readable up to here, by this package and by any rosbag2
        reader (``rosbags``, ``ros2 bag info``): the provisional metadata counts what is on
        disk.
        """
        self._w.flush()
        self.write_metadata()

    def write_metadata(self) -> None:
        """Write ``metadata.yaml`` for what was written so far (atomically replaced)."""
        tmp = self.path / 'metadata.yaml.tmp'
        tmp.write_text(yaml.safe_dump(self.metadata(), sort_keys=False))
        tmp.replace(self.path / 'metadata.yaml')

    @property
    def message_count(self) -> int:
        """Return the messages written so far."""
        return sum(t.count for t in self.topics.values())

    def metadata(self) -> dict:
        """Return the rosbag2 (version 9) metadata of what was written."""
        start = self.t_min or 0
        dur = (self.t_max - self.t_min) if self.t_min is not None else 0
        n = self.message_count
        return {'rosbag2_bagfile_information': {
            'version': 9,
            'storage_identifier': 'mcap',
            'duration': {'nanoseconds': dur},
            'starting_time': {'nanoseconds_since_epoch': start},
            'message_count': n,
            'topics_with_message_count': [
                {'topic_metadata': {'name': t.name, 'type': t.msgtype,
                                    'serialization_format': 'cdr',
                                    'offered_qos_profiles': [t.qos.as_dict()],
                                    'type_description_hash': t.type_hash},
                 'message_count': t.count} for t in self.topics.values()],
            'compression_format': '',
            'compression_mode': '',
            'relative_file_paths': [self.file_name],
            'files': [{'path': self.file_name,
                       'starting_time': {'nanoseconds_since_epoch': start},
                       'duration': {'nanoseconds': dur}, 'message_count': n}],
            'custom_data': dict(self.custom_data) or None,
            'ros_distro': 'jazzy',
        }}

    def close(self) -> None:
        """Finish the MCAP (summary, footer) and write ``metadata.yaml``."""
        if self.closed:
            return
        self.closed = True
        meta = self.metadata()
        self._w.add_metadata('rosbag2', {'serialized_metadata': yaml.safe_dump(
            meta['rosbag2_bagfile_information'], sort_keys=False), 'ROS_DISTRO': 'jazzy'})
        self._f.tailing = False                  # the real end comes now
        self._w.finish()
        self._f.close()
        self.write_metadata()

    def __enter__(self) -> 'BagWriter':
        return self

    def __exit__(self, *exc) -> None:
        self.close()
