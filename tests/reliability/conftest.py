"""Fixtures of the reliability tests: the bad-input corpus and small good files, made once per run."""

from __future__ import annotations

import signal
from pathlib import Path

import numpy as np
import pytest
from reliability_helpers import make_corpus


@pytest.fixture(scope="session", autouse=True)
def sigint_as_in_a_terminal() -> None:
    """The Ctrl-C tests' children must start with SIGINT at its default, as a foreground command
    does. A shell starts background jobs (``pytest &``, nohup) with SIGINT ignored, and an ignored
    signal stays ignored across exec: Python would then install no KeyboardInterrupt handler and
    the tests' SIGINT would do nothing. A handler set here is reset to the default in each child."""
    if signal.getsignal(signal.SIGINT) == signal.SIG_IGN:
        signal.signal(signal.SIGINT, signal.default_int_handler)


@pytest.fixture(scope="session")
def corpus(tmp_path_factory) -> tuple[Path, list]:
    directory = tmp_path_factory.mktemp("bad_corpus")
    return directory, make_corpus.make_corpus(directory)


@pytest.fixture(scope="session")
def good_files(tmp_path_factory) -> dict[str, Path]:
    """A short real BVH, an npz made from it, and the MCAP convert makes of it."""
    directory = tmp_path_factory.mktemp("good")
    bvh = directory / "small.bvh"
    bvh.write_text(make_corpus.small_bvh_text())
    npz = directory / "small_amass.npz"
    np.savez(npz, **make_corpus.good_npz_arrays("smplh"))
    mcap = directory / "small.mcap"
    mcap.write_bytes(make_corpus.good_mcap_bytes(directory))
    return {"bvh": bvh, "npz": npz, "mcap": mcap}
