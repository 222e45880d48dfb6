"""Property-based fuzzing of the three readers (short run; scripts/fuzz_long.py runs it long).

Random mutations of real files (the shipped BVH clips, an npz made from one with
``clip_to_amass_arrays``, the MCAP ``convert`` makes of it) may load or may fail, but only with an
``InputError`` subclass; a file that loads gives finite values. Derandomised so CI is repeatable.
"""

from __future__ import annotations

from fuzz_targets import TARGETS, bvh_seeds, check_bvh, check_mcap, check_npz, mcap_seeds, npz_seed_arrays
from hypothesis import HealthCheck, given, settings

EXAMPLES = {"bvh": 150, "npz": 120, "mcap": 150}
SHORT = dict(deadline=None, derandomize=True, database=None,
             suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large, HealthCheck.filter_too_much])


@settings(max_examples=EXAMPLES["bvh"], **SHORT)
@given(TARGETS["bvh"][1]())
def test_fuzz_bvh(data):
    check_bvh(data)


@settings(max_examples=EXAMPLES["npz"], **SHORT)
@given(TARGETS["npz"][1]())
def test_fuzz_npz(data):
    check_npz(data)


@settings(max_examples=EXAMPLES["mcap"], **SHORT)
@given(TARGETS["mcap"][1]())
def test_fuzz_mcap(data):
    check_mcap(data)


def test_seeds_are_good():
    """The unmutated seeds load: a mutation, not the seed, is what fails."""
    from reliability_helpers import make_corpus

    assert all(check_mcap(seed) == "summarised/read" for seed in mcap_seeds())
    assert all(check_bvh(seed) == "loaded" for seed in bvh_seeds())
    assert all(check_npz(make_corpus.npz_bytes(arrays)) == "loaded" for arrays in npz_seed_arrays())
