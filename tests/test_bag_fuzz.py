"""Seeded corruptions of a real bag: each a clean one-line error or correct data (issue 11).

Bit flips, truncations and zeroed runs in the chunks, the summary, the footer,
the header and metadata.yaml. Each case must end, within a second of CPU time
(wall time under 10 s: a hang), in either a
`BagError` (one line, naming the bag) or data whose every sample equals the
recording's sample at the same stamp, with a `BagWarning` whenever samples
are missing. Any other exception fails the test with its traceback.
"""

from __future__ import annotations

import time
import warnings
from dataclasses import fields

import numpy as np
import pytest
from mcap.reader import make_reader

from halfcar_bags.messages import BagError, BagWarning
from halfcar_bags.reader import read_bag, read_metadata
from halfcar_bags.writer import BagRecorder
from halfcar_bringup.run.graph import run_graph
from halfcar_plant.rundata import RunBuffer, RunData
from halfcar_controller.base import PassiveController
from halfcar_plant.model import VehicleParams
from halfcar_plant.plant import Plant
from road_profile.shapes import SineRoad

N_CASES = 520


class _Tee:
    def __init__(self, *sinks):
        self.sinks = sinks

    def record(self, *args):
        for s in self.sinks:
            s.record(*args)


@pytest.fixture(scope='module')
def bag(tmp_path_factory):
    path = tmp_path_factory.mktemp('fuzz') / 'ref'
    buf = RunBuffer()
    with BagRecorder(path, custom_data={'halfcar.road': 'sine'}, chunk_size=24 * 1024) as rec:
        run_graph(SineRoad(), Plant(VehicleParams()), PassiveController(), 0.3, _Tee(rec, buf))
    mcap = (path / 'ref_0.mcap').read_bytes()
    meta = (path / 'metadata.yaml').read_bytes()
    with (path / 'ref_0.mcap').open('rb') as f:
        summary = make_reader(f).get_summary()
    chunks = [(c.chunk_start_offset, c.chunk_start_offset + c.chunk_length)
              for c in summary.chunk_indexes]
    return buf.data(), mcap, meta, chunks


def _regions(mcap: bytes, chunks):
    """Named byte ranges of the MCAP file to aim at."""
    summary_start = int.from_bytes(mcap[-37 + 9:-37 + 17], 'little')
    return {
        'header': (0, chunks[0][0]),
        'chunks': (chunks[0][0], chunks[-1][1]),
        'summary': (summary_start, len(mcap) - 37),
        'footer': (len(mcap) - 37, len(mcap)),
        'anywhere': (0, len(mcap)),
    }


def _corrupt(rng, mcap: bytes, meta: bytes, regions):
    """One seeded corruption: (new mcap bytes, new metadata.yaml bytes, label)."""
    kind = rng.choice(['flip', 'flip', 'zero', 'truncate', 'meta'])
    if kind == 'meta':
        data = bytearray(meta)
        if rng.random() < 0.3:
            return mcap, bytes(data[:rng.integers(0, len(data))]), 'meta-truncate'
        for _ in range(rng.integers(1, 4)):
            i = rng.integers(0, len(data))
            data[i] ^= 1 << rng.integers(0, 8)
        return mcap, bytes(data), 'meta-flip'
    if kind == 'truncate':
        return mcap[:rng.integers(0, len(mcap))], meta, 'truncate'
    where = rng.choice(list(regions))
    lo, hi = regions[where]
    data = bytearray(mcap)
    if kind == 'flip':
        for _ in range(rng.integers(1, 9)):
            i = rng.integers(lo, hi)
            data[i] ^= 1 << rng.integers(0, 8)
    else:
        i = rng.integers(lo, hi)
        n = int(rng.integers(1, 513))
        data[i:i + n] = bytes(len(data[i:i + n]))
    return bytes(data), meta, f'{kind}-{where}'


def _check_correct(run: RunData, ref: RunData, label):
    ns = np.round(run.t * 1e9).astype(np.int64)
    ref_ns = np.round(ref.t * 1e9).astype(np.int64)
    idx = np.searchsorted(ref_ns, ns)
    assert np.all(idx < len(ref_ns)) and np.array_equal(ref_ns[idx], ns), label
    for f in fields(RunData):
        if f.name != 't':
            np.testing.assert_array_equal(getattr(run, f.name), getattr(ref, f.name)[idx],
                                          err_msg=f'{label}: {f.name}')


def test_fuzzed_bags_fail_cleanly_or_read_correctly(bag, tmp_path):
    ref, mcap, meta, chunks = bag
    regions = _regions(mcap, chunks)
    rng = np.random.default_rng(20261216)
    outcomes: dict[str, int] = {}
    slowest = 0.0
    for case in range(N_CASES):
        data, yml, label = _corrupt(rng, mcap, meta, regions)
        d = tmp_path / f'case{case:03d}'
        d.mkdir()
        (d / 'ref_0.mcap').write_bytes(data)
        (d / 'metadata.yaml').write_bytes(yml)
        t0, wall0 = time.process_time(), time.perf_counter()
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter('always')
            try:
                run = read_bag(d)
                if label.startswith('meta'):
                    read_metadata(d)
            except BagError as err:
                msg = str(err)
                assert '\n' not in msg and str(d) in msg, (label, msg)
                outcome = 'error'
            else:
                _check_correct(run, ref, label)
                texts = [str(w.message) for w in caught if issubclass(w.category, BagWarning)]
                assert all('\n' not in t for t in texts), (label, texts)
                if len(run) < len(ref):
                    assert texts, (label, len(run))
                    outcome = 'partial'
                else:
                    outcome = 'warned' if texts else 'intact'
        cpu, wall = time.process_time() - t0, time.perf_counter() - wall0
        slowest = max(slowest, cpu)
        assert cpu < 1.0 and wall < 10.0, (label, cpu, wall)  # CPU: other jobs share the cores
        outcomes[outcome] = outcomes.get(outcome, 0) + 1
        for p in d.iterdir():
            p.unlink()
        d.rmdir()
    print(outcomes, f'slowest {slowest:.3f} s')
    assert sum(outcomes.values()) == N_CASES
    # the mix shows the corruptions bite: some errors, some partial reads with a warning
    assert outcomes.get('error', 0) > 20 and outcomes.get('partial', 0) > 50, outcomes
