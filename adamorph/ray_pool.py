"""Per-clip jobs as Ray tasks, on a local Ray or a cluster: ``WorkerPool``'s interface.

Ray is an optional dependency (``pip install 'adamorph[ray]'``), imported only here and only
when a ``RayPool`` is made. Tasks write their outputs themselves, through ``atomic_output``, so
a run cut short leaves finished files and nothing half-written, exactly as the process pool.
"""

from __future__ import annotations

import logging
import os
import re
import socket
from collections.abc import Callable, Iterable, Iterator
from typing import Any

from adamorph.errors import InputError

INSTALL_HINT = "pip install 'adamorph[ray]'"


class ClusterError(InputError):
    """The Ray cluster named by ``--ray`` cannot be reached, or lost a task for good."""


def import_ray() -> Any:
    """The ``ray`` module, or a one-line error saying how to install it."""
    try:
        import ray  # noqa: PLC0415 - optional, only with --ray
    except ImportError:
        raise ClusterError(f"--ray: Ray is not installed ({INSTALL_HINT})") from None
    return ray


_INSTALLED: str | None = None  # the initializer call this worker process last ran (its object id)


def _run(func: Callable[[Any], Any], item: Any, cwd: str, setup: list) -> Any:
    """One task on a Ray worker: the pool's initializer once per worker process, then ``func``."""
    global _INSTALLED
    if os.path.isdir(cwd):  # relative paths mean what they meant to the caller (shared storage)
        os.chdir(cwd)
    if setup:
        initializer, ref = setup
        if _INSTALLED != ref.hex():
            import ray  # noqa: PLC0415

            initializer(*ray.get(ref))
            _INSTALLED = ref.hex()
    return func(item)


class RayPool:
    """``with RayPool(address, workers) as pool: pool.imap_unordered(func, items)``.

    ``address``: None or "" for ``ray.init()`` (a local Ray, or the one ``RAY_ADDRESS`` names),
    else a cluster address (``auto``, ``ray://host:10001``). A Ray session that is already
    initialised is used as it is and left running. ``workers`` caps the tasks in flight
    (default: all submitted at once, so an autoscaling cluster sees the whole demand).
    ``initializer(*initargs)`` runs once in each worker process before its first task, as with
    ``multiprocessing.Pool``; the arguments travel once through Ray's object store.
    """

    def __init__(self, address: str | None = None, workers: int | None = None,
                 initializer: Callable[..., None] | None = None, initargs: tuple = ()) -> None:
        self.ray = import_ray()
        self.address = address or None
        self.workers = workers
        self.initializer, self.initargs = initializer, initargs
        self._started = False
        self._pending: list = []

    def __enter__(self) -> RayPool:
        ray = self.ray
        if not ray.is_initialized():
            options: dict[str, Any] = {"logging_level": logging.WARNING}
            if self.address is None and not os.environ.get("RAY_ADDRESS"):
                options["include_dashboard"] = False  # a fresh local Ray: no dashboard to start
            if self.address is not None:
                check_reachable(self.address)
            try:
                ray.init(address=self.address, **options)
            except (ConnectionError, RuntimeError, ValueError) as exc:
                where = self.address or os.environ.get("RAY_ADDRESS") or "local"
                raise ClusterError(f"--ray {where}: cannot start or reach Ray ({_first_line(exc)})") from None
            self._started = True
        self._setup = [self.initializer, ray.put(self.initargs)] if self.initializer is not None else []
        self._remote = ray.remote(num_cpus=1)(_run)
        return self

    def __exit__(self, *exc_info: object) -> None:
        if self._pending:  # interrupted: the tasks still running unwind (their temp files removed)
            for ref in self._pending:
                self.ray.cancel(ref)
            self._pending = []
        if self._started:
            self.ray.shutdown()
            self._started = False

    def imap_unordered(self, func: Callable[[Any], Any], items: Iterable[Any]) -> Iterator[Any]:
        """``func(item)`` for every item, yielded as tasks finish."""
        ray = self.ray
        cwd = os.getcwd()
        queue = iter(items)
        limit = self.workers or float("inf")

        def submit() -> bool:
            for item in queue:
                self._pending.append(self._remote.remote(func, item, cwd, self._setup))
                return True
            return False

        while len(self._pending) < limit and submit():
            pass
        while self._pending:
            ready, self._pending = ray.wait(self._pending, num_returns=1)
            try:
                result = ray.get(ready[0])
            except ray.exceptions.RayTaskError:  # func itself raised (strict runs): also of the cause's type
                raise
            except ray.exceptions.RayError as exc:  # a worker or node died, after Ray's own retries
                raise ClusterError(f"--ray: a task was lost ({_first_line(exc)}); run the same command "
                                   f"again to resume") from None
            submit()
            yield result


def check_reachable(address: str) -> None:
    """A one-line error for a HOST:PORT or ray://HOST:PORT nobody answers on: ray.init retries
    such an address for minutes (over 5 min measured with Ray 2.61) before it gives up."""
    match = re.fullmatch(r"(?:ray://)?\[?([\w.\-:]+?)\]?:(\d+)", address)
    if match is None:
        return  # auto, local: Ray itself answers at once
    try:
        socket.create_connection((match[1], int(match[2])), timeout=10).close()
    except OSError as exc:
        raise ClusterError(f"--ray {address}: no Ray answers there ({exc.strerror or exc}); start the "
                           f"head node with `ray start --head`, or check the address") from None


def _first_line(exc: BaseException) -> str:
    text = str(exc).strip()
    return text.splitlines()[0] if text else type(exc).__name__
