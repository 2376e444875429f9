"""The README's layout and the package docstring name each subpackage, module and tool there is."""

import ast
from pathlib import Path
import pkgutil
import re

import imdrive_sensorless
from imdrive_sensorless import core

ROOT = Path(__file__).resolve().parents[1]


def _layout_block() -> str:
    text = (ROOT / 'README.md').read_text()
    return text.split('## Layout\n\n```\n', 1)[1].split('```\n', 1)[0]


def _children(package, packages: bool) -> set:
    return {m.name for m in pkgutil.iter_modules(package.__path__) if m.ispkg == packages}


def test_the_readme_layout_names_every_subpackage_and_nothing_else():
    block = _layout_block()
    top = set(re.findall(r'^imdrive_sensorless/(\w+)/', block, re.M))
    assert top == _children(imdrive_sensorless, True)
    inner = set(re.findall(r'^  (\w+)/', block, re.M))
    assert inner == _children(core, True)


def test_the_readme_layout_names_every_top_level_module():
    block = _layout_block()
    named = set(re.findall(r'(\w+)\.py\b', block))
    modules = (_children(imdrive_sensorless, False) | _children(core, False))
    assert modules - {'__init__'} <= named, modules - named
    assert named <= modules


def test_the_readme_layout_names_every_command_line_tool():
    setup = (ROOT / 'setup.py').read_text()
    tools = set(re.findall(r"'imdrive-([\w-]+) = ", setup))
    line = next(ln for ln in _layout_block().splitlines()
                if ln.startswith('imdrive_sensorless/cli/'))
    assert tools == set(re.findall(r'(?:imdrive)?-([\w-]+)', line.split('(', 1)[1]))


def test_the_package_docstring_names_every_subpackage():
    doc = ast.get_docstring(ast.parse((ROOT / 'imdrive_sensorless' / '__init__.py').read_text()))
    assert set(re.findall(r'``(\w+)``', doc)) == _children(imdrive_sensorless, True)
