"""Command-line entry points: the console scripts of ``setup.py``, one module each."""

from __future__ import annotations

import functools
import sys
from typing import Callable

__all__ = ['interruptible']


def interruptible(prog: str) -> Callable:
    """
    Make a ``main(argv)`` end a Ctrl-C with one line and status 130, not a traceback.

    What the command wrote before is kept as it was (each writes its outputs whole, or
    through a temporary name).
    """
    def wrap(main: Callable[..., int]) -> Callable[..., int]:
        @functools.wraps(main)
        def run(argv=None) -> int:
            try:
                return main(argv)
            except KeyboardInterrupt:
                print(f'\n{prog}: interrupted', file=sys.stderr, flush=True)
                return 130
        return run
    return wrap
