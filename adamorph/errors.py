"""The one exception family for bad user input: the CLI turns these into a one-line error, exit 2."""

from __future__ import annotations

import errno


class InputError(ValueError):
    """A user file or argument cannot be used. ``str(err)`` starts with the file it is about."""


_OS_HINTS = {
    errno.ENOSPC: "free some disk space or write elsewhere",
    errno.EDQUOT: "free some disk space or write elsewhere",
    errno.EFBIG: "the file system or a size limit refuses files this big; write elsewhere",
    errno.EROFS: "choose a writable output location",
    errno.EACCES: "check the permissions, or choose another location",
    errno.EPERM: "check the permissions, or choose another location",
    errno.ENOENT: "check the path",
    errno.ENOTDIR: "a part of the path is a file, not a folder",
    errno.EISDIR: "give a file name, not a folder",
}


def describe_os_error(exc: OSError, default_name: object = "") -> str:
    """``FILE: what is wrong (what to do)`` for an OSError from reading or writing a file."""
    name = exc.filename or default_name
    hint = _OS_HINTS.get(exc.errno) if exc.errno is not None else None
    what = exc.strerror or str(exc)
    return f"{name}: {what}" + (f" ({hint})" if hint else "")
