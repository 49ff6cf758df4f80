"""The recorder serialises a block straight into the chunk buffer: the bytes are rosbags'."""

from __future__ import annotations

from dataclasses import fields

import numpy as np
from mcap.reader import make_reader

from halfcar_bags import messages as bagio
from halfcar_bags.writer import BagRecorder
from halfcar_plant.rundata import RunData


def _random_block(rng, ns):
    shapes = {'t': (len(ns),), 'heave_acc': (len(ns),), 'pitch_acc': (len(ns),),
              'position': (len(ns), 4), 'velocity': (len(ns), 4)}
    block = RunData(**{f.name: rng.normal(size=shapes.get(f.name, (len(ns), 2)))
                       * 10.0 ** rng.integers(-6, 6, shapes.get(f.name, (len(ns), 2)))
                       for f in fields(RunData)})
    block.t = ns / 1e9
    return block


def test_payloads_of_random_values_equal_the_serializer_across_chunks(tmp_path, topic_rows):
    """Random values and awkward stamps, chunks small enough that both buffers are reused."""
    rng = np.random.default_rng(11)
    ns = np.concatenate([[0, 999_999_999, 1_000_000_000, 12_345_678_901],
                         12_345_678_901 + 1_000_000 * np.arange(1, 300)])
    block = _random_block(rng, ns)
    with BagRecorder(tmp_path / 'b', chunk_size=8 * 1024) as rec:
        rec.write_block(block)
    rows = topic_rows(block)
    seen = {rel: 0 for rel in bagio.TOPICS}
    with (tmp_path / 'b' / 'b_0.mcap').open('rb') as f:
        reader = make_reader(f, validate_crcs=True)
        assert reader.get_summary().statistics.chunk_count > 10
        for _, channel, message in reader.iter_messages(log_time_order=False):
            rel = channel.topic.removeprefix('/halfcar/')
            k = seen[rel]
            assert message.log_time == message.publish_time == ns[k]
            assert message.data == bagio.serialize(rel, int(ns[k]), rows[rel][k]), (rel, k)
            seen[rel] += 1
    assert set(seen.values()) == {len(ns)}


def test_the_fast_crc_is_zlibs_crc32():
    import zlib

    from halfcar_bags.chunks import crc32

    data = np.random.default_rng(2).integers(0, 256, 100_003, dtype=np.uint8).tobytes()
    assert crc32(data) == zlib.crc32(data)
    assert crc32(data[5000:], crc32(data[:5000])) == zlib.crc32(data)


def test_writeback_is_started_for_a_written_range(tmp_path):
    import sys

    from halfcar_bags.bagfile import start_writeback

    with (tmp_path / 'f').open('wb') as f:
        f.write(b'x' * 10000)
        f.flush()
        assert start_writeback(f.fileno(), 0, 0) is False  # nothing to write
        assert start_writeback(f.fileno(), 0, 10000) is sys.platform.startswith('linux')
