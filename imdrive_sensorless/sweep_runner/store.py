"""
A sweep's output directory: the spec, one Parquet part per finished batch, the joined table.

``DIR/spec.yaml`` is the spec the sweep runs; ``DIR/parts/batch-NNNNNN.parquet`` appear as
batches finish (written to a temporary name and renamed, so a killed sweep leaves only whole
parts); ``DIR/runs.parquet`` (and ``runs.csv`` on request) is the table of every run, one row
each, sorted by run number, written when the sweep ends. ``--resume`` skips the batches whose
part exists.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any, Iterable

import pyarrow as pa
import pyarrow.csv as pacsv
import pyarrow.parquet as pq

__all__ = ['SweepStore', 'read_runs', 'StoreError']


class StoreError(ValueError):
    """The output directory does not hold what was asked for (named in the message)."""


def _part_id(path: Path) -> int | None:
    stem = path.name[len('batch-'):-len('.parquet')]
    return int(stem) if path.name.startswith('batch-') and stem.isdigit() else None


def _table(rows: Iterable[dict[str, Any]]) -> pa.Table:
    """Return rows as a table, columns in first-seen order (a row lacking one gets null)."""
    rows = list(rows)
    names: dict[str, None] = {}
    for r in rows:
        names.update(dict.fromkeys(r))
    return pa.table({n: [r.get(n) for r in rows] for n in names})


class SweepStore:
    """The output directory of one sweep (see the module docstring)."""

    def __init__(self, out: Path, spec_text: str, spec_data: Any, resume: bool,
                 parse=None) -> None:
        self.out = Path(out)
        self.parts = self.out / 'parts'
        spec_file = self.out / 'spec.yaml'
        if spec_file.exists():
            if not resume:
                raise StoreError(f'{self.out} already holds a sweep: --resume to continue it, '
                                 f'or another --out')
            if parse is not None and parse(spec_file.read_text()) != spec_data:
                raise StoreError(f'{self.out} holds another sweep (its spec.yaml differs from '
                                 f'this spec): --resume needs the same spec')
        elif resume and self.parts.is_dir() and any(self.parts.iterdir()):
            raise StoreError(f'{self.out}: parts without spec.yaml; not a sweep directory')
        self.parts.mkdir(parents=True, exist_ok=True)
        if not spec_file.exists():
            spec_file.write_text(spec_text)

    def done(self) -> set[int]:
        """Return the numbers of the batches whose part is written."""
        return {i for i in map(_part_id, self.parts.glob('batch-*.parquet')) if i is not None}

    def write_batch(self, batch_id: int, rows: list[dict[str, Any]]) -> None:
        """Write one finished batch's rows (atomically: a temporary file, then a rename)."""
        path = self.parts / f'batch-{batch_id:06d}.parquet'
        tmp = path.with_suffix('.parquet.tmp')
        pq.write_table(_table(rows), tmp)
        os.replace(tmp, path)

    def finish(self, csv: bool = False) -> pa.Table:
        """Join the parts into ``runs.parquet`` (and ``runs.csv``); return the table."""
        table = read_runs(self.out, parts_only=True)
        pq.write_table(table, self.out / 'runs.parquet')
        if csv:
            pacsv.write_csv(table, self.out / 'runs.csv')
        return table


def read_runs(out: Path, parts_only: bool = False) -> pa.Table:
    """Return the runs of sweep directory ``out`` (its ``runs.parquet``, else its parts)."""
    out = Path(out)
    joined = out / 'runs.parquet'
    if joined.exists() and not parts_only:
        return pq.read_table(joined)
    parts = sorted((out / 'parts').glob('batch-*.parquet'))
    if not parts:
        raise StoreError(f'{out}: no runs (neither runs.parquet nor parts/batch-*.parquet)')
    tables = []
    for p in parts:
        try:
            tables.append(pq.read_table(p))
        except (pa.ArrowInvalid, OSError) as err:
            raise StoreError(f'{p}: not a readable Parquet part ({err}); delete it and '
                             f'--resume to run that batch again') from None
    table = pa.concat_tables(tables, promote_options='default')
    return table.sort_by('run_id')
