"""A tune study's Optuna storage, its samplers, and the loop of one worker.

Storage: Optuna's journal file (``OUT/study.journal``, `JournalFileBackend`), chosen
over SQLite because it is one append-only file whose every write is a whole line,
fsync'd under a lock (`FlockLock`: a kill cannot leave it held, and can at most cut
the last line, which `repair` drops before the storage is opened), and it needs no
database engine: two workers on one machine (or one shared filesystem) append to it
side by side, where SQLite under concurrent writers raises "database is locked".

A killed worker leaves its trial RUNNING.  Every trial records its worker (host, pid,
the process's start time); before each trial a worker looks at the RUNNING trials of
its host, and one whose process is gone is marked FAIL (``killed``) and its parameters
queued again (``retry_of``), so the point is evaluated once more and none is lost (a
trial killed before it named its worker is a dead one's when no other worker holds its
`Presence`, else `UNNAMED_S` after its start); a completed trial is never run again.
The budget counts completed trials and trials that failed on their own (a run that
went non-finite), not killed ones, so the same command after a kill ends with exactly
``--trials`` trials (two workers can each overshoot by the trial they started in the
same instant).
"""

from __future__ import annotations

import datetime
import fcntl
import os
import socket
import time
from pathlib import Path
from typing import TYPE_CHECKING, Any, Callable

from halfcar_bringup.run.executors import open_executor
from halfcar_bringup.studies.study_dir import StudyDirError, StudyLock, check_identity
from halfcar_bringup.studies.tune import (CONSTRAINTS, TuneStudy, case_specs, constraints,
                                         evaluate)
from halfcar_bringup.studies.tune_report import write_outputs

if TYPE_CHECKING:
    import optuna
    from optuna.trial import FrozenTrial

JOURNAL = 'study.journal'
STUDY_NAME = 'halfcar-tune'
NSGA_POPULATION = 20
"""NSGA-II population (several objectives)."""
UNNAMED_S = 60.0
"""A RUNNING trial that names no worker this long after its start is a killed one [s] (a
live worker names itself within milliseconds of `ask`); at once when no other worker lives."""
WORKERS = '.tune-workers'
"""The directory of the workers' `Presence` files."""


class FlockLock:
    """The journal's lock: a ``flock(2)`` on ``study.journal.lock`` (the interface of
    Optuna's ``BaseJournalFileLock``).  Optuna's own locks are files a holder removes, so a
    holder killed with one leaves it, and the others wait out a 30 s grace period before
    they break it; the kernel drops a flock with its process."""

    def __init__(self, journal: Path):
        self.path = Path(str(journal) + '.lock')
        self._file = None

    def acquire(self) -> bool:
        """Block until this process holds the lock."""
        self._file = open(self.path, 'a')
        fcntl.flock(self._file, fcntl.LOCK_EX)
        return True

    def release(self) -> None:
        """Let go of the lock."""
        fcntl.flock(self._file, fcntl.LOCK_UN)
        self._file.close()
        self._file = None


def repair(path: Path) -> None:
    """Drop a line a killed writer cut short (under the journal's lock)."""
    if not path.exists():
        return
    lock = FlockLock(path)
    lock.acquire()
    try:
        data = path.read_bytes()
        if data and not data.endswith(b'\n'):
            with path.open('r+b') as f:
                f.truncate(data.rfind(b'\n') + 1)
    finally:
        lock.release()


def open_study(out: Path, study: TuneStudy, seed_offset: int | None = None) -> optuna.Study:
    """The study in ``out/study.journal`` (made if missing) with its sampler."""
    import optuna   # heavy (0.4 s): only tune needs it
    from optuna.storages import JournalStorage
    from optuna.storages.journal import JournalFileBackend

    path = out / JOURNAL
    repair(path)
    storage = JournalStorage(JournalFileBackend(str(path), lock_obj=FlockLock(path)))
    existing = optuna.load_study(study_name=STUDY_NAME, storage=storage) if any(
        s.study_name == STUDY_NAME for s in storage.get_all_studies()) else None
    n_before = 0 if existing is None else len(existing.trials)
    seed = study.seed + (n_before if seed_offset is None else seed_offset)
    # a resumed worker draws from a new seed: the same seed would propose the same points
    sampler = make_sampler(study, seed)
    optuna.logging.set_verbosity(optuna.logging.WARNING)
    s = optuna.create_study(study_name=STUDY_NAME, storage=storage, sampler=sampler,
                            directions=['minimize'] * len(study.objectives),
                            load_if_exists=True)
    if n_before == 0 and not s.trials:
        defaults = study.defaults()
        if all(r.low <= defaults[r.name] <= r.high for r in study.ranges):
            s.enqueue_trial(defaults, user_attrs={'default': True})
    return s


def _constraints(trial: FrozenTrial):
    return trial.user_attrs.get('constraints', [0.0, 0.0, 0.0])


def _per_trial_constraints() -> bool:
    """Optuna 5 takes constraints per trial (``Trial.set_constraint``); 4 by a function."""
    import optuna

    return hasattr(optuna.trial.Trial, 'set_constraint')


def make_sampler(study: TuneStudy, seed: int):
    """TPE (one objective), NSGA-II (several) or CMA-ES, the limits as constraints."""
    import optuna

    kind = study.sampler
    given = {} if _per_trial_constraints() else {'constraints_func': _constraints}
    if kind == 'auto':
        kind = 'tpe' if len(study.objectives) == 1 else 'nsga2'
    if kind == 'tpe':
        return optuna.samplers.TPESampler(seed=seed, **given)
    if kind == 'nsga2':
        return optuna.samplers.NSGAIISampler(seed=seed, population_size=NSGA_POPULATION,
                                             **given)
    # CMA-ES has no constraints_func: the limits then only decide which trial is best
    return optuna.samplers.CmaEsSampler(seed=seed, warn_independent_sampling=False)


def worker_id(pid: int | None = None) -> str | None:
    """``host:pid:start`` of process `pid` (this one), or None if it is gone."""
    pid = os.getpid() if pid is None else pid
    try:
        stat = Path(f'/proc/{pid}/stat').read_text()
    except OSError:
        return None
    start = stat.rsplit(')', 1)[1].split()[19]   # field 22, after the command's parentheses
    return f'{socket.gethostname()}:{pid}:{start}'


def alive(worker: str) -> bool | None:
    """Whether the process of `worker` still runs (None: another host, unknown)."""
    host, _, rest = worker.partition(':')
    if host != socket.gethostname():
        return None
    pid = int(rest.split(':')[0])
    return worker_id(pid) == worker


def counted(t: FrozenTrial) -> bool:
    """Whether trial `t` counts toward the budget (done, and not killed)."""
    from optuna.trial import TrialState

    return t.state == TrialState.COMPLETE or (t.state == TrialState.FAIL
                                              and 'killed' not in t.user_attrs)


class Presence:
    """This worker's presence in a study directory: a flock on ``OUT/.tune-workers/HOST-PID``
    held for the process's life (a kill releases it), so a worker can tell whether any other
    is alive."""

    def __init__(self, out: Path):
        self.dir = Path(out) / WORKERS
        self.dir.mkdir(parents=True, exist_ok=True)
        self.path = self.dir / f'{socket.gethostname()}-{os.getpid()}'
        self._file = open(self.path, 'w')
        fcntl.flock(self._file, fcntl.LOCK_EX)

    def others(self) -> bool:
        """Whether another worker holds its presence (the files of dead ones are removed)."""
        found = False
        for path in self.dir.iterdir():
            if path == self.path:
                continue
            try:
                with open(path, 'a') as f:
                    fcntl.flock(f, fcntl.LOCK_EX | fcntl.LOCK_NB)
                    path.unlink(missing_ok=True)   # a dead worker's: ours to remove
            except BlockingIOError:
                found = True
            except OSError:
                pass
        return found

    def close(self) -> None:
        """Leave the directory."""
        self.path.unlink(missing_ok=True)
        self._file.close()


def requeue_dead(s: optuna.Study, alone: bool = False) -> list[int]:
    """FAIL every RUNNING trial of a dead worker of this host and queue its parameters
    again; the numbers of those trials.  `alone`: no other worker is alive, so a RUNNING
    trial that names no worker is a dead one's too."""
    from optuna.trial import TrialState

    found = []
    now = datetime.datetime.now()
    for t in s.get_trials(deepcopy=False, states=(TrialState.RUNNING,)):
        worker = t.user_attrs.get('worker')
        if worker is None:   # killed between ask and naming its worker
            young = t.datetime_start is not None and (
                now - t.datetime_start).total_seconds() < UNNAMED_S
            if young and not alone:
                continue
        elif alive(worker) is not False:
            continue
        try:
            s._storage.set_trial_user_attr(t._trial_id, 'killed', 'worker gone')
            s._storage.set_trial_state_values(t._trial_id, TrialState.FAIL)
        except (RuntimeError, ValueError):   # another worker took it first
            continue
        s.enqueue_trial(dict(t.params), user_attrs={'retry_of': t.number})
        found.append(t.number)
    return found


def suggest(trial: optuna.Trial, study: TuneStudy) -> dict[str, Any]:
    """The trial's value of every range."""
    values = {}
    for r in study.ranges:
        if r.integer:
            values[r.name] = trial.suggest_int(r.name, int(r.low), int(r.high), log=r.log)
        else:
            values[r.name] = trial.suggest_float(r.name, r.low, r.high, log=r.log)
    return values


def work(s: optuna.Study, study: TuneStudy, n_trials: int, executor, passive,
         should_stop: Callable[[], bool] | None = None,
         progress: Callable[[int, int], None] | None = None,
         presence: Presence | None = None) -> bool:
    """Run trials until `n_trials` count (True) or a stop (False: the trial it cut is
    queued again)."""
    from optuna.trial import TrialState

    stopped = should_stop or (lambda: False)
    me = worker_id()
    while not stopped():
        requeue_dead(s, presence is not None and not presence.others())
        trials = s.get_trials(deepcopy=False)
        done = sum(counted(t) for t in trials)
        running = sum(t.state == TrialState.RUNNING for t in trials)
        if progress:
            progress(done, n_trials)
        if done + running >= n_trials:
            return True
        trial = s.ask()
        trial.set_user_attr('worker', me)
        values = suggest(trial, study)
        try:
            specs = study.specs(values)
        except ValueError as err:   # a combination the builder refuses
            trial.set_user_attr('failure', ' '.join(str(err).split())[:300])
            s.tell(trial, state=TrialState.FAIL)
            continue
        metrics, why = evaluate(specs, executor, stopped)
        if why == 'stopped':
            trial.set_user_attr('killed', 'interrupted')
            s.tell(trial, state=TrialState.FAIL)
            s.enqueue_trial(values, user_attrs={'retry_of': trial.number})
            return False
        if metrics is None:
            trial.set_user_attr('failure', why[:300])
            s.tell(trial, state=TrialState.FAIL)
            continue
        limits = constraints(metrics)
        trial.set_user_attr('constraints', limits)
        if _per_trial_constraints():
            for (name, _), value in zip(CONSTRAINTS, limits):
                trial.set_constraint(name, value)
        trial.set_user_attr('cases', {n: {k: m[k] for k in _KEPT if k in m}
                                      for (n, _), m in zip(specs, metrics)})
        s.tell(trial, [o.value(metrics, passive) for o in study.objectives])
    return False


_KEPT = ('heave_acc_wk_rms_mps2', 'heave_acc_rms_mps2', 'pitch_acc_rms_radps2',
         'pitch_rate_peak_degps', 'tyre_load_ratio_front', 'tyre_load_ratio_rear',
         'deflection_ratio_front', 'deflection_ratio_rear', 'force_ratio')
"""Metrics of each case kept in a trial (for the tables)."""


class Passive:
    """The passive car's metrics on every case of a part, run once per worker."""

    def __init__(self, study: TuneStudy, executor):
        self.study, self.executor, self._got = study, executor, {}

    def __call__(self, part: str) -> list[dict]:
        if part not in self._got:
            metrics, why = evaluate(case_specs(part, 'passive', list(self.study.base)),
                                    self.executor)
            if metrics is None:
                raise RuntimeError(f'the passive car failed on {why}')
            self._got[part] = metrics
        return self._got[part]


def locked(out: Path, what: str, wait_s: float = 60.0) -> StudyLock:
    """`out`'s StudyLock, waiting up to `wait_s` for another worker's short hold."""
    deadline = time.monotonic() + wait_s
    while True:
        lock = StudyLock(out, what)
        try:
            return lock.__enter__()
        except StudyDirError:
            if time.monotonic() > deadline:
                raise
            time.sleep(0.2)


def run_tune(study: TuneStudy, out: Path, n_trials: int, workers: int = 1,
             scheduler: str | None = None, should_stop=None, progress=None,
             figures: bool = True, check_part: str = 'grid'):
    """Run (or resume, or join) the study in `out` until `n_trials` count; then write the
    outputs.  ``(finished, study, best trial or None)``.

    ``out/study.json`` is checked under the directory's lock: a different study there
    is refused with one line naming the difference.
    """
    out = Path(out)
    with open_executor(workers, scheduler) as executor:
        lock = locked(out, 'tune')
        try:
            check_identity(out, study.identity(), True, (out / JOURNAL).exists())
            s = open_study(out, study)
        finally:
            lock.__exit__(None, None, None)
        passive = Passive(study, executor)
        presence = Presence(out)
        try:
            finished = work(s, study, n_trials, executor, passive(study.part), should_stop,
                            progress, presence)
        finally:
            presence.close()
        best = None
        if finished:
            lock = locked(out, 'tune')
            try:
                best = write_outputs(out, study, s, executor, passive, check_part, figures)
            finally:
                lock.__exit__(None, None, None)
    return finished, s, best
