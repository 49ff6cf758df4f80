"""``halfcar fields [BAG]``: what each array of each recorded topic holds (the field table).

From BAG's stored table (`field_table.FIELDS_KEY` in its custom data) when given, else this
halfcar's; a bag without one (older bags, a plain ``ros2 bag record``) is said in one line and
the current table printed.  Aligned text, Markdown (the table of docs/bags.md) or CSV.
"""

from __future__ import annotations

import csv
import io
import sys
from pathlib import Path

from halfcar_bags.reader import read_metadata
from halfcar_plant.field_table import COLUMNS, FIELDS_KEY, FieldRow, field_rows, parse_fields

from halfcar_bringup.cli.commands import CliError

FORMATS = ('text', 'md', 'csv')
NO_JOINT = '-'
"""How text and Markdown show the joint of ``body/accel`` (none); CSV leaves it empty."""


def add_parser(sub) -> None:
    """The ``fields`` subcommand on the subparsers `sub`."""
    q = sub.add_parser('fields', help='what each array of each recorded topic holds: topic, '
                       'array, joint, RunData field, unit, meaning')
    q.add_argument('bag', nargs='?', help="a bag: print its stored table (default: this "
                   "halfcar's)")
    q.add_argument('--format', default='text', choices=FORMATS,
                   help='aligned text (default), Markdown or CSV')
    q.set_defaults(func=cmd_fields)


def render(rows: tuple[FieldRow, ...], fmt: str = 'text') -> str:
    """`rows` as aligned text, a Markdown table or CSV (header first, a newline at the end)."""
    if fmt == 'csv':
        buf = io.StringIO()
        w = csv.writer(buf, lineterminator='\n')
        w.writerow(COLUMNS)
        w.writerows(rows)
        return buf.getvalue()
    shown = [r._replace(joint=r.joint or NO_JOINT) for r in rows]
    if fmt == 'md':
        code = ('topic', 'type', 'array', 'field')
        lines = [f'| {" | ".join(COLUMNS)} |', f'|{"---|" * len(COLUMNS)}']
        lines += ['| ' + ' | '.join(f'`{v}`' if c in code else v.replace('|', r'\|')
                                    for c, v in zip(COLUMNS, r)) + ' |' for r in shown]
        return '\n'.join(lines) + '\n'
    if fmt != 'text':
        raise ValueError(f'--format {fmt!r} is not known: expected one of {", ".join(FORMATS)}')
    table = [COLUMNS, *shown]
    widths = [max(len(r[i]) for r in table) for i in range(len(COLUMNS) - 1)]
    return ''.join('  '.join(v.ljust(w) for v, w in zip(r, widths)) + '  ' + r[-1] + '\n'
                   for r in table)


def bag_rows(bag: Path) -> tuple[tuple[FieldRow, ...], str]:
    """The table stored in `bag`, else the current one, and one line saying which."""
    if not bag.exists():
        raise CliError(f'{bag}: no such bag')
    text = read_metadata(bag).get(FIELDS_KEY)   # a BagError (one line) when it is not a bag
    if text is None:
        return field_rows(), (f'{bag}: no field table in the bag (recorded before halfcar '
                              f'stored {FIELDS_KEY}, or by another recorder): the current '
                              'table follows')
    try:
        rows = parse_fields(text)
    except ValueError as err:
        raise CliError(f'{bag}: {err}') from None
    same = rows == field_rows()
    return rows, (f'{bag}: the field table stored in the bag'
                  + ('' if same else " (it differs from this halfcar's)"))


def cmd_fields(args) -> int:
    """Print the field table: the bag's (a line on stderr says whose) or the current one."""
    if args.bag is None:
        rows = field_rows()
    else:
        rows, note = bag_rows(Path(args.bag))
        print(note, file=sys.stderr)
    sys.stdout.write(render(rows, args.format))
    return 0
