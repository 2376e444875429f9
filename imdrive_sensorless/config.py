"""
Reading this package's YAML files into the core's validated dataclasses.

The core never touches files; this module does, and turns every problem into a ``ValueError``
that names the file and the offending key.
"""

from __future__ import annotations

from pathlib import Path
import re
from typing import Any

import yaml

from .core.drive.inverter import InverterConfig
from .core.drive.plant import PlantConfig
from .core.params import MotorParams
from .core.protocol.estimator_side import VOLTAGE_INPUTS, VoltageInput
from .core.settings import as_setting
from .core.sim.scenario import Scenario

__all__ = ['load_yaml', 'parse_yaml', 'parse_assignments', 'motor_from_yaml', 'plant_from_yaml',
           'package_config_dir', 'load_scenario', 'list_scenarios', 'scenario_from_yaml',
           'estimator_values_from_yaml', 'estimator_presets', 'resolve_estimator', 'voltage_input']


def package_config_dir() -> Path:
    """Directory of the shipped ``config/`` files (source tree or ament share directory)."""
    here = Path(__file__).resolve().parent
    source = here.parent / 'config'
    if source.is_dir():
        return source
    try:
        from ament_index_python.packages import get_package_share_directory
        return Path(get_package_share_directory('imdrive_sensorless')) / 'config'
    except (ImportError, LookupError, ValueError, OSError):   # not in an ament prefix
        return source


class DuplicateKeyError(yaml.constructor.ConstructorError):
    """A mapping names one key twice (YAML forbids it; PyYAML would keep the last silently)."""


class _Loader(yaml.SafeLoader):
    """PyYAML's safe loader with YAML 1.2 floats and no duplicate keys."""

    def construct_mapping(self, node: yaml.MappingNode, deep: bool = False) -> dict:
        """Refuse a key given twice in one mapping, naming it and both lines."""
        first: dict[Any, int] = {}
        for key_node, _ in node.value:
            if key_node.tag == 'tag:yaml.org,2002:merge':
                continue              # '<<' merges: the merged keys may be overridden
            key = self.construct_object(key_node, deep=True)
            line = key_node.start_mark.line + 1
            try:
                seen = key in first
            except TypeError:         # an unhashable key: the base class says so
                break
            if seen:
                raise DuplicateKeyError(None, None, f'duplicate key {key!r} at line {line} '
                                        f'(first at line {first[key]})', key_node.start_mark)
            first[key] = line
        return super().construct_mapping(node, deep=deep)


# YAML 1.1 (PyYAML) wants a dot and a signed exponent, so 2e-3 came back as the string '2e-3';
# integers (also 0x.., 0o..) keep their own resolver, which is tried first
_FLOAT = re.compile(r"""^(?:[-+]?[0-9][0-9_]*\.[0-9_]*(?:[eE][-+]?[0-9]+)?
                       |[-+]?\.[0-9][0-9_]*(?:[eE][-+]?[0-9]+)?
                       |[-+]?[0-9][0-9_]*[eE][-+]?[0-9]+
                       |[-+]?\.(?:inf|Inf|INF)
                       |\.(?:nan|NaN|NAN))$""", re.X)
_Loader.yaml_implicit_resolvers = {
    ch: [(tag, rx) for tag, rx in rs if tag != 'tag:yaml.org,2002:float']
    for ch, rs in yaml.SafeLoader.yaml_implicit_resolvers.items()}
_Loader.add_implicit_resolver('tag:yaml.org,2002:float', _FLOAT, list('-+0123456789.'))


def parse_yaml(text: str) -> Any:
    """Parse YAML text (safe, YAML 1.2 floats); bad syntax raises ``ValueError``."""
    try:
        return yaml.load(text, Loader=_Loader)
    except DuplicateKeyError as err:
        raise ValueError(f'not valid YAML: {err.problem}') from None
    except yaml.YAMLError as err:
        raise ValueError(f'not valid YAML: {err}') from None


def parse_assignments(items: list[str], option: str, labels: list[str] | None = None,
                      split: str | None = None) -> dict[str, dict[str, Any]]:
    """
    Parse ``[LABEL:]KEY=VALUE`` items by label (each item split at ``split`` when given).

    VALUE is a YAML scalar or a signed percentage (``R_s=+30%``, a :class:`~imdrive_sensorless.
    core.settings.Relative`). An item without a label applies to every label; ``labels``
    ``None`` allows none and returns ``{'': settings}``. Errors name ``option`` and the item.
    """
    out: dict[str, dict[str, Any]] = {lab: {} for lab in (labels if labels is not None else [''])}
    for item in items:
        for part in (item.split(split) if split else [item]):
            target, colon, rest = part.partition(':')
            if not colon or '=' in target:
                target, rest = '', part
            key, eq, value = rest.partition('=')
            key = key.strip()
            if not eq or not key or (target and labels is None):
                form = 'KEY=VALUE' if labels is None else '[LABEL:]KEY=VALUE'
                raise ValueError(f'{option} expects {form}, got {part!r}')
            if target and target not in out:
                raise ValueError(f'{option} {part!r}: no estimator labelled {target!r} '
                                 f'(have {", ".join(out)})')
            text = value.strip()
            parsed = as_setting(text if text.endswith('%') else parse_yaml(text),
                                f'{option} {key}')
            for lab in ([target] if target else list(out)):
                out[lab][key] = parsed
    return out


# the largest configuration file read (a scenario, a params file, a sweep spec, a fault plan):
# the shipped ones are a few kB; a 50 MB speed profile took minutes and 3.8 GB to parse, and
# one of 1 MiB (70 000 points) takes about 8 s
MAX_CONFIG_BYTES = 2**20
# the longest file name a path component may have (NAME_MAX on Linux)
NAME_MAX = 255


def read_config_text(path: str | Path, what: str = 'file') -> str:
    """
    Return a configuration file's text; ``ValueError`` names the file and what is wrong.

    Refused: a missing or unreadable file, one over ``MAX_CONFIG_BYTES``, one that is not
    UTF-8 text (a binary file, an image).
    """
    path = Path(path)
    try:
        size = path.stat().st_size
        if size > MAX_CONFIG_BYTES:
            raise ValueError(f'{path}: {size / 2**20:.1f} MiB is over the '
                             f'{MAX_CONFIG_BYTES // 2**20} MiB a {what} may have')
        data = path.read_bytes()
    except OSError as err:
        raise ValueError(f'{_short(path)}: cannot read the {what}: '
                         f'{err.strerror or err}') from None
    try:
        return data.decode('utf-8')
    except UnicodeDecodeError as err:
        raise ValueError(f'{path}: not UTF-8 text (byte {err.start}): a {what} is YAML text'
                         ) from None


def _short(path: Path, keep: int = 80) -> str:
    """Return ``path`` for a message, cut in the middle when long."""
    text = str(path)
    return text if len(text) <= keep else f'{text[:keep // 2]}...{text[-keep // 2:]} ' \
        f'({len(text)} characters)'


def load_yaml(path: str | Path, what: str = 'file') -> Any:
    """Parse a YAML file; a missing, oversized or binary file or bad syntax: ``ValueError``."""
    path = Path(path)
    text = read_config_text(path, what)
    try:
        return parse_yaml(text)
    except ValueError as err:
        raise ValueError(f'{path}: {err}') from None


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


def scenario_from_yaml(path: str | Path) -> Scenario:
    """Validate one scenario file; errors name the file and the key."""
    try:
        return Scenario.from_mapping(load_yaml(path, 'scenario file'), where=str(path))
    except ValueError as err:
        msg = str(err)
        raise ValueError(msg if msg.startswith(str(path)) else f'{path}: {msg}') from None


def list_scenarios() -> list[Scenario]:
    """Return the shipped scenarios (``config/scenarios/*.yaml``), sorted by name."""
    return sorted((scenario_from_yaml(p) for p in
                   (package_config_dir() / 'scenarios').glob('*.yaml')), key=lambda s: s.name)


def load_scenario(name_or_path: str | Path) -> Scenario:
    """Return a shipped scenario by name, or a scenario file by path."""
    path = Path(name_or_path)
    longest = max((len(part) for part in path.parts), default=0)
    if longest > NAME_MAX:
        raise ValueError(f'scenario {_short(path)}: a name (or path component) of {longest} '
                         f'characters is longer than a file name can be ({NAME_MAX})')
    try:
        exists = path.exists()
    except OSError as err:
        raise ValueError(f'scenario {_short(path)}: {err.strerror or err}') from None
    if path.suffix in ('.yaml', '.yml') or exists:
        return scenario_from_yaml(path)
    candidate = package_config_dir() / 'scenarios' / f'{name_or_path}.yaml'
    if candidate.is_file():
        return scenario_from_yaml(candidate)
    names = sorted(p.stem for p in (package_config_dir() / 'scenarios').glob('*.yaml'))
    raise ValueError(f'unknown scenario {str(name_or_path)!r}; available: {names} '
                     f'(or give a path to a scenario .yaml)')


def estimator_values_from_yaml(path: str | Path, node: str = 'estimator') -> dict[str, Any]:
    """
    Return the estimator parameters of a ROS parameter file (``--ros-args --params-file``).

    Reads ``<node>: ros__parameters:`` (or ``/**/<node>:``, ``/**:``); returns the tunable
    values (the names of ``core.estimator_params.LIVE``). Read-only node settings (kind,
    scenario, ...) are left out, an unknown name raises ``ValueError`` naming it.
    """
    from .core.estimator_params import LIVE_NAMES, STRUCTURAL_NAMES
    data = load_yaml(path)
    section = None
    if isinstance(data, dict):
        for key in (node, f'/{node}', f'/**/{node}', '/**'):
            if isinstance(data.get(key), dict) and 'ros__parameters' in data[key]:
                section = data[key]['ros__parameters']
                break
    if not isinstance(section, dict):
        raise ValueError(f'{path}: no "{node}: ros__parameters:" mapping (a ROS 2 parameter '
                         f'file for the {node} node)')
    unknown = sorted(set(section) - LIVE_NAMES - STRUCTURAL_NAMES)
    if unknown:
        raise ValueError(f'{path}: unknown estimator parameter(s) {", ".join(unknown)}')
    return {k: v for k, v in section.items() if k in LIVE_NAMES}


def estimator_presets() -> dict[str, tuple[str, dict[str, Any]]]:
    """
    Return the shipped estimator presets, ``config/presets/NAME.yaml``: name -> (kind, overrides).

    A preset is what ``imdrive-tune`` wrote (``kind``, ``overrides``, with the command and
    budget that made it); each is checked to make a valid configuration.
    """
    from .core.estimation.estimator_config import EstimatorConfig
    out = {}
    for path in sorted((package_config_dir() / 'presets').glob('*.yaml')):
        data = load_yaml(path)
        if not isinstance(data, dict) or not isinstance(data.get('overrides'), dict):
            raise ValueError(f'{path}: a preset needs a kind and a mapping of overrides')
        EstimatorConfig(kind=data.get('kind')).replace(**data['overrides'])
        out[path.stem] = (data['kind'], dict(data['overrides']))
    return out


def resolve_estimator(name: str) -> tuple[str, dict[str, Any]]:
    """Return ``(kind, overrides)`` of an estimator kind (no overrides) or a shipped preset."""
    from .core.estimation.estimator_config import ESTIMATOR_KINDS
    if name in ESTIMATOR_KINDS:
        return name, {}
    presets = estimator_presets()
    if name not in presets:
        raise ValueError(f'estimator {name!r}: neither a kind {list(ESTIMATOR_KINDS)} nor a '
                         f'preset {sorted(presets)}')
    return presets[name]


def estimator_config_of(name: str, scenario: str = ''):
    """
    Return the ``EstimatorConfig`` of a kind or a shipped preset, on a scenario's design.

    A preset (``config/presets/NAME.yaml``) is its kind with its values over the scenario's (or
    over the defaults, without a scenario).
    """
    from .core.estimation.estimator_config import EstimatorConfig
    kind, overrides = resolve_estimator(name)
    if scenario:
        return load_scenario(scenario).estimator_config(kind, **overrides)
    return EstimatorConfig(kind=kind).replace(**overrides)


def node_parameters(node: str):
    """
    Return the documented parameter rows of ``node`` (``docs/nodes.md``, ``--help``).

    ``core.param_specs.documented`` with the estimator node's defaults those of its default
    preset (``DEFAULT_ESTIMATOR``), as the node starts without a ``kind``.
    """
    from .core.param_specs import DEFAULT_ESTIMATOR, documented
    return documented(node, estimator_config_of(DEFAULT_ESTIMATOR) if node == 'estimator'
                      else None)


def voltage_input(mode: str, scenario: str) -> VoltageInput:
    """
    Return the estimator's voltage input: ``mode`` ('command', 'applied', '' for the scenario's).

    The compensation is designed on the scenario's inverter (its ``estimator.compensation``, else
    its plant's inverter); without a scenario, on the ideal inverter the plant node then runs.
    """
    if mode and mode not in VOLTAGE_INPUTS:
        raise ValueError(f'voltage_input must be one of {list(VOLTAGE_INPUTS)} (empty: the '
                         f"scenario's), got {mode!r}")
    if scenario:
        sc = load_scenario(scenario)
        return VoltageInput.design(mode or sc.estimator_voltage, sc.voltage_compensation(),
                                   bus=sc.dc_link is not None)
    return VoltageInput.design(mode or 'command', InverterConfig())
