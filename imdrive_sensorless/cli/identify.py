r"""
``imdrive-identify BAG``: identify the motor offline from a recorded bag (paper Section VI).

    imdrive-sim --scenario identification --bag id_bag
    imdrive-identify id_bag --out identified.yaml --report identified.json
    imdrive-replay run_bag --estimator rdkf=nominal --estimator rdkf=identified \\
        --params identified:identified.yaml
    ros2 run imdrive_sensorless estimator_node --ros-args --params-file identified.yaml

Reads ``plant/applied_voltage``, ``plant/phase_currents`` and ``plant/encoder`` (the same
pairing as ``imdrive-replay``), fits ``beta = [R_s, L_s, sigma_L_s, T_r]`` of model (41)-(42)
by Levenberg-Marquardt over the window ``--start .. --end`` and derives ``L_m, L_r, R_r``
with ``sigma_r = 2 sigma_s``. The speed in the model is the derivative of the encoder angle
(zero lag, ``--speed angle``, default) or the encoder's PLL velocity (``--speed encoder``,
which lags in accelerations and biases the result: the report says so). ``--out`` is an
``estimator_node`` parameter file; ``--report`` a JSON with values, standard errors, 95 %
intervals, the residual and the warnings; a PNG shows the fit.
"""

from __future__ import annotations

import argparse
import math
from pathlib import Path
import sys
import warnings

import numpy as np

from . import interruptible
from ._documents import write_json
from ._progress import Progress
from .replay import add_input_arguments, load_inputs
from ..core.estimator_params import motor_values
from ..core.identify import (BETA, DERIVED, IdentificationResult, identify, MAX_NFEV,
                             speed_from_angle)
from ..core.params import MotorParams, SUBSTITUTE_750W

FAILED_RESIDUAL = 10.0        # residual / noise floor above which the fit is refused
UNITS = {'R_s': 'ohm', 'L_s': 'H', 'sigma_L_s': 'H', 'T_r': 's', 'L_m': 'H', 'L_r': 'H',
         'R_r': 'ohm'}


def _parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(prog='imdrive-identify', description=__doc__.split('\n')[1],
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument('bag', type=Path, help='bag directory (metadata.yaml + .mcap) or .mcap')
    ap.add_argument('--out', type=Path, default=Path('identified.yaml'),
                    help='estimator parameter YAML to write (default identified.yaml)')
    ap.add_argument('--report', type=Path, help='JSON report to write')
    ap.add_argument('--start', type=float, default=None, help='window start (s, bag time)')
    ap.add_argument('--end', type=float, default=None, help='window end (s, bag time)')
    ap.add_argument('--speed', choices=('angle', 'encoder'), default='angle',
                    help='model speed: encoder-angle derivative (default) or PLL velocity')
    ap.add_argument('--initial', type=Path, metavar='FILE',
                    help='estimator parameter file whose nominal motor is the starting point '
                         '(default: the substitute 750 W motor)')
    ap.add_argument('--pole-pairs', type=int, default=SUBSTITUTE_750W.n_p,
                    help=f'pole pairs n_p (default {SUBSTITUTE_750W.n_p})')
    add_input_arguments(ap)
    ap.add_argument('--plot', type=Path, help='PNG of the fit (default: next to --out)')
    ap.add_argument('--no-plot', action='store_true', help='skip the PNG')
    return ap


def _initial(path: Path | None) -> MotorParams:
    if path is None:
        return SUBSTITUTE_750W
    from ..config import estimator_values_from_yaml
    from ..core.estimation.estimator_config import EstimatorConfig
    from ..core.estimator_params import config_from_values
    return config_from_values(EstimatorConfig(), estimator_values_from_yaml(path)).motor


def _window(d, start: float | None, end: float | None) -> slice:
    t = d.t
    a = 0 if start is None else int(np.searchsorted(t, start - 0.5 * d.T_s))
    b = len(t) if end is None else int(np.searchsorted(t, end + 0.5 * d.T_s))
    if start is not None and end is not None and not end > start:
        raise ValueError(f'--end {end} must be after --start {start}')
    if a >= len(t) or b <= 0:
        raise ValueError(f'the window {start}..{end} s lies outside the bag '
                         f'({t[0]:.4f}..{t[-1]:.4f} s)')
    return slice(a, b)


def _speed(d, how: str, sl: slice) -> np.ndarray:
    src = d.theta_encoder if how == 'angle' else d.w_encoder
    bad = ~np.isfinite(src[sl])
    if bad.any():
        raise ValueError(f'plant/encoder: {int(bad.sum())} sample(s) of the window have no '
                         f'encoder message (first at t = {d.t[sl][np.argmax(bad)]:.4f} s)')
    if how == 'encoder':
        return src[sl]
    return speed_from_angle(src[sl], d.T_s)


def yaml_text(res: IdentificationResult, motor: MotorParams, source: str) -> str:
    """Return the estimator parameter file of an identification (with its provenance)."""
    lines = [f'# imdrive-identify: {source}, window {res.window_s[0]:.4f}..'
             f'{res.window_s[1]:.4f} s, {res.n_samples} samples, residual '
             f'{res.residual_rms_a:.4g} A rms (noise floor {res.noise_floor_a:.4g} A)',
             '# identified (paper symbols, +- one standard error): '
             + ', '.join(f'{k} = {res.beta[k]:.6g} +- {res.std[k]:.2g} {UNITS[k]}' for k in BETA),
             '# derived with sigma_r = 2 sigma_s (eqs. 45-48): '
             + ', '.join(f'{k} = {res.derived[k]:.6g} {UNITS[k]}' for k in DERIVED)]
    lines += [f'# WARNING: {w}' for w in res.warnings]
    lines += ['/**/estimator:', '  ros__parameters:']
    lines += [f'    {name}: {value!r}' for name, value in motor_values(motor).items()]
    return '\n'.join(lines) + '\n'


def _plot(path: Path, d, sl: slice, w: np.ndarray, res: IdentificationResult) -> None:
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt
    t = d.t[sl]
    i = d.i[sl]
    fit = res.i_fit
    dec = slice(None, None, max(1, len(t) // 20000))
    fig, ax = plt.subplots(3, 1, figsize=(10, 9), sharex=True)
    ax[0].plot(t[dec], w[dec], 'k', lw=0.8)
    ax[0].set_ylabel('speed in the model (rad/s)')
    ax[1].plot(t[dec], i.real[dec], lw=0.6, label='measured i_alpha')
    ax[1].plot(t[dec], fit.real[dec], lw=0.8, label='model i_alpha')
    ax[1].set_ylabel('current (A)')
    ax[1].legend(loc='upper right')
    e = i - fit
    ax[2].plot(t[dec], e.real[dec], lw=0.5, label='alpha')
    ax[2].plot(t[dec], e.imag[dec], lw=0.5, label='beta')
    ax[2].set_ylabel('residual (A)')
    ax[2].set_xlabel('time (s)')
    ax[2].legend(loc='upper right')
    ax[0].set_title('identification: ' + ', '.join(f'{k}={res.beta[k]:.4g}' for k in BETA)
                    + f'; residual {res.residual_rms_a:.3g} A rms')
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


class FitFailed(RuntimeError):
    """The fit ran but did not identify the motor (the reason in the message)."""


def _failure(res: IdentificationResult) -> str | None:
    """Return why a fit is not an identification, or ``None`` for a usable one."""
    if not math.isfinite(res.residual_rms_a):
        return f'the residual is not finite ({res.residual_rms_a!r}); {res.message}'
    bad = [k for k in BETA if not (math.isfinite(res.beta[k])
                                   and math.isfinite(res.std.get(k, math.nan)))]
    if bad:
        return f'no finite estimate or standard error for {", ".join(bad)}'
    if res.residual_rms_a > FAILED_RESIDUAL * res.noise_floor_a:
        return (f'the model does not explain the data: residual {res.residual_rms_a:.3g} A '
                f'rms, more than {FAILED_RESIDUAL:g} times the noise floor '
                f'{res.noise_floor_a:.3g} A (wrong --pole-pairs, --speed, or window?)')
    return None


def run(args: argparse.Namespace) -> tuple[IdentificationResult, MotorParams, list[str]]:
    """Identify; write the outputs; return the result, the motor and the bag warnings."""
    if args.out.exists() and args.out.is_dir():
        raise ValueError(f'--out {args.out} is a directory; give a .yaml file name')
    if not 1 <= args.pole_pairs <= 64:
        raise ValueError(f'--pole-pairs must be an integer in 1..64, got {args.pole_pairs}')
    if args.sample_period is not None and not (
            math.isfinite(args.sample_period) and 1e-6 <= args.sample_period <= 1.0):
        raise ValueError(f'--sample-period must be in 1e-6..1 s, got {args.sample_period!r}')
    base = _initial(args.initial)
    d = load_inputs(args.bag, args.remap, args.sample_period, drive=args.drive)
    sl = _window(d, args.start, args.end)
    n_gap = int(np.count_nonzero(np.diff(d.k[sl]) != 1))
    if n_gap:
        raise ValueError(f'the window has {n_gap} gap(s) in the sample sequence (samples lost '
                         f'in recording); choose a window without gaps (--start/--end)')
    w = _speed(d, args.speed, sl)
    fit = Progress(MAX_NFEV, 'fit (model evaluations)')
    # a fit wandering through overflowing trial parameters is judged by _failure below, in
    # one line: numpy's RuntimeWarnings on the way say nothing more
    with np.errstate(all='ignore'), warnings.catch_warnings():
        warnings.simplefilter('ignore', RuntimeWarning)
        res = identify(d.u[sl], d.i[sl], w, d.T_s, args.pole_pairs, base,
                       t0=float(d.t[sl][0]), progress=fit.update)
    fit.close()
    if args.speed == 'encoder':
        res.warnings.append('the model speed is the encoder PLL velocity, which lags in '
                            'accelerations; --speed angle is the unbiased choice')
    failed = _failure(res)
    motor = res.motor(base) if failed is None else None
    if failed is None:
        args.out.parent.mkdir(parents=True, exist_ok=True)
        args.out.write_text(yaml_text(res, motor, str(args.bag)))
    if args.report:
        args.report.parent.mkdir(parents=True, exist_ok=True)
        doc = {'bag': str(args.bag), 'speed': args.speed, 'sample_period_s': d.T_s,
               'bag_warnings': d.warnings, **res.report(), 'failed': failed,
               'estimator_parameters': motor_values(motor) if motor else None}
        write_json(args.report, doc)
    if failed is not None:
        raise FitFailed(f'{failed}; no parameter file written')
    if not args.no_plot:
        _plot(args.plot or args.out.with_suffix('.png'), d, sl, w, res)
    return res, motor, d.warnings


@interruptible('imdrive-identify')
def main(argv: list[str] | None = None) -> int:
    """Console entry point."""
    args = _parser().parse_args(argv)
    try:
        res, motor, bag_warnings = run(args)
    except (ValueError, OSError) as err:
        print(f'imdrive-identify: error: {err}', file=sys.stderr)
        return 2
    except FitFailed as err:
        print(f'imdrive-identify: fit failed: {err}', file=sys.stderr)
        return 1
    for w in bag_warnings + res.warnings:
        print(f'imdrive-identify: warning: {w}', file=sys.stderr)
    print(f'{"parameter":<10}{"value":>12}{"std":>11}{"95 % interval":>26}  unit')
    for k in BETA + DERIVED:
        v = res.beta.get(k, res.derived.get(k))
        s = res.std.get(k, res.derived_std.get(k))
        lo, hi = res.interval95(k)
        print(f'{k:<10}{v:12.6g}{s:11.2g}   [{lo:10.6g}, {hi:10.6g}]  {UNITS[k]}')
    print(f'{res.n_samples} samples ({res.window_s[0]:.3f}..{res.window_s[1]:.3f} s), residual '
          f'{res.residual_rms_a:.4g} A rms (noise floor {res.noise_floor_a:.4g} A), Jacobian '
          f'condition {res.condition:.3g}, {res.nfev} evaluations; wrote {args.out}'
          + (f', {args.report}' if args.report else ''))
    return 0


if __name__ == '__main__':
    sys.exit(main())
