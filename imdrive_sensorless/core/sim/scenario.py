"""
Test scenarios as data: speed reference, load, plant deviations, estimator design, windows.

A scenario is plain data (the YAML files under ``config/scenarios/``) validated into a frozen
dataclass; every error names the offending key. Speeds are mechanical rad/s, as in the paper.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
import math
from typing import Any, Mapping

from ..control.controller import ControllerConfig
from ..control.reference import SpeedProfile
from ..drive.dc_link import DCLinkConfig
from ..drive.inverter import InverterConfig
from ..drive.load import LoadProfile
from ..drive.motor import ThermalDrift
from ..drive.plant import PlantConfig
from ..drive.sensors import CurrentSensorConfig, EncoderConfig
from ..estimation.estimator_config import EstimatorConfig
from ..estimation.uncertainty import UncertaintyBox
from ..params import MotorParams, SUBSTITUTE_750W
from ..protocol.estimator_side import VOLTAGE_INPUTS, VoltageInput
from ..settings import (as_setting, defaults, deviate, motor_deviations, MOTOR_KEYS, resolve,
                        split_motor)

__all__ = ['Scenario', 'VOLTAGE_INPUTS']

# the longest scenario: imdrive-sim keeps ~200 bytes per sample (12 kHz)
MAX_DURATION_S = 1000.0
# a scenario's name names files (OUT/<name>.png) and the description is printed with results
MAX_NAME = 128
MAX_DESCRIPTION = 2000
_TOP = {'name', 'description', 'duration_s', 'speed_reference', 'load', 'plant', 'estimator',
        'controller', 'windows', 'paper', 'seed'}


# the keys of the earlier syntax, with the one that replaced them
_MOVED = {'deviations': 'plant.overrides (e.g. {R_r: +40%})',
          'design_deviations': 'estimator.overrides (e.g. {R_s: +30%, q_flux: 2.0e-2})'}


def _mapping(data: Any, where: str, allowed: set[str]) -> dict[str, Any]:
    if data is None:
        return {}
    if not isinstance(data, Mapping):
        raise ValueError(f'{where}: expected a mapping, got {data!r}')
    moved = sorted(set(data) & set(_MOVED) - allowed)
    if moved:
        raise ValueError(f'{where}.{moved[0]}: write these changes in {_MOVED[moved[0]]}: a '
                         f'value is absolute, a signed percentage relative')
    unknown = sorted(set(data) - allowed)
    if unknown:
        raise ValueError(f'{where}: unknown key(s) {unknown}; allowed: {sorted(allowed)}')
    return dict(data)


def _settings(data: Any, where: str, allowed: set[str]) -> dict[str, Any]:
    """Return a mapping of settings (``core.settings``: absolute or ``+N%``)."""
    return {k: as_setting(v, f'{where}.{k}') for k, v in _mapping(data, where, allowed).items()}


@dataclass(frozen=True)
class Scenario:
    """One closed-loop test: what the drive is asked to do and under which deviations."""

    name: str
    description: str
    duration_s: float
    speed_reference: SpeedProfile
    load: LoadProfile = field(default_factory=LoadProfile)
    motor: MotorParams = SUBSTITUTE_750W
    plant_deviations: dict[str, float] = field(default_factory=dict)
    sensors: CurrentSensorConfig = field(default_factory=lambda: CurrentSensorConfig(
        noise_std_a=0.02))
    inverter: InverterConfig = field(default_factory=InverterConfig)
    encoder: EncoderConfig = field(default_factory=EncoderConfig)
    thermal: ThermalDrift | None = None     # the plant's resistances drifting with temperature
    dc_link: DCLinkConfig | None = None     # a finite DC link (None: the ideal bus V_dc)
    estimator_design_deviations: dict[str, float] = field(default_factory=dict)
    estimator_overrides: dict[str, Any] = field(default_factory=dict)
    # what the estimator is told the inverter applied: the controller's command through the
    # dead-time and device-drop compensation designed on ``compensation`` (None: the plant's
    # own inverter, an exact compensation), or the applied voltage (a drive with voltage sensing)
    estimator_voltage: str = 'command'
    compensation: InverterConfig | None = None
    controller_overrides: dict[str, Any] = field(default_factory=dict)
    windows: dict[str, tuple[float, float]] = field(default_factory=dict)
    paper: dict[str, str] = field(default_factory=dict)
    seed: int = 0

    def __post_init__(self) -> None:
        if not (isinstance(self.duration_s, (int, float)) and math.isfinite(self.duration_s)
                and 0.0 < self.duration_s <= MAX_DURATION_S):
            raise ValueError(f'scenario {self.name!r}: duration_s must be in (0, '
                             f'{MAX_DURATION_S:g}] s, got {self.duration_s!r} (the simulator '
                             f'records every sample: ~2.4 GB for {MAX_DURATION_S:g} s)')
        if self.estimator_voltage not in VOLTAGE_INPUTS:
            raise ValueError(f'scenario {self.name!r}: estimator.voltage must be one of '
                             f'{list(VOLTAGE_INPUTS)}, got {self.estimator_voltage!r}')
        for wname, (t0, t1) in self.windows.items():
            if not (0.0 <= t0 < t1 <= self.duration_s):
                raise ValueError(f'scenario {self.name!r}: windows.{wname} = [{t0}, {t1}] must '
                                 f'lie within [0, duration_s={self.duration_s}] with t0 < t1')
        # build everything once so that a bad override fails here, naming its key
        self.plant_config()
        self.estimator_config('rdkf')
        self.controller_config('sensorless')

    # -- derived configurations -----------------------------------------------------------------
    def plant_config(self) -> PlantConfig:
        """Return the true drive: motor with the plant deviations, sensors, inverter, load."""
        return PlantConfig(motor=deviate(self.motor, self.plant_deviations),
                           inverter=self.inverter, sensors=self.sensors, encoder=self.encoder,
                           load=self.load, thermal=self.thermal, dc_link=self.dc_link)

    def voltage_compensation(self) -> InverterConfig:
        """Return the inverter the estimator's voltage compensation is designed on."""
        return self.inverter if self.compensation is None else self.compensation

    def on_inverter(self, inverter: InverterConfig, compensation_error: float = 0.0
                    ) -> 'Scenario':
        """
        Return this scenario on ``inverter``, its compensation off by ``compensation_error``.

        The compensation is designed on the inverter's dead time and device drop times
        ``1 + compensation_error`` (``-0.2``: it undoes 80 % of the error).
        """
        if not (math.isfinite(compensation_error) and -1.0 <= compensation_error <= 1.0):
            raise ValueError(f'the compensation error must be within [-1, 1], got '
                             f'{compensation_error!r}')
        scale = 1.0 + compensation_error
        comp = dataclasses.replace(inverter, dead_time_s=inverter.dead_time_s * scale,
                                   device_drop_v=inverter.device_drop_v * scale)
        return dataclasses.replace(self, inverter=inverter, compensation=comp)

    def voltage_input(self) -> VoltageInput:
        """Return what the estimator is fed (its voltage input and compensation)."""
        return VoltageInput.design(self.estimator_voltage, self.voltage_compensation())

    def design_motor(self) -> MotorParams:
        """Return the motor the estimator and the controller are designed on."""
        return deviate(self.motor, self.estimator_design_deviations)

    def with_estimator_settings(self, settings: Mapping[str, Any]) -> Scenario:
        """
        Return the scenario with estimator ``settings`` (``core.settings``) over its own.

        A relative change is taken of the scenario's value: ``q_flux=+50%`` over the file's
        ``q_flux: 2.0e-2`` gives ``3e-2``, ``R_s=+50%`` over its ``R_s: +30%`` designs on
        1.3 x 1.5 times the nominal ``R_s``.
        """
        where = f'scenario {self.name!r}: estimator'
        design, other = split_motor(settings)
        design = resolve(design, {k: getattr(self.design_motor(), k) for k in design}, where)
        own = resolve(self.estimator_overrides, defaults(EstimatorConfig), where)
        devs = {**self.estimator_design_deviations,
                **motor_deviations(self.motor, design, where)}
        return dataclasses.replace(self, estimator_design_deviations=devs, estimator_overrides={
            **self.estimator_overrides, **resolve(other, {**defaults(EstimatorConfig), **own},
                                                  where)})

    def estimator_config(self, kind: str, **overrides: Any) -> EstimatorConfig:
        """Return the estimator designed on the nominal motor with the design deviations."""
        where = f'scenario {self.name!r}: estimator'
        data = resolve({**self.estimator_overrides, **overrides}, defaults(EstimatorConfig),
                       where)
        try:
            if isinstance(data.get('uncertainty'), Mapping):
                data['uncertainty'] = UncertaintyBox(**data['uncertainty'])
            return EstimatorConfig(**data, kind=kind, motor=self.design_motor())
        except (TypeError, ValueError) as err:
            raise ValueError(f'{where}: {err}') from None

    def controller_config(self, feedback: str, **overrides: Any) -> ControllerConfig:
        """Return the PI cascade, designed on the same nominal motor as the estimator."""
        where = f'scenario {self.name!r}: controller'
        data = resolve({'V_dc_v': self.inverter.V_dc, **self.controller_overrides,
                        **overrides}, defaults(ControllerConfig), where)
        try:
            return ControllerConfig(**data, feedback=feedback, motor=self.design_motor())
        except (TypeError, ValueError) as err:
            raise ValueError(f'{where}: {err}') from None

    # -- plain data -----------------------------------------------------------------------------
    @classmethod
    def from_mapping(cls, data: Any, *, where: str = 'scenario') -> Scenario:
        """Validate a parsed scenario file; errors name the key (``where.key``)."""
        if not isinstance(data, Mapping):
            raise ValueError(f'{where}: expected a mapping, got {type(data).__name__}')
        unknown = sorted(set(data) - _TOP)
        if unknown:
            raise ValueError(f'{where}: unknown key(s) {unknown}; allowed: {sorted(_TOP)}')
        for key in ('name', 'duration_s', 'speed_reference'):
            if key not in data:
                raise ValueError(f'{where}: missing key {key!r}')
        name = data['name']
        if not isinstance(name, str) or not name:
            raise ValueError(f'{where}.name: a non-empty string, got {name!r}')
        if len(name) > MAX_NAME:
            raise ValueError(f'{where}.name: at most {MAX_NAME} characters, got {len(name)}')
        where = f'{where} {name!r}'
        description = data.get('description', '')
        if not isinstance(description, str) or len(description) > MAX_DESCRIPTION:
            got = f'{len(description)} characters' if isinstance(description, str) else \
                type(description).__name__
            raise ValueError(f'{where}.description: a text of at most {MAX_DESCRIPTION} '
                             f'characters, got {got}')
        duration = data['duration_s']
        if isinstance(duration, bool) or not isinstance(duration, (int, float)):
            raise ValueError(f'{where}.duration_s: a number of seconds, got {duration!r}')
        plant = _mapping(data.get('plant'), f'{where}.plant',
                         {'motor', 'overrides', 'sensors', 'inverter', 'encoder', 'thermal',
                          'dc_link'})
        est = _mapping(data.get('estimator'), f'{where}.estimator',
                       {'overrides', 'voltage', 'compensation'})
        kwargs: dict[str, Any] = {
            'name': name, 'description': description,
            'duration_s': float(duration),
            'speed_reference': SpeedProfile.from_data(data['speed_reference'],
                                                      where=f'{where}.speed_reference'),
            'load': LoadProfile.from_mapping(data.get('load'), where=f'{where}.load'),
            'controller_overrides': _settings(data.get('controller'), f'{where}.controller',
                                              {f.name for f in dataclasses.fields(
                                                  ControllerConfig)} - {'feedback', 'motor'}),
            'paper': {str(k): str(v) for k, v in _mapping(
                data.get('paper'), f'{where}.paper', {'rdkf', 'dkf', 'text'}).items()},
        }
        kwargs.update(_plant_parts(plant, where))
        motor = kwargs.get('motor', SUBSTITUTE_750W)
        kwargs['plant_deviations'] = motor_deviations(
            motor, _settings(plant.get('overrides'), f'{where}.plant.overrides',
                             set(MOTOR_KEYS)), f'{where}.plant.overrides')
        design, other = split_motor(_settings(
            est.get('overrides'), f'{where}.estimator.overrides',
            {f.name for f in dataclasses.fields(EstimatorConfig)} - {'kind', 'motor'}
            | set(MOTOR_KEYS)))
        kwargs['estimator_design_deviations'] = motor_deviations(
            motor, design, f'{where}.estimator.overrides')
        kwargs['estimator_overrides'] = other
        if 'voltage' in est:
            kwargs['estimator_voltage'] = est['voltage']
        if 'compensation' in est:
            comp = _mapping(est['compensation'], f'{where}.estimator.compensation',
                            {f.name for f in dataclasses.fields(InverterConfig)})
            try:
                kwargs['compensation'] = InverterConfig(**comp)
            except (TypeError, ValueError) as err:
                raise ValueError(f'{where}.estimator.compensation: {err}') from None
        kwargs['windows'] = _windows(data.get('windows'), f'{where}.windows')
        if 'seed' in data:
            if isinstance(data['seed'], bool) or not isinstance(data['seed'], int):
                raise ValueError(f'{where}.seed: an integer, got {data["seed"]!r}')
            kwargs['seed'] = data['seed']
        try:
            return cls(**kwargs)
        except ValueError as err:
            raise ValueError(f'{where}: {err}') from None


def _plant_parts(plant: Mapping, where: str) -> dict[str, Any]:
    """Return the scenario's plant motor, sensors, inverter, encoder and drift the file sets."""
    out: dict[str, Any] = {}
    if 'motor' in plant:
        out['motor'] = MotorParams.from_mapping(plant['motor'], where=f'{where}.plant.motor')
    for key, typ in (('sensors', CurrentSensorConfig), ('inverter', InverterConfig),
                     ('encoder', EncoderConfig), ('thermal', ThermalDrift),
                     ('dc_link', DCLinkConfig)):
        if key in plant:
            sub = _mapping(plant[key], f'{where}.plant.{key}',
                           {f.name for f in dataclasses.fields(typ)})
            sub = {k: tuple(v) if isinstance(v, list) else v for k, v in sub.items()}
            try:
                out[key] = typ(**sub)
            except (TypeError, ValueError) as err:
                raise ValueError(f'{where}.plant.{key}: {err}') from None
    return out


def _windows(data: Any, where: str) -> dict[str, tuple[float, float]]:
    """Return the named ``[t0_s, t1_s]`` metric windows."""
    windows = _mapping(data, where, set(data or {}))
    win = {}
    for wname, span in windows.items():
        try:
            t0, t1 = (float(v) for v in span)
        except (TypeError, ValueError):
            raise ValueError(f'{where}.{wname}: expected [t0_s, t1_s], got {span!r}') from None
        win[str(wname)] = (t0, t1)
    return win
