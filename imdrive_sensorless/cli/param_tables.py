"""
The parameter tables of ``docs/nodes.md``, generated from ``core.param_specs``.

    python -m imdrive_sensorless.cli.param_tables                      # print them
    python -m imdrive_sensorless.cli.param_tables --write docs/nodes.md

Each node's table sits between ``<!-- BEGIN parameters NODE -->`` and
``<!-- END parameters NODE -->``; ``--write`` replaces what is there, ``--check`` exits 1 when
the file differs (``test/test_docs_tables.py`` does the same).
"""

from __future__ import annotations

import argparse
from pathlib import Path
import re
import sys

from ..config import node_parameters
from ..core.param_specs import markdown_table

NODES = ('plant', 'estimator', 'controller')
_BLOCK = re.compile(r'(<!-- BEGIN parameters (\w+) -->\n)(?:.*?\n)?(<!-- END parameters \2 -->)',
                    re.S)


def table(node: str) -> str:
    """Return the Markdown table of a node's parameters (defaults of no scenario)."""
    return markdown_table(node_parameters(node))


def render(text: str) -> str:
    """Return ``text`` with every marked parameter block replaced by the generated table."""
    return _BLOCK.sub(lambda m: m.group(1) + table(m.group(2)) + '\n' + m.group(3), text)


def blocks(text: str) -> list[str]:
    """Return the node names of the marked blocks in ``text``."""
    return [m.group(2) for m in _BLOCK.finditer(text)]


def main(argv: list[str] | None = None) -> int:
    """Console entry point."""
    ap = argparse.ArgumentParser(prog='python -m imdrive_sensorless.cli.param_tables',
                                 description=__doc__.strip().split('\n')[0])
    group = ap.add_mutually_exclusive_group()
    group.add_argument('--write', type=Path, metavar='MD', help='rewrite the blocks of MD')
    group.add_argument('--check', type=Path, metavar='MD', help='exit 1 if MD differs')
    args = ap.parse_args(argv)
    path = args.write or args.check
    if path is None:
        print('\n\n'.join(f'{n}_node\n\n{table(n)}' for n in NODES))
        return 0
    text = path.read_text()
    new = render(text)
    if args.check:
        if new != text:
            print(f'{path}: parameter tables differ from core/param_specs.py; run with '
                  f'--write {path}', file=sys.stderr)
            return 1
        return 0
    path.write_text(new)
    print(f'{path}: {len(blocks(text))} parameter tables written')
    return 0


if __name__ == '__main__':
    sys.exit(main())
