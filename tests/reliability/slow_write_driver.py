"""Run ``adamorph ARGS...`` with every atomic output stalling after its first write.

    python slow_write_driver.py MARKER ARGS...

After the first bytes reach the temp file, MARKER is written and the process sleeps, so a test can
send SIGINT at a known moment mid-write. Used by test_interrupts.py only.
"""

from __future__ import annotations

import contextlib
import sys
import time
from pathlib import Path


class StallingHandle:
    def __init__(self, handle, marker: Path) -> None:
        self._handle, self._marker, self._writes = handle, marker, 0

    def write(self, data) -> int:
        written = self._handle.write(data)
        self._writes += 1
        if self._writes == 1:
            self._handle.flush()
            self._marker.write_text("writing\n")
            time.sleep(120)  # SIGINT arrives here
        return written

    def __getattr__(self, name):
        return getattr(self._handle, name)


def main() -> None:
    marker, args = Path(sys.argv[1]), sys.argv[2:]
    from adamorph.io import atomic, hdf5, mcap_human

    real = atomic.atomic_output

    @contextlib.contextmanager
    def stalling_output(path, *args, **kwargs):
        with real(path, *args, **kwargs) as handle:
            yield StallingHandle(handle, marker)

    mcap_human.atomic_output = stalling_output
    hdf5.atomic_output = stalling_output
    from adamorph_cli.main import cli

    cli.main(args=args, prog_name="adamorph")


if __name__ == "__main__":
    main()
