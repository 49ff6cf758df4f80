"""The field table (issue 22): what each array of each recorded topic holds, in every bag.

One row per topic, array and joint, derived from `topics.FIELDS` and `field_table.SIGNALS`
(whose text is RunData's docstrings); ``halfcar run``'s bags carry it as ``halfcar.fields``;
``halfcar fields [BAG]`` prints the bag's, says when a bag has none, and refuses what is not a
bag; docs/bags.md shows the same table.  (The ``ros2 bag record`` bags of run_graph.sh and the
launch file: tests/test_ros_graphs.py, two namespaces.)
"""

import ast
import csv
import io
import json
from contextlib import redirect_stderr, redirect_stdout
from dataclasses import fields
from pathlib import Path

import numpy as np
import pytest
import yaml
from mcap.reader import make_reader

from halfcar_bags.reader import read_metadata
from halfcar_bags.writer import BagRecorder
from halfcar_bringup.cli import main as cli
from halfcar_bringup.cli.fields_cmd import render
from halfcar_plant import field_table
from halfcar_plant.field_table import (COLUMNS, FIELDS_KEY, SIGNALS, FieldRow, field_rows,
                                       fields_json, parse_fields, record_custom_data)
from halfcar_plant.rundata import RECORD_COLUMNS, RECORD_WIDTH, RunData
from halfcar_plant.topics import FIELDS, TOPICS

ROOT = Path(__file__).resolve().parents[1]
SI_UNITS = {'s', 'm', 'm/s', 'm/s^2', 'rad', 'rad/s', 'rad/s^2', 'N'}
WIDTH = {name: 1 if j is None else j - i for name, i, j in RECORD_COLUMNS}
SHAPE = {name: '(n,)' if j is None else f'(n, {j - i})' for name, i, j in RECORD_COLUMNS}


def halfcar(*argv) -> tuple[int, str, str]:
    out, err = io.StringIO(), io.StringIO()
    with redirect_stdout(out), redirect_stderr(err):
        try:
            status = cli.main([str(a) for a in argv])
        except SystemExit as exc:   # argparse's errors: one line, status 2
            status = exc.code
    return status, out.getvalue(), err.getvalue()


@pytest.fixture(scope='module')
def run_bag(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp('run')
    status, _, err = halfcar('run', '--controller', 'passive', '--road', 'bump',
                             '--duration', '0.05', '--out', out, '--quiet')
    assert status == 0, err
    return out / 'passive_bump'


def set_stored(bag: Path, value: str | None) -> Path:
    """Replace (None: remove) the table in `bag`'s metadata.yaml."""
    meta = bag / 'metadata.yaml'
    doc = yaml.safe_load(meta.read_text())
    custom = doc['rosbag2_bagfile_information']['custom_data']
    if value is None:
        custom.pop(FIELDS_KEY)
    else:
        custom[FIELDS_KEY] = value
    meta.write_text(yaml.safe_dump(doc))
    return bag


# -- the table ------------------------------------------------------------------------------------

def test_every_fields_entry_has_a_row_per_array_and_joint():
    rows = field_rows()
    for topic, f in FIELDS.items():
        got = [(r.array, r.joint, r.field) for r in rows if r.topic == topic]
        assert got == [(a, j, s) for a, s in zip(f.arrays, f.sources) for j in f.names or ('',)]
        assert {r.type for r in rows if r.topic == topic} == {TOPICS[topic]}
    assert [r.topic for r in rows] == [t for t, f in FIELDS.items() for _ in range(f.n_values)]
    assert len(rows) == RECORD_WIDTH - 1   # every recorded value but the stamp, once
    assert len(set((r.topic, r.array, r.joint) for r in rows)) == len(rows)


def test_every_runData_field_has_a_meaning_and_si_units_per_column():
    assert set(SIGNALS) == {f.name for f in fields(RunData)}
    for name, sig in SIGNALS.items():
        assert sig.meaning.strip() and all(u in SI_UNITS for u in sig.units), name
        assert len(sig.units) in (1, WIDTH[name]), name
        assert len(sig.columns) in ((0, 1) if WIDTH[name] == 1 else (WIDTH[name],)), name
        assert all(c.strip() and ',' not in c for c in sig.columns), name
    for r in field_rows():
        assert r.unit in SI_UNITS and r.meaning.startswith(SIGNALS[r.field].meaning), r
    state = {(r.array, r.joint): r.unit for r in field_rows() if r.topic == 'state'}
    assert [state['position', j] for j in FIELDS['state'].names] == ['m', 'rad', 'm', 'm']
    assert [state['velocity', j] for j in FIELDS['state'].names] == ['m/s', 'rad/s', 'm/s', 'm/s']


def rundata_docstrings() -> dict[str, str]:
    """RunData's field docstrings, read from its source (Python keeps none at run time)."""
    tree = ast.parse((ROOT / 'src/halfcar_plant/halfcar_plant/rundata.py').read_text())
    (cls,) = [n for n in tree.body if isinstance(n, ast.ClassDef) and n.name == 'RunData']
    docs = {}
    for a, b in zip(cls.body, cls.body[1:]):
        if isinstance(a, ast.AnnAssign) and isinstance(b, ast.Expr) and isinstance(
                b.value, ast.Constant) and isinstance(b.value.value, str):
            docs[a.target.id] = ' '.join(b.value.value.split())
    return docs


def test_runData_docstrings_are_the_signals_text():
    docs = rundata_docstrings()
    assert set(docs) == set(SIGNALS)
    for name, sig in SIGNALS.items():
        assert docs[name] == f'{sig.doc}, {SHAPE[name]}', name


def test_the_stored_json_is_one_line_without_equals_and_reads_back():
    text = fields_json()
    assert '\n' not in text and '=' not in text   # ros2 bag record --custom-data KEY=VALUE
    assert record_custom_data().split('=') == [FIELDS_KEY, text]
    doc = json.loads(text)
    assert doc['columns'] == list(COLUMNS) == list(FieldRow._fields)
    assert parse_fields(text) == field_rows()


@pytest.mark.parametrize('text', ['not json', '[]', '{"version": 2}',
                                  '{"version": 1, "columns": ["topic"], "rows": []}',
                                  json.dumps({'version': 1, 'columns': list(COLUMNS),
                                              'rows': [['tyre/load', 'x']]})])
def test_a_malformed_stored_table_is_one_error_naming_the_key(text):
    with pytest.raises(ValueError, match=FIELDS_KEY):
        parse_fields(text)


# -- in the bag, and halfcar fields ---------------------------------------------------------------

def test_a_bag_of_halfcar_run_carries_the_table_in_both_places(run_bag):
    meta = read_metadata(run_bag)
    assert meta[FIELDS_KEY] == fields_json()
    assert meta['halfcar.controller'] == 'passive'   # beside the run's own custom data
    with (run_bag / 'passive_bump_0.mcap').open('rb') as f:
        records = {m.name: m.metadata for m in make_reader(f).iter_metadata()}
    assert records['halfcar'][FIELDS_KEY] == fields_json()   # what Foxglove shows


def test_the_writer_stores_its_own_table_over_one_given(tmp_path):
    """A replay copies its source bag's custom data: a stale table there is not kept."""
    rows = np.zeros((3, RECORD_WIDTH))
    rows[:, 0] = [0.0, 1e-3, 2e-3]
    with BagRecorder(tmp_path / 'b', custom_data={FIELDS_KEY: 'stale', 'k': 'v'}) as rec:
        rec.write_block(RunData.from_record(rows))
    assert read_metadata(tmp_path / 'b') == {'k': 'v', FIELDS_KEY: fields_json()}


def test_halfcar_fields_prints_the_bags_table(run_bag):
    status, out, err = halfcar('fields', run_bag)
    assert status == 0 and out == render(field_rows())
    assert err.splitlines() == [f'{run_bag}: the field table stored in the bag']
    lines = out.splitlines()
    assert lines[0].split() == list(COLUMNS)
    tyre = [ln.split(None, 6) for ln in lines if ln.startswith('tyre/load')]
    assert [t[2:6] for t in tyre] == [['position', 'front', 'tyre_deflection', 'm'],
                                      ['position', 'rear', 'tyre_deflection', 'm'],
                                      ['effort', 'front', 'tyre_load', 'N'],
                                      ['effort', 'rear', 'tyre_load', 'N']]
    start = lines[0].index('meaning')   # every column aligned: the meanings start together
    assert [ln[start:] for ln in lines[1:]] == [r.meaning for r in field_rows()]
    assert all(ln[start - 2:start] == '  ' for ln in lines)
    status, out, _ = halfcar('fields', run_bag, '--format', 'csv')
    assert status == 0
    assert [FieldRow(*r) for r in list(csv.reader(io.StringIO(out)))[1:]] == list(field_rows())


def test_the_bags_own_table_is_printed_even_when_it_differs(run_bag, tmp_path):
    bag = tmp_path / 'b'
    bag.mkdir()
    for f in run_bag.iterdir():
        (bag / f.name).write_bytes(f.read_bytes())
    rows = list(field_rows())
    rows[0] = rows[0]._replace(meaning='height of the road, as an older halfcar said')
    set_stored(bag, fields_json(tuple(rows)))
    status, out, err = halfcar('fields', bag, '--format', 'md')
    assert status == 0 and out == render(tuple(rows), 'md')
    assert 'height of the road, as an older halfcar said' in out
    assert err.splitlines() == [f"{bag}: the field table stored in the bag (it differs from "
                                "this halfcar's)"]
    (bag / 'metadata.yaml').unlink()   # a killed run: from the MCAP file's first record
    status, out, err = halfcar('fields', bag)
    assert status == 0 and out == render(field_rows())
    assert err.strip().endswith('the field table stored in the bag')


def test_an_old_bag_without_the_table_says_so_in_one_line(run_bag, tmp_path):
    bag = tmp_path / 'old'
    bag.mkdir()
    for f in run_bag.iterdir():
        (bag / f.name).write_bytes(f.read_bytes())
    set_stored(bag, None)
    status, out, err = halfcar('fields', bag)
    assert status == 0 and out == render(field_rows())
    (line,) = err.splitlines()
    assert line.startswith(f'{bag}: no field table in the bag') and 'current table' in line


def test_what_is_not_a_bag_is_one_line_and_exit_2(tmp_path, run_bag):
    text = tmp_path / 'notes.txt'
    text.write_text('not a bag\n')
    (tmp_path / 'empty').mkdir()
    broken = tmp_path / 'broken'
    broken.mkdir()
    for f in run_bag.iterdir():
        (broken / f.name).write_bytes(f.read_bytes())
    set_stored(broken, '{"version": 1, "rows": []}')
    for path, why in ((tmp_path / 'nowhere', 'no such bag'), (text, 'not an MCAP file'),
                      (tmp_path / 'empty', 'not a bag'), (broken, f'{FIELDS_KEY}: expected')):
        status, out, err = halfcar('fields', path)
        assert status == 2 and out == '', path
        (line,) = err.splitlines()
        assert line.startswith(f'halfcar: error: {path}') and why in line, line
    status, _, err = halfcar('fields', '--format', 'xml')
    assert status == 2 and len(err.splitlines()) == 1 and "'md'" in err


def test_without_a_bag_it_prints_the_current_table():
    status, out, err = halfcar('fields', '--format', 'md')
    assert status == 0 and err == '' and out == render(field_rows(), 'md')


# -- the docs and the recorders -------------------------------------------------------------------

def test_docs_show_the_table_the_function_gives():
    text = (ROOT / 'docs/bags.md').read_text()
    table = render(field_rows(), 'md')
    assert table in text, 'docs/bags.md: paste `halfcar fields --format md` again'
    assert text.count(table.splitlines()[0]) == 1   # and no second, older copy


def test_the_ros2_bag_record_wrappers_store_the_same_key():
    script = (ROOT / 'src/halfcar_bringup/scripts/run_graph.sh').read_text()
    # both take KEY=VALUE from the one function: no second copy of the key to drift
    assert 'from halfcar_plant.field_table import record_custom_data as d; print(d())' in script
    assert '--custom-data "$fields_data"' in script
    record = (ROOT / 'src/halfcar_bringup/halfcar_bringup/record.py').read_text()
    assert "'--custom-data', record_custom_data()," in ' '.join(record.split())
    assert field_table.FIELDS_KEY == 'halfcar.fields'   # what older tools look up
