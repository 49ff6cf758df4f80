"""The batched core (`runner.run_batch`, `graph.run_graphs`): each vehicle of a batch is its
single run, bit for bit, whatever else is in the batch."""

from __future__ import annotations

import contextlib
import json
import math
import os
import subprocess
import sys
import textwrap
from dataclasses import fields

import numpy as np
import pytest

from halfcar_bags.reader import read_bag
from halfcar_controller import registry
from halfcar_plant import jit
from halfcar_plant.rundata import RunBuffer, RunData

from halfcar_bringup.run import graph, runner
from halfcar_bringup.run.graph import Lane, run_graphs
from halfcar_bringup.run.executors import LocalExecutor
from halfcar_bringup.run.runner import Sinks, batches, run, run_batch, run_batches
from halfcar_bringup.run.spec import RunSpec

ROADS = ('bump', 'sine', 'random')


def random_specs(rng, count: int) -> list[RunSpec]:
    """`count` specs over every registered controller, road, vehicle, seed and length."""
    names = sorted(registry.CONTROLLERS)
    specs = []
    for i in range(count):
        plant = {'sprung_mass': float(rng.uniform(450, 550)),
                 'unsprung_mass': [float(rng.uniform(27, 33)), float(rng.uniform(27, 33))]}
        road = {'seed': int(rng.integers(0, 1000)), 'speed': float(rng.uniform(5, 20))}
        specs.append(RunSpec.from_sources(names[i % len(names)], ROADS[int(rng.integers(3))],
                                          float(rng.choice([0.2, 0.35, 0.5])),
                                          plant=plant, road_params=road))
    return specs


def assert_same_metrics(got: dict, want: dict) -> None:
    """Every metric of `want` in `got`, the same bits (NaN where `want` has NaN)."""
    assert got.keys() == want.keys()
    for k, v in want.items():
        assert got[k] == v or (math.isnan(v) and math.isnan(got[k])), k


def assert_same_run(got, want) -> None:
    for f in fields(RunData):
        np.testing.assert_array_equal(getattr(got.data, f.name), getattr(want.data, f.name),
                                      err_msg=f.name)
    assert_same_metrics(got.metrics, want.metrics)
    assert got.stats.steps == want.stats.steps == got.spec.steps


class Blow:
    """A road whose front height turns NaN at step 123."""

    def __init__(self, road):
        self.road = road

    def sample_block(self, k0, n, dt):
        out = self.road.sample_block(k0, n, dt)
        if 0 <= 123 - k0 < n:
            out[123 - k0, 0] = math.nan
        return out


def test_each_vehicle_of_a_mixed_batch_is_its_single_run_bit_for_bit():
    """Random specs of every controller (several of each kind, different lengths) in one
    batch: samples and metrics equal their runs alone, bit for bit (the reassociated GL sum
    of MFAFLC too: the batch calls the same compiled kernel per vehicle)."""
    specs = random_specs(np.random.default_rng(20), 3 * len(registry.CONTROLLERS))
    batch = run_batch(specs, [Sinks(keep_data=True)] * len(specs))
    assert [r.spec for r in batch] == specs
    for spec, got in zip(specs, batch):
        assert_same_run(got, run(spec, Sinks(keep_data=True)))
    peaks = {r.metrics['heave_acc_peak_mps2'] for r in batch}
    assert len(peaks) == len(batch)   # the vehicles did differ


def test_a_batch_of_one_kind_runs_in_slices_and_gives_the_same_bits(monkeypatch):
    """More vehicles than one compiled call takes: the slices give the same samples."""
    monkeypatch.setattr(graph, 'CALL_VEHICLE_STEPS', 600)   # two 300-step vehicles a call
    calls = []
    inner = graph.run_block
    monkeypatch.setattr(graph, 'run_block', lambda *a: calls.append(a[8].size) or inner(*a))
    specs = [RunSpec.from_sources('mfaflc', 'random', 0.3, road_params={'seed': s})
             for s in range(5)]
    batch = run_batch(specs, [Sinks(keep_data=True)] * 5)
    assert calls == [2, 2, 1]
    for spec, got in zip(specs, batch):
        assert_same_run(got, run(spec, Sinks(keep_data=True)))


class _NoKernel:
    """A registry controller seen only through ``update`` (as one with no compiled law)."""

    def __init__(self, inner):
        self.inner = inner
        self.force_limit = inner.force_limit

    def update(self, t, meas, dt):
        return self.inner.update(t, meas, dt)


def _lanes(specs, wrap=lambda c: c, road=lambda r: r):
    lanes, bufs = [], []
    for spec in specs:
        r, p, c = spec.build()
        bufs.append(RunBuffer())
        lanes.append(Lane(road(r), p, wrap(c), spec.steps, [bufs[-1]], spec.command_timeout))
    return lanes, bufs


def test_lanes_without_kernels_run_one_at_a_time_beside_the_compiled_ones():
    """A controller without ``kernel_args`` goes through the Python path, in the same batch
    as compiled lanes: the same bits as the compiled run of the same controller."""
    specs = [RunSpec.from_sources(c, 'sine', 0.1) for c in ('pid', 'mfaflc')]
    plain, want = _lanes(specs)
    slow, got = _lanes(specs, wrap=_NoKernel)
    stats = run_graphs([slow[0], plain[0], slow[1], plain[1]])
    assert [s.steps for s in stats] == [100] * 4
    for a, b in zip(got, want):
        np.testing.assert_array_equal(a.data().position, b.data().position)
        np.testing.assert_array_equal(a.data().force, b.data().force)


def test_a_vehicle_that_goes_non_finite_stops_alone():
    """One vehicle's road turns NaN at step 123: it stops there with its line; the others
    run to the end with their own samples."""
    specs = [RunSpec.from_sources('ipid', 'random', 0.4, road_params={'seed': s})
             for s in range(3)]
    ref, ref_bufs = _lanes(specs)
    run_graphs(ref)

    lanes, bufs = _lanes(specs)
    lanes[1].road = Blow(lanes[1].road)
    stats = run_graphs(lanes, block_steps=100)
    assert stats[1].steps == 123 and 't = 0.123000 s' in stats[1].nonfinite
    assert [stats[0].steps, stats[2].steps] == [400, 400]
    assert stats[0].nonfinite is None and stats[2].nonfinite is None
    for j in (0, 2):
        np.testing.assert_array_equal(bufs[j].data().force, ref_bufs[j].data().force)
    np.testing.assert_array_equal(bufs[1].data().force, ref_bufs[1].data().force[:123])


def _metrics_lanes(specs, second_sink: bool):
    """Lanes of `specs` as `run_batch` wires them: the metrics accumulator as the one sink,
    and with `second_sink` a `RunBuffer` too (which needs the blocks: the metrics then come
    from them)."""
    vehicles = [runner._Vehicle(spec, Sinks(keep_data=second_sink)) for spec in specs]
    for v in vehicles:
        v.open(contextlib.ExitStack())   # no bag, no progress: nothing to close
    return [v.lane for v in vehicles]


def test_a_studys_metrics_are_taken_inside_the_loop_with_the_same_bits(monkeypatch):
    """A vehicle whose one sink is its metrics accumulator has its statistics taken inside
    the compiled call (`run_block`'s `win`, `window_pass.rows_pass`), `FUSED_ROWS` rows at a
    time: every metric equals that of the same run with its blocks delivered, bit for bit.
    Random specs of every controller on the random road, parts of 37 rows (not a
    divisor of any length), calls of a few vehicles, lengths that end in different calls (a
    vehicle held while the others go on), and a vehicle that goes non-finite at step 123."""
    monkeypatch.setattr(graph, 'FUSED_ROWS', 37)
    monkeypatch.setattr(graph, 'CALL_VEHICLE_STEPS', 1200)   # at most 3 vehicles a call
    fused = []
    inner = graph.run_block
    monkeypatch.setattr(graph, 'run_block', lambda *a: fused.append(a[-1] is not None) or inner(*a))
    rng = np.random.default_rng(37)
    specs = [RunSpec.from_sources(name, 'random', float(rng.choice([0.2, 0.35, 0.5])),
                                  plant={'sprung_mass': float(rng.uniform(450, 550))},
                                  road_params={'seed': int(rng.integers(0, 1000)),
                                               'speed': float(rng.uniform(5, 20))})
             for name in sorted(registry.CONTROLLERS) for _ in range(2)]

    runs = {}
    for second in (False, True):
        lanes = _metrics_lanes(specs, second)
        lanes[1].road = Blow(lanes[1].road)
        fused.clear()
        stats = run_graphs(lanes, block_steps=300)
        runs[second] = (stats, [lane.sinks[0].result() for lane in lanes], list(fused))
    (stats, got, calls), (ref_stats, want, ref_calls) = runs[False], runs[True]
    assert calls and all(calls) and not any(ref_calls)
    assert stats[1].steps == ref_stats[1].steps == 123 and stats[1].nonfinite
    for a, b, spec in zip(stats, ref_stats, specs):
        assert (a.steps, a.nonfinite) == (b.steps, b.nonfinite), spec.controller
    for g, w in zip(got, want):
        assert_same_metrics(g, w)


def test_a_stop_marks_every_unfinished_vehicle_interrupted():
    """`should_stop` turning true between calls ends the batch: every vehicle interrupted,
    each with the same whole number of blocks, none run past it."""
    specs = [RunSpec.from_sources('pid', 'random', 3.0, road_params={'seed': s})
             for s in range(4)]
    polls = []
    results = run_batch(specs, [Sinks(keep_data=True)] * 4,   # 1000-step blocks, one call each
                        should_stop=lambda: polls.append(1) or len(polls) > 2)
    assert all(r.stats.interrupted for r in results)
    assert [r.stats.steps for r in results] == [2000] * 4
    assert [len(r.data) for r in results] == [2000] * 4


def test_a_run_stopped_before_its_first_step_is_interrupted_not_failed(tmp_path):
    """Ctrl-C before the first block: a result with no samples, marked interrupted, whose
    exit status is the signal's (130), its bag closed and readable; it used to raise "the run
    recorded no samples" (exit 2)."""
    from halfcar_bringup.run.outcome import finish

    class Stopped:
        status = 130

    result = run(RunSpec.from_sources('pid', 'bump', 1.0), Sinks(bag=tmp_path / 'b'),
                 should_stop=lambda: True)
    assert result.stats.interrupted and result.stats.steps == 0
    assert finish(result.stats, result.metrics, result.bag, Stopped()) == 130
    assert len(read_bag(tmp_path / 'b')) == 0


def test_run_batch_refuses_sinks_that_do_not_match_the_specs():
    spec = RunSpec.from_sources('passive', 'bump', 0.01)
    with pytest.raises(ValueError, match='2 Sinks for 1 specs'):
        run_batch([spec], [Sinks(), Sinks()])


def test_each_vehicle_of_a_batch_may_record_its_own_bag(tmp_path):
    """Bags optional per vehicle: the recorded one holds the samples of its run alone."""
    specs = [RunSpec.from_sources('mfaflc', 'bump', 0.2, road_params={'bump_height': h})
             for h in (0.03, 0.05)]
    run_batch(specs, [Sinks(), Sinks(bag=tmp_path / 'b')])
    run(specs[1], Sinks(bag=tmp_path / 'alone'))
    assert sorted(p.name for p in tmp_path.iterdir()) == ['alone', 'b']
    got, want = read_bag(tmp_path / 'b'), read_bag(tmp_path / 'alone')
    for f in fields(RunData):
        np.testing.assert_array_equal(getattr(got, f.name), getattr(want, f.name), f.name)
    assert len(got) == 200


METRIC_KEYS = ('heave_acc_rms_mps2', 'heave_acc_wk_rms_mps2', 'pitch_acc_peak_radps2',
               'deflection_peak_m_front', 'tyre_load_ratio_rear', 'force_ratio',
               'heave_acc_fft_peak_mps2')
"""Metrics of every statistic `window_pass` keeps (sums, filters, peaks, copies)."""


@pytest.mark.skipif(not jit.COMPILED, reason='numba not importable or disabled here')
def test_the_batched_loop_runs_uncompiled_with_the_same_numbers():
    """NUMBA_DISABLE_JIT=1: the batched loop's Python source gives the compiled batch's
    samples (the passive and PID bits exactly; MFAFLC's reassociated sum to 1e-12), and a
    study's metrics taken inside the loop the same way."""
    code = textwrap.dedent('''
        import json
        import numpy as np
        from halfcar_bringup.run.runner import Sinks, run_batch
        from halfcar_bringup.run.spec import RunSpec
        specs = [RunSpec.from_sources(c, 'random', 0.05, road_params={'seed': s})
                 for c in ('passive', 'pid', 'mfaflc') for s in (1, 2)]
        out = run_batch(specs, [Sinks(keep_data=True)] * len(specs))
        study = run_batch([RunSpec.from_sources(c, 'random', 2.5)   # metrics only: taken
                           for c in ('passive', 'pid', 'mfaflc')])   # inside the loop
        print(json.dumps([np.column_stack([r.data.force, r.data.position]).tolist() for r in out]))
        print(json.dumps([[r.metrics[k] for k in KEYS] for r in study]))
    ''').replace('KEYS', repr(METRIC_KEYS))
    env = dict(os.environ, NUMBA_DISABLE_JIT='1')
    res = subprocess.run([sys.executable, '-c', code], env=env, capture_output=True, text=True,
                         timeout=600)
    assert res.returncode == 0, res.stderr[-2000:]
    ref, ref_metrics = (json.loads(line) for line in res.stdout.splitlines()[-2:])
    specs = [RunSpec.from_sources(c, 'random', 0.05, road_params={'seed': s})
             for c in ('passive', 'pid', 'mfaflc') for s in (1, 2)]
    got = run_batch(specs, [Sinks(keep_data=True)] * len(specs))
    study = [RunSpec.from_sources(c, 'random', 2.5) for c in ('passive', 'pid', 'mfaflc')]
    for spec, want, r in zip(study, ref_metrics, run_batch(study)):
        have = [r.metrics[k] for k in METRIC_KEYS]
        if spec.controller == 'mfaflc':
            np.testing.assert_allclose(have, want, rtol=1e-12, atol=0)
        else:
            np.testing.assert_array_equal(have, want, err_msg=spec.controller)
    for i, r in enumerate(got):
        a = np.asarray(ref[i], dtype=float)
        b = np.column_stack([r.data.force, r.data.position])
        if specs[i].controller == 'mfaflc':
            scale = np.maximum(np.abs(a).max(axis=0), 1e-300)
            assert (np.abs(a - b) / scale).max() <= 1e-12
        else:
            np.testing.assert_array_equal(a, b)


def test_batches_group_by_controller_and_size_keeping_order():
    specs = [RunSpec.from_sources(c, 'bump', 0.01, road_params={'bump_height': h})
             for h in (0.01, 0.02, 0.03) for c in ('pid', 'mfaflc')]
    got = list(batches(specs, 2))
    assert [[s.controller for s in b] for b in got] == [['pid', 'pid'], ['mfaflc', 'mfaflc'],
                                                         ['pid'], ['mfaflc']]
    assert sorted(id(s) for b in got for s in b) == sorted(id(s) for s in specs)
    assert [s.road_values['bump_height'] for b in got for s in b if s.controller == 'pid'] == [
        0.01, 0.02, 0.03]
    with pytest.raises(ValueError, match='batch size 0'):
        list(batches(specs, 0))


def test_run_batches_hands_batches_to_an_executor():
    """A suite's or a tuner's way: mixed specs in batches of one controller on the threads,
    each result its run alone's metrics."""
    specs = [RunSpec.from_sources(c, 'bump', 0.1, road_params={'bump_height': h})
             for h in (0.02, 0.04, 0.06) for c in ('passive', 'ipid')]
    with LocalExecutor(2) as ex:
        done = list(run_batches(ex, specs, 2))
    assert sorted(len(b) for b, _ in done) == [1, 1, 2, 2]
    for batch, results in done:
        assert len({s.controller for s in batch}) == 1
        for spec, got in zip(batch, results):
            assert got.spec is spec
            assert_same_metrics(got.metrics, run(spec).metrics)


def test_a_study_reuses_its_threads_call_buffers_and_a_keeping_sink_gets_its_own(monkeypatch):
    """Metrics-only vehicles (every sink ``keeps_blocks = False``) run call after call in the
    same record rows, with the same metrics as their runs alone; a sink that says nothing
    about keeping blocks gets new rows each call, and the blocks it kept stay intact."""
    monkeypatch.setattr(graph, 'CALL_VEHICLE_STEPS', 600)   # two 300-step vehicles a call
    recs = []
    inner = graph.run_block
    monkeypatch.setattr(graph, 'run_block', lambda *a: recs.append(a[14]) or inner(*a))
    specs = [RunSpec.from_sources(c, 'random', 0.3, road_params={'seed': s})
             for c in ('pid', 'mfaflc') for s in range(4)]
    batch = run_batch(specs)
    assert len(recs) == 4 and all(np.shares_memory(r, recs[0]) for r in recs)
    for spec, got in zip(specs, batch):
        assert_same_metrics(got.metrics, run(spec, Sinks(keep_data=True)).metrics)

    class Keeper:   # a user's sink that keeps the blocks it is given
        def __init__(self):
            self.blocks = []

        def write_block(self, block):
            self.blocks.append(block)

    recs.clear()
    keepers = [Keeper() for _ in specs]
    batch = run_batch(specs, [Sinks(extra=(k,)) for k in keepers])
    assert len(recs) == 4 and not any(np.shares_memory(a, b) for i, a in enumerate(recs)
                                      for b in recs[i + 1:])
    for spec, keeper in zip(specs, keepers):
        want = run(spec, Sinks(keep_data=True)).data
        (block,) = keeper.blocks
        np.testing.assert_array_equal(block.force, want.force)
        np.testing.assert_array_equal(block.heave_acc, want.heave_acc)
    assert graph.keeps_no_blocks([])
    assert not graph.keeps_no_blocks([keepers[0]])


def test_a_road_whose_sample_block_takes_no_out_is_copied_into_the_call():
    """`graph.fills_out`: the loop hands ``out=`` only to a ``sample_block`` that takes it
    (every road of road_profile); a road that overrides it the older way still runs,
    with the same samples."""
    from road_profile.iso8608 import RandomRoad
    from road_profile.shapes import BumpRoad
    from road_profile.tabulated import TabulatedRoad
    from halfcar_plant.plant import Plant

    class OldStyle(RandomRoad):
        def sample_block(self, k0, n, dt):
            return super().sample_block(k0, n, dt)

    assert graph.fills_out(RandomRoad) and graph.fills_out(BumpRoad)
    assert graph.fills_out(TabulatedRoad) and not graph.fills_out(OldStyle)
    spec = RunSpec.from_sources('pid', 'random', 0.3, road_params={'seed': 4})
    got = []
    for road in (RandomRoad(speed=spec.speed, seed=4), OldStyle(speed=spec.speed, seed=4)):
        _, plant, ctrl = spec.build()
        buffer = RunBuffer()
        graph.run_graph(road, Plant(plant.params, dt=plant.dt), ctrl, 0.3, [buffer])
        got.append(buffer.data())
    for f in fields(RunData):
        np.testing.assert_array_equal(getattr(got[0], f.name), getattr(got[1], f.name))
