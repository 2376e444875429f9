"""
A sweep as data: scenarios x estimators x swept parameters x seeds, expanded into numbered runs.

A spec (``config/sweeps/*.yaml``, parsed by :meth:`SweepSpec.from_mapping`) names the scenarios,
the estimators (a label per kind, or per shipped preset such as ``ekf-tuned``, and design
overrides over it), the swept parameters (grids and seeded
random draws), the noise seeds and the metric windows. Every error names the offending key, and
all of them are found before a run starts (:meth:`SweepSpec.validate` builds each scenario at the
extremes of every parameter).

The swept parameters (:data:`PARAMETERS`), each a key ``group.name``:

- ``plant.R_s`` ... ``plant.L_r``: the true motor's relative deviation from the scenario's motor
  (``0.2`` is +20 %; it replaces the scenario's own deviation of that parameter);
- ``design.R_s`` ... ``design.L_r``: the motor the estimator and the controller are designed on,
  relative to the scenario's motor;
- ``estimator.<field>``, ``controller.<field>``: absolute values of the configurations' fields
  (``estimator.q_flux``);
- ``sensors.<field>``, ``inverter.<field>``, ``encoder.<field>``: absolute values of the plant's
  parts (``sensors.noise_std_a``);
- ``speed.max_rad_s``, ``load.max_n_m``: the operating point; the speed reference (the load
  steps) scaled so that its largest magnitude is the value;
- ``compensation.error``: the estimator's dead-time compensation designed on the plant's
  inverter values times ``1 + error`` (``-0.2``: 20 % low; :meth:`~..sim.scenario.Scenario.
  on_inverter`).

Runs are numbered in a fixed order (scenario, estimator, parameter point, seed), so a run's
number and its values are the same on every backend and on a resumed sweep.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
import itertools
import math
from typing import Any, Mapping, NamedTuple, Sequence

import numpy as np
from numpy.typing import NDArray
from scipy.stats import truncnorm

from ..control.controller import ControllerConfig
from ..control.reference import SpeedProfile
from ..drive.inverter import InverterConfig
from ..drive.sensors import CurrentSensorConfig, EncoderConfig
from ..estimation.estimator_config import ESTIMATOR_KINDS, EstimatorConfig
from ..settings import MOTOR_KEYS
from ..sim.scenario import Scenario

__all__ = ['MAX_RUNS', 'PARAMETERS', 'SweepSpec', 'SweepRun', 'Batch', 'Distribution',
           'apply_parameters']

_PARTS = {'sensors': CurrentSensorConfig, 'inverter': InverterConfig, 'encoder': EncoderConfig}
_CONFIGS = {'estimator': EstimatorConfig, 'controller': ControllerConfig}


def _parameter_names() -> dict[str, str]:
    """Return every sweepable key with what it means (for errors and ``--help``)."""
    out = {f'plant.{k}': 'true motor, relative' for k in MOTOR_KEYS}
    out.update({f'design.{k}': 'design motor, relative' for k in MOTOR_KEYS})
    for group, typ in {**_CONFIGS, **_PARTS}.items():
        for f in dataclasses.fields(typ):
            if f.name not in ('kind', 'motor', 'feedback', 'uncertainty'):
                out[f'{group}.{f.name}'] = f'{typ.__name__}.{f.name}, absolute'
    out['speed.max_rad_s'] = 'largest |speed reference| (rad/s)'
    out['load.max_n_m'] = 'largest |load step| (N m)'
    out['compensation.error'] = "dead-time compensation against the plant's inverter, relative"
    return out


PARAMETERS = _parameter_names()
# the most runs a spec may expand to unless imdrive-sweep --max-runs says more: a spec of 1e9
# runs was a MemoryError after 34 s and 5.4 GB (a run's row is a few hundred bytes, and a
# million runs is days of this machine)
MAX_RUNS = 1_000_000
_TOP = {'name', 'description', 'scenarios', 'estimators', 'feedback', 'parameters', 'draws',
        'draw_seed', 'seeds', 'windows', 'batch_size'}
_FEEDBACKS = ('sensorless', 'sensored')
_KINDS = ESTIMATOR_KINDS


def _fail(where: str, what: str) -> ValueError:
    return ValueError(f'{where}: {what}')


def _number(value: Any, where: str) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise _fail(where, f'a finite number, got {value!r}')
    return float(value)


def _mapping(data: Any, where: str, allowed: set[str] | None = None) -> dict[str, Any]:
    if not isinstance(data, Mapping):
        raise _fail(where, f'expected a mapping, got {data!r}')
    if allowed is not None:
        unknown = sorted(set(data) - allowed)
        if unknown:
            raise _fail(where, f'unknown key(s) {unknown}; allowed: {sorted(allowed)}')
    return dict(data)


@dataclass(frozen=True)
class Distribution:
    """A swept parameter: a grid of values, or seeded random draws within bounds."""

    kind: str                               # 'grid', 'uniform' or 'normal'
    values: tuple[Any, ...] = ()            # the grid
    low: float = math.nan
    high: float = math.nan
    mean: float = math.nan
    std: float = math.nan

    @classmethod
    def from_data(cls, data: Any, where: str) -> Distribution:
        """Parse ``{grid: [...]}``, ``{uniform: [low, high]}`` or ``{normal: {...}}``."""
        if isinstance(data, Sequence) and not isinstance(data, str):
            data = {'grid': data}                       # a bare list is a grid
        d = _mapping(data, where, {'grid', 'uniform', 'normal'})
        if len(d) != 1:
            raise _fail(where, 'give exactly one of grid, uniform, normal')
        (kind, body), = d.items()
        where = f'{where}.{kind}'
        if kind == 'grid':
            if not isinstance(body, Sequence) or isinstance(body, str) or not body:
                raise _fail(where, f'a non-empty list of values, got {body!r}')
            return cls('grid', tuple(body))
        if kind == 'uniform':
            if not isinstance(body, Sequence) or isinstance(body, str) or len(body) != 2:
                raise _fail(where, f'the bounds [low, high], got {body!r}')
            low, high = (_number(v, where) for v in body)
            if not low < high:
                raise _fail(where, f'low < high, got [{low}, {high}]')
            return cls('uniform', low=low, high=high)
        n = _mapping(body, where, {'mean', 'std', 'low', 'high'})
        missing = sorted({'mean', 'std', 'low', 'high'} - set(n))
        if missing:
            raise _fail(where, f'missing {missing}: a normal draw needs its mean, std and the '
                               f'bounds low, high it is truncated to')
        mean, std, low, high = (_number(n[k], f'{where}.{k}')
                                for k in ('mean', 'std', 'low', 'high'))
        if not std > 0.0:
            raise _fail(f'{where}.std', f'a positive number, got {std}')
        if not low < high:
            raise _fail(where, f'low < high, got low={low}, high={high}')
        return cls('normal', low=low, high=high, mean=mean, std=std)

    @property
    def random(self) -> bool:
        """Whether values are drawn (not a grid)."""
        return self.kind != 'grid'

    def extremes(self) -> tuple[Any, ...]:
        """Return the values a validation tries: the grid, or the bounds."""
        return self.values if not self.random else (self.low, self.high)

    def draw(self, rng: np.random.Generator, n: int) -> NDArray:
        """Return ``n`` draws (uniform, or the normal truncated to ``[low, high]``)."""
        if self.kind == 'uniform':
            return rng.uniform(self.low, self.high, n)
        a, b = (self.low - self.mean) / self.std, (self.high - self.mean) / self.std
        return truncnorm.rvs(a, b, loc=self.mean, scale=self.std, size=n, random_state=rng)


class SweepRun(NamedTuple):
    """One closed-loop run of a sweep."""

    run_id: int
    scenario: str
    estimator: str                          # the spec's label
    params: tuple[tuple[str, Any], ...]     # the swept values, sorted by name
    seed: int


class Batch(NamedTuple):
    """Runs that one compiled batch runs together (one duration, one estimator kernel)."""

    batch_id: int
    runs: tuple[SweepRun, ...]


def _scaled(points: Sequence[tuple[float, float]], peak: float, where: str
            ) -> tuple[tuple[float, float], ...]:
    top = max((abs(v) for _, v in points), default=0.0)
    if top == 0.0:
        raise _fail(where, 'the scenario has no nonzero value to scale')
    return tuple((t, v * peak / top) for t, v in points)


def apply_parameters(scenario: Scenario, params: Mapping[str, Any]) -> tuple[Scenario, dict]:
    """
    Return ``scenario`` with the swept ``params`` applied, and the estimator overrides among them.

    The estimator's fields travel as overrides of :class:`~..sim.closed_loop.Run` (they join
    the estimator label's own); everything else changes the scenario.
    """
    sc = scenario
    plant_dev = dict(sc.plant_deviations)
    design_dev = dict(sc.estimator_design_deviations)
    est: dict[str, Any] = {}
    ctrl = dict(sc.controller_overrides)
    parts: dict[str, dict[str, Any]] = {}
    changes: dict[str, Any] = {}
    comp_error = None
    for key, value in params.items():
        group, name = key.split('.', 1)
        if group == 'plant':
            plant_dev[name] = float(value)
        elif group == 'design':
            design_dev[name] = float(value)
        elif group == 'estimator':
            est[name] = value
        elif group == 'controller':
            ctrl[name] = value
        elif group in _PARTS:
            parts.setdefault(group, {})[name] = value
        elif key == 'speed.max_rad_s':
            changes['speed_reference'] = SpeedProfile(_scaled(sc.speed_reference.points,
                                                              float(value), key))
        elif key == 'load.max_n_m':
            changes['load'] = dataclasses.replace(sc.load, steps=_scaled(sc.load.steps,
                                                                         float(value), key))
        elif key == 'compensation.error':
            comp_error = float(value)
    for group, values in parts.items():
        try:
            changes[group] = dataclasses.replace(getattr(sc, group), **values)
        except (TypeError, ValueError) as err:
            raise _fail(f'parameters {group}', str(err)) from None
    try:
        sc = dataclasses.replace(sc, plant_deviations=plant_dev,
                                 estimator_design_deviations=design_dev,
                                 controller_overrides=ctrl, **changes)
        if comp_error is not None:
            sc = sc.on_inverter(sc.inverter, comp_error)
        if est:
            sc.estimator_config('rdkf', **est)
    except ValueError as err:
        raise _fail('parameters', str(err)) from None
    return sc, est


@dataclass(frozen=True)
class SweepSpec:
    """A validated sweep (see the module docstring)."""

    name: str
    scenarios: tuple[str, ...]
    estimators: dict[str, tuple[str, dict[str, Any]]]      # label -> (kind, overrides)
    parameters: dict[str, Distribution]
    seeds: tuple[int, ...] = (0,)
    draws: int = 0
    draw_seed: int = 0
    feedback: str = 'sensorless'
    windows: dict[str, tuple[float, float]] | None = None  # None: each scenario's own
    batch_size: int = 64
    description: str = ''

    @classmethod
    def from_mapping(cls, data: Any, where: str = 'sweep', max_runs: int = 0,
                     presets: Mapping[str, tuple[str, dict[str, Any]]] | None = None
                     ) -> SweepSpec:
        """
        Validate a parsed spec file; errors name the key (``sweep.parameters.plant.R_s``).

        An estimator's ``kind`` may name one of ``presets`` (name -> kind and overrides, the
        shipped ones: ``config.estimator_presets``); its own ``overrides`` apply over the preset's.

        The runs are counted before any is made: more than ``max_runs`` (default
        ``MAX_RUNS``) is refused, naming the factors.
        """
        max_runs = max_runs or MAX_RUNS
        d = _mapping(data, where, _TOP)
        for key in ('name', 'scenarios', 'estimators'):
            if key not in d:
                raise _fail(where, f'missing key {key!r}')
        name = d['name']
        if not isinstance(name, str) or not name:
            raise _fail(f'{where}.name', f'a non-empty string, got {name!r}')
        scen = d['scenarios']
        if isinstance(scen, str):
            scen = [scen]
        if not isinstance(scen, Sequence) or not scen \
                or not all(isinstance(s, str) and s for s in scen):
            raise _fail(f'{where}.scenarios', f'a non-empty list of scenario names, got {scen!r}')
        estimators = _estimators(d['estimators'], f'{where}.estimators', presets or {})
        params = _parameters(d.get('parameters') or {}, f'{where}.parameters')
        draws = d.get('draws', 0)
        if isinstance(draws, bool) or not isinstance(draws, int) or draws < 0:
            raise _fail(f'{where}.draws', f'a count >= 0, got {draws!r}')
        if draws > max_runs:
            raise _fail(f'{where}.draws', f'{draws} draws are more than the {max_runs} runs a '
                                          f'sweep may have (imdrive-sweep --max-runs)')
        if any(p.random for p in params.values()) and draws == 0:
            raise _fail(f'{where}.draws', 'random parameters need the number of draws')
        if draws and not any(p.random for p in params.values()):
            raise _fail(f'{where}.draws', 'draws without a random (uniform/normal) parameter')
        seeds = _seeds(d.get('seeds', [0]), f'{where}.seeds', max_runs)
        feedback = d.get('feedback', 'sensorless')
        if feedback not in _FEEDBACKS:
            raise _fail(f'{where}.feedback', f'one of {list(_FEEDBACKS)}, got {feedback!r}')
        windows = _windows(d.get('windows'), f'{where}.windows')
        batch = d.get('batch_size', 64)
        if isinstance(batch, bool) or not isinstance(batch, int) or batch < 1:
            raise _fail(f'{where}.batch_size', f'a count >= 1, got {batch!r}')
        seed = d.get('draw_seed', 0)
        if isinstance(seed, bool) or not isinstance(seed, int):
            raise _fail(f'{where}.draw_seed', f'an integer, got {seed!r}')
        spec = cls(name=name, scenarios=tuple(scen), estimators=estimators,
                   parameters=dict(sorted(params.items())), seeds=seeds, draws=draws,
                   draw_seed=seed, feedback=feedback, windows=windows, batch_size=batch,
                   description=str(d.get('description', '')))
        spec.check_size(max_runs, where)
        return spec

    def check_size(self, max_runs: int, where: str = 'sweep') -> None:
        """Refuse more than ``max_runs`` runs, naming the factors (counted, not expanded)."""
        if self.n_runs > max_runs:
            grids = ' x '.join(str(len(p.values)) for p in self.parameters.values()
                               if not p.random)
            raise _fail(where, f'{self.n_runs} runs ({len(self.scenarios)} scenarios x '
                               f'{len(self.estimators)} estimators x grids {grids or "1"} x '
                               f'{self.draws or 1} draws x {len(self.seeds)} seeds) are more '
                               f'than {max_runs} (imdrive-sweep --max-runs N raises the limit)')

    # -- expansion ------------------------------------------------------------------------------
    def points(self) -> list[dict[str, Any]]:
        """Return the parameter points: the grids' product, times each random draw."""
        grid = {k: p.values for k, p in self.parameters.items() if not p.random}
        rand = {k: p for k, p in self.parameters.items() if p.random}
        rng = np.random.default_rng(self.draw_seed)
        drawn = {k: p.draw(rng, self.draws) for k, p in rand.items()}
        combos = [dict(zip(grid, c)) for c in itertools.product(*grid.values())]
        if not rand:
            return combos
        return [{**c, **{k: float(v[j]) for k, v in drawn.items()}}
                for j in range(self.draws) for c in combos]

    def runs(self) -> list[SweepRun]:
        """Return every run, numbered in the fixed order (scenario, estimator, point, seed)."""
        pts = [tuple(sorted(p.items())) for p in self.points()]
        out = []
        for s, e, p, seed in itertools.product(self.scenarios, self.estimators, pts, self.seeds):
            out.append(SweepRun(len(out), s, e, p, seed))
        return out

    def batches(self, durations: Mapping[str, float]) -> list[Batch]:
        """
        Group the runs into batches of at most ``batch_size``.

        A batch shares the scenario's duration (``durations``: scenario -> s) and the estimator's
        kernel (RDKF and DKF share one).
        """
        groups: dict[tuple, list[SweepRun]] = {}
        for r in self.runs():
            kind = self.estimators[r.estimator][0]
            key = (durations[r.scenario], 'sensorless' if kind in ('rdkf', 'dkf') else kind)
            groups.setdefault(key, []).append(r)
        out = []
        for runs in groups.values():
            for j in range(0, len(runs), self.batch_size):
                out.append(Batch(len(out), tuple(runs[j:j + self.batch_size])))
        return out

    @property
    def n_runs(self) -> int:
        """Return the number of runs."""
        n_points = math.prod(len(p.values) for p in self.parameters.values() if not p.random)
        n_points *= self.draws or 1
        return len(self.scenarios) * len(self.estimators) * n_points * len(self.seeds)

    # -- checks before anything runs ------------------------------------------------------------
    def validate(self, scenarios: Mapping[str, Scenario]) -> None:
        """
        Build every scenario at the extremes of each parameter, with each estimator.

        Raises ``ValueError`` naming the key at fault; ``scenarios`` maps the names to the
        loaded scenarios.
        """
        for sname in self.scenarios:
            sc = scenarios[sname]
            windows = self.windows if self.windows is not None else sc.windows
            for wname, (t0, t1) in windows.items():
                if not 0.0 <= t0 < t1 <= sc.duration_s:
                    raise _fail(f'sweep.windows.{wname}', f'[{t0}, {t1}] must lie within '
                                f'[0, {sc.duration_s}] s of scenario {sname!r}, t0 < t1')
            for label, (kind, overrides) in self.estimators.items():
                try:
                    cfg = sc.estimator_config(kind, **overrides)
                except ValueError as err:
                    raise _fail(f'sweep.estimators.{label}.overrides', str(err)) from None
                if kind == 'rdkf' and cfg.lambda_rule == 'optimal':
                    raise _fail(f'sweep.estimators.{label}', 'the optimal-lambda RDKF has no '
                                'compiled batch; use imdrive-sim for it')
            for key, dist in self.parameters.items():
                for value in dist.extremes():
                    try:
                        apply_parameters(sc, {key: value})
                    except (ValueError, TypeError) as err:
                        raise _fail(f'sweep.parameters.{key}', f'{value!r} on scenario '
                                    f'{sname!r}: {err}') from None


def _estimators(data: Any, where: str, presets: Mapping[str, tuple[str, dict[str, Any]]]
                ) -> dict[str, tuple[str, dict[str, Any]]]:
    """Parse ``estimators``: label -> kind (or preset) and overrides over the preset's."""
    estimators = {}
    for label, body in _mapping(data, where).items():
        w = f'{where}.{label}'
        if isinstance(body, str):
            body = {'kind': body}
        e = _mapping(body, w, {'kind', 'overrides'})
        kind, base = e.get('kind'), {}
        if kind not in _KINDS and isinstance(kind, str) and kind in presets:
            kind, base = presets[kind]                  # a preset: its kind and values
        if kind not in _KINDS:
            raise _fail(f'{w}.kind', f'one of {list(_KINDS)} or a preset '
                        f'{sorted(presets)}, got {e.get("kind")!r}')
        own = _mapping(e.get('overrides') or {}, f'{w}.overrides')
        estimators[str(label)] = (kind, {**base, **own})
    if not estimators:
        raise _fail(where, 'name at least one estimator')
    return estimators


def _parameters(data: Any, where: str) -> dict[str, Distribution]:
    """Parse ``parameters``: each a sweepable key (a hint for a near miss) and its values."""
    params = {}
    for key, body in _mapping(data, where).items():
        if key not in PARAMETERS:
            close = [p for p in PARAMETERS if p.split('.')[-1] == str(key).split('.')[-1]]
            hint = f'; did you mean {close[0]!r}?' if close else \
                '; groups: plant, design, estimator, controller, sensors, inverter, ' \
                'encoder, speed.max_rad_s, load.max_n_m'
            raise _fail(f'{where}.{key}', f'not a sweepable parameter{hint}')
        params[key] = Distribution.from_data(body, f'{where}.{key}')
    return params


def _windows(data: Any, where: str) -> dict[str, tuple[float, float]] | None:
    """Parse ``windows`` (None: each scenario's own)."""
    if data is None:
        return None
    windows = {}
    for wname, span in _mapping(data, where).items():
        if not isinstance(span, Sequence) or isinstance(span, str) or len(span) != 2:
            raise _fail(f'{where}.{wname}', f'[t0_s, t1_s], got {span!r}')
        t0, t1 = (_number(v, f'{where}.{wname}') for v in span)
        windows[str(wname)] = (t0, t1)
    return windows


def _seeds(data: Any, where: str, max_runs: int) -> tuple[int, ...]:
    """Return ``[s, ...]`` or ``{count: N, start: S}`` as a tuple of seeds."""
    if isinstance(data, Mapping):
        d = _mapping(data, where, {'count', 'start'})
        count, start = d.get('count'), d.get('start', 0)
        if isinstance(count, bool) or not isinstance(count, int) or count < 1:
            raise _fail(f'{where}.count', f'a count >= 1, got {count!r}')
        if count > max_runs:
            raise _fail(f'{where}.count', f'{count} seeds are more than the {max_runs} runs a '
                                          f'sweep may have (imdrive-sweep --max-runs)')
        if isinstance(start, bool) or not isinstance(start, int):
            raise _fail(f'{where}.start', f'an integer, got {start!r}')
        return tuple(range(start, start + count))
    if isinstance(data, int) and not isinstance(data, bool):
        data = [data]
    if not isinstance(data, Sequence) or isinstance(data, str) or not data \
            or not all(isinstance(s, int) and not isinstance(s, bool) for s in data):
        raise _fail(where, f'a non-empty list of integer seeds or {{count, start}}, got {data!r}')
    return tuple(data)
