"""
The nodes' parameters, one table per configuration: name, default, range, live or structural.

Each table drives the node's declarations (``ros2 param describe`` shows the ranges), the
YAML parameter files (``imdrive-identify --out``, ``imdrive-replay --params``), ``--help``
and the tables of ``docs/nodes.md`` (``python -m imdrive_sensorless.cli.param_tables``
writes them; a test fails when they differ). A row with a ``field`` maps to the core
configuration: its default is that field of the base configuration (the scenario's), and a
value replaces it (``motor.R_s``: the nested dataclass's field).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Any, Iterable, Sequence

from .params import CONTROL_PERIOD_S

__all__ = ['DEFAULT_ESTIMATOR', 'ParamSpec', 'ESTIMATOR', 'CONTROLLER', 'PLANT', 'with_defaults',
           'field_value', 'apply_values', 'structural', 'live', 'names', 'markdown_table',
           'documented']


@dataclass(frozen=True)
class ParamSpec:
    """One node parameter; ``field`` is the configuration field it sets (or ``None``)."""

    name: str
    default: Any
    description: str
    lo: float | None = None
    hi: float | None = None
    read_only: bool = False      # structural: fixed while the node is configured
    field: str | None = None

    @property
    def ranged(self) -> bool:
        """Whether the parameter has a numeric range (not for flags and strings)."""
        return (self.lo is not None and self.hi is not None
                and not isinstance(self.default, (bool, str)))


def _ro(name: str, default: Any, description: str, lo=None, hi=None) -> ParamSpec:
    return ParamSpec(name, default, description, lo, hi, read_only=True)


def _cfg(name: str, field: str, description: str, lo=None, hi=None) -> ParamSpec:
    return ParamSpec(name, None, description, lo, hi, field=field)


# the estimator of a drive not told otherwise (the node, the launch files, imdrive-sim and
# imdrive-demo): the shipped preset config/presets/rdkf+rs.yaml, the RDKF + TLS with its R_s law,
# the configuration that holds most of the low-speed goals on a real inverter (docs/findings.md)
DEFAULT_ESTIMATOR = 'rdkf+rs'

ESTIMATOR = (
    _ro('kind', DEFAULT_ESTIMATOR, "Estimator: 'rdkf', 'dkf', 'ekf', 'mras' or 'rfo', or a "
        "shipped preset (config/presets/, e.g. 'ekf-tuned'; the default 'rdkf+rs' is the RDKF "
        'with its R_s law)'),
    _ro('speed_law', 'tls', "Speed law of rdkf/dkf: 'tls' or 'rls'"),
    _ro('scenario', '', 'Scenario whose estimator design (deviations, overrides) to use'),
    _ro('sample_period_s', CONTROL_PERIOD_S, 'Estimation period (s)', 1e-5, 1e-2),
    _ro('voltage_input', '', "The voltage fed to the estimator: 'command' (plant/applied_voltage, "
        'the command the inverter took, through the dead-time and device-drop compensation of '
        "the scenario's inverter), 'applied' (plant/terminal_voltage, as a drive with voltage "
        "sensing measures it); empty: the scenario's (estimator.voltage), else 'command'"),
    _ro('flying_start', True, 'Joining a running loop (first sample > 0): search the speed '
        'before estimating (not for mras)'),
    _ro('flying_start_window', 600, 'Flying start: samples the search lasts once the flux is '
        'established (it waits for that up to 1 s, and retries an inconclusive search up to '
        '3 times)', 1, 120000),
    _ro('flying_start_speed_max', 150.0, 'Flying start: candidates span +- this mechanical '
        'speed (rad/s)', 1.0, 1e4),
    _ro('flying_start_speed_step', 15.0, 'Flying start: candidate spacing (rad/s)', 0.1, 1e4),
    _cfg('q_current', 'q_current', 'Q entry of the current equations (flux^2 units)', 1e-9, 1e3),
    _cfg('q_flux', 'q_flux', 'Q entry of the flux equations (Wb^2)', 1e-9, 1e3),
    _cfg('r_current_a2', 'r', 'R, measurement noise variance assumed (A^2)', 1e-9, 1e3),
    _cfg('p0', 'p0', 'Initial covariance P0 = p0 I4', 1e-9, 1e6),
    _cfg('uncertainty_stator_resistance', 'uncertainty.R_s', 'Design box: R_s +- fraction',
         0.0, 0.95),
    _cfg('uncertainty_rotor_resistance', 'uncertainty.R_r', 'Design box: R_r +- fraction',
         0.0, 0.95),
    _cfg('uncertainty_mutual_inductance', 'uncertainty.L_m', 'Design box: L_m +- fraction',
         0.0, 0.95),
    _cfg('lambda_factor', 'lambda_factor', 'RDKF lambda = this x lambda_l, eq. (36) (-)', 1.01,
         100.0),
    _cfg('data_uncertainty', 'data_uncertainty', 'RDKF: model uncertainty also on the data, '
         'db = dF x^ as eq. (32) (biased toward zero rotor current)'),
    _cfg('rs_adaptation', 'rs_adaptation', 'Online stator-resistance adaptation (rdkf, dkf, '
         'rfo)'),
    _cfg('rs_adaptation_time_s', 'rs_adaptation_time_s', 'R_s adaptation time constant (s)',
         0.01, 60.0),
    _cfg('tls_mu', 'tls_mu', 'TLS EXIN normalised step per sample (-)', 1e-6, 0.99),
    _cfg('tls_scale_rad_s', 'tls_scale_rad_s', 'TLS EXIN speed scaling s (el. rad/s): the TLS '
         'assumes as much noise in s T_s psi as in the flux increment; large s is nearly the '
         'normalised LS', 1.0, 1e5),
    _cfg('discretisation', 'discretisation', "Model of rdkf/dkf: 'euler' (the paper's eqs. "
         "(9)-(10)) or 'second-order' (no steady-state error of first order in the period)"),
    _cfg('rls_forgetting', 'rls_forgetting', 'RLS forgetting factor tau (-)', 0.5, 1.0),
    _cfg('rfo_zeta', 'rfo_zeta', 'Reduced-order observer (rfo): k_1 = (alpha/2 + zeta |w_m|) / '
         '(alpha - j w_m) (-)', 1e-3, 10.0),
    _cfg('rfo_speed_bandwidth_hz', 'rfo_speed_bandwidth_hz', 'Reduced-order observer (rfo): '
         'speed adaptation pole (Hz)', 0.1, 1000.0),
    _cfg('psi_min_wb', 'psi_min_wb', 'Speed adaptation frozen below this flux (Wb)', 1e-4, 2.0),
    _cfg('adapt_after_s', 'adapt_after_s', 'Speed adaptation frozen this long after a reset '
         '(s; kind rfo: the current model alone meanwhile)', 0.0, 60.0),
    _cfg('i_max_a', 'i_max_a', 'Current vector beyond this is rejected as absurd (A)', 0.1,
         1e4),
    _cfg('auto_reset', 'auto_reset', 'Reset automatically on divergence'),
    _cfg('stator_resistance_ohm', 'motor.R_s', 'Nominal R_s (ohm)', 1e-4, 1e3),
    _cfg('rotor_resistance_ohm', 'motor.R_r', 'Nominal R_r (ohm)', 1e-4, 1e3),
    _cfg('stator_inductance_h', 'motor.L_s', 'Nominal L_s (H)', 1e-6, 10.0),
    _cfg('rotor_inductance_h', 'motor.L_r', 'Nominal L_r (H)', 1e-6, 10.0),
    _cfg('mutual_inductance_h', 'motor.L_m', 'Nominal L_m (H)', 1e-6, 10.0),
)

CONTROLLER = (
    _ro('scenario', '', 'Scenario: speed profile, controller overrides, nominal motor'),
    _ro('feedback', 'sensorless', "'sensorless' (estimator) or 'sensored' (encoder)"),
    _ro('sample_period_s', CONTROL_PERIOD_S, 'Control period (s)', 1e-5, 1e-2),
    ParamSpec('speed_reference_rad_s', 0.0, 'Speed reference without a scenario (mechanical '
              'rad/s)', -500.0, 500.0),
    _cfg('current_bandwidth_hz', 'current_bandwidth_hz', 'Current-loop bandwidth (Hz)', 1.0,
         2000.0),
    _cfg('flux_bandwidth_hz', 'flux_bandwidth_hz', 'Flux-loop bandwidth (Hz)', 0.1, 500.0),
    _cfg('speed_bandwidth_hz', 'speed_bandwidth_hz', 'Speed-loop bandwidth (Hz)', 0.1, 500.0),
    _cfg('flux_reference_wb', 'flux_reference_wb', 'Rotor-flux reference (Wb)', 0.01, 2.0),
    _cfg('current_limit_a', 'i_max_a', 'Stator current vector limit (A, peak)', 0.1, 100.0),
    _cfg('anti_windup', 'anti_windup', 'Back-calculation anti-windup on the speed loop'),
    _cfg('decoupling', 'decoupling', 'Decoupling feed-forward of the current loops'),
    _cfg('field_weakening', 'field_weakening', 'Lower the flux reference above base speed '
         '(1/w feed-forward and a voltage-feedback integrator)'),
    _cfg('field_weakening_margin', 'field_weakening_margin', 'Voltage the field weakening '
         'keeps the current loops under (fraction of u_max)', 0.5, 1.0),
)

PLANT = (
    _ro('scenario', '', 'Scenario name or path (load profile, plant deviations, duration); '
        'empty: nominal plant, no load, runs until stopped'),
    _ro('mode', 'lockstep', "'lockstep' (wait for each command), 'free_run' (paced to the "
        "wall clock, holding a late command) or 'realtime' (lockstep paced to the wall clock, "
        'deadline misses counted)'),
    _ro('seed', 0, "Seed of the sensor noise (-1: the scenario's)", -1, 2**31 - 1),
    _ro('sample_period_s', CONTROL_PERIOD_S, 'Control and simulation period (s)', 1e-5, 1e-2),
    _ro('duration_s', -1.0, "Simulated time to run (s); -1: the scenario's, 0: forever", -1.0,
        1e6),
    _ro('wait_for_subscribers', 2, 'Start once this many nodes subscribe to '
        'plant/phase_currents (and a controller publishes commands)', 0, 100),
    _ro('exit_when_done', False, 'Shut the node down at the end of the scenario'),
    _ro('truth_every_n', 1, 'Publish the simulation truth every n samples', 1, 12000),
    _ro('clock_every_n', 12, 'Publish /clock every n samples', 1, 12000),
    _ro('publish_clock', True, 'Publish /clock: true on one plant of a graph, false on the '
        'others (their nodes then run on the clock of that one, with use_sim_time)'),
    ParamSpec('realtime_factor', 0.1, 'Pace of free_run and realtime: simulated s per wall s '
              '(imdrive-stack --realtime: 1.0)', 1e-4, 10.0),
    ParamSpec('command_timeout_s', 1.0, 'Wall time without a command before the inverter is '
              'turned off (s)', 0.01, 600.0),
    ParamSpec('load_torque_scale', 1.0, 'Multiplier on the scenario load profile (-)', 0.0,
              5.0),
    ParamSpec('load_torque_offset_n_m', 0.0, 'Extra load torque (N m); negative drives', -20.0,
              20.0),
    ParamSpec('stator_resistance_scale', 1.0, 'Plant R_s drift factor (-)', 0.5, 2.0),
    ParamSpec('rotor_resistance_scale', 1.0, 'Plant R_r drift factor (-)', 0.5, 2.0),
    _cfg('current_noise_std_a', 'sensors.noise_std_a', 'Current-sensor noise std (A)', 0.0,
         1.0),
)


def structural(specs: Iterable[ParamSpec]) -> list[ParamSpec]:
    """Return the structural rows (set while a node is unconfigured, applied by configure)."""
    return [s for s in specs if s.read_only]


def live(specs: Iterable[ParamSpec]) -> list[ParamSpec]:
    """Return the rows ``ros2 param set`` may change while the node runs."""
    return [s for s in specs if not s.read_only]


def names(specs: Iterable[ParamSpec]) -> frozenset[str]:
    """Return the parameter names of ``specs``."""
    return frozenset(s.name for s in specs)


def field_value(cfg: Any, path: str) -> Any:
    """Return the value of the configuration field ``path`` (``motor.R_s``, ``tls_mu``)."""
    obj = cfg
    for part in path.split('.'):
        obj = getattr(obj, part)
    return obj


def with_defaults(specs: Iterable[ParamSpec], cfg: Any) -> list[ParamSpec]:
    """Return ``specs`` with the default of each ``field`` row taken from ``cfg``."""
    return [dataclasses.replace(s, default=field_value(cfg, s.field)) if s.field else s
            for s in specs]


def apply_values(base: Any, specs: Sequence[ParamSpec], values: dict) -> Any:
    """
    Return ``base`` with the ``field`` rows set from ``values`` (the names present).

    Nested fields (``motor.R_s``) replace inside their dataclass; the configurations validate
    on construction, so a bad value raises ``ValueError`` naming the field.
    """
    top: dict[str, Any] = {}
    nested: dict[str, dict[str, Any]] = {}
    for s in specs:
        if s.field is None or s.name not in values:
            continue
        head, _, rest = s.field.partition('.')
        if rest:
            nested.setdefault(head, {})[rest] = values[s.name]
        else:
            top[s.field] = values[s.name]
    for head, changes in nested.items():
        top[head] = dataclasses.replace(getattr(base, head), **changes)
    return dataclasses.replace(base, **top) if top else base


def _number(v: int | float) -> str:
    """Return ``v`` short, a float always with a point or exponent (``ros2 param set`` types)."""
    if isinstance(v, int):
        return str(v)
    text = f'{v:g}'
    return text if any(c in text for c in '.einf') else text + '.0'


def markdown_table(specs: Iterable[ParamSpec]) -> str:
    """Return the Markdown table of ``specs`` (as ``docs/nodes.md`` shows them)."""
    rows = ['| parameter | default | range | set | description |', '|---|---|---|---|---|']
    for s in specs:
        kind = type(s.default)
        rng = f'{_number(kind(s.lo))} .. {_number(kind(s.hi))}' if s.ranged else ''
        default = _number(s.default) if kind in (int, float) else repr(s.default)
        rows.append(f'| `{s.name}` | `{default}` | {rng} | '
                    f'{"configure" if s.read_only else "live"} | {s.description} |')
    return '\n'.join(rows)


def documented(node: str, base: Any = None) -> list[ParamSpec]:
    """
    Return the rows of ``plant``, ``estimator`` or ``controller``: defaults of no scenario.

    ``base``: the configuration the defaults come from (default: the node's config class's own
    defaults; ``config.node_parameters`` passes the estimator node's default preset).
    """
    from .control.controller import ControllerConfig
    from .estimation.estimator_config import EstimatorConfig
    from .drive.plant import PlantConfig
    tables = {'plant': (PLANT, PlantConfig), 'estimator': (ESTIMATOR, EstimatorConfig),
              'controller': (CONTROLLER, ControllerConfig)}
    table, config = tables[node]
    return with_defaults(table, config() if base is None else base)
