"""The process pool of every parallel job that writes outputs (teacher, dataset build, convert,
retarget): Ctrl-C and SIGTERM end it without tracebacks or half-written temp files."""

from __future__ import annotations

import multiprocessing
import multiprocessing.pool
import signal
import sys
from collections.abc import Callable
from typing import Any


def _exit_on_sigterm(signum: int, _frame: object) -> None:
    sys.exit(128 + signum)


def init_pool_worker() -> None:
    """``multiprocessing.Pool`` initializer: workers ignore SIGINT.

    Ctrl-C reaches the whole process group; the interrupt is the parent's to handle (otherwise
    each worker prints its own KeyboardInterrupt traceback). The parent's pool then ends the
    workers with SIGTERM (see ``_CleanExitTask`` for what that does)."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_DFL)


class _CleanExitTask:
    """A pool task during which SIGTERM raises SystemExit, so a half-written output's temp file
    is removed as ``io.atomic.atomic_output`` unwinds (the default action would end the process at once
    and leave it behind).

    Only *during* the task: a Python handler runs in the main thread, but the kernel may hand
    the signal to another thread (OpenBLAS's). A busy main thread still notices at its next
    bytecode; an idle worker blocked on the task queue's lock does not wake, and
    ``Pool.terminate`` then waited for it forever (1 hang in ~15 runs of a 12-robot ``ik``).
    Between tasks SIGTERM keeps its default action, which ends the process from any thread."""

    def __init__(self, func: Callable[[Any], Any]) -> None:
        self.func = func

    def __call__(self, task: Any) -> Any:
        signal.signal(signal.SIGTERM, _exit_on_sigterm)
        try:
            return self.func(task)
        finally:
            signal.signal(signal.SIGTERM, signal.SIG_DFL)


class WorkerPool(multiprocessing.pool.Pool):
    """A fork pool for jobs whose workers write outputs: ``init_pool_worker`` in every worker,
    and every task given to ``imap`` / ``imap_unordered`` (the two our jobs use) run as a
    ``_CleanExitTask``. Use it as ``with WorkerPool(n) as pool:``."""

    def __init__(self, workers: int) -> None:
        super().__init__(workers, initializer=init_pool_worker, context=multiprocessing.get_context("fork"))

    def imap(self, func, iterable, chunksize=1):  # noqa: ANN001, ANN201 (Pool's signature)
        return super().imap(_CleanExitTask(func), iterable, chunksize)

    def imap_unordered(self, func, iterable, chunksize=1):  # noqa: ANN001, ANN201
        return super().imap_unordered(_CleanExitTask(func), iterable, chunksize)
