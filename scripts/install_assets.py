#!/usr/bin/env python
"""Unpack the data files (MJCF, URDF, meshes, textures) of robot asset wheels and sdists.

The asset packages' own dependency pins conflict with adamorph's, and only their model files are
needed, so they are not pip-installed: ``install.sh`` downloads the exact versions with
``pip download --no-deps`` and this script extracts their data files into

    <venv>/share/adamorph/assets/<distribution-name>/<path relative to the install root>

which is where ``adamorph.robots.assets.locate_asset`` looks (``ADAMORPH_ASSETS_DIR`` overrides
it). For a wheel a member's path is relative to site-packages (``<name>.data/purelib`` and
``platlib`` count as site-packages); for an sdist the top-level ``<name>-<version>/`` folder is
stripped, so ``loco_mujoco/...`` lands where the installed package would have put it. Python code,
compiled extension modules, byte code and the dist-info / egg-info metadata are skipped, and so
are an sdist's top-level files (setup.py, PKG-INFO, README...), which pip never installs.

    .venv/bin/python -m pip download --no-deps --dest /tmp/assets loco-mujoco==0.4.1
    .venv/bin/python scripts/install_assets.py /tmp/assets           # every archive in a folder
    .venv/bin/python scripts/install_assets.py a.whl b.tar.gz --dest DIR

Standard library only. Each distribution is unpacked into a temporary folder next to its target
and renamed into place, replacing an older copy, so an interrupted run leaves the old copy or the
new one, never a mix.
"""

from __future__ import annotations

import argparse
import email.parser
import json
import os
import re
import shutil
import sys
import tarfile
import zipfile
from collections.abc import Iterator
from pathlib import Path, PurePosixPath

ASSETS_DIR_ENV = "ADAMORPH_ASSETS_DIR"
MARKER = ".adamorph-asset.json"  # name, version and archive of an unpacked distribution
CODE_SUFFIXES = {".py", ".pyc", ".pyo", ".pyi", ".pyx", ".pxd", ".so", ".pyd", ".dll", ".dylib"}
SDIST_SUFFIXES = (".tar.gz", ".tgz", ".tar.bz2", ".tar.xz", ".tar", ".zip")


class AssetArchiveError(Exception):
    """The archive cannot be read or holds an unsafe path."""


def default_assets_dir() -> Path:
    """``$ADAMORPH_ASSETS_DIR`` or ``<sys.prefix>/share/adamorph/assets``."""
    env = os.environ.get(ASSETS_DIR_ENV)
    return Path(env) if env else Path(sys.prefix) / "share" / "adamorph" / "assets"


def normalize_name(name: str) -> str:
    """PEP 503 form of a distribution name: ``Loco_Mujoco`` -> ``loco-mujoco``."""
    return re.sub(r"[-_.]+", "-", name).lower()


def is_code(path: PurePosixPath) -> bool:
    """Python sources, byte code and compiled extension modules (``x.so``, ``x.so.1``)."""
    suffixes = {s.lower() for s in path.suffixes}
    return "__pycache__" in path.parts or bool(suffixes & CODE_SUFFIXES)


def _safe(name: str) -> PurePosixPath:
    path = PurePosixPath(name.replace("\\", "/"))
    if path.is_absolute() or ".." in path.parts or (path.parts and ":" in path.parts[0]):
        raise AssetArchiveError(f"unsafe member path '{name}'")
    return path


def wheel_target(name: str) -> PurePosixPath | None:
    """Where a wheel member goes, relative to the install root, or None to skip it."""
    path = _safe(name)
    if not path.parts or path.parts[0].endswith(".dist-info"):
        return None
    if path.parts[0].endswith(".data"):  # only purelib/platlib install into site-packages
        if len(path.parts) < 3 or path.parts[1] not in ("purelib", "platlib"):
            return None
        path = PurePosixPath(*path.parts[2:])
    return None if is_code(path) else path


def sdist_target(name: str) -> PurePosixPath | None:
    """Where an sdist member goes: the top-level folder stripped, top-level files and
    ``*.egg-info`` skipped."""
    path = _safe(name)
    if len(path.parts) < 3:  # "<name>-<version>/<file>": setup.py, PKG-INFO, README, ...
        return None
    path = PurePosixPath(*path.parts[1:])
    if path.parts[0].endswith(".egg-info"):
        return None
    return None if is_code(path) else path


def _metadata_name(text: str) -> tuple[str, str]:
    message = email.parser.Parser().parsestr(text, headersonly=True)
    return message.get("Name", ""), message.get("Version", "")


def _name_from_filename(archive: Path) -> tuple[str, str]:
    stem = archive.name
    if stem.endswith(".whl"):
        parts = stem[: -len(".whl")].split("-")
        return parts[0], parts[1] if len(parts) > 1 else ""
    for suffix in SDIST_SUFFIXES:
        if stem.endswith(suffix):
            stem = stem[: -len(suffix)]
            break
    name, _, version = stem.rpartition("-")
    return (name, version) if name else (stem, "")


class Archive:
    """A wheel or sdist: its distribution name, version and data files."""

    def __init__(self, path: Path):
        self.path = Path(path)
        self.is_wheel = self.path.name.endswith(".whl")
        if not self.is_wheel and not self.path.name.endswith(SDIST_SUFFIXES):
            raise AssetArchiveError(f"{self.path.name}: not a wheel (.whl) or sdist (.tar.gz, .zip)")
        name, version = "", ""
        try:
            if self.is_wheel or self.path.name.endswith(".zip"):
                self._zip = zipfile.ZipFile(self.path)
                self._tar = None
                names = self._zip.namelist()
            else:
                self._tar = tarfile.open(self.path)
                self._zip = None
                names = self._tar.getnames()
            meta = next((n for n in names if self._is_metadata(n)), None)
            if meta is not None:
                name, version = _metadata_name(self._read(meta).decode("utf-8", "replace"))
        except (OSError, zipfile.BadZipFile, tarfile.TarError, EOFError) as exc:
            raise AssetArchiveError(f"{self.path.name}: not a readable archive ({exc})") from None
        if not name:
            name, version = _name_from_filename(self.path)
        self.name = normalize_name(name)
        self.version = version

    def _is_metadata(self, member: str) -> bool:
        parts = PurePosixPath(member).parts
        if self.is_wheel:
            return len(parts) == 2 and parts[0].endswith(".dist-info") and parts[1] == "METADATA"
        return len(parts) == 2 and parts[1] == "PKG-INFO"

    def _read(self, member: str) -> bytes:
        if self._zip is not None:
            return self._zip.read(member)
        handle = self._tar.extractfile(member)
        return handle.read() if handle is not None else b""

    def data_files(self) -> Iterator[tuple[PurePosixPath, object]]:
        """(relative target path, member) of every data file, in archive order."""
        target = wheel_target if self.is_wheel else sdist_target
        if self._zip is not None:
            for info in self._zip.infolist():
                if info.is_dir():
                    continue
                path = target(info.filename)
                if path is not None:
                    yield path, info
        else:
            for info in self._tar.getmembers():
                if not info.isfile():  # links, devices, folders: nothing a model needs
                    continue
                path = target(info.name)
                if path is not None:
                    yield path, info

    def copy(self, member: object, destination: Path) -> None:
        destination.parent.mkdir(parents=True, exist_ok=True)
        if self._zip is not None:
            source = self._zip.open(member)  # type: ignore[arg-type]
        else:
            source = self._tar.extractfile(member)  # type: ignore[arg-type]
        with source, open(destination, "wb") as out:
            shutil.copyfileobj(source, out, 1 << 20)

    def close(self) -> None:
        (self._zip or self._tar).close()


def install_archive(archive: Path, dest: Path) -> tuple[str, int, Path]:
    """Unpack one archive's data files into ``dest/<name>``; returns (name, files, folder)."""
    source = Archive(archive)
    try:
        dest.mkdir(parents=True, exist_ok=True)
        target = dest / source.name
        temp = dest / f".{source.name}.{os.getpid()}.tmp"
        shutil.rmtree(temp, ignore_errors=True)
        count = 0
        try:
            for path, member in source.data_files():
                source.copy(member, temp.joinpath(*path.parts))
                count += 1
            (temp / MARKER).write_text(json.dumps({"name": source.name, "version": source.version,
                                                   "archive": source.path.name, "files": count}) + "\n")
            old = dest / f".{source.name}.{os.getpid()}.old"
            if target.exists():
                os.replace(target, old)
            os.replace(temp, target)
            shutil.rmtree(old, ignore_errors=True)
        except BaseException:
            shutil.rmtree(temp, ignore_errors=True)
            raise
    finally:
        source.close()
    return source.name, count, target


def expand(paths: list[Path]) -> list[Path]:
    """Archives named directly, plus every wheel/sdist inside a named folder."""
    archives: list[Path] = []
    for path in paths:
        if path.is_dir():
            archives += sorted(p for p in path.iterdir() if p.name.endswith((".whl", *SDIST_SUFFIXES)))
        else:
            archives.append(path)
    return archives


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0],
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("archives", nargs="+", type=Path, help="wheels / sdists, or folders of them")
    parser.add_argument("--dest", type=Path, default=None,
                        help=f"assets folder (default: ${ASSETS_DIR_ENV} or <sys.prefix>/share/adamorph/assets)")
    args = parser.parse_args(argv)
    dest = args.dest or default_assets_dir()
    archives = expand(args.archives)
    if not archives:
        print("install_assets: error: no .whl / .tar.gz archives found in " + " ".join(map(str, args.archives)),
              file=sys.stderr)
        return 2
    for archive in archives:
        try:
            name, count, folder = install_archive(archive, dest)
        except (AssetArchiveError, OSError) as exc:
            print(f"install_assets: error: {archive}: {' '.join(str(exc).split())}", file=sys.stderr)
            return 2
        print(f"{name}: {count} data files -> {folder}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
