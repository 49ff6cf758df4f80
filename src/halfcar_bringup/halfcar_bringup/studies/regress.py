"""Bag-driven regression (``halfcar regress``): a folder of bags as a CI gate.

Every bag under a folder is replayed open loop (`replay.replay_open_loop`)
with the controller it names (``halfcar.controller``) or one given, and
judged by a `replay.Tolerance`.  A bag that cannot be checked (damaged, cut
short, naming no controller) is a failure with its reason; the others are
still checked.  `junit_xml` gives the results in the shape pytest's
``--junitxml`` writes (one testcase per bag), for a CI system to show.

`update` regenerates, with today's controllers, the bags ``halfcar run`` made
(the reference bags): only a directory that is a whole bag of ours (its
metadata.yaml, its .mcap files, the Foxglove layout at most) is replaced, and
each bag's line says whether its forces changed and by how much.
"""

from __future__ import annotations

import hashlib
import json
import time
import warnings
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable

import numpy as np

from halfcar_bags.messages import BagWarning

from halfcar_bringup.report.foxglove import BAG_LAYOUT_NAME
from halfcar_bringup.run.presets import PRESETS
from halfcar_bringup.run.recorded import Recording, recorded_plant
from halfcar_bringup.run.runner import Sinks, run
from halfcar_bringup.run.spec import RunSpec, Sources
from halfcar_bringup.studies.replay import WHEELS, Tolerance, replay_open_loop

NOTE_WARNINGS = ('stamps that lack one of the', 'repeat a stamp of their topic')
"""Reading warnings that leave a bag checkable (a recorder's lost or repeated messages); any
other warning while reading (damage, a killed writer) makes the bag fail."""


def find_bags(root: Path) -> list[Path]:
    """The bags under `root`, sorted: directories with a metadata.yaml or an .mcap file.

    A bag is not searched further; hidden entries (a killed run's ``.NAME.partial-PID``,
    locks) are skipped.  `root` itself may be a bag.
    """
    found: list[Path] = []

    def walk(folder: Path) -> None:
        entries = sorted(folder.iterdir())
        if (folder / 'metadata.yaml').is_file() or any(
                e.suffix == '.mcap' and e.is_file() for e in entries):
            found.append(folder)
            return
        for e in entries:
            if not e.name.startswith('.') and e.is_dir() and not e.is_symlink():
                walk(e)

    walk(Path(root))
    return found


def bag_name(root: Path, bag: Path) -> str:
    """`bag`'s name in a report: its path below `root` (its own name when it is `root`)."""
    rel = Path(bag).relative_to(root)
    return rel.as_posix() if rel.parts else Path(root).resolve().name


def _one_line(text) -> str:
    return ' '.join(str(text).split())[:400]


@dataclass(frozen=True)
class BagCheck:
    """One bag's open-loop replay and its verdict."""

    name: str
    bag: Path
    controller: str | None
    report: dict[str, Any] | None
    """`replay_open_loop`'s report (None when the bag could not be replayed)"""
    beyond: str | None
    """one line: how the forces are beyond tolerance (None: within it)"""
    error: str | None
    """one line: why the bag could not be checked (None: it was)"""
    notes: tuple[str, ...]
    seconds: float

    @property
    def verdict(self) -> str:
        """'pass', 'FAIL' (beyond tolerance) or 'ERROR' (not checked)."""
        return 'ERROR' if self.error else 'FAIL' if self.beyond else 'pass'

    @property
    def reason(self) -> str | None:
        """Why the bag did not pass (None when it did)."""
        return self.error or self.beyond


def _read_problems(caught) -> tuple[str | None, tuple[str, ...]]:
    """(the damage among the warnings `caught`, the other warnings as notes)."""
    damage, notes = None, []
    for w in caught:
        text = _one_line(w.message)
        if any(s in text for s in NOTE_WARNINGS) or not issubclass(w.category, BagWarning):
            notes.append(text)
        elif damage is None:
            damage = text
    return damage, tuple(notes)


def check_bag(bag: Path, name: str, controller: str | None, sources: Sources,
              tolerance: Tolerance) -> BagCheck:
    """Replay `bag` open loop with `controller` (None: the one it names) and judge it."""
    start = time.monotonic()
    chosen, report, beyond, error = controller, None, None, None
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter('always')
        try:
            recorded = recorded_plant(bag)
            chosen = controller or recorded.metadata.get('halfcar.controller')
            if not chosen:
                raise ValueError('names no controller (no halfcar.controller in its metadata: '
                                 'a bag of ros2 bag record?): give --controller')
            spec = RunSpec.from_bag(bag, chosen, sources)
            samples = len(spec.recorded.data)
            if recorded.duration is not None:
                expected = int(round(recorded.duration * spec.nodes['plant_node']['rate_hz']))
                if samples < expected:
                    raise ValueError(f'holds {samples} of the {expected} samples its metadata '
                                     f'gives (halfcar.duration = {recorded.duration:g} s): '
                                     'cut short')
            report = replay_open_loop(spec, tolerance)
        except Exception as err:   # one bag's trouble: its reason, and on to the next bag
            kind = '' if isinstance(err, (ValueError, OSError)) else f'{type(err).__name__}: '
            error = f'{kind}{_one_line(err)}'
    damage, notes = _read_problems(caught)
    if damage is not None:   # what reading the bag found wrong: the reason, or its cause
        error, report = (f'{error} ({damage})' if error else damage), None
    if error is None:
        beyond = tolerance.beyond(report)
    return BagCheck(name, Path(bag), chosen, report, beyond, error, notes,
                    time.monotonic() - start)


def regress(root: Path, controller: str | None = None, sources: Sources = (),
            tolerance: Tolerance = Tolerance(),
            on_check: Callable[[BagCheck], None] | None = None) -> list[BagCheck]:
    """Every bag under `root` checked by `check_bag`; `on_check` sees each as it finishes.

    Raises
    ------
    ValueError
        When `root` is not a folder or holds no bag.
    """
    root = Path(root)
    if not root.is_dir():
        raise ValueError(f'{root}: not a folder of bags')
    bags = find_bags(root)
    if not bags:
        raise ValueError(f'{root}: no bags under it (a bag: a directory with a metadata.yaml '
                         'or an .mcap file)')
    checks = []
    for bag in bags:
        check = check_bag(bag, bag_name(root, bag), controller, sources, tolerance)
        checks.append(check)
        if on_check is not None:
            on_check(check)
    return checks


# -- what the gate shows --------------------------------------------------------------------------

def _number(value) -> str:
    return '-' if value is None else f'{value:.3g}' if isinstance(value, float) else str(value)


def table(checks: list[BagCheck]) -> str:
    """The results as an aligned text table, one row per bag."""
    head = ('bag', 'controller', 'samples', 'max front N', 'max rear N', 'rms front N',
            'rms rear N', 'first step', 'result')
    rows = [head]
    for c in checks:
        r = c.report or {}
        rows.append((c.name, c.controller or '-', _number(r.get('samples')),
                     *(_number(r.get(f'max_abs_force_difference_{w}_N')) for w in WHEELS),
                     *(_number(r.get(f'rms_force_difference_{w}_N')) for w in WHEELS),
                     _number(r.get('first_differing_step')), c.verdict))
    widths = [max(len(row[i]) for row in rows) for i in range(len(head))]
    return '\n'.join('  '.join(cell.ljust(w) if i < 2 else cell.rjust(w)
                               for i, (cell, w) in enumerate(zip(row, widths))).rstrip()
                     for row in rows)


def summary(checks: list[BagCheck], seconds: float) -> str:
    """One line: how many bags passed, failed and could not be checked."""
    n = {v: sum(c.verdict == v for c in checks) for v in ('pass', 'FAIL', 'ERROR')}
    return (f'{len(checks)} bags: {n["pass"]} passed, {n["FAIL"]} beyond tolerance, '
            f'{n["ERROR"]} not checked ({seconds:.1f} s)')


def as_json(checks: list[BagCheck]) -> list[dict[str, Any]]:
    """The results as plain data (`--json`)."""
    return [{'bag': c.name, 'path': str(c.bag), 'controller': c.controller,
             'result': c.verdict, 'reason': c.reason, 'notes': list(c.notes),
             'seconds': c.seconds, 'report': c.report} for c in checks]


def _seconds(value: float) -> str:
    return f'{max(value, 0.0):.3f}'


def junit_xml(checks: list[BagCheck], suite: str, seconds: float, timestamp: str,
              hostname: str, tolerance: Tolerance) -> str:
    """The results as JUnit XML, in the shape of pytest's ``--junitxml`` (xunit2).

    ``<testsuites><testsuite name tests failures errors skipped time timestamp
    hostname><testcase classname name time>``, one testcase per bag.  A bag beyond
    tolerance and a bag that could not be checked are both a ``<failure>`` (its
    ``type`` says which): the schema pytest's output follows (junit-10.xsd) allows
    ``failure`` in a testcase but has no ``error`` element.
    """
    root = ET.Element('testsuites', name='halfcar regress')
    failures = sum(c.verdict != 'pass' for c in checks)
    ts = ET.SubElement(root, 'testsuite', name=suite, errors='0', failures=str(failures),
                       skipped='0', tests=str(len(checks)), time=_seconds(seconds),
                       timestamp=timestamp, hostname=hostname)
    props = ET.SubElement(ts, 'properties')
    ET.SubElement(props, 'property', name='tolerance', value=tolerance.text())
    classname = 'regress.' + suite.replace('.', '_').replace('/', '.').strip('.')
    for c in checks:
        case = ET.SubElement(ts, 'testcase', classname=classname, name=c.name,
                             time=_seconds(c.seconds))
        if c.reason:
            failure = ET.SubElement(case, 'failure', message=c.reason,
                                    type='not checked' if c.error else 'beyond tolerance')
            failure.text = '\n'.join(
                [f'{c.bag}: {c.controller or "no controller"}: {c.reason}', *c.notes,
                 *(f'{k}  {v}' for k, v in (c.report or {}).items())])
        elif c.notes:
            ET.SubElement(case, 'system-err').text = '\n'.join(c.notes)
    return ('<?xml version="1.0" encoding="utf-8"?>'
            + ET.tostring(root, encoding='unicode'))


# -- update: regenerate the bags of halfcar run ---------------------------------------------------

@dataclass(frozen=True)
class BagUpdate:
    """What `update_bag` did to one bag."""

    name: str
    bag: Path
    outcome: str
    """one line: 'identical (same bytes)', 'forces differ by ...', 'not replaced: ...'"""
    replaced: bool
    changed: bool


def _owned(bag: Path, meta: dict[str, str]) -> str | None:
    """None when `bag` is a whole bag of ``halfcar run``, else why it is not replaced."""
    if bag.is_symlink():
        return 'a symbolic link'
    others = [e.name for e in sorted(bag.iterdir())
              if e.name not in ('metadata.yaml', BAG_LAYOUT_NAME) and e.suffix != '.mcap']
    if others:
        return f'holds other files ({", ".join(others[:3])}): not a bag halfcar run wrote'
    if not (bag / 'metadata.yaml').is_file():
        return 'no metadata.yaml'
    missing = [k for k in ('halfcar.controller', 'halfcar.road', 'halfcar.duration')
               if not meta.get(k)]
    if missing:
        return f'no {", ".join(missing)} in its metadata: not a bag of halfcar run'
    if meta['halfcar.road'] not in PRESETS:
        return f'road {meta["halfcar.road"]!r} is not a preset'
    if meta.get('halfcar.replayed_from'):
        return 'a replay of another bag (halfcar replay): regenerate its source'
    return None


def _digest(bag: Path) -> str:
    h = hashlib.sha256()
    for f in sorted(bag.iterdir()):
        if f.is_file() and f.name != BAG_LAYOUT_NAME:
            h.update(f.name.encode() + b'\0' + f.read_bytes())
    return h.hexdigest()


def spec_of(recorded, sources: Sources = ()) -> RunSpec:
    """The run that made a bag of ``halfcar run``: its controller, road, duration, car and road
    parameters from its metadata, today's controller gains, then `sources`."""
    meta = recorded.metadata
    road_params = json.loads(meta.get('halfcar.road_parameters', '{}'))
    return RunSpec.from_sources(meta['halfcar.controller'], meta['halfcar.road'],
                                float(meta['halfcar.duration']),
                                [{'plant_node': recorded.plant, 'road_node': road_params},
                                 *sources])


def update_bag(bag: Path, name: str, sources: Sources = ()) -> BagUpdate:
    """Regenerate `bag` in place, if it is a whole bag of ``halfcar run``; say what changed."""
    try:
        recorded = recorded_plant(bag)
    except Exception as err:
        return BagUpdate(name, bag, f'not replaced: {_one_line(err)}', False, False)
    why = _owned(bag, recorded.metadata)
    if why:
        return BagUpdate(name, bag, f'not replaced: {why}', False, False)
    try:
        spec = spec_of(recorded, sources)
    except ValueError as err:
        return BagUpdate(name, bag, f'not replaced: {_one_line(err)}', False, False)
    old, unreadable = None, None
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter('always')
        try:
            old = Recording.read(recorded).data.force
        except Exception as err:
            unreadable = _one_line(err)
    damage, _ = _read_problems(caught)
    unreadable = unreadable or damage
    had_layout = (bag / BAG_LAYOUT_NAME).exists()
    before = _digest(bag)
    result = run(spec, Sinks(bag=bag, force=True, keep_data=True))
    if not had_layout:   # the layout the run just wrote beside it: the bag keeps its shape
        (bag / BAG_LAYOUT_NAME).unlink(missing_ok=True)
    if result.failure:
        return BagUpdate(name, bag, f'regenerated, but the run failed: {result.failure}',
                         True, True)
    new = result.data.force
    same_bytes = _digest(bag) == before
    if unreadable is not None:
        outcome = f'regenerated (the old bag was not readable: {unreadable})'
    elif old.shape != new.shape:
        outcome = f'samples {len(old)} -> {len(new)}'
    elif np.array_equal(old, new):
        outcome = 'identical' + (' (same bytes)' if same_bytes else
                                 ' forces (the files differ: metadata or layout of the bag)')
    else:
        d = np.abs(new - old)
        k = int(np.flatnonzero((d > 0).any(axis=1) | ~np.isfinite(d).all(axis=1))[0])
        size = ', '.join(f'{w} {_number(float(np.nanmax(d[:, i])))} N'
                         for i, w in enumerate(WHEELS))
        outcome = f'forces differ by up to {size}, from step {k}'
    return BagUpdate(name, bag, outcome, True, not same_bytes)


def update(root: Path, sources: Sources = (),
           on_update: Callable[[BagUpdate], None] | None = None) -> list[BagUpdate]:
    """`update_bag` on every bag under `root` (the same search as `regress`)."""
    root = Path(root)
    if not root.is_dir():
        raise ValueError(f'{root}: not a folder of bags')
    bags = find_bags(root)
    if not bags:
        raise ValueError(f'{root}: no bags under it to regenerate')
    done = []
    for bag in bags:
        u = update_bag(bag, bag_name(root, bag), sources)
        done.append(u)
        if on_update is not None:
            on_update(u)
    return done

