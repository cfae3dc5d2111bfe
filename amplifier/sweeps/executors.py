"""Where the variants run: a local process pool, this process (``--jobs 1``) or Dask.

Each executor has ``submit(batch)``, ``wait(pending)``, ``broken(exc)``, ``interrupt(signal)``
and ``shutdown(cancel)``; a batch is a few ``(variant, values, controller)`` tasks
(:func:`batch_size`).
"""

from __future__ import annotations


from amplifier import workers
from amplifier.sweeps.variant import Context, _dask_task, _init_worker, _task, _warm, run_batch


BATCH_MAX = 16
"""At most this many variants go to a worker in one round trip."""


def batch_size(todo: int, window: int) -> int:
    """Variants per round trip for ``todo`` variants and ``window`` tasks in flight: a few,
    to spread the pickling and the parent's work, but at least four rounds per slot so that
    every core stays busy to the end; one each for small sweeps."""
    return max(1, min(BATCH_MAX, todo // (4 * window)))


class LocalExecutor:
    """A process pool; a crashed worker is replaced and its tasks are retried once."""

    def __init__(self, ctx: Context, jobs: int):
        self.ctx, self.jobs = ctx, max(1, jobs)
        self.window = 2 * self.jobs
        self._pool = None

    def _make(self):
        self._pool = workers.Pool(self.jobs, initializer=_init_worker, initargs=(self.ctx,))

    def submit(self, task):
        if self._pool is None:
            self._make()
        return self._pool.submit(_task, task)

    def wait(self, pending):
        from concurrent.futures import FIRST_COMPLETED, wait

        return wait(pending, return_when=FIRST_COMPLETED)

    def broken(self, exc: BaseException) -> bool:
        from concurrent.futures.process import BrokenProcessPool

        if isinstance(exc, BrokenProcessPool):
            self.shutdown(cancel=True)
            return True
        return False

    def interrupt(self, signal_name: str) -> None:
        """Stop on a signal: skip what has not started, interrupt what runs (its rows are
        not results) and end the workers within seconds."""
        if self._pool is not None:
            pool, self._pool = self._pool, None
            pool.interrupt(signal_name, timeout=10.0)

    def shutdown(self, cancel: bool = False) -> None:
        if self._pool is not None:
            pool, self._pool = self._pool, None
            if cancel:
                procs = pool.worker_processes()
                pool.shutdown(wait=False, cancel_futures=True)
                for p in procs:  # the workers this pool started, by their handles
                    if p.is_alive():
                        p.terminate()
                for p in procs:
                    p.join(5)
            else:
                pool.shutdown(wait=True)


class InlineExecutor(LocalExecutor):
    """``--jobs 1``: the variants run in this process, one after another."""

    def __init__(self, ctx: Context):
        super().__init__(ctx, 1)
        self.window = 1
        _warm(ctx)

    def submit(self, task):
        from concurrent.futures import Future

        fut: Future = Future()
        try:
            fut.set_result(run_batch(self.ctx, task))
        except KeyboardInterrupt:
            raise
        except Exception as exc:
            fut.set_exception(exc)
        return fut

    def wait(self, pending):
        return set(pending), set()

    def interrupt(self, signal_name: str) -> None:
        pass

    def shutdown(self, cancel: bool = False) -> None:
        pass


class DaskExecutor:
    """Tasks on a Dask distributed scheduler (``pip install 'dask[distributed]'``)."""

    def __init__(self, ctx: Context, address: str | None, jobs: int):
        try:
            from dask.distributed import Client
        except ImportError:
            raise ImportError("--executor dask needs dask.distributed: "
                              "pip install 'dask[distributed]'") from None
        if not address:
            raise ValueError("--executor dask needs --scheduler ADDRESS (e.g. tcp://host:8786)")
        self.client = Client(address, timeout="30s", set_as_default=False)
        workers = sum(self.client.nthreads().values()) or 1
        self.window = 2 * (jobs or workers)
        self._ctx = self.client.scatter(ctx, broadcast=True, hash=False)
        self._done = None

    def submit(self, task):
        from dask.distributed import as_completed

        fut = self.client.submit(_dask_task, self._ctx, task, pure=False)
        if self._done is None:
            with self.client.as_current():
                self._done = as_completed([fut])
        else:
            self._done.add(fut)
        return fut

    def wait(self, pending):
        with self.client.as_current():
            fut = next(self._done)
        return {fut}, set(pending) - {fut}

    def broken(self, exc: BaseException) -> bool:
        return False

    def interrupt(self, signal_name: str) -> None:
        self.shutdown(cancel=True)

    def shutdown(self, cancel: bool = False) -> None:
        try:
            self.client.close()
        except Exception:
            pass
