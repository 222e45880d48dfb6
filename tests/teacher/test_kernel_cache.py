"""The kernel package drops its numba caches when any of its sources changes (numba checks only a
function's own file, so a kernel that inlined a sibling module's function would keep its old code)."""

from __future__ import annotations

from pathlib import Path

from adamorph.teacher.kernel import _drop_stale_caches


def _package(tmp_path: Path) -> tuple[Path, Path]:
    (tmp_path / "fk.py").write_text("x = 1\n")
    (tmp_path / "driver.py").write_text("y = 2\n")
    cache = tmp_path / "__pycache__"
    cache.mkdir()
    return tmp_path, cache


def _cached(cache: Path) -> Path:
    entry = cache / "driver.run-10.py311.nbi"
    entry.write_bytes(b"index")
    (cache / "driver.run-10.py311.1.nbc").write_bytes(b"code")
    return entry


def test_caches_kept_while_the_sources_are_unchanged(tmp_path: Path) -> None:
    package, cache = _package(tmp_path)
    _drop_stale_caches(package)  # first sight: stamps the sources
    entry = _cached(cache)
    _drop_stale_caches(package)
    assert entry.exists()


def test_a_sibling_module_edit_drops_every_cache(tmp_path: Path) -> None:
    package, cache = _package(tmp_path)
    _drop_stale_caches(package)
    entry = _cached(cache)
    bytecode = cache / "driver.cpython-311.pyc"
    bytecode.write_bytes(b"pyc")
    (package / "fk.py").write_text("x = 3\n")  # the driver's own file is unchanged
    _drop_stale_caches(package)
    assert not entry.exists() and not list(cache.glob("*.nbc"))
    assert bytecode.exists()  # only numba's files go
    other = _cached(cache)  # recompiled against the new source: kept from now on
    _drop_stale_caches(package)
    assert other.exists()


def test_the_installed_package_is_stamped() -> None:
    import adamorph.teacher.kernel as kernel  # noqa: PLC0415

    stamp = Path(kernel.__file__).parent / "__pycache__" / "kernel-sources.sha256"
    assert stamp.is_file() and len(stamp.read_text()) == 64
