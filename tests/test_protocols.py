"""The ROS graph's protocols without ROS: `Lockstep`, `RoadAhead` and `Realtime`
driven by in-process message queues, against the embedded graph (`halfcar run`).

Messages travel as the nodes send them: lists of floats through per-topic FIFO
queues, delivered in a seeded random interleaving of the topics (what any load
on the machine can do to the order of arrival); the plant's answer is what the
controller node computes from the message fields.  Every payload must equal
the embedded graph's, bit for bit.
"""

from __future__ import annotations

import random
from collections import defaultdict, deque

import numpy as np
import pytest

from halfcar_bringup.run.runner import Sinks, run
from halfcar_bringup.run.spec import RunSpec
from halfcar_controller.pairing import InputPairing
from halfcar_plant.rundata import Measurement
from halfcar_plant.lockstep import (CLOCK_EVERY, ROAD_AHEAD_STEPS, Lockstep, RoadAhead,
                                    RoadBuffer)
from halfcar_plant.plant import CommandGate, ns_step, step_ns
from halfcar_plant.realtime import Realtime
from halfcar_plant.start_gate import CHECK_PERIOD, START_SETTLE, StartGate

TOPICS = ('clock', 'road', 'outputs', 'command')


class Graph:
    """Road (`RoadAhead`), plant protocol and controller exchanging messages through queues.

    `drop` names command stamps (ns) the controller never answers; `hold` is a
    predicate on a topic: True keeps its queue from being delivered this turn.
    """

    def __init__(self, spec: RunSpec, mode='lockstep', seed=None, drop=(), timeout=30.0,
                 hold=0.1):
        road, plant, controller = spec.build()
        values = spec.plant
        duration = spec.duration
        self.rate = int(values['rate_hz'])
        self.dt = 1.0 / self.rate
        self.n = int(round(duration * self.rate))
        gate = CommandGate(values['force_limit'], values['command_timeout'])
        self.plant = plant
        self.ahead = RoadAhead(road, self.rate, n_steps=self.n)
        self.controller = controller
        self.queues = {topic: deque() for topic in TOPICS}
        self.rng = random.Random(seed) if seed is not None else None
        self.drop = set(drop)
        self.rows = defaultdict(dict)
        self.logs = []
        if mode == 'lockstep':
            self.protocol = Lockstep(plant, gate, self.n, self, warn_every=1.0, timeout=timeout)
        else:
            self.protocol = Realtime(plant, gate, self.n, self, hold=hold)

    # Port
    def clock(self, ns):
        self.queues['clock'].append(ns)

    def outputs(self, ns, out, x):
        r = self.rows
        for name, value in (('heave_acc', float(out.heave_acc)),
                            ('pitch_acc', float(out.pitch_acc)),
                            ('corner_pos', out.corner_pos.tolist()),
                            ('corner_vel', out.corner_vel.tolist()),
                            ('corner_acc', out.corner_acc.tolist()),
                            ('deflection', out.deflection.tolist()),
                            ('deflection_rate', out.deflection_rate.tolist()),
                            ('tyre_deflection', out.tyre_deflection.tolist()),
                            ('tyre_load', out.tyre_load.tolist()),
                            ('position', x[:4].tolist()), ('velocity', x[4:].tolist())):
            assert ns not in r[name], f'{name} published twice at {ns}'
            r[name][ns] = value
        self.queues['outputs'].append((ns, r['corner_pos'][ns], r['corner_vel'][ns],
                                       r['corner_acc'][ns], r['deflection'][ns],
                                       r['deflection_rate'][ns]))

    def log(self, level, text):
        self.logs.append((level, text))

    # the other two nodes
    def deliver(self, topic, now=0.0):
        item = self.queues[topic].popleft()
        if topic == 'clock':
            for ns, z, z_rate in self.ahead.clock(item):
                assert ns not in self.rows['road'], 'road sample published twice'
                self.rows['road'][ns], self.rows['road_rate'][ns] = list(z), list(z_rate)
                self.queues['road'].append((ns, list(z), list(z_rate)))
        elif topic == 'road':
            self.protocol.road(item[0], item[1], item[2], ['front', 'rear'], now)
        elif topic == 'outputs':
            ns, *fields = item
            if ns in self.drop:
                return
            meas = Measurement(*(np.array(f, dtype=float) for f in fields))
            k = ns_step(ns, self.rate)
            u = np.asarray(self.controller.update(k * self.dt, meas, self.dt), dtype=float)
            self.rows['force'][ns] = u.tolist()
            self.queues['command'].append((ns, u.tolist()))
        else:
            self.protocol.command(item[0], item[1], ['front', 'rear'], now)

    def pending(self):
        return [t for t in TOPICS if self.queues[t]]

    def deliver_some(self, now=0.0):
        """Deliver one message of a random (or the first) non-empty queue; False if none."""
        ready = self.pending()
        if not ready:
            return False
        self.deliver(self.rng.choice(ready) if self.rng else ready[0], now)
        return True

    def run_lockstep(self):
        self.protocol.start(0.0)
        while self.deliver_some():
            pass
        return self

    def data(self, key, stamps):
        return np.array([self.rows[key][ns] for ns in stamps], dtype=float)


def assert_equal_to_embedded(graph, spec):
    result = run(spec, Sinks(keep_data=True))
    ref = result.data
    n = len(ref)
    stamps = [step_ns(k, graph.rate) for k in range(n)]
    assert graph.plant.k == n
    for key in ('heave_acc', 'pitch_acc', 'corner_pos', 'corner_vel', 'corner_acc',
                'deflection', 'deflection_rate', 'tyre_deflection', 'tyre_load', 'position',
                'velocity', 'force', 'road', 'road_rate'):
        assert sorted(graph.rows[key])[:n] == stamps, key
        np.testing.assert_array_equal(graph.data(key, stamps), getattr(ref, key), err_msg=key)
        assert graph.data(key, stamps).tobytes() == getattr(ref, key).tobytes(), key


ROADS = ('bump', 'sine', 'random')
CONTROLLERS = ('passive', 'pid', 'ipid', 'mfaflc', 'skyhook', 'groundhook', 'hybrid', 'lqr',
               'lqg', 'hinf', 'mpc')


@pytest.mark.parametrize('road', ROADS)
@pytest.mark.parametrize('controller', CONTROLLERS)
def test_lockstep_equals_the_embedded_graph_in_any_arrival_order(controller, road):
    spec = RunSpec.from_sources(controller, road, 0.6)
    graph = Graph(spec, seed=hash((controller, road)) % 1000).run_lockstep()
    assert graph.protocol.done and not graph.protocol.failed
    assert_equal_to_embedded(graph, spec)
    assert graph.protocol.counts == dict(late_commands=0, rejected_commands=0, waits=0)
    assert graph.protocol.road_buffer.counts == dict(rejected_road=0, late_road=0)
    assert graph.logs == []


def test_the_road_runs_ahead_and_publishes_each_sample_once_up_to_the_end():
    graph = Graph(RunSpec.from_sources('passive', 'sine', 0.5)).run_lockstep()
    assert sorted(graph.rows['road']) == [step_ns(k, graph.rate) for k in range(graph.n)]
    clocks = []
    graph = Graph(RunSpec.from_sources('passive', 'sine', 0.05))
    graph.clock = lambda ns: (clocks.append(ns), Graph.clock(graph, ns))
    graph.run_lockstep()
    assert clocks == [step_ns(k, 1000) for k in range(0, 50, CLOCK_EVERY)]


def test_a_missing_answer_is_waited_for_loudly_and_fails_after_the_timeout():
    spec = RunSpec.from_sources('pid', 'bump', 0.2)
    lost = step_ns(50, 1000)
    graph = Graph(spec, drop=[lost], timeout=5.0)
    graph.protocol.start(0.0)
    while graph.deliver_some():
        pass
    p = graph.protocol
    assert graph.plant.k == 50 and p.phase == p.WAIT_COMMAND and not p.done
    for now in (0.5, 1.0, 1.5, 2.0, 3.0):
        p.poll(now)
    assert graph.plant.k == 50, 'the plant never steps without the answer'
    warnings = [t for level, t in graph.logs if level == 'warn']
    assert len(warnings) == 3 and all('WAITING' in t and 't = 0.050 s' in t for t in warnings)
    p.poll(5.0)
    assert p.done and p.failed and graph.plant.k == 50
    assert graph.logs[-1][0] == 'error' and 'lockstep_timeout = 5 s' in graph.logs[-1][1]


def test_a_late_answer_continues_the_run_unchanged():
    spec = RunSpec.from_sources('mfaflc', 'bump', 0.3)
    late = step_ns(100, 1000)
    graph = Graph(spec, drop=[late])
    graph.protocol.start(0.0)
    while graph.deliver_some():
        pass
    graph.protocol.poll(2.5)
    # The answer arrives after all (the controller computes it now).
    graph.drop.clear()
    graph.queues['outputs'].append((late, *(graph.rows[k][late] for k in (
        'corner_pos', 'corner_vel', 'corner_acc', 'deflection', 'deflection_rate'))))
    while graph.deliver_some():
        pass
    assert graph.protocol.done and not graph.protocol.failed
    assert_equal_to_embedded(graph, spec)
    assert graph.protocol.counts['waits'] == 1


def test_duplicates_and_bad_samples_are_counted_not_used():
    buf = RoadBuffer()
    assert buf.put(5, [0.0, 0.0], [0.0, 0.0], ['front', 'rear'])
    assert not buf.put(5, [1.0, 1.0], [0.0, 0.0])
    assert not buf.put(6, [float('nan'), 0.0], [0.0, 0.0])
    assert not buf.put(7, [0.0, 0.0], [0.0, 0.0], ['rear', 'front'])
    assert not buf.put(3, [0.0, 0.0], [0.0, 0.0], now_ns=4)
    assert buf.counts == dict(rejected_road=2, late_road=2)
    assert buf.take(5)[0].tolist() == [0.0, 0.0] and buf.take(5) is None


def test_road_ahead_keeps_its_window_restarts_and_ignores_off_grid_clocks():
    graph = Graph(RunSpec.from_sources('passive', 'sine', 0.1))
    ahead = RoadAhead(graph.ahead.road, 1000)
    first = ahead.clock(0)
    assert [ns for ns, *_ in first] == [step_ns(k, 1000) for k in range(ROAD_AHEAD_STEPS + 1)]
    assert [ns for ns, *_ in ahead.clock(step_ns(10, 1000))] == [
        step_ns(k, 1000) for k in range(ROAD_AHEAD_STEPS + 1, ROAD_AHEAD_STEPS + 11)]
    assert ahead.clock(1234) == [] and ahead.off_grid == 1
    restarted = ahead.clock(0)                        # a restarted plant: from its clock on
    assert [ns for ns, *_ in restarted] == [step_ns(k, 1000) for k in range(ROAD_AHEAD_STEPS + 1)]
    limited = RoadAhead(graph.ahead.road, 1000, n_steps=30)
    assert len(limited.clock(0)) == 30 and limited.clock(step_ns(20, 1000)) == []


def run_realtime(graph, answer_within=1, jitter=0.0):
    """Tick the realtime protocol on a simulated wall clock.

    The road is delivered at once; the controller's answer to tick k arrives
    before tick k + `answer_within` (1: in time), `jitter` [s] of lateness per tick.
    """
    p = graph.protocol
    p.prime()
    while graph.queues['clock']:
        graph.deliver('clock')
    while graph.queues['road']:
        graph.deliver('road')
    assert p.ready()
    p.start(0.0)
    backlog = deque()
    while not p.done:
        while graph.queues['clock']:
            graph.deliver('clock')
        while graph.queues['road']:
            graph.deliver('road')
        while graph.queues['outputs']:
            graph.deliver('outputs')
        while graph.queues['command']:
            backlog.append((graph.plant.k, graph.queues['command'].popleft()))
        while backlog and graph.plant.k - backlog[0][0] >= answer_within - 1:
            _, (ns, u) = backlog.popleft()
            p.command(ns, u, ['front', 'rear'])
        p.tick(p.next_due() + jitter)
    return graph


@pytest.mark.parametrize('controller', CONTROLLERS)
def test_realtime_with_every_answer_in_time_is_the_lockstep_run(controller):
    spec = RunSpec.from_sources(controller, 'bump', 0.4)
    graph = run_realtime(Graph(spec, mode='realtime'))
    c = graph.protocol.counts
    assert c == dict(late_ticks=0, held_ticks=0, stale_commands=0, stale_after_start=0,
                     missing_road=0,
                     late_commands=0, rejected_commands=0)
    assert not any('WATCHDOG' in t for _, t in graph.logs), 'quiet at start'
    # the last outputs (t = duration) are not part of the embedded run
    assert_equal_to_embedded(graph, spec)


def test_realtime_late_answers_are_stale_then_trip_the_watchdog():
    graph = run_realtime(Graph(RunSpec.from_sources('pid', 'sine', 0.2), mode='realtime'),
                         answer_within=2, jitter=0.0008)
    c = graph.protocol.counts
    n = graph.n
    assert c['late_ticks'] == n and c['stale_commands'] == n
    assert c['stale_after_start'] == n - 20
    assert any('WATCHDOG at t = 0.021 s' in t for _, t in graph.logs)
    assert np.array_equal(graph.plant.u, [0.0, 0.0])


def run_realtime_polled(graph, delay):
    """Drive `Realtime.poll` on a simulated wall clock, the controller answering tick k
    `delay(k)` seconds after its outputs were sent (None: never); returns the end time."""
    p = graph.protocol
    p.prime()
    while graph.queues['clock'] or graph.queues['road']:
        graph.deliver('clock' if graph.queues['clock'] else 'road')
    now = 0.0
    p.start(now)
    answers = []                                        # (arrival time, ns, u)
    while not p.done:
        while graph.queues['clock'] or graph.queues['road']:
            graph.deliver('clock' if graph.queues['clock'] else 'road')
        while graph.queues['outputs']:
            ns = graph.queues['outputs'][0][0]
            graph.deliver('outputs')
            d = delay(ns_step(ns, graph.rate))
            ns, u = graph.queues['command'].pop()
            if d is not None:
                answers.append((now + d, ns, u))
        answers.sort()
        wake = p.poll(now)
        if graph.queues['outputs']:                     # a tick: its outputs go out now
            continue
        if answers and answers[0][0] <= now:
            _, ns, u = answers.pop(0)
            p.command(ns, u, ['front', 'rear'], now)
            continue
        if not p.done:
            now = max(now, min(wake, answers[0][0]) if answers else wake)
    return now


def test_realtime_holds_a_tick_for_a_late_answer_and_stays_the_lockstep_run():
    spec = RunSpec.from_sources('mfaflc', 'bump', 0.4)
    graph = Graph(spec, mode='realtime')
    slow = set(range(100, 350, 37))                     # answers 4-15 ms late, then on time
    end = run_realtime_polled(graph, lambda k: 0.004 + 0.001 * (k % 12) if k in slow else 2e-4)
    c = graph.protocol.counts
    assert c['stale_commands'] == 0 and c['missing_road'] == 0
    assert c['late_ticks'] >= len(slow), 'a held tick is a late tick'
    assert end == pytest.approx(0.4, abs=0.001), 'the ticks after a hold catch up'
    assert not any('WATCHDOG' in t for _, t in graph.logs)
    assert_equal_to_embedded(graph, spec)


def test_realtime_holds_at_most_hold_then_the_watchdog_takes_over():
    spec = RunSpec.from_sources('pid', 'sine', 0.3)
    graph = Graph(spec, mode='realtime', hold=0.05)
    end = run_realtime_polled(graph, lambda k: 2e-4 if k < 100 else None)  # the controller dies
    c = graph.protocol.counts
    n = graph.n
    assert c['stale_commands'] == n - 100, 'every tick after the last answer steps stale'
    assert any('WATCHDOG at t = 0.120 s' in t for _, t in graph.logs)
    assert np.array_equal(graph.plant.u, [0.0, 0.0])
    # Ticks 101-120 are each held 50 ms past their due time, until the watchdog trips after
    # command_timeout (20 ms) of sim time; then no tick waits, and the ticks overdue by then
    # (50 + 20) catch up at once: 70 late ticks, and the run ends on schedule.
    assert c['late_ticks'] == 70
    assert end == pytest.approx(0.3)


def test_realtime_with_no_hold_keeps_the_schedule_and_late_answers_are_stale():
    spec = RunSpec.from_sources('pid', 'sine', 0.2)
    graph = Graph(spec, mode='realtime', hold=0.0)
    end = run_realtime_polled(graph, lambda k: 0.0015 if k % 50 == 7 else 2e-4)
    c = graph.protocol.counts
    assert c['late_ticks'] == 0 and c['stale_commands'] == 4   # k = 7, 57, 107, 157
    assert end == pytest.approx(0.2)


def test_lateness_histogram_quantiles_and_counts_in_bounded_memory():
    from halfcar_plant.realtime import LatenessHistogram
    rng = np.random.default_rng(3)
    late = np.concatenate([rng.exponential(80e-6, 59_000), rng.uniform(1e-3, 0.3, 1_000)])
    h = LatenessHistogram()
    size = h.bins.nbytes
    for v in late:
        h.add(float(v))
    assert len(h) == late.size and h.bins.nbytes == size
    for q in (0.5, 0.9, 0.99):
        assert 0.0 <= h.quantile(q) - np.quantile(late, q, method='inverted_cdf') <= h.BIN
    assert h.max == late.max()
    assert h.over(1e-3) == int((late >= 1e-3).sum()) and h.over(5e-3) == int((late >= 5e-3).sum())


def test_realtime_counts_held_ticks_apart_from_the_plants_own_lateness():
    graph = Graph(RunSpec.from_sources('pid', 'sine', 0.2), mode='realtime')
    run_realtime_polled(graph, lambda k: 0.003 if k == 50 else 2e-4)
    c = graph.protocol.counts
    # tick 51 waits 2 ms for its answer, tick 52 (catching up) 0.2 ms; tick 53 starts 0.4 ms
    # after its due time: not late
    assert c['late_ticks'] == c['held_ticks'] == 2 and c['stale_commands'] == 0


class _Protocol:
    """What `StartGate` calls, recorded: prime(), ready() (true after `ready_after` looks)."""

    def __init__(self, ready_after=0):
        self.calls = []
        self.looks = 0
        self.ready_after = ready_after

    def prime(self):
        self.calls.append('prime')

    def ready(self):
        self.looks += 1
        return self.looks > self.ready_after

    def start(self, now):
        self.calls.append(('start', now))


@pytest.mark.parametrize('prime', [False, True])
def test_the_start_gate_waits_for_the_graph_to_stay_connected(prime):
    protocol = _Protocol(ready_after=3)
    graph = {'missing': ['a controller']}
    gate = StartGate(protocol, lambda: graph['missing'], prime=prime)
    now = 0.0

    def run_until(t_end):
        nonlocal now
        while now < t_end and not gate.started:
            now += gate.poll(now)

    run_until(2.0)
    assert protocol.calls == [] and not gate.started, 'nothing while a reader is missing'
    graph['missing'] = []
    connected = now
    run_until(connected + START_SETTLE / 2)
    graph['missing'] = ['a recorder']                # a reader leaves: the settling starts over
    run_until(connected + 2 * START_SETTLE)
    assert protocol.calls == []
    graph['missing'] = []
    again = now
    run_until(again + 10.0)
    assert gate.started
    if prime:                                        # prime once; start once the road is there
        assert protocol.calls[0] == 'prime' and protocol.looks == 4
    assert protocol.calls[-1] == ('start', gate.started_at)
    assert len(protocol.calls) == 1 + prime
    settle_end = again + START_SETTLE                # and no sooner than settled, and soon after
    assert settle_end <= gate.started_at <= settle_end + (2 + 2 * prime) * CHECK_PERIOD


def test_the_controller_pairs_its_inputs_by_stamp_once_each():
    pairs = InputPairing()       # keeps a reader queue's worth: nothing dropped here
    rng = random.Random(5)
    queues = {side: deque(step_ns(k, 1000) for k in range(50)) for side in 'cd'}
    arrivals = []                # each topic in order, the two interleaved at random
    while any(queues.values()):
        side = rng.choice([s for s in 'cd' if queues[s]])
        arrivals.append((side, queues[side].popleft()))
    answered = []
    for side, ns in arrivals:
        put = pairs.put_corners if side == 'c' else pairs.put_deflection
        pair = put(ns, (side, ns))
        if pair is not None:
            assert pair == (('c', ns), ('d', ns))
            answered.append(ns)
    assert answered == [step_ns(k, 1000) for k in range(50)], 'every stamp answered once'
    assert not pairs.corners and not pairs.deflection
    last = answered[-1]
    assert pairs.last_ns == last
    assert pairs.put_corners(last, ('c', last)) is None and pairs.repeated == 1
    nxt = last + 1_000_000
    pairs.put_deflection(nxt, ('d', nxt))
    assert pairs.put_deflection(nxt, ('d', nxt)) is None and pairs.repeated == 2
    assert pairs.put_corners(nxt, ('c', nxt)) == (('c', nxt), ('d', nxt))
    assert pairs.older(0) and not pairs.older(nxt)
    pairs.reset()
    assert not pairs.older(0) and pairs.put_corners(0, 'c') is None
    assert pairs.put_deflection(0, 'd') == ('c', 'd')


def test_the_controller_keeps_at_most_keep_unpaired_samples():
    pairs = InputPairing(keep=4)
    for k in range(10):
        assert pairs.put_corners(step_ns(k, 1000), k) is None
    assert sorted(pairs.corners) == [step_ns(k, 1000) for k in range(6, 10)]   # the newest 4
    assert pairs.put_deflection(step_ns(9, 1000), 'd9') == (9, 'd9')
    assert not pairs.corners and not pairs.deflection
