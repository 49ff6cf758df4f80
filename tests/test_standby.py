"""`pairing.Standby`, the handover of a managed controller, without ROS.

The ROS tests (test_ros_graphs.py) swap controllers in a running graph; here the rule
alone: at activation a standby answers the newest complete sample that no controller
answered, and only that one.
"""

from __future__ import annotations

import random

from halfcar_controller.pairing import InputPairing, Standby

MS = 1_000_000


def test_the_newest_unanswered_sample_is_answered_at_take_over():
    s = Standby()
    s.sample(3 * MS, 'c3', 'd3')
    s.answered(2 * MS)
    assert s.take_over() == (3 * MS, 'c3', 'd3')
    assert s.take_over() is None, 'once only'


def test_a_sample_another_controller_answered_is_not_answered_again():
    s = Standby()
    s.sample(3 * MS, 'c3', 'd3')
    s.answered(3 * MS)
    assert s.take_over() is None
    s.sample(4 * MS, 'c4', 'd4')
    s.answered(5 * MS)   # the force seen is newer than the sample (it came in first)
    assert s.take_over() is None


def test_before_any_sample_there_is_nothing_to_answer_and_reset_forgets():
    s = Standby()
    s.answered(7 * MS)
    assert s.take_over() is None
    s.sample(8 * MS, 'c', 'd')
    s.reset()
    assert s.take_over() is None


def test_any_arrival_order_of_forces_and_samples_answers_each_stamp_once():
    """A plant in lockstep, an active controller answering up to a random step, then the
    standby: over random interleavings every stamp gets exactly one answer."""
    rng = random.Random(22)
    for _ in range(200):
        n = rng.randint(2, 30)
        swap_at = rng.randint(0, n - 1)          # the old controller answered stamps < swap_at
        pairs, standby, answers = InputPairing(), Standby(), {}
        events = [('sample', k) for k in range(min(swap_at + 1, n))]
        events += [('force', k) for k in range(swap_at)]
        rng.shuffle(events)
        # what is delivered before the activation: every force (the deactivation waits for
        # their acknowledgement) and, in the lockstep order, samples up to the plant's
        # newest: the plant publishes k only once k-1 was answered
        for kind, k in events:
            if kind == 'force':
                answers[k] = answers.get(k, 0) + 1
                standby.answered(k * MS)
            else:
                for put in (pairs.put_corners, pairs.put_deflection):
                    got = put(k * MS, (k,))
                    if got is not None:
                        standby.sample(k * MS, *got)
        first = standby.take_over()
        if first is not None:
            k = first[0] // MS
            answers[k] = answers.get(k, 0) + 1
        assert all(v == 1 for v in answers.values()), answers
        assert sorted(answers) == list(range(len(answers)))
        assert len(answers) == min(swap_at + 1, n), (swap_at, n, answers)
