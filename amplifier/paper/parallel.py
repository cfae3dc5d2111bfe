"""Independent start states of the paper's optimal-control tables over ``--jobs`` processes.

:func:`map_ordered` calls one function on each item, in this process (``jobs`` 1) or in a
process pool of quiet workers (:class:`amplifier.workers.Pool`, as ``hpa sweep`` uses),
and returns the results in the order of the items, whatever the number of processes or
the order in which they finish: each item is computed alone from its arguments (no state
shared between items), so the results are the same for every ``jobs``.

Signals behave as in ``hpa sweep`` (docs/reference.md): SIGINT or SIGTERM to the parent
(or to the whole process group) stops the workers within seconds
(:meth:`amplifier.workers.Pool.interrupt`) and raises the interrupt in the caller; an item
whose worker alone was signalled raises it too (a table with a state missing is not the
table). ``hpa paper`` writes its folder whole or not at all, so nothing is written then.
"""

from __future__ import annotations

from typing import Callable, Sequence

from amplifier import workers


def resolve_jobs(jobs: int, items: int) -> int:
    """Processes to use: ``jobs`` (0: one per core), at most one per item and per core,
    at least 1 (:func:`amplifier.workers.count`)."""
    return workers.count(jobs, items)


def _call(func: Callable, item) -> object:
    """Pool entry point: ``func(*item)`` inside a worker's task (a signal interrupts it);
    nothing once the parent is stopping."""
    with workers.task():
        if workers.stopping():
            raise workers.WorkerInterrupt("SIGTERM")
        return func(*item)


def map_ordered(func: Callable, items: Sequence[tuple], jobs: int = 1,
                done: Callable[[int, int], None] | None = None) -> list:
    """``[func(*item) for item in items]``, over ``jobs`` processes.

    Parameters
    ----------
    func : callable
        A module-level function (it is pickled by name for the workers).
    items : sequence of tuple
        The positional arguments of each call (picklable).
    jobs : int
        Processes; 0 means one per core (:func:`resolve_jobs`), 1 runs in this process.
    done : callable, optional
        ``done(finished, total)`` after each item (progress).

    Returns
    -------
    list
        The results, in the order of ``items``.

    Raises
    ------
    KeyboardInterrupt
        On SIGINT or SIGTERM (``signal_name`` says which), after the workers stopped.
    """
    items = list(items)
    n = resolve_jobs(jobs, len(items))
    done = done or (lambda k, total: None)
    if n == 1:
        out = []
        for item in items:
            out.append(func(*item))
            done(len(out), len(items))
        return out
    from concurrent.futures import FIRST_COMPLETED, wait

    pool = workers.Pool(n)
    futures: list = []
    try:
        # one item per worker in flight: none waits in the pool's queue, so a stop has
        # nothing to cancel (measured: cancelling a queued item could hold the pool's
        # shutdown until Pool.interrupt's timeout) and each worker takes the next item
        pending: set = set()
        finished_count = 0
        while finished_count < len(items):
            while len(futures) < len(items) and len(pending) < n:
                fut = pool.submit(_call, func, items[len(futures)])
                futures.append(fut)
                pending.add(fut)
            finished, pending = wait(pending, return_when=FIRST_COMPLETED)
            for fut in finished:
                fut.result()  # an error or an interrupted worker raises here
                finished_count += 1
                done(finished_count, len(items))
        results = [f.result() for f in futures]
    except KeyboardInterrupt as exc:
        pool.interrupt(workers.interrupt_name(exc), futures, timeout=10.0)
        raise
    except BaseException:
        pool.shutdown(wait=False, cancel_futures=True)
        for p in pool.worker_processes():
            if p.is_alive():
                p.terminate()
        raise
    pool.shutdown(wait=True)
    return results

