"""Run one function over many items: in this process, on local worker processes, or on a Dask
cluster. Results are handed over as they finish, so callers can store each one at once."""

from __future__ import annotations

import signal
from collections.abc import Callable, Sequence
from concurrent.futures import Executor, Future, ProcessPoolExecutor, as_completed
from dataclasses import dataclass
from typing import Any


@dataclass(frozen=True)
class Range:
    """A searched or sampled value's range; log-uniform if ``log``."""

    lo: float
    hi: float
    log: bool = False

    def at(self, unit: float) -> float:
        """The value at ``unit`` in [0, 1] of the range (clipped to it)."""
        import math

        unit = min(1.0, max(0.0, unit))
        if self.log:
            return math.exp(math.log(self.lo) + unit * (math.log(self.hi) - math.log(self.lo)))
        return self.lo + unit * (self.hi - self.lo)


def run_missing(
    fn: Callable[[Any], Any],
    items: Sequence[Any],
    reuse: Callable[[int], Any],
    on_new: Callable[[int, Any], None],
    *,
    workers: int,
    scheduler: str | None = None,
    executor: Executor | None = None,
) -> list[Any]:
    """``fn`` over ``items``, order preserved, for the items a store does not already hold.

    ``reuse(index)`` gives an item's kept result or None (then it runs); ``on_new(index,
    result)`` is called for every newly computed result as it finishes (to store it at once).
    Runs through :func:`run_each`.
    """
    results = [reuse(i) for i in range(len(items))]
    pending = [i for i, r in enumerate(results) if r is None]

    def finished(slot: int, result: Any) -> None:
        results[pending[slot]] = result
        on_new(pending[slot], result)

    run_each(
        fn,
        [items[i] for i in pending],
        finished,
        workers=workers,
        scheduler=scheduler,
        executor=executor,
    )
    return results


def run_each(
    fn: Callable[[Any], Any],
    items: Sequence[Any],
    on_result: Callable[[int, Any], None],
    *,
    workers: int,
    scheduler: str | None = None,
    executor: Executor | None = None,
) -> None:
    """``on_result(index, fn(items[index]))`` for every item, in completion order.

    ``scheduler``: a Dask scheduler address or ``"local"`` (:mod:`studies.cluster`);
    otherwise ``executor`` if given, else a process pool of ``workers`` (in this process for
    one worker or one item). An exception raised by ``fn`` is raised here; what has not
    started yet is cancelled.
    """
    if not items:
        return  # nothing to run: no pool, no cluster connection
    if scheduler:
        from studies.cluster import run_on_dask

        run_on_dask(fn, items, scheduler, workers, on_result)
        return
    if executor is None and (workers <= 1 or len(items) <= 1):
        for index, item in enumerate(items):
            on_result(index, fn(item))
        return
    own = executor is None
    pool: Executor | None = executor
    futures: dict[Future[Any], int] = {}
    try:
        # inside the try: a Ctrl-C while the pool starts its workers (the first submits spawn
        # them) must stop them too, or the interpreter's exit waits for them for ever
        if pool is None:
            pool = ProcessPoolExecutor(
                max_workers=min(workers, len(items)), initializer=_leave_interrupts_to_the_parent
            )
        for index, item in enumerate(items):
            futures[pool.submit(fn, item)] = index
        for future in as_completed(futures):
            on_result(futures[future], future.result())
    except BaseException:
        if own and isinstance(pool, ProcessPoolExecutor):
            _stop_workers(pool)  # interrupted: a running item is not waited for
        raise
    finally:
        for future in futures:
            future.cancel()
        if own and pool is not None:
            pool.shutdown(cancel_futures=True)


def _leave_interrupts_to_the_parent() -> None:
    """A worker's start: Ctrl-C on a terminal reaches every process of its group, but only the
    parent acts on it (it kills the workers and says what it kept); a worker left to it would
    print its KeyboardInterrupt's traceback on the terminal first."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)


def _stop_workers(pool: ProcessPoolExecutor) -> None:
    """Kill the pool's worker processes (the executor has no public way before 3.14)."""
    processes = getattr(pool, "_processes", None) or {}
    for process in list(processes.values()):
        if process.is_alive():
            process.kill()
