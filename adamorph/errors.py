"""The one exception family for bad user input: the CLI turns these into a one-line error, exit 2."""

from __future__ import annotations


class InputError(ValueError):
    """A user file or argument cannot be used. ``str(err)`` starts with the file it is about."""
