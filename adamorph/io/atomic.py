"""Crash-safe output files: a result either appears complete or not at all."""

from __future__ import annotations

import contextlib
import os
import secrets
from collections.abc import Iterable, Iterator
from pathlib import Path
from typing import BinaryIO

from adamorph.errors import InputError


class OutputPathError(InputError):
    """The output path would overwrite one of the inputs."""


def refuse_overwriting_inputs(output: str | os.PathLike, inputs: Iterable[str | os.PathLike]) -> None:
    """Raise ``OutputPathError`` if ``output`` is (or links to) any of ``inputs``."""
    out = Path(output).resolve()
    for item in inputs:
        candidate = Path(item)
        same = candidate.resolve() == out
        if not same and out.exists() and candidate.exists():
            same = os.path.samefile(out, candidate)  # hard links, bind mounts
        if same:
            raise OutputPathError(f"{output}: output path is also an input ({item}); choose another")


@contextlib.contextmanager
def atomic_output(path: str | os.PathLike, durable: bool = True) -> Iterator[BinaryIO]:
    """Open a binary temp file next to ``path``; on success fsync it and rename it over ``path``.

    The temp file lives in the same directory so ``os.replace`` is an atomic rename on the same
    file system. On any exception, KeyboardInterrupt included, the temp file is removed and
    ``path`` is left untouched. ``durable=False`` skips the fsyncs (the rename is still atomic,
    so readers never see a partial file): batch jobs that write thousands of small files do one
    ``os.sync()`` at the end instead (measured 2.5 ms per file saved, ~20% of a short clip).
    """
    target = Path(path)
    temp_name = target.parent / f".{target.name}.{secrets.token_hex(6)}.tmp"
    fd = handle = None
    # The temp file is created inside the try: a Ctrl-C landing right after os.open still removes it.
    try:
        # os.open with 0o666 lets the umask decide the final permissions, as for a plain open().
        fd = os.open(temp_name, os.O_WRONLY | os.O_CREAT | os.O_EXCL | getattr(os, "O_BINARY", 0), 0o666)
        handle = os.fdopen(fd, "wb")
        yield handle  # type: ignore[misc]
        handle.flush()
        if durable:
            os.fsync(handle.fileno())
        handle.close()
        os.replace(temp_name, target)
    except BaseException as exc:
        with contextlib.suppress(OSError):  # closing flushes, which fails again on a full disk
            if handle is not None:
                handle.close()
            elif fd is not None:
                os.close(fd)
        if fd is not None:  # (if os.open itself failed there is no temp file, maybe someone else's)
            with contextlib.suppress(OSError):  # gone, or a read-only folder
                os.unlink(temp_name)
        if isinstance(exc, OSError):
            raise _renamed(exc, temp_name, target) from None
        raise
    if durable:
        _fsync_directory(target.parent)


def _renamed(exc: OSError, temp: Path, target: Path) -> OSError:
    """``exc`` naming ``target`` instead of our temp file (the user never asked for that name)."""
    if exc.filename is not None and Path(exc.filename) == temp:
        renamed = OSError(exc.errno, exc.strerror, str(target))
    elif exc.filename is None and exc.errno:  # a write to our handle (ENOSPC, EFBIG), or h5py
        renamed = OSError(exc.errno, os.strerror(exc.errno), str(target))
    else:
        return exc
    renamed.__cause__ = exc.__cause__
    return renamed


def _fsync_directory(directory: Path) -> None:
    """Make the rename itself durable (best effort: not every platform can fsync a directory)."""
    with contextlib.suppress(OSError):
        fd = os.open(directory, os.O_RDONLY)
        try:
            os.fsync(fd)
        finally:
            os.close(fd)


@contextlib.contextmanager
def atomic_path(path: str | os.PathLike) -> Iterator[Path]:
    """Like ``atomic_output`` for libraries that want a file *name* (h5py, rerun, ffmpeg).

    Yields a temp path in the same directory; renamed over ``path`` only if the block succeeds.
    """
    target = Path(path)
    temp = target.parent / f".{target.stem}.{secrets.token_hex(6)}.tmp{target.suffix}"
    try:
        yield temp
        if not temp.exists():
            raise FileNotFoundError(f"{temp}: nothing was written")
        os.replace(temp, target)
    except BaseException as exc:
        with contextlib.suppress(OSError):  # gone, or a read-only folder
            os.unlink(temp)
        if isinstance(exc, OSError):
            raise _renamed(exc, temp, target) from None
        raise
    _fsync_directory(target.parent)
