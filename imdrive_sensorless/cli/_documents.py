"""The CLIs' JSON documents: one writer (numpy numbers, relative settings as written)."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

from ..core.settings import Relative


def _plain(value: Any) -> Any:
    return str(value) if isinstance(value, Relative) else float(value)


def write_json(path: Path, doc: Any) -> None:
    """Write ``doc`` to ``path`` as indented JSON with a final newline."""
    path.write_text(json.dumps(doc, indent=2, default=_plain) + '\n')
