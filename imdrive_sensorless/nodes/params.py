"""
ROS parameters of the nodes: declared with descriptors, validated on set, checked at start.

A ``core.param_specs.ParamSpec`` row becomes a declared parameter with its range; the
``ParamValidator`` validates a change through the core's own configuration; unknown
overrides and params files keyed for another node are refused at start.
"""

from __future__ import annotations

import math
import re
from typing import Any, Callable, Iterable, Sequence

from rcl_interfaces.msg import (FloatingPointRange, IntegerRange, ParameterDescriptor,
                                SetParametersResult)
from rclpy.node import Node
from rclpy.parameter import Parameter

from ..config import load_yaml
from ..core.param_specs import ParamSpec

__all__ = ['descriptor', 'declare_params', 'ParamValidator', 'check_params_files', 'params_files',
           'check_overrides', 'node_usage', 'user_args', 'STRUCTURAL_NOTE', 'checked']

# what a structural row's description says (the managed nodes: ``nodes.lifecycle``)
STRUCTURAL_NOTE = 'structural: set while unconfigured, configure applies it'


def descriptor(spec: ParamSpec, settable: bool = False) -> ParameterDescriptor:
    """
    Return the ``ParameterDescriptor`` to declare ``spec`` with.

    Bounds become a ``FloatingPointRange`` / ``IntegerRange`` (shown by ``ros2 param
    describe``); ``read_only`` marks the settings fixed at start. ``settable``: a structural
    row of a managed node, not read-only (it may be set while the node is unconfigured), its
    description saying so.
    """
    text = spec.description
    if spec.read_only and settable:
        text = f'{text} ({STRUCTURAL_NOTE})'
    d = ParameterDescriptor(name=spec.name, description=text,
                            read_only=spec.read_only and not settable)
    if spec.ranged and isinstance(spec.default, int):
        d.integer_range = [IntegerRange(from_value=int(spec.lo), to_value=int(spec.hi),
                                        step=1)]
    elif spec.ranged and isinstance(spec.default, float):
        d.floating_point_range = [FloatingPointRange(from_value=float(spec.lo),
                                                     to_value=float(spec.hi))]
    return d


def declare_params(node: Node, specs: Iterable[ParamSpec],
                   settable: bool = False) -> dict[str, Any]:
    """
    Declare every spec; return ``{name: value}`` (a bad value in a params file raises).

    ``settable``: the structural rows are not read-only (see :func:`descriptor`).
    """
    values = {}
    for spec in specs:
        param = node.declare_parameter(spec.name, spec.default, descriptor(spec, settable))
        values[spec.name] = param.value
    return values


def checked(changes: dict[str, Any], build: Callable[[dict[str, Any]], Any]
            ) -> SetParametersResult:
    """
    Return the answer to a set of ``changes`` (an on-set callback's result).

    Refused when one is a float that is not finite, or when ``build(changes)`` raises
    ``ValueError``/``TypeError`` (its message is the reason).
    """
    for name, value in changes.items():
        if isinstance(value, float) and not math.isfinite(value):
            return SetParametersResult(successful=False,
                                       reason=f'{name} must be finite, got {value!r}')
    if changes:
        try:
            build(changes)
        except (ValueError, TypeError) as err:
            return SetParametersResult(successful=False, reason=str(err))
    return SetParametersResult(successful=True)


class ParamValidator:
    """
    Live parameter changes: validated on set, applied after the set.

    ``build(values)`` must return the new core configuration or raise ``ValueError``. The
    on-set callback only checks (finite, not read-only, ``build`` succeeds) and names the
    reason of a refusal; the post-set callback, once rclpy has set the values, builds the
    configuration again and stages it for ``take()``, which the node calls between samples
    (never mid-step). Names the node does not own are accepted untouched.
    """

    def __init__(self, node: Node, specs: Sequence[ParamSpec], values: dict[str, Any],
                 build: Callable[[dict[str, Any]], Any]) -> None:
        self._owned = {s.name: s for s in specs}
        self.values = dict(values)
        self._build = build
        self._staged: Any = None
        self._node = node
        node.add_on_set_parameters_callback(self._validate)
        node.add_post_set_parameters_callback(self._commit)

    def close(self) -> None:
        """Remove the callbacks from the node (its parameters are about to go)."""
        self._node.remove_on_set_parameters_callback(self._validate)
        self._node.remove_post_set_parameters_callback(self._commit)

    def _changes(self, params: list[Parameter]) -> dict[str, Any]:
        return {p.name: p.value for p in params if p.name in self._owned}

    def _validate(self, params: list[Parameter]) -> SetParametersResult:
        changes = self._changes(params)
        for name in changes:
            if self._owned[name].read_only:
                return SetParametersResult(successful=False, reason=f'{name} is read-only')
        return checked(changes, lambda c: self._build({**self.values, **c}))

    def _commit(self, params: list[Parameter]) -> None:
        changes = self._changes(params)
        if changes:
            merged = {**self.values, **changes}
            self._staged = self._build(merged)
            self.values = merged

    def take(self) -> Any:
        """Return the staged configuration once (``None`` when nothing changed)."""
        staged, self._staged = self._staged, None
        return staged


def user_args(argv: list[str]) -> list[str]:
    """Return the arguments before ``--ros-args`` (the program's own)."""
    return argv[1:argv.index('--ros-args')] if '--ros-args' in argv else argv[1:]


def params_files(argv: list[str]) -> list[str]:
    """Return the ``--params-file`` paths of a command line."""
    out = []
    for i, a in enumerate(argv[:-1]):
        if a == '--params-file':
            out.append(argv[i + 1])
    return out


def _section_matches(key: str, name: str, namespace: str) -> bool:
    fqn = (namespace.rstrip('/') + '/' + name) if namespace != '/' else '/' + name
    if key in (name, fqn, '/**', '/' + name):
        return True
    pattern = re.escape(key if key.startswith('/') else '/' + key)
    pattern = pattern.replace(r'/\*\*', '(/[^/]+)*').replace(r'\*', '[^/]+')
    return re.fullmatch(pattern, fqn) is not None


def check_params_files(argv: list[str], nodes: Sequence[Node]) -> None:
    """
    Refuse a params file that configures none of ``nodes`` (keyed for another node).

    rcl applies the sections whose key matches a node (``plant``, ``/plant``, ``/**``,
    ``/**/plant``, ...) and ignores the rest silently; a file with no section for this process
    is a mistake worth one line.
    """
    for path in params_files(argv):
        try:
            data = load_yaml(path)
        except ValueError as err:
            raise ValueError(f'params file {err}') from None
        if not isinstance(data, dict):
            raise ValueError(f'params file {path}: expected a mapping of node names')
        keys = [str(k) for k in data]
        if not any(_section_matches(k, n.get_name(), n.get_namespace())
                   for k in keys for n in nodes):
            names = ', '.join(n.get_fully_qualified_name() for n in nodes)
            raise ValueError(f'params file {path}: no section for {names} (its sections: '
                             f'{", ".join(keys) or "none"}; key them by node name, e.g. '
                             f'/**/{nodes[0].get_name()}:)')


def check_overrides(node: Node) -> None:
    """
    Refuse parameter overrides (params files, ``-p``) this node does not take.

    A managed node's ``parameter_names`` also holds the live parameters it declares at
    configure; other nodes take what they declared.
    """
    known = getattr(node, 'parameter_names', None) or set(node._parameters)
    unknown = sorted(set(node._parameter_overrides) - set(known))
    if unknown:
        raise ValueError(f'node {node.get_fully_qualified_name()}: unknown parameter(s) '
                         f'{", ".join(unknown)} (ros2 param list shows the known ones)')


def node_usage(executable: str, doc: str, specs: Iterable[ParamSpec]) -> str:
    """``--help`` text of a node executable: what it is, how to run it, its parameters."""
    lines = [f'usage: {executable} [--ros-args [-p NAME:=VALUE] [--params-file FILE] '
             f'[-r __ns:=/NS] ...]', '', doc.strip().split('\n\n')[0], '',
             'parameters (ros2 param describe shows ranges; structural ones are set while '
             'the node is unconfigured, and configure applies them):']
    for sp in specs:
        ro = ' (structural)' if sp.read_only else ''
        rng = f' [{sp.lo:g}, {sp.hi:g}]' if sp.ranged else ''
        lines.append(f'  {sp.name} = {sp.default!r}{rng}{ro}: {sp.description}')
    return '\n'.join(lines)
