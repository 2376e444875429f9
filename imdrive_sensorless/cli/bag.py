"""
``imdrive-bag``: look into a bag, and rewrite a damaged one as a clean bag.

    imdrive-bag info BAG            topics, types, counts, warnings (truncation, counts)
    imdrive-bag repair BAG OUT      what can be read of BAG, rewritten as a clean bag OUT
    imdrive-bag view BAG PNG        the panels of docs/foxglove/bag-layout.json, in matplotlib

``repair`` is what a recording cut by a SIGKILL or a full disk needs: the reader recovers every
message up to the damage (``bag/reader.py``), the writer lays them out again with a fresh
summary and a ``metadata.yaml`` whose counts are the messages kept.
"""

from __future__ import annotations

import argparse
from pathlib import Path
import sys

from . import interruptible
from ..bag.reader import read_bag
from ..bag.writer import BagWriter


def _parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(prog='imdrive-bag', description=__doc__.split('\n')[1])
    sub = ap.add_subparsers(dest='cmd', required=True)
    p = sub.add_parser('info', help='topics, types, counts and warnings of a bag')
    p.add_argument('bag', type=Path)
    p = sub.add_parser('repair', help='rewrite what can be read as a clean bag')
    p.add_argument('bag', type=Path)
    p.add_argument('out', type=Path)
    p = sub.add_parser('view', help="the Foxglove layout's panels as a PNG (matplotlib)")
    p.add_argument('bag', type=Path)
    p.add_argument('out', type=Path, metavar='PNG')
    return ap


@interruptible('imdrive-bag')
def main(argv: list[str] | None = None) -> int:
    """Console entry point."""
    args = _parser().parse_args(argv)
    try:
        data = read_bag(args.bag)
        for w in data.warnings:
            print(f'imdrive-bag: warning: {w}', file=sys.stderr)
        if args.cmd == 'info':
            n = sum(t.count for t in data.topics.values())
            print(f'{args.bag}: {n} messages, {len(data.topics)} topics, '
                  f'{"complete" if data.complete else "INCOMPLETE (damaged; see warnings)"}')
            print(data.listing())
            return 0
        if args.cmd == 'view':
            from .plots import plot_bag_panels
            print(f'wrote {plot_bag_panels(data, args.out)}')
            return 0
        with BagWriter(args.out) as w:
            w.custom_data['repaired_from'] = str(args.bag)
            for name, td in data.topics.items():
                w.add_topic(name, td.msgtype)
                w.write_many(name, td.payloads, td.log_times)
        print(f'wrote {args.out}: {w.message_count} messages on {len(w.topics)} topics')
        return 0
    except (ValueError, OSError) as err:
        print(f'imdrive-bag: error: {err}', file=sys.stderr)
        return 2


if __name__ == '__main__':
    sys.exit(main())
