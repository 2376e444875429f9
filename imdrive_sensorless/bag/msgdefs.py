"""
Message definitions and type hashes of the installed ROS 2 message packages.

A rosbag2 MCAP stores each type's definition (``ros2msg`` schema: the ``.msg`` text followed by
its dependencies, each after a line of 80 ``=`` and ``MSG: pkg/Type``) and the type's RIHS01
hash. Both come from the interface files the message packages install under
``share/<pkg>/msg/`` (found through ``AMENT_PREFIX_PATH``), as ``ros2 bag record`` does.
"""

from __future__ import annotations

from functools import lru_cache
import json
import os
from pathlib import Path
import re
import sys

__all__ = ['message_definition', 'type_hash', 'interface_file']

_PRIMITIVES = {'bool', 'byte', 'char', 'float32', 'float64', 'int8', 'uint8', 'int16',
               'uint16', 'int32', 'uint32', 'int64', 'uint64', 'string', 'wstring'}
_SEP = '=' * 80


def _prefixes() -> list[Path]:
    paths = [Path(p) for p in os.environ.get('AMENT_PREFIX_PATH', '').split(os.pathsep) if p]
    paths.append(Path(sys.prefix))            # a venv with the PyPI ROS wheels
    return paths


def interface_file(msgtype: str, ext: str) -> Path:
    """Return ``share/<pkg>/msg/<Type>.<ext>`` of ``pkg/msg/Type``; ValueError if absent."""
    pkg, _, name = _split(msgtype)
    for prefix in _prefixes():
        p = prefix / 'share' / pkg / 'msg' / f'{name}.{ext}'
        if p.is_file():
            return p
    raise ValueError(f'no interface file {pkg}/msg/{name}.{ext} under AMENT_PREFIX_PATH '
                     f'({os.environ.get("AMENT_PREFIX_PATH", "unset")})')


def _split(msgtype: str) -> tuple[str, str, str]:
    parts = msgtype.split('/')
    if len(parts) == 2:
        parts = [parts[0], 'msg', parts[1]]
    if len(parts) != 3 or parts[1] != 'msg':
        raise ValueError(f'not a message type name: {msgtype!r} (want pkg/msg/Type)')
    return parts[0], parts[1], parts[2]


def _dependencies(pkg: str, text: str) -> list[str]:
    deps = []
    for line in text.splitlines():
        tokens = line.split('#', 1)[0].split()
        if len(tokens) < 2 or '=' in ' '.join(tokens[1:]):
            continue                                      # blank, comment or a constant
        base = re.sub(r'(<=\d+)?(\[.*\])?$', '', tokens[0])
        if base in _PRIMITIVES:
            continue
        if base == 'Header':
            base = 'std_msgs/Header'
        if '/' not in base:
            base = f'{pkg}/{base}'
        deps.append(base)
    return deps


@lru_cache(maxsize=None)
def message_definition(msgtype: str) -> str:
    """Return the ``ros2msg`` definition of ``pkg/msg/Type`` with its dependencies."""
    pkg, _, _ = _split(msgtype)
    main = interface_file(msgtype, 'msg').read_text()
    parts, seen, queue = [main.rstrip('\n')], {msgtype}, _dependencies(pkg, main)
    while queue:
        dep = queue.pop(0)
        dpkg, dname = dep.split('/')[0], dep.split('/')[-1]
        full = f'{dpkg}/msg/{dname}'
        if full in seen:
            continue
        seen.add(full)
        text = interface_file(full, 'msg').read_text()
        parts.append(f'{_SEP}\nMSG: {dpkg}/{dname}\n{text.rstrip(chr(10))}')
        queue.extend(_dependencies(dpkg, text))
    return '\n'.join(parts) + '\n'


@lru_cache(maxsize=None)
def type_hash(msgtype: str) -> str:
    """Return the RIHS01 type hash of ``pkg/msg/Type`` (from its installed ``.json``)."""
    try:
        data = json.loads(interface_file(msgtype, 'json').read_text())
    except ValueError:
        return ''
    for h in data.get('type_hashes', []):
        if h.get('type_name') == msgtype:
            return h.get('hash_string', '')
    return ''
