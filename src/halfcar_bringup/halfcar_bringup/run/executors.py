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
from concurrent.futures import FIRST_COMPLETED, Future, ThreadPoolExecutor, wait
from typing import Callable, Iterable, Iterator, TypeVar

T = TypeVar('T')
R = TypeVar('R')

IN_FLIGHT_PER_WORKER = 4
"""Tasks submitted ahead per worker thread (enough to keep every thread busy)."""


class ExecutorError(ValueError):
    """An executor that cannot be had as asked (one line for the user)."""


class LocalExecutor:
    """`workers` threads of this process."""

    def __init__(self, workers: int = 1):
        self.workers = max(1, int(workers))
        self._pool = ThreadPoolExecutor(self.workers, thread_name_prefix='halfcar-run')

    def map_unordered(self, fn: Callable[[T], R], tasks: Iterable[T]) -> Iterator[tuple[T, R]]:
        """``(task, fn(task))`` as each finishes; an exception in `fn` is raised here.

        Closing the iterator early (a signal, an error) cancels the tasks not started.
        """
        todo = iter(tasks)
        running: dict[Future, T] = {}
        try:
            for task in itertools.islice(todo, self.workers * IN_FLIGHT_PER_WORKER):
                running[self._pool.submit(fn, task)] = task
            while running:
                done, _ = wait(running, timeout=0.2, return_when=FIRST_COMPLETED)
                for fut in done:
                    task = running.pop(fut)
                    for more in itertools.islice(todo, 1):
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

        try:
            self._client = Client(address, timeout='10s')
        except (OSError, TimeoutError, ValueError) as err:
            raise ExecutorError(f'--scheduler {address}: cannot connect ({err})') from None
        self.retries = retries
        self.workers = max(1, sum(self._client.nthreads().values()))

    def map_unordered(self, fn: Callable[[T], R], tasks: Iterable[T]) -> Iterator[tuple[T, R]]:
        """``(task, fn(task))`` as each finishes on the cluster (a lost worker's tasks are
        retried); `fn` and the tasks must pickle."""
        from distributed import as_completed

        tasks = list(tasks)
        futures = self._client.map(fn, tasks, pure=False, retries=self.retries)
        index = {f.key: i for i, f in enumerate(futures)}
        try:
            for fut in as_completed(futures):
                yield tasks[index[fut.key]], fut.result()
        finally:
            self._client.cancel(futures)

    def close(self) -> None:
        """Leave the cluster running; close this client."""
        self._client.close()

    def __enter__(self) -> 'DaskExecutor':
        return self

    def __exit__(self, *exc) -> bool:
        self.close()
        return False


def open_executor(workers: int = 1, scheduler: str | None = None):
    """A `DaskExecutor` on `scheduler`, else a `LocalExecutor` of `workers` threads."""
    return DaskExecutor(scheduler) if scheduler else LocalExecutor(workers)
