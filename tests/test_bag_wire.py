"""halfcar_bags.frozen's tables are rosbags' output, and writing a bag does not need rosbags."""

from __future__ import annotations

import subprocess
import sys

from halfcar_bags import frozen as bag_wire
from halfcar_bags import messages as bag_layout
from halfcar_bags import refreeze


def test_tables_equal_rosbags():
    assert set(bag_wire.DEFINITIONS) == set(bag_layout.TOPICS.values())
    for msgtype, frozen in bag_wire.DEFINITIONS.items():
        assert frozen == bag_layout.reference_definition(msgtype), msgtype
    assert list(bag_wire.SENTINEL_PAYLOADS) == list(bag_layout.TOPICS)
    for topic, payload in bag_wire.SENTINEL_PAYLOADS.items():
        assert payload == bag_layout.sentinel_payload(topic), topic


def test_the_module_is_what_render_writes():
    source = open(bag_wire.__file__).read()
    assert refreeze.render() == source, 'run: python -m halfcar_bags.refreeze'


def test_recording_a_bag_does_not_import_rosbags(tmp_path):
    code = ('import sys; from halfcar_bringup.run.runner import Sinks, run; '
            'from halfcar_bringup.run.spec import RunSpec; from pathlib import Path; '
            'run(RunSpec.from_sources("pid", "bump", 0.2), '
            f'Sinks(bag=Path({str(tmp_path / "b")!r}))); '
            'print(sorted(m for m in sys.modules if m.startswith("rosbags")))')
    out = subprocess.run([sys.executable, '-c', code], capture_output=True, text=True,
                         check=True, timeout=300).stdout
    assert out.strip() == '[]'
    assert (tmp_path / 'b' / 'b_0.mcap').stat().st_size > 0
