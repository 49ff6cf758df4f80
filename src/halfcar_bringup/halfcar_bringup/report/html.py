"""``report.html``: one self-contained page of a comparison or a sweep, to look at and share.

The page has no external reference at all (figures are PNG data URIs, the
style is inline, there is no script), so it opens offline and survives being
mailed. It is built from the same data as metrics.md and summary.md (the
``results`` of `studies.compare.run_comparison`, the rows of a results.csv), not by
parsing the Markdown; other tables (e.g. an ablation) join as `Table`.
"""

from __future__ import annotations

import base64
import html
import math
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Mapping, Sequence

from halfcar_bringup.report.sweep_figures import COMFORT, SAFETY, summarise
from halfcar_bringup.studies.leaderboard import LEADERBOARD, REFERENCE, cell
from halfcar_bringup.studies.tables import PAPER_SINE_HEAVE_REDUCTION, PAPER_SINE_PITCH, road_tables

REPORT = 'report.html'


@dataclass
class Table:
    """One table of the page: cells are text, already formatted."""

    caption: str
    header: Sequence[str]
    rows: Sequence[Sequence[str]]
    note: str = ''
    paper_columns: Sequence[int] = field(default_factory=tuple)
    """indices of columns holding the paper's values (shown apart)"""


def fmt(v: Any) -> str:
    """A cell of ours: 4 significant digits for floats, '–' for nothing or non-finite.

    The paper's values are shown as printed (``str``), never rounded.
    """
    if v is None:
        return '–'
    if isinstance(v, float):
        return f'{v:.4g}' if math.isfinite(v) else '–'
    return str(v)


def _difference(ours, paper) -> str:
    if ours is None or paper is None or not paper:
        return '–'
    return f'{100.0 * (ours - paper) / paper:+.1f} %'


def comparison_tables(results: Mapping[tuple[str, str], tuple[dict, Any]]) -> list[Table]:
    """The tables of metrics.md from `results` ((road, controller) -> (metrics, run))."""
    tables = []
    sine = {c: m for (r, c), (m, _) in results.items() if r == 'sine'}
    if sine:
        rows = []
        for ctrl, paper in PAPER_SINE_PITCH.items():
            ours = sine.get(ctrl, {}).get('ss_pitch_rate_peak_degps')
            rows.append([f'peak pitch rate θ̇, {ctrl} [deg/s]', str(paper), fmt(ours),
                         _difference(ours, paper)])
        mf = sine.get('mfaflc', {}).get('ss_heave_acc_peak_mps2')
        for ctrl, paper in PAPER_SINE_HEAVE_REDUCTION.items():
            other = sine.get(ctrl, {}).get('ss_heave_acc_peak_mps2')
            ours = None if mf is None or other is None or not other else \
                100.0 * (other - mf) / other
            rows.append([f'MFAFLC peak z̈c reduction vs {ctrl} [%]', str(paper), fmt(ours),
                         _difference(ours, paper)])
        tables.append(Table(
            "The paper's values beside ours (sine road, steady state)",
            ['quantity', 'paper', 'ours', 'ours − paper'], rows, paper_columns=(1,),
            note='The paper\'s "maximum body angular acceleration" reads as the peak pitch '
                 'rate in deg/s (SPEC §8).'))
    for road, mine, windows, extra in road_tables(results):
        for prefix, caption, cols in windows:
            header = ['controller'] + [h for _, h in cols]
            paper_col = []
            if road == 'sine' and any(k == 'ss_pitch_rate_peak_degps' for k, _ in cols):
                header.append('paper: peak θ̇ [deg/s]')
                paper_col = [len(header) - 1]
            rows = []
            for ctrl, m in mine.items():
                row = [ctrl] + [fmt(m.get(k)) for k, _ in cols]
                if paper_col:
                    row.append(str(PAPER_SINE_PITCH.get(ctrl, '–')))
                rows.append(row)
            tables.append(Table(f'{road} road — {caption}', header, rows,
                                paper_columns=paper_col))
        if extra:
            tables.append(Table(f'{road} road — more', ['controller'] + extra,
                                [[c] + [fmt(m.get(k)) for k in extra] for c, m in mine.items()]))
    return tables


def sweep_tables(rows: Sequence[Mapping[str, str]]) -> list[Table]:
    """The tables of summary.md from the rows of a results.csv."""
    s = summarise(rows)
    tables = [Table('Runs', ['controller', 'runs', 'breaking a limit', 'non-finite', 'failed'],
                    [[c, str(d['runs']), str(d['limit']), str(d['nonfinite']), str(d['failed'])]
                     for c, d in s.items()],
                    note='"breaking a limit": suspension travel beyond its limit or a tyre '
                         'lifting off (dynamic load above the static one) somewhere in the run.')]
    for caption, keys in (('Comfort', COMFORT), ('Safety (1 = at the limit)', SAFETY)):
        tables.append(Table(f'{caption}: median / p95 / worst over the runs',
                            ['metric'] + list(s),
                            [[k] + [' / '.join(fmt(x) for x in d['stats'][k])
                                    for d in s.values()] for k in keys]))
    return tables


_STYLE = """
body{font:15px/1.45 system-ui,-apple-system,'Segoe UI',sans-serif;margin:2em auto;max-width:90em;
color:#1b1f24;background:#fff;padding:0 1em}
h1{font-size:1.6em;margin-bottom:.2em}
h2{font-size:1.2em;margin-top:2em;border-bottom:1px solid #ddd}
.meta{color:#57606a}
table{border-collapse:collapse;margin:.6em 0;font-variant-numeric:tabular-nums}
th,td{border:1px solid #d0d7de;padding:.25em .6em;text-align:right}
th{background:#f3f5f7}td:first-child,th:first-child{text-align:left}
td.paper,th.paper{background:#fff8e1}
caption{text-align:left;font-weight:600;padding:.3em 0}
.note{color:#57606a;font-size:.9em;margin-top:0}
figure{display:inline-block;margin:.5em;vertical-align:top;max-width:46%}
figure img{max-width:100%;border:1px solid #eee}figcaption{font-size:.85em;color:#57606a}
pre{background:#f6f8fa;padding:.6em;overflow-x:auto}
nav a{margin-right:1em}.wide{overflow-x:auto}
"""


def _table_html(t: Table) -> str:
    paper = set(t.paper_columns)

    def cell(tag, j, text):
        cls = ' class="paper"' if j in paper else ''
        return f'<{tag}{cls}>{html.escape(text)}</{tag}>'

    head = ''.join(cell('th', j, h) for j, h in enumerate(t.header))
    body = ''.join('<tr>' + ''.join(cell('td', j, c) for j, c in enumerate(r)) + '</tr>'
                   for r in t.rows)
    note = f'<p class="note">{html.escape(t.note)}</p>' if t.note else ''
    return (f'<div class="wide"><table><caption>{html.escape(t.caption)}</caption><thead><tr>'
            f'{head}</tr></thead><tbody>{body}</tbody></table></div>{note}')


def _figure_html(path: Path) -> str:
    data = base64.b64encode(Path(path).read_bytes()).decode('ascii')
    name = html.escape(Path(path).stem.replace('_', ' '))
    return (f'<figure><img alt="{name}" src="data:image/png;base64,{data}">'
            f'<figcaption>{name}</figcaption></figure>')


def render(title: str, tables: Sequence[Table], figures: Sequence[Path] = (),
           commands: Sequence[str] = (), intro: str = '') -> str:
    """The whole page as one HTML string."""
    stamp = time.strftime('%Y-%m-%d %H:%M UTC', time.gmtime())
    parts = ['<!DOCTYPE html>', '<html lang="en"><head><meta charset="utf-8">',
             '<meta name="viewport" content="width=device-width, initial-scale=1">',
             f'<title>{html.escape(title)}</title><style>{_STYLE}</style>'
             # no favicon request: the page must not ask the network for anything
             '<link rel="icon" href="data:,"></head><body>',
             f'<h1>{html.escape(title)}</h1>',
             f'<p class="meta">halfcar, written {stamp}. {html.escape(intro)}</p>',
             '<nav><a href="#tables">tables</a><a href="#figures">figures</a>'
             '<a href="#commands">commands</a></nav>',
             '<h2 id="tables">Tables</h2>']
    parts += [_table_html(t) for t in tables]
    parts.append('<h2 id="figures">Figures</h2>')
    parts += [_figure_html(p) for p in figures] or ['<p class="note">no figures</p>']
    parts.append('<h2 id="commands">Commands</h2>')
    parts.append('<pre>' + html.escape('\n'.join(commands) or '–') + '</pre>')
    parts.append('</body></html>')
    return '\n'.join(parts) + '\n'


def write_report(path: Path, title: str, tables: Sequence[Table], figures: Sequence[Path] = (),
                 commands: Sequence[str] = (), intro: str = '') -> Path:
    """Write `render(...)` to `path`; returns it."""
    path = Path(path)
    path.write_text(render(title, tables, figures, commands, intro), encoding='utf-8')
    return path


def comparison_report(out: Path, results, figures: Sequence[Path], command: str = '',
                      specs: Sequence = (), extra: Sequence[Table] = ()) -> Path:
    """``out/report.html`` of ``halfcar compare``: its tables, figures and commands."""
    commands = [command] if command else []
    commands += [f'halfcar run --controller {s.controller} --road {s.road}'
                 f'   # bag {out / f"{s.controller}_{s.road}"}' for s in specs]
    return write_report(out / REPORT, 'Controller comparison',
                        comparison_tables(results) + list(extra), figures, commands,
                        'Nominal car (M = 500 kg, m_t = 30 kg) unless overridden, presets of '
                        'SPEC §4; metric definitions in docs/metrics.md; lower is better '
                        'everywhere. Paper columns are shaded.')


def sweep_report(out: Path, rows, figures: Sequence[Path], title: str, command: str = '') -> Path:
    """``out/report.html`` of ``halfcar sweep``."""
    return write_report(out / REPORT, title, sweep_tables(rows), figures,
                        [command] if command else [],
                        f'{len(rows)} runs; median / p95 / worst over the runs that finished.')


def suite_tables(board, flags) -> list[Table]:
    """The leaderboard per family, then the cases that broke a limit."""
    tables = []
    for fam, entries in board.items():
        rows = []
        for ctrl, e in entries.items():
            ref = ctrl == REFERENCE
            rows.append([ctrl + (' (values)' if ref else '')]
                        + [cell(e[k], relative and not ref) for k, _, relative in LEADERBOARD]
                        + [f'{e["flagged"]} of {e["cases"]}'])
        tables.append(Table(f'Leaderboard: {fam}',
                            ['controller', *(lb for _, lb, _ in LEADERBOARD), 'limits broken'],
                            rows, '% entries: the mean over the family\'s cases of 100 (x / '
                            'x_passive − 1); the others mean values; lower is better; a corner '
                            'metric is the worse corner.'))
    tables.append(Table('Cases that broke a limit', ['controller', 'case', 'status'],
                        [list(f) for f in flags] or [['–', 'none', 'every limit kept']]))
    return tables


def suite_report(out: Path, board, flags, figures: Sequence[Path], tag: str,
                 command: str = '') -> Path:
    """``out/report.html`` of ``halfcar suite``."""
    return write_report(out / REPORT, f'Benchmark suite {tag}', suite_tables(board, flags),
                        figures, [command] if command else [],
                        'Cases and metrics: docs/suite.md and docs/metrics.md; every row in '
                        'suite.csv.')
