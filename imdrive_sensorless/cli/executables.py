"""Finding this package's installed executables, the way ``ros2 run`` does."""

from __future__ import annotations

from pathlib import Path
import sys

PACKAGE = 'imdrive_sensorless'


def executable(name: str) -> Path:
    """
    Return the path of the installed executable ``name`` (e.g. ``plant_node``).

    Looked up, in order: next to the running console script (a sibling in the same install),
    in ``<prefix>/lib/imdrive_sensorless/`` of the package's ament index entry (a colcon or
    apt install, as ``ros2 run`` finds it), next to the interpreter (a venv). A name found
    nowhere is returned in the last place, so the error names a path.
    """
    candidates = []
    if sys.argv and sys.argv[0]:
        candidates.append(Path(sys.argv[0]).resolve().parent)
    try:
        from ament_index_python.packages import get_package_prefix
        candidates.append(Path(get_package_prefix(PACKAGE)) / 'lib' / PACKAGE)
    except (ImportError, LookupError, ValueError, OSError):
        pass
    candidates.append(Path(sys.executable).parent)
    for where in candidates:
        if (where / name).is_file():
            return where / name
    return candidates[-1] / name
