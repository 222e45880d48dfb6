"""Run ``adamorph ARGS...``, stalling mid-write in the N-th atomic output of the run.

    python stall_nth_write_driver.py MARKER N ARGS...

Counts every ``atomic_output`` of the dataset build (dataset.json, each clip's HDF5, index.json);
in the N-th, after its first bytes reach the temp file, MARKER is written and the process sleeps,
so a test can ``kill -9`` it at a known point. Used by test_resume.py only.
"""

from __future__ import annotations

import contextlib
import sys
import time
from pathlib import Path


def main() -> None:
    marker, stall_at, args = Path(sys.argv[1]), int(sys.argv[2]), sys.argv[3:]
    from adamorph.io import atomic, hdf5
    from adamorph.dataset import build as dataset

    real = atomic.atomic_output
    calls = {"n": 0}

    @contextlib.contextmanager
    def counting_output(path, *a, **kw):
        calls["n"] += 1
        with real(path, *a, **kw) as handle:
            if calls["n"] == stall_at:
                handle.write(b"\x89HDF partial")
                handle.flush()
                marker.write_text(str(path))
                time.sleep(300)  # kill -9 arrives here
            yield handle

    hdf5.atomic_output = counting_output
    dataset.atomic_output = counting_output
    from adamorph_cli.main import cli

    cli.main(args=args, prog_name="adamorph")


if __name__ == "__main__":
    main()
