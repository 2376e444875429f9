"""
Reading this package's YAML files into the core's validated dataclasses.

The core never touches files; this module does, and turns every problem into a ``ValueError``
that names the file and the offending key.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import yaml

from .core.params import MotorParams
from .core.plant import PlantConfig

__all__ = ['load_yaml', 'motor_from_yaml', 'plant_from_yaml', 'package_config_dir']


def package_config_dir() -> Path:
    """Directory of the shipped ``config/`` files (source tree or ament share directory)."""
    here = Path(__file__).resolve().parent
    source = here.parent / 'config'
    if source.is_dir():
        return source
    try:
        from ament_index_python.packages import get_package_share_directory
        return Path(get_package_share_directory('imdrive_sensorless')) / 'config'
    except (ImportError, LookupError, ValueError):      # not installed in an ament prefix
        return source


def load_yaml(path: str | Path) -> Any:
    """Parse a YAML file; a missing file or bad syntax raises ``ValueError`` naming it."""
    path = Path(path)
    try:
        text = path.read_text(encoding='utf-8')
    except OSError as err:
        raise ValueError(f'{path}: cannot read: {err.strerror or err}') from None
    try:
        return yaml.safe_load(text)
    except yaml.YAMLError as err:
        raise ValueError(f'{path}: not valid YAML: {err}') from None


def motor_from_yaml(path: str | Path, key: str = 'motor') -> MotorParams:
    """Motor parameters from the mapping under ``key`` (or the top level if absent)."""
    data = load_yaml(path)
    if isinstance(data, dict) and key in data:
        data = data[key]
    return MotorParams.from_mapping(data, where=f'{path}: {key}')


def plant_from_yaml(path: str | Path, key: str = 'plant') -> PlantConfig:
    """Plant configuration from the mapping under ``key`` (or the top level if absent)."""
    data = load_yaml(path)
    if isinstance(data, dict) and key in data:
        data = data[key]
    return PlantConfig.from_mapping(data, where=f'{path}: {key}')
