"""
The robustness study: estimators x scenarios x plants at the corners of a mismatch cube.

Every estimator variant on every paper and stress scenario, on the nominal plant and on plants
at the corners of a mismatch cube inside the design box.

Pure data and one run function (no ROS, no files): ``imdrive-robustness`` spreads the cases over
processes and writes the table and the plot. A case is (scenario, plant deviation, estimator
variant, seed); its result is the speed error (estimated - true, mechanical rad/s) per metric
window and the stability verdict of :func:`.metrics.stable`.
"""

from __future__ import annotations

import dataclasses
import itertools
from typing import Any, Mapping, NamedTuple

import numpy as np

from .closed_loop import simulate
from .metrics import run_metrics, slip_bound
from .scenario import Scenario
from ..drive.inverter import InverterConfig, REALISTIC_1KW

__all__ = ['VARIANTS', 'PAPER_SCENARIOS', 'CORNER_SCENARIOS', 'MISMATCH_CUBE', 'INVERTERS', 'Case',
           'versus', 'cube_corners', 'cases', 'run_case']

# label -> (kind, estimator overrides). 'rdkf' is the paper's filter; 'rdkf-paper-data' the
# paper's data uncertainty (eq. (32), db = dF x^) with the structured bound, 'rdkf-elementwise'
# the first, element-wise reading of eq. (12) (no valid bound), both with the paper's
# lambda = 1.5 lambda_l (the default with the R_s law is the preset 'rdkf+rs'); 'rfo'
# the reduced-order observer, 'rfo+rs' with its R_s adaptation.
VARIANTS: dict[str, tuple[str, dict[str, Any]]] = {
    'rdkf': ('rdkf', {}),
    'rdkf-paper-data': ('rdkf', {'data_uncertainty': True, 'lambda_factor': 1.5}),
    'rdkf-elementwise': ('rdkf', {'uncertainty_form': 'elementwise', 'data_uncertainty': True,
                                  'lambda_factor': 1.5}),
    'dkf': ('dkf', {}),
    'ekf': ('ekf', {}),
    'mras': ('mras', {}),
    'rfo': ('rfo', {}),
    'rfo+rs': ('rfo', {'rs_adaptation': True}),
}
PAPER_SCENARIOS = ('paper-trapezoid', 'paper-load', 'paper-low-speed', 'paper-low-speed-load',
                   'paper-step-detuned', 'stress-zero-crossing', 'stress-low-speed-regen',
                   'stress-zero-crossing-rs-20', 'stress-zero-crossing-rs+20',
                   'stress-low-speed-regen-rs-20', 'stress-low-speed-regen-rs+20',
                   'thermal-low-speed', 'field-weakening-2x')
# the plant's inverter of a study: the scenario's own, the ideal one, or a 1 kW IGBT inverter
INVERTERS = {'ideal': InverterConfig(), 'realistic': REALISTIC_1KW}
CORNER_SCENARIOS = ('corner-high-speed-load', 'corner-low-speed-load')
# plant against the nominal design: inside the design box (R_s, R_r +-50 %, L_m +-30 %)
MISMATCH_CUBE = {'R_s': 0.2, 'R_r': 0.3, 'L_m': 0.1}


def cube_corners(cube: dict[str, float] = MISMATCH_CUBE) -> list[dict[str, float]]:
    """Return the 8 corners of the mismatch cube as plant deviations, in a fixed order."""
    names = sorted(cube)
    return [{n: s * cube[n] for n, s in zip(names, signs)}
            for signs in itertools.product((-1.0, 1.0), repeat=len(names))]


def corner_label(dev: dict[str, float]) -> str:
    """``'R_s-20% R_r+30% L_m-10%'`` (``'nominal'`` for no deviation)."""
    parts = [f'{n}{100 * v:+.0f}%' for n, v in sorted(dev.items()) if v]
    return ' '.join(parts) or 'nominal'


class Case(NamedTuple):
    """One closed-loop run of the study."""

    scenario: str
    plant: tuple[tuple[str, float], ...]     # plant deviations (sorted items)
    variant: str
    seed: int
    inverter: str = ''                       # INVERTERS key, '' for the scenario's own
    compensation_error: float = 0.0          # its compensation's error (with an inverter)


def cases(variants: list[str], seeds: list[int], scenarios: tuple[str, ...] = PAPER_SCENARIOS,
          corners: tuple[str, ...] = CORNER_SCENARIOS,
          deviations: list[dict[str, float]] | None = None,
          known: Mapping[str, Any] = VARIANTS, inverter: str = '',
          compensation_error: float = 0.0) -> list[Case]:
    """
    Return the nominal-plant runs of ``scenarios`` and the deviated-plant runs of ``corners``.

    ``deviations`` are the plants of the second part (default: the cube's 8 corners);
    ``known`` the variants by label (default :data:`VARIANTS`; presets may join them);
    ``inverter`` (an :data:`INVERTERS` key) and ``compensation_error`` the plant's inverter
    and its compensation's error in every case (default: each scenario's own).
    """
    for v in variants:
        if v not in known:
            raise ValueError(f'unknown estimator variant {v!r}; known: {list(known)}')
    if inverter and inverter not in INVERTERS:
        raise ValueError(f'unknown inverter {inverter!r}; known: {list(INVERTERS)}')
    inv = (inverter, float(compensation_error))
    out = [Case(s, (), v, seed, *inv) for seed in seeds for s in scenarios for v in variants]
    plants = cube_corners() if deviations is None else deviations
    out += [Case(s, tuple(sorted(d.items())), v, seed, *inv) for seed in seeds for s in corners
            for d in plants for v in variants]
    return out


def run_case(case: Case, scenario: Scenario,
             definition: tuple[str, dict[str, Any]] | None = None) -> dict[str, Any]:
    """
    Simulate one case (``scenario`` is the loaded scenario of ``case.scenario``).

    ``definition`` is the variant's ``(kind, overrides)`` (default: its entry of VARIANTS).
    """
    kind, overrides = definition if definition is not None else VARIANTS[case.variant]
    sc = scenario
    if case.inverter:
        sc = sc.on_inverter(INVERTERS[case.inverter], case.compensation_error)
    if case.plant:
        sc = dataclasses.replace(sc, plant_deviations={**sc.plant_deviations, **dict(case.plant)})
    r = simulate(sc, kind, 'sensorless', seed=case.seed, estimator_overrides=overrides)
    m = run_metrics(r, sc.windows)
    keep = ('speed_error_mean_rad_s', 'speed_error_max_abs_rad_s', 'speed_error_rms_rad_s',
            'paper_error_min_rad_s', 'paper_error_max_rad_s', 'paper_error_mean_rad_s',
            'flux_magnitude_error_mean_wb')
    windows = {name: {k: w[k] for k in keep if k in w}
               for name, w in m['windows'].items()}
    for name, (t0, t1) in sc.windows.items():
        if name in windows:
            windows[name]['slip_bound_rad_s'] = slip_bound(r, sc, t0, t1)
    return {'scenario': scenario.name, 'plant': dict(case.plant),
            'corner': corner_label(dict(case.plant)), 'variant': case.variant,
            'seed': case.seed, 'inverter': case.inverter or 'scenario',
            'compensation_error': case.compensation_error,
            'stable': m['stable'], 'tripped': m['tripped'],
            'windows': windows,
            'preflux_flux_error': preflux_flux_error(r)}


def preflux_flux_error(r) -> float:
    """
    Relative rotor-flux magnitude error ``|psi^| / |psi| - 1`` at the end of pre-fluxing.

    The end of pre-fluxing is the last sample before the speed reference leaves zero.
    """
    moving = np.nonzero(r.w_ref != 0.0)[0]
    k = int(moving[0]) - 1 if moving.size and moving[0] > 0 else r.t_s.size - 1
    true = abs(r.psi_r[k])
    return float(abs(r.psi_est[k]) / true - 1.0) if true > 0 else float('nan')


def versus(results: list[dict[str, Any]], a: str, b: str, tie: float = 0.1
           ) -> list[dict[str, Any]]:
    """
    Return, per scenario, corner and window, whether variant ``a`` beats, ties or loses to ``b``.

    On the worst speed-error rms over the seeds: stable in every seed against not ('beats',
    'loses'), both unstable somewhere ('both unstable'), else within ``tie`` of the larger plus
    0.02 rad/s ('ties'), else the smaller wins. Rows in the results' order.
    """
    groups: dict[tuple, dict[str, list]] = {}
    for r in results:
        if r['variant'] not in (a, b):
            continue
        for w, m in r['windows'].items():
            g = groups.setdefault((r['scenario'], r['corner'], w), {a: [], b: []})
            g[r['variant']].append((bool(r['stable']), float(m['speed_error_rms_rad_s'])))
    rows = []
    for (sc, corner, w), g in groups.items():
        if not (g[a] and g[b]):
            continue
        ok_a, ok_b = all(s for s, _ in g[a]), all(s for s, _ in g[b])
        rms_a, rms_b = max(x for _, x in g[a]), max(x for _, x in g[b])
        if ok_a != ok_b:
            verdict = 'beats' if ok_a else 'loses'
        elif not ok_a:
            verdict = 'both unstable'
        elif abs(rms_a - rms_b) <= tie * max(rms_a, rms_b) + 0.02:
            verdict = 'ties'
        else:
            verdict = 'beats' if rms_a < rms_b else 'loses'
        rows.append({'scenario': sc, 'corner': corner, 'window': w, a: rms_a, b: rms_b,
                     f'{a}_stable': sum(s for s, _ in g[a]), f'{b}_stable':
                     sum(s for s, _ in g[b]), 'runs': len(g[a]), 'verdict': verdict})
    return rows
