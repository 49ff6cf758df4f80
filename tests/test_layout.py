"""The Foxglove layout: every series resolves in a bag of ``halfcar run``, in the SDK format."""

import json
from numbers import Real

import pytest
from mcap.reader import make_reader
from rosbags.typesys import Stores, get_typestore

from halfcar_bringup.report import foxglove as layout


@pytest.fixture(scope='module')
def bag(tmp_path_factory):
    from halfcar_bringup.cli.main import main

    out = tmp_path_factory.mktemp('layout')
    assert main(['run', '--controller', 'mfaflc', '--road', 'bump', '--duration', '0.2',
                 '--out', str(out), '--quiet', '--set', 'plant_node.sprung_mass=550',
                 '--set', 'plant_node.deflection_limit=0.08']) == 0
    return out / 'mfaflc_bump'


def first_messages(bag):
    """topic -> first decoded message, from the bag's MCAP file with mcap's own reader."""
    ts = get_typestore(Stores.ROS2_JAZZY)
    found = {}
    with open(next(bag.glob('*.mcap')), 'rb') as f:
        for schema, channel, message in make_reader(f).iter_messages():
            if channel.topic not in found:
                found[channel.topic] = ts.deserialize_cdr(message.data, schema.name)
    return found


def resolve(msg, parts):
    value = msg
    for p in parts:
        value = value[p] if isinstance(p, int) else getattr(value, p)
    return value


def test_shipped_layout_is_the_nominal_build_and_covers_every_quantity():
    shipped = json.loads(layout.LAYOUT_FILE.read_text(encoding='utf-8'))
    assert shipped == layout.build_layout()
    paths = layout.series_paths(shipped)
    topics = {layout.split_path(p)[0] for p in paths}
    assert topics == {'/halfcar/road/profile', '/halfcar/body/accel', '/halfcar/state',
                      '/halfcar/suspension/deflection', '/halfcar/tyre/load',
                      '/halfcar/actuator/force'}
    assert len(paths) == 11


@pytest.mark.parametrize('which', ['shipped', 'bag copy'])
def test_every_topic_and_field_path_resolves_in_a_bag(bag, which):
    path = layout.LAYOUT_FILE if which == 'shipped' else bag / layout.BAG_LAYOUT_NAME
    paths = layout.series_paths(json.loads(path.read_text(encoding='utf-8')))
    messages = first_messages(bag)
    for p in paths:
        topic, parts = layout.split_path(p)
        assert topic in messages, f'{p}: no topic {topic} in the bag'
        value = resolve(messages[topic], parts)
        assert isinstance(value, Real) and not isinstance(value, bool), f'{p}: {value!r}'


def test_bag_copy_carries_the_runs_limits(bag):
    copy = json.loads((bag / layout.BAG_LAYOUT_NAME).read_text(encoding='utf-8'))
    plots = {p['title']: p['config'] for row in copy['content']['items']
             for p in (i['content'] for i in row['content']['items'])}
    deflection = next(c for t, c in plots.items() if t.startswith('Suspension deflection'))
    assert (deflection['minYValue'], deflection['maxYValue']) == (-0.08, 0.08)
    tyre = next(c for t, c in plots.items() if t.startswith('Dynamic tyre load'))
    static_rear = 9.8 * (1.5 * 550 / 3.0 + 30)   # SPEC 7, M = 550 kg, a = b
    assert tyre['maxYValue'] == pytest.approx(static_rear)


def test_layout_is_the_foxglove_sdk_layout_format():
    fl = pytest.importorskip('foxglove.layouts')

    def series(s):
        return fl.PlotSeries(value=s['value'], label=s['label'], enabled=s['enabled'],
                             timestamp_method=s['timestampMethod'])

    def panel(p):
        c = p['config']
        return fl.PlotPanel(title=p['title'], config=fl.PlotConfig(
            paths=[series(s) for s in c['paths']], show_legend=c['showLegend'],
            legend_display=c['legendDisplay'], y_axis_label=c['yAxisLabel'],
            is_synced=c['isSynced'], x_axis_val=c['xAxisVal'],
            min_y_value=c.get('minYValue'), max_y_value=c.get('maxYValue')))

    def node(n):
        if n['type'] == 'split':
            return fl.SplitContainer(direction=n['direction'], items=[
                fl.SplitItem(proportion=i['proportion'], content=node(i['content']))
                for i in n['items']])
        return panel(n)

    ours = layout.build_layout()
    sdk = json.loads(fl.Layout(content=node(ours['content'])).to_json())
    assert sdk == ours


def test_a_malformed_path_is_named():
    with pytest.raises(ValueError, match="'halfcar' is not a topic.field message path"):
        layout.split_path('halfcar')
