"""The reader's fast paths (issue 8, metrics of a long bag): each refuses what it cannot read.

`StepLayout.read` checks the constant bytes of a chunk word by word and the
stamps of the seven topics as one word each; `McapScan.chunks` decompresses
ahead in a worker thread. Neither may change what is read or what damage is
reported.
"""

from __future__ import annotations

import warnings
from dataclasses import fields

import numpy as np
import pytest
from mcap.reader import make_reader

from halfcar_bags import reader as bag_reader
from halfcar_bags.messages import TOPICS, BagWarning, StepLayout
from halfcar_bags.writer import BagRecorder
from halfcar_bags.scan import McapScan
from halfcar_plant.rundata import RunData


def _block(n: int, seed: int = 0) -> RunData:
    rng = np.random.default_rng(seed)
    cols = {}
    for f in fields(RunData):
        if f.name != 't':
            width = {'position': 4, 'velocity': 4, 'heave_acc': 1, 'pitch_acc': 1}.get(f.name, 2)
            shape = (n,) if width == 1 else (n, width)
            cols[f.name] = rng.normal(size=shape)
    return RunData(t=np.arange(n) * 1_000_000 / 1e9, **cols)   # as stamps read back


@pytest.mark.parametrize('n', [1, 7, 64])
def test_step_layout_reads_what_it_filled_and_refuses_any_changed_constant(n):
    lay = StepLayout({rel: i + 3 for i, rel in enumerate(TOPICS)})
    block = _block(n)
    arr, ns = lay.fill(block)
    data = arr.view(np.uint8).reshape(-1).copy()
    assert len(data) % 8 or n == 64   # both a ragged tail and whole words are met
    got_ns, got = lay.read(data)
    np.testing.assert_array_equal(got_ns, ns)
    for f in fields(RunData):
        np.testing.assert_array_equal(getattr(got, f.name), getattr(block, f.name), f.name)
    const = np.flatnonzero(np.tile(lay.const, n))
    rng = np.random.default_rng(1)
    picks = np.unique(np.concatenate([const[:40], const[-40:],
                                      rng.choice(const, 200, replace=n * lay.size < 200)]))
    for at in picks:   # the first, the last and a sample
        bad = data.copy()
        bad[at] ^= 0x01
        assert lay.read(bad) is None, f'constant byte {at} changed and read'
    variable = np.flatnonzero(~np.tile(lay.const, n))
    value = variable[-1]   # a byte of the last value of the last step
    ok = data.copy()
    ok[value] ^= 0x01
    assert lay.read(ok) is not None


def test_step_layout_refuses_a_topic_whose_stamp_differs():
    lay = StepLayout({rel: i + 1 for i, rel in enumerate(TOPICS)})
    arr, _ = lay.fill(_block(20))
    for k in (1, len(TOPICS) - 1):
        for field in (f'sec{k}', f'nsec{k}'):
            bad = arr.copy()
            bad[field][13] += 1
            assert lay.read(bad.view(np.uint8).reshape(-1)) is None, field


def _scan_all(path, lookahead, monkeypatch):
    monkeypatch.setattr(McapScan, 'LOOKAHEAD', lookahead)
    scan = McapScan(path)
    chunks = [(c.offset, c.data.tobytes(), {k: v.tolist() for k, v in c.messages.items()})
              for c in scan.chunks()]
    return chunks, list(scan.damage), scan.closed


def test_lookahead_reads_and_reports_as_one_chunk_at_a_time(tmp_path, monkeypatch):
    bag = tmp_path / 'run'
    with BagRecorder(bag, chunk_size=16 * 1024) as rec:
        rec.write_block(_block(4000))
    file = bag / 'run_0.mcap'
    with file.open('rb') as f:
        chunks = make_reader(f).get_summary().chunk_indexes
    assert len(chunks) > 12
    data = bytearray(file.read_bytes())
    for victim in (chunks[2], chunks[3], chunks[9]):   # CRC failures, two in a row
        data[victim.chunk_start_offset + victim.chunk_length // 2] ^= 0x10
    cut = chunks[-2].chunk_start_offset + 100          # and a file cut inside a chunk
    file.write_bytes(bytes(data[:cut]))
    one, damage_one, closed_one = _scan_all(file, 0, monkeypatch)
    ahead, damage_ahead, closed_ahead = _scan_all(file, 4, monkeypatch)
    assert ahead == one and not closed_one and not closed_ahead
    assert damage_ahead == damage_one
    assert [o for o, _ in damage_one[:3]] == [chunks[i].chunk_start_offset for i in (2, 3, 9)]
    assert 'cut short' in damage_one[-1][1] or 'lost' in damage_one[-1][1]
    with warnings.catch_warnings(record=True) as seen:
        warnings.simplefilter('always')
        run = bag_reader.read_bag(bag)
    assert len(run) < 4000 and any(issubclass(w.category, BagWarning) for w in seen)


def test_a_reader_that_stops_early_leaves_no_worker_running(tmp_path):
    import threading

    bag = tmp_path / 'run'
    with BagRecorder(bag, chunk_size=16 * 1024) as rec:
        rec.write_block(_block(3000))
    gen = McapScan(bag / 'run_0.mcap').chunks()
    next(gen)
    gen.close()
    assert not [t for t in threading.enumerate() if t.name.startswith('mcap-inflate')]
