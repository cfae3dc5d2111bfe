"""Worker processes of ``hpa compare``, ``sweep``, ``worst`` and ``paper``: signals and lifetime.

:class:`Pool` is a ``concurrent.futures.ProcessPoolExecutor`` whose workers behave under
signals and outlive their parent by at most :data:`PARENT_POLL` s:

- SIGTERM or SIGINT reaching a worker (Ctrl-C in a terminal or ``kill -TERM -PGID`` reach
  the whole process group; the parent forwards its own with :meth:`Pool.interrupt`) stops
  the task running in it: :class:`WorkerInterrupt` is raised there once, so a simulation
  ends at the next sample as ``"status": "incomplete"`` (:mod:`amplifier.simulation` reads
  ``signal_name``) and is returned (or written) as such. A signal that comes once the
  simulation is over (inside :class:`finishing`: judging and writing the run folder) does
  not throw the finished run away: it is let through, the run is written. A second signal
  during the same task is ignored (the part simulated is being written), and so is a
  signal to an idle worker: the pool's shutdown ends it, without a traceback.
- Once the parent stops (:meth:`Pool.interrupt` sets a shared event), a task that has not
  started yet is skipped: :func:`stopping` tells the task function, which returns at once.
  The pool drains in moments and its workers exit normally.
- A worker whose parent is gone (killed by SIGKILL, say) exits silently on its own.

A task function wraps its work in ``with workers.task():`` and checks :func:`stopping`
first.
"""

from __future__ import annotations

import _thread
import multiprocessing
import os
import signal
import sys
import threading
import time
from concurrent.futures import Future, ProcessPoolExecutor, wait
from typing import Callable, Iterable

from amplifier.output import alive

PARENT_POLL = 0.25
"""Seconds between two checks that a worker's parent still lives."""

DRAIN_TIMEOUT = 30.0
"""Seconds :meth:`Pool.interrupt` waits for interrupted tasks before killing workers."""

REDELIVER_DELAY = 0.01
"""Seconds after which a signal whose interrupt was lost in a C callback is delivered again."""

SIGNAL_NAMES = {signal.SIGTERM: "SIGTERM", signal.SIGINT: "SIGINT"}
EXIT_CODES = {"SIGTERM": 143, "SIGINT": 130}
"""Exit codes of a command stopped by a signal (128 + its number, docs/reference.md)."""


class WorkerInterrupt(KeyboardInterrupt):
    """A signal stopped the task running in a worker (raised once per task)."""

    def __init__(self, signal_name: str = "SIGTERM"):
        super().__init__(signal_name)
        self.signal_name = signal_name
        self.exit_code = EXIT_CODES.get(signal_name, 130)


class Stopped(KeyboardInterrupt):
    """A command stopped by a signal after writing what it had.

    ``hpa`` prints ``hpa COMMAND: interrupted by SIGNAL; DETAIL`` and exits with
    :attr:`exit_code` (130 for SIGINT, 143 for SIGTERM).
    """

    def __init__(self, signal_name: str = "SIGINT", detail: str = ""):
        super().__init__(signal_name)
        self.signal_name = signal_name
        self.exit_code = EXIT_CODES.get(signal_name, 130)
        self.detail = detail


def interrupt_name(exc: BaseException) -> str:
    """``"SIGTERM"`` or ``"SIGINT"``: which signal an interrupt came from."""
    return getattr(exc, "signal_name", "SIGINT")


# ---------------------------------------------------------------- how many, how started


def cores() -> int:
    """The cores this process may run on (its CPU affinity where the OS says, else all)."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except (AttributeError, OSError):
        return max(1, os.cpu_count() or 1)


def count(requested: int, work: int) -> int:
    """Worker processes for ``work`` independent tasks when ``requested`` (0: one per
    core): never more than the tasks nor than the cores (``--jobs 500`` on a 2-core
    machine for 2 variants starts 2), at least 1."""
    n = int(requested) or cores()
    return max(1, min(n, cores(), max(1, int(work))))


def _other_threads() -> list:
    """The threads besides this one that could hold a lock when this one forks: all but
    the management threads of earlier process pools (``concurrent.futures``, which stay a
    moment after a pool's shutdown and never touch what a worker uses)."""
    from concurrent.futures import process

    manager = getattr(process, "_ExecutorManagerThread", ())
    me = threading.current_thread()
    return [t for t in threading.enumerate()
            if t is not me and t.is_alive() and not isinstance(t, manager)]


def context():
    """The ``multiprocessing`` context a :class:`Pool` starts its workers with.

    The platform's default, unless that is ``fork`` and this process runs other threads
    (:func:`_other_threads`):
    a thread may hold a lock at the moment of the fork (numba's import or compiler lock, a
    stream's), which the child would inherit held by a thread it does not have, and wait
    for forever (``amplifier.run`` in one thread while another calls
    ``amplifier.compare(..., jobs=2)``). The workers then start from a fresh
    single-threaded server instead (``forkserver``, ``spawn`` where there is none), which
    imports the package once; as with any non-fork start, what a task refers to must be
    importable (a script's own controller class lives in its ``__main__``, guarded by
    ``if __name__ == "__main__":``).
    """
    default = multiprocessing.get_start_method(allow_none=True) or \
        multiprocessing.get_context().get_start_method()
    if default != "fork" or not _other_threads():
        return multiprocessing.get_context()
    methods = multiprocessing.get_all_start_methods()
    ctx = multiprocessing.get_context("forkserver" if "forkserver" in methods else "spawn")
    if ctx.get_start_method() == "forkserver":
        ctx.set_forkserver_preload(["amplifier.workers", "amplifier.runner"])
    return ctx


# ---------------------------------------------------------------- in the worker


class _State:
    in_task = 0                  # nesting depth of :class:`task`
    finishing = 0                # nesting depth of :class:`finishing`
    raised = False               # WorkerInterrupt was raised in the current task
    event = None                 # the parent's stop event (multiprocessing.Event)


_STATE = _State()


def _on_signal(signum, frame) -> None:
    if _STATE.in_task and not _STATE.raised:
        _STATE.raised = True
        if not _STATE.finishing:
            raise WorkerInterrupt(SIGNAL_NAMES.get(signum, "SIGTERM"))
    # idle, or this task is already stopping: the pool's shutdown ends the worker


_SIGNUMS = {"SIGTERM": signal.SIGTERM, "SIGINT": signal.SIGINT}
_previous_unraisable = None


def _unraisable(unraisable) -> None:
    """``sys.unraisablehook``: a signal's interrupt raised where Python cannot propagate
    it (a ctypes callback, such as llvmlite's object-cache notification while numba loads
    or compiles a kernel; a ``__del__``) would be printed as "Exception ignored" and lost,
    and the command would go on as if never signalled. Deliver that signal again instead,
    quietly: its handler raises the interrupt at the main thread's next Python step,
    outside the callback."""
    exc = unraisable.exc_value
    if isinstance(exc, KeyboardInterrupt):
        name = getattr(exc, "signal_name", "SIGINT")
        if isinstance(exc, WorkerInterrupt):
            _STATE.raised = False  # it never reached the task: the next one raises
        # from another thread a moment later, so that the handler runs once this callback
        # has returned (should it still be inside one then, this hook delivers it again);
        # _thread: threading.Thread.start would wait here for the thread
        _thread.start_new_thread(_signal_main, (_SIGNUMS.get(name, signal.SIGINT),))
        return
    where = str(getattr(unraisable.object, "__module__", "") or "")
    if _QUIET and where.startswith(_HALF_BUILT):
        return
    (_previous_unraisable or sys.__unraisablehook__)(unraisable)


_HALF_BUILT = ("llvmlite.", "numba.")
"""Modules whose objects an interrupted compile leaves half built (:func:`quiet_half_built`)."""
_QUIET = False


def quiet_half_built() -> None:
    """After an interrupt: a numba compile cut short leaves half-built llvmlite objects
    whose finalizers fail as the interpreter exits ("Exception ignored in ... __del__");
    from now on :func:`_unraisable` says nothing of those (the command has already said
    it was interrupted, in one line)."""
    global _QUIET
    _QUIET = True
    redeliver_lost_signals()


def _signal_main(signum: int) -> None:
    time.sleep(REDELIVER_DELAY)
    try:
        signal.pthread_kill(threading.main_thread().ident, signum)
    except (ValueError, OSError, AttributeError):
        pass


def redeliver_lost_signals() -> None:
    """Install :func:`_unraisable` as ``sys.unraisablehook`` (once per process; the hook
    it replaces still sees every other unraisable exception)."""
    global _previous_unraisable
    if sys.unraisablehook is not _unraisable:
        _previous_unraisable = sys.unraisablehook
        sys.unraisablehook = _unraisable


def init(parent_pid: int | None = None, event=None) -> None:
    """Make this process a quiet worker (the first thing a pool's initializer does).

    Parameters
    ----------
    parent_pid : int, optional
        The process not to outlive (default: this process's parent at the call).
    event : multiprocessing.Event, optional
        Set by the parent when it stops (:func:`stopping`).
    """
    _STATE.in_task, _STATE.finishing, _STATE.raised, _STATE.event = 0, 0, False, event
    redeliver_lost_signals()
    for sig in SIGNAL_NAMES:
        try:
            signal.signal(sig, _on_signal)
        except (ValueError, OSError):  # not the main thread of the worker
            pass
    ppid = os.getppid()
    threading.Thread(target=_watch_parent, args=(parent_pid or ppid, ppid), daemon=True,
                     name="hpa-parent-watch").start()


def _watch_parent(parent_pid: int, ppid: int) -> None:
    """Exit silently once the parent is gone (this process reparented, or no parent)."""
    while True:
        time.sleep(PARENT_POLL)
        if os.getppid() != ppid or not alive(parent_pid):
            os._exit(0)


def stopping() -> bool:
    """Whether the parent is stopping (a task not started yet should not start)."""
    event = _STATE.event
    try:
        return bool(event is not None and event.is_set())
    except (OSError, ValueError):  # the parent is gone with its semaphore
        return True


class task:
    """Context manager around one task: a signal meanwhile raises :class:`WorkerInterrupt`
    (once); outside it a signal does nothing."""

    def __enter__(self):
        if _STATE.in_task == 0:
            _STATE.raised = False
        _STATE.in_task += 1
        return self

    def __exit__(self, *exc):
        _STATE.in_task -= 1
        return False


class finishing:
    """Context manager around the end of a task that must not be interrupted (a finished
    simulation being judged and written): a signal meanwhile only stops the task from
    being interrupted later. Does nothing outside a worker's task."""

    def __enter__(self):
        _STATE.finishing += 1
        return self

    def __exit__(self, *exc):
        _STATE.finishing -= 1
        return False


def _initializer(parent_pid: int, event, initializer, initargs) -> None:
    init(parent_pid, event)
    if initializer is not None:
        initializer(*initargs)


# ---------------------------------------------------------------- the parent's side


class signals_ignored:
    """Context manager for a command that is already stopping on a signal: inside the block
    (main thread only; elsewhere it does nothing) SIGINT and SIGTERM are ignored, so what
    the command has is written whole. A later signal (a second Ctrl-C, or the command's
    own SIGTERM arriving after a worker's interrupted result reached it first, as happens
    when a process group is signalled) would otherwise abort the write. The previous
    handlers are back at the end."""

    def __enter__(self) -> "signals_ignored":
        self._old: dict = {}
        if threading.current_thread() is not threading.main_thread():
            return self
        for sig in SIGNAL_NAMES:
            try:
                self._old[sig] = signal.signal(sig, signal.SIG_IGN)
            except (ValueError, OSError):
                pass
        return self

    def __exit__(self, *exc) -> bool:
        for sig, handler in self._old.items():
            signal.signal(sig, handler if handler is not None else signal.SIG_DFL)
        return False


class Pool(ProcessPoolExecutor):
    """A ``ProcessPoolExecutor`` of quiet workers (see the module docstring).

    Parameters
    ----------
    jobs : int
        Worker processes.
    initializer, initargs
        As for ``ProcessPoolExecutor``; run after :func:`init`.
    """

    def __init__(self, jobs: int, initializer: Callable | None = None, initargs: tuple = ()):
        ctx = context()
        self.jobs = int(jobs)
        self.stop_event = ctx.Event()
        super().__init__(max_workers=jobs, mp_context=ctx, initializer=_initializer,
                         initargs=(os.getpid(), self.stop_event, initializer, tuple(initargs)))

    def worker_processes(self) -> list:
        """The ``multiprocessing.Process`` handles of the workers started so far."""
        return [p for p in list((getattr(self, "_processes", None) or {}).values())
                if p is not None]

    def interrupt(self, signal_name: str = "SIGTERM", futures: Iterable[Future] = (),
                  timeout: float = DRAIN_TIMEOUT) -> None:
        """Stop: skip what has not started, send ``signal_name`` to the workers (their
        running tasks end as interrupted), wait up to ``timeout`` s for ``futures`` and
        the workers, and kill what still runs then (or at a second interrupt)."""
        sig = signal.SIGINT if signal_name == "SIGINT" else signal.SIGTERM
        procs = self.worker_processes()
        try:
            self.stop_event.set()
            for p in procs:
                try:
                    if p.is_alive() and p.pid:
                        os.kill(p.pid, sig)
                except (ProcessLookupError, OSError, ValueError):
                    pass
            self.shutdown(wait=False, cancel_futures=True)
            deadline = time.monotonic() + timeout
            pending = [f for f in futures if not f.done()]
            if pending:
                wait(pending, timeout=max(0.0, deadline - time.monotonic()))
            for p in procs:
                p.join(max(0.0, deadline - time.monotonic()))
        except KeyboardInterrupt:  # a second Ctrl-C or SIGTERM: no more waiting
            pass
        finally:
            for p in procs:
                if p.is_alive():
                    p.kill()
            for p in procs:
                p.join(5)
