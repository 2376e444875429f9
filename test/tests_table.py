"""
docs/tests.md's table of the test files, generated from each file's docstring.

    python test/tests_table.py --write docs/tests.md

The table sits between ``<!-- BEGIN tests -->`` and ``<!-- END tests -->``;
``test_docs_tables.py`` checks that it is the generated one.
"""

import argparse
import ast
from pathlib import Path
import re
import sys

TESTS = Path(__file__).resolve().parent
_BLOCK = re.compile(r'(<!-- BEGIN tests -->\n).*?(<!-- END tests -->)', re.S)


def table() -> str:
    """Return the Markdown table: each test file and the first paragraph of its docstring."""
    rows = ['| test file | what it shows |', '|---|---|']
    for path in sorted(TESTS.rglob('test_*.py')):
        doc = ast.get_docstring(ast.parse(path.read_text())) or ''
        first = ' '.join(doc.split('\n\n')[0].split()).replace('|', '\\|')
        rows.append(f'| `{path.relative_to(TESTS.parent).as_posix()}` | {first} |')
    return '\n'.join(rows) + '\n'


def render(text: str) -> str:
    """Return ``text`` with the marked block replaced by the generated table."""
    return _BLOCK.sub(lambda m: m.group(1) + table() + m.group(2), text)


def main(argv=None) -> int:
    """Rewrite (``--write``) the table of a Markdown file."""
    ap = argparse.ArgumentParser(description=__doc__.strip().split('\n')[0])
    ap.add_argument('--write', type=Path, required=True, metavar='MD')
    args = ap.parse_args(argv)
    args.write.write_text(render(args.write.read_text()))
    return 0


if __name__ == '__main__':
    sys.exit(main())
