"""Executors that hand tasks of runs to workers: in this process, or on a Dask cluster.

Both give ``map_unordered(fn, tasks)``: an iterator of ``(task, fn(task))`` in
the order the tasks finish.  `LocalExecutor` runs them on threads of this
process (the compiled loop releases the GIL, so each thread has a core):
nothing is serialised, so a task may carry a stop flag and return in-memory
data; tasks are submitted a few at a time, so a study of a million runs does
not hold a million futures.  `DaskExecutor` sends them to an existing Dask
scheduler (``--scheduler``), for more machines than this one.  compare,
sweep and the ablation use them through `open_executor`.
"""

from __future__ import annotations

import itertools
import logging
import re
import time
from concurrent.futures import FIRST_COMPLETED, Future, ThreadPoolExecutor, wait
from typing import Callable, Iterable, Iterator, TypeVar

T = TypeVar('T')
R = TypeVar('R')

IN_FLIGHT_PER_WORKER = 4
"""Tasks submitted ahead per worker thread (enough to keep every thread busy)."""


ADDRESS = re.compile(r'(tcp|tls)://([A-Za-z0-9._-]+|\[[0-9A-Fa-f:.]+\]):[0-9]{1,5}')
"""A scheduler address ``--scheduler`` accepts."""

POLL_S = 0.2
"""How often a wait for tasks looks at its stop flag [s]."""


RECONNECT_S = 10.0
"""How long a study waits for a lost scheduler to come back before it gives up [s]."""


class ExecutorError(ValueError):
    """An executor that cannot be had as asked (one line for the user)."""


class ExecutorLost(RuntimeError):
    """The cluster went away mid-study (one line: what happened); finished tasks stand."""


def check_address(address: str) -> None:
    """Refuse a ``--scheduler`` address that is not ``tcp://HOST:PORT`` (or ``tls://``)."""
    m = ADDRESS.fullmatch(address)
    if m is None or not 0 < int(address.rsplit(':', 1)[1]) < 65536:
        raise ExecutorError(f'--scheduler {address}: expected tcp://HOST:PORT (or '
                            'tls://HOST:PORT, PORT 1 to 65535), e.g. tcp://10.0.0.5:8786')


class LocalExecutor:
    """`workers` threads of this process."""

    def __init__(self, workers: int = 1):
        self.workers = max(1, int(workers))
        self._pool = ThreadPoolExecutor(self.workers, thread_name_prefix='halfcar-run')

    def map_unordered(self, fn: Callable[[T], R], tasks: Iterable[T],
                      should_stop: Callable[[], bool] | None = None) -> Iterator[tuple[T, R]]:
        """``(task, fn(task))`` as each finishes; an exception in `fn` is raised here.

        `tasks` are drawn as threads free up (a generator of a million is fine). When
        `should_stop()` turns true, or the iterator is closed early, no task is started
        any more and the iterator ends (the running ones finish: give them the flag too).
        """
        todo = iter(tasks)
        running: dict[Future, T] = {}
        stopped = should_stop or (lambda: False)
        try:
            for task in itertools.islice(todo, self.workers * IN_FLIGHT_PER_WORKER):
                running[self._pool.submit(fn, task)] = task
            while running and not stopped():
                done, _ = wait(running, timeout=POLL_S, return_when=FIRST_COMPLETED)
                for fut in done:
                    task = running.pop(fut)
                    for more in itertools.islice(todo, 0 if stopped() else 1):
                        running[self._pool.submit(fn, more)] = more
                    yield task, fut.result()
        finally:
            for fut in running:
                fut.cancel()

    def close(self) -> None:
        """Wait for the running tasks (they poll their stop flag) and end the threads."""
        self._pool.shutdown(wait=True, cancel_futures=True)

    def __enter__(self) -> 'LocalExecutor':
        return self

    def __exit__(self, *exc) -> bool:
        self.close()
        return False


class DaskExecutor:
    """The workers of an existing Dask scheduler at `address` (``tcp://host:port``)."""

    def __init__(self, address: str, retries: int = 2):
        from distributed import Client  # heavy: only a study that names a scheduler needs it

        check_address(address)
        self.address = address
        try:
            self._client = Client(address, timeout='10s')
        except (OSError, TimeoutError, ValueError) as err:
            raise ExecutorError(f'--scheduler {address}: cannot connect '
                                f'({" ".join(str(err).split())[:200]})') from None
        self.retries = retries
        self.workers = max(1, sum(self._client.nthreads().values()))
        # a lost scheduler is reported as one line (ExecutorLost), not pages of log
        names = [n for n in logging.root.manager.loggerDict
                 if n.split('.', 1)[0] in ('distributed', 'tornado', 'asyncio')]
        self._quiet = [(logging.getLogger(n), logging.getLogger(n).level)
                       for n in {'distributed', 'tornado', 'asyncio', *names}]
        for logger, _ in self._quiet:
            logger.setLevel(logging.CRITICAL)

    def map_unordered(self, fn: Callable[[T], R], tasks: Iterable[T],
                      should_stop: Callable[[], bool] | None = None) -> Iterator[tuple[T, R]]:
        """``(task, fn(task))`` as each finishes on the cluster (a lost worker's tasks are
        retried); `fn` and the tasks must pickle. At most `IN_FLIGHT_PER_WORKER` tasks per
        worker thread are on the cluster at once; `should_stop` as `LocalExecutor`'s.

        Raises
        ------
        ExecutorLost
            When the scheduler goes away (or the connection to it).
        """
        from distributed import wait as dask_wait

        todo = iter(tasks)
        running: dict = {}
        stopped = should_stop or (lambda: False)

        def submit(n: int) -> None:
            for task in itertools.islice(todo, n):
                running[self._client.submit(fn, task, pure=False, retries=self.retries)] = task

        task_error: BaseException | None = None
        away: float | None = None
        try:
            submit(self.workers * IN_FLIGHT_PER_WORKER)
            while running and not stopped() and task_error is None:
                if self._client.status == 'running':
                    away = None
                elif away is None:
                    away = time.monotonic()
                elif time.monotonic() - away > RECONNECT_S:
                    raise ExecutorLost(f'lost the scheduler {self.address} (no connection '
                                       f'for {RECONNECT_S:.0f} s)')
                try:
                    done = dask_wait(list(running), timeout=POLL_S,
                                     return_when='FIRST_COMPLETED').done
                except TimeoutError:
                    continue
                for fut in done:
                    task = running.pop(fut)
                    if fut.status == 'error':   # the task itself raised: not the cluster
                        task_error = fut.exception()
                        break
                    result = fut.result()
                    submit(0 if stopped() else 1)
                    yield task, result
        except ExecutorLost:
            raise
        except Exception as err:  # noqa: BLE001 - the cluster's, not a task's: lost
            raise ExecutorLost(f'lost the scheduler {self.address} '
                               f'({type(err).__name__})') from None
        finally:
            try:
                self._client.cancel(list(running))
            except Exception:  # noqa: BLE001 - the cluster is gone: nothing to cancel
                pass
        if task_error is not None:
            raise task_error

    def close(self) -> None:
        """Leave the cluster running; close this client."""
        try:
            self._client.close(timeout=5)
        except Exception:  # noqa: BLE001 - a scheduler already gone
            pass
        for logger, level in self._quiet:
            logger.setLevel(level)

    def __enter__(self) -> 'DaskExecutor':
        return self

    def __exit__(self, *exc) -> bool:
        self.close()
        return False


def open_executor(workers: int = 1, scheduler: str | None = None):
    """A `DaskExecutor` on `scheduler`, else a `LocalExecutor` of `workers` threads."""
    return DaskExecutor(scheduler) if scheduler else LocalExecutor(workers)
