"""The docs' generated tables: nodes.md's parameters (``core.param_specs``), tests.md's files."""

import importlib.util
from pathlib import Path

from imdrive_sensorless.cli import param_tables
from imdrive_sensorless.core.param_specs import CONTROLLER, ESTIMATOR, PLANT

DOC = Path(__file__).resolve().parents[1] / 'docs' / 'nodes.md'
TESTS_DOC = DOC.with_name('tests.md')
_SPEC = importlib.util.spec_from_file_location('tests_table',
                                               Path(__file__).with_name('tests_table.py'))
tests_table = importlib.util.module_from_spec(_SPEC)
_SPEC.loader.exec_module(tests_table)


def test_the_docs_tables_are_the_generated_ones():
    text = DOC.read_text()
    assert param_tables.blocks(text) == list(param_tables.NODES)
    assert param_tables.render(text) == text, (
        'docs/nodes.md differs from core/param_specs.py: run python -m '
        'imdrive_sensorless.cli.param_tables --write docs/nodes.md')
    for table in (PLANT, ESTIMATOR, CONTROLLER):
        for spec in table:
            assert f'| `{spec.name}` |' in text


def test_a_changed_table_is_caught(monkeypatch):
    text = DOC.read_text()
    import imdrive_sensorless.core.param_specs as ps
    changed = tuple(s if s.name != 'tls_mu' else ps.ParamSpec(
        s.name, s.default, s.description, s.lo, 0.5, field=s.field) for s in ps.ESTIMATOR)
    monkeypatch.setattr(ps, 'ESTIMATOR', changed)
    assert param_tables.render(text) != text


def test_the_tests_table_is_the_generated_one():
    text = TESTS_DOC.read_text()
    assert '<!-- BEGIN tests -->' in text
    assert tests_table.render(text) == text, (
        'docs/tests.md differs from the test files: run python test/tests_table.py --write '
        'docs/tests.md')
    assert '`test/test_docs_tables.py`' in tests_table.table()
