"""
A sweep's summary and plots, from its table of runs.

The summary has one line per scenario and estimator: runs, the share that stayed stable, and the
quantiles of the absolute mean speed error and of the rms speed error in a window (stable runs
only), and under each scenario's estimators the slip bound: the |speed error| any estimator on
the design R_r must make in steady state, over the same runs (``metrics.slip_bound``). The
plots: for two swept parameters, the stability map and the heat map of the mean
absolute speed error (one panel per estimator, binned), and the distribution of the error per
estimator.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np
import pyarrow as pa
import pyarrow.compute as pc

__all__ = ['summary', 'format_summary', 'swept', 'windows', 'scenario_window', 'plot_maps',
           'plot_distributions']

QUANTILES = (0.5, 0.9, 0.99)


def swept(table: pa.Table) -> list[str]:
    """Return the swept parameters (``p:`` columns) whose values vary, in column order."""
    out = []
    for name in table.column_names:
        if name.startswith('p:'):
            col = table.column(name).to_numpy(zero_copy_only=False)
            if len(set(col.tolist())) > 1:
                out.append(name[2:])
    return out


def windows(table: pa.Table) -> list[str]:
    """Return the metric windows of the table (``run`` first)."""
    seen = {n.split(':')[0]: None for n in table.column_names
            if n.endswith(':speed_error_mean_rad_s')}
    return list(seen)


def _col(table: pa.Table, name: str) -> np.ndarray:
    return np.asarray(table.column(name).to_numpy(zero_copy_only=False))


def scenario_window(table: pa.Table, scenario: str, window: str | None = None) -> str:
    """
    Return the metric window to report for ``scenario``.

    That is ``window`` when given, else the scenario's first own window (the spec's or the
    scenario file's), else ``run``.
    """
    rows = _col(table, 'scenario') == scenario
    for w in ([window] if window else [w for w in windows(table) if w != 'run']):
        col = f'{w}:speed_error_mean_rad_s'
        if col in table.column_names:
            if pc.is_valid(table.column(col)).to_numpy(zero_copy_only=False)[rows].any():
                return w
        if window:
            raise ValueError(f'no window {window!r} for scenario {scenario!r}; windows: '
                             f'{windows(table)}')
    return 'run'


def _errors(table: pa.Table, window: str, name: str) -> np.ndarray:
    """Return a figure's column as floats (NaN where a run has no such window)."""
    return np.asarray(pc.fill_null(table.column(f'{window}:{name}'), np.nan)
                      .to_numpy(zero_copy_only=False), dtype=float)


def summary(table: pa.Table, window: str | None = None) -> list[dict[str, Any]]:
    """Return the summary rows (see the module docstring), each in its scenario's window."""
    scen, est = _col(table, 'scenario'), _col(table, 'estimator')
    ok = _col(table, 'stable').astype(bool)
    rows = []
    for s in dict.fromkeys(scen):
        w = scenario_window(table, s, window)
        mean = np.abs(_errors(table, w, 'speed_error_mean_rad_s'))
        rms = _errors(table, w, 'speed_error_rms_rad_s')
        for e in dict.fromkeys(est):
            m = (scen == s) & (est == e)
            if not m.any():
                continue
            good = m & ok & np.isfinite(mean)
            row: dict[str, Any] = {'scenario': s, 'window': w, 'estimator': e,
                                   'runs': int(m.sum()), 'stable': float(ok[m].mean())}
            for name, v in (('abs mean', mean), ('rms', rms)):
                for q in QUANTILES:
                    row[f'{name} p{100 * q:g}'] = float(np.quantile(v[good], q)) \
                        if good.any() else float('nan')
            rows.append(row)
        bound = _errors(table, w, 'slip_bound_rad_s') \
            if f'{w}:slip_bound_rad_s' in table.column_names else None
        if bound is not None:
            rows.append(_bound_row(scen == s, s, w, np.abs(bound)))
    return rows


def _bound_row(m: np.ndarray, scenario: str, window: str, bound: np.ndarray) -> dict[str, Any]:
    """Return the line under a scenario's estimators: the slip bound's |value| over its runs."""
    good = m & np.isfinite(bound)
    row: dict[str, Any] = {'scenario': scenario, 'window': window, 'estimator': 'slip bound',
                           'runs': int(m.sum()), 'stable': float('nan')}
    for q in QUANTILES:
        row[f'abs mean p{100 * q:g}'] = float(np.quantile(bound[good], q)) if good.any() \
            else float('nan')
        row[f'rms p{100 * q:g}'] = float('nan')
    return row


def format_summary(rows: list[dict[str, Any]]) -> str:
    """Return the summary as a Markdown table (errors in mechanical rad/s)."""
    if not rows:
        return '(no runs)\n'
    keys = list(rows[0])
    lines = ['Speed error (estimated - true, mechanical rad/s) in the window; quantiles over '
             'the stable runs.', '',
             '| ' + ' | '.join(keys) + ' |', '|' + '---|' * len(keys)]
    for r in rows:
        cells = []
        for k in keys:
            v = r[k]
            if isinstance(v, float) and math.isnan(v):
                cells.append('-')
            elif k == 'stable':
                cells.append(f'{100 * v:.1f} %')
            elif isinstance(v, float):
                cells.append(f'{v:.3g}')
            else:
                cells.append(str(v))
        lines.append('| ' + ' | '.join(cells) + ' |')
    return '\n'.join(lines) + '\n'


def _pyplot():
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt
    return plt


def _bins(v: np.ndarray, n: int) -> tuple[np.ndarray, np.ndarray]:
    """Return bin edges and each value's bin: the distinct values of a grid, else ``n`` bins."""
    u = np.unique(v)
    if u.size <= n:
        mids = (u[1:] + u[:-1]) / 2 if u.size > 1 else np.array([])
        step = (u[-1] - u[0]) / max(u.size - 1, 1) or 1.0
        edges = np.concatenate([[u[0] - step / 2], mids, [u[-1] + step / 2]])
    else:
        edges = np.linspace(u[0], u[-1], n + 1)
    idx = np.clip(np.searchsorted(edges, v, side='right') - 1, 0, len(edges) - 2)
    return edges, idx


def plot_maps(table: pa.Table, x: str, y: str, path: Path, window: str | None = None,
              n_bins: int = 12) -> Path:
    """
    Stability map and mean-|error| heat map over swept parameters ``x``, ``y``.

    One column per estimator, two rows per scenario: the share of stable runs per bin, and the
    mean of the absolute mean speed error of the stable runs per bin (rad/s, logarithmic
    colours) in the scenario's window (:func:`scenario_window`).
    """
    plt = _pyplot()
    from matplotlib.colors import LogNorm
    xv, yv = _col(table, f'p:{x}').astype(float), _col(table, f'p:{y}').astype(float)
    est, scen = _col(table, 'estimator'), _col(table, 'scenario')
    ok = _col(table, 'stable').astype(bool)
    xe, xi = _bins(xv, n_bins)
    ye, yi = _bins(yv, n_bins)
    labels, scenarios = list(dict.fromkeys(est)), list(dict.fromkeys(scen))
    fig, ax = plt.subplots(2 * len(scenarios), len(labels),
                           figsize=(3.8 * len(labels) + 1.5, 3.0 * 2 * len(scenarios)),
                           squeeze=False, sharex=True, sharey=True)
    for i, sname in enumerate(scenarios):
        w = scenario_window(table, sname, window)
        err = np.abs(_errors(table, w, 'speed_error_mean_rad_s'))
        grids = []
        for lab in labels:
            share = np.full((len(ye) - 1, len(xe) - 1), np.nan)
            mean_err = np.full_like(share, np.nan)
            sel = (est == lab) & (scen == sname)
            for a in range(len(xe) - 1):
                for b in range(len(ye) - 1):
                    m = sel & (xi == a) & (yi == b)
                    if m.any():
                        share[b, a] = ok[m].mean()
                        good = m & ok & np.isfinite(err)
                        if good.any():
                            mean_err[b, a] = max(err[good].mean(), 1e-4)
            grids.append((share, mean_err))
        finite = np.concatenate([g[1][np.isfinite(g[1])] for g in grids])
        norm = LogNorm(vmin=max(finite.min(), 1e-4), vmax=max(finite.max(), 2e-4)) \
            if finite.size else None              # one scale per scenario: compare estimators
        for j, (lab, (share, mean_err)) in enumerate(zip(labels, grids)):
            top, bottom = ax[2 * i, j], ax[2 * i + 1, j]
            im = top.pcolormesh(xe, ye, share, cmap='RdYlGn', vmin=0.0, vmax=1.0)
            fig.colorbar(im, ax=top, label='stable share')
            im = bottom.pcolormesh(xe, ye, mean_err, cmap='viridis', norm=norm)
            fig.colorbar(im, ax=bottom, label='|mean error| (rad/s)')
            top.set_title(f'{lab}: {sname}\nstable share', fontsize=9)
            bottom.set_title(f'{lab}: |mean speed error|, {w}', fontsize=9)
            if j == 0:
                top.set_ylabel(y)
                bottom.set_ylabel(y)
    for j in range(len(labels)):
        ax[-1, j].set_xlabel(x)
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return path


def plot_distributions(table: pa.Table, path: Path, window: str | None = None) -> Path:
    """Histograms of the rms speed error of the stable runs, a panel per scenario."""
    plt = _pyplot()
    est, scen = _col(table, 'estimator'), _col(table, 'scenario')
    ok = _col(table, 'stable').astype(bool)
    scenarios = list(dict.fromkeys(scen))
    fig, axes = plt.subplots(len(scenarios), 1, figsize=(8, 3.6 * len(scenarios)),
                             squeeze=False)
    for ax, sname in zip(axes[:, 0], scenarios):
        w = scenario_window(table, sname, window)
        rms = _errors(table, w, 'speed_error_rms_rad_s')
        good = ok & np.isfinite(rms) & (rms > 0) & (scen == sname)
        if good.any():
            edges = np.logspace(np.log10(rms[good].min()), np.log10(rms[good].max()) + 1e-9, 40)
            for lab in dict.fromkeys(est):
                m = good & (est == lab)
                unstable = int(((est == lab) & (scen == sname) & ~ok).sum())
                if m.any():
                    ax.hist(rms[m], bins=edges, histtype='step', lw=1.4,
                            label=f'{lab} ({m.sum()} stable, {unstable} not)')
            ax.set_xscale('log')
            ax.legend(fontsize=8)
        ax.set_xlabel(f'rms speed error in window {w!r} (rad/s)')
        ax.set_ylabel('runs')
        ax.set_title(f'{sname}: speed-error distribution of the stable runs', fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return path
