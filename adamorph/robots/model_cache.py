"""A disk cache of compiled robot models (MuJoCo's binary MJB format), for fast start-up.

Compiling a robot from MJCF/URDF parses every mesh and builds its bounding-volume tree (seconds
for Apptronik Apollo); loading the saved binary model skips all of that. An entry is keyed by a
hash of everything the compiled model depends on:

- the robot file's bytes (when given) and the model file's bytes, with every MJCF ``<include>``;
- path, size and mtime of every mesh / texture / height field the model names;
- the compile arguments (format, root body, package folders, free joint);
- the MuJoCo version, the machine, and the bytes of the code that compiles (``assets.py`` and
  this module), so an edit there rebuilds every entry.

Entries live in ``$ADAMORPH_CACHE_DIR``, else ``$XDG_CACHE_HOME/adamorph``, else
``~/.cache/adamorph``, under ``models/``, named ``<robot>-<slot>-<key>-<crc32>.mjb``: the slot
names the robot file + model file pair, so a newer entry replaces the old one instead of piling
up beside it. An entry is written to a temporary file and renamed into place; its CRC-32 is
checked on load, and a corrupt, truncated or unreadable entry is ignored (and rebuilt). A cache
folder that cannot be created or written just means no caching.
"""

from __future__ import annotations

import contextlib
import functools
import hashlib
import mmap
import os
import platform
import re
import secrets
import sys
import xml.etree.ElementTree as ET
import zipfile
import zlib
from collections.abc import Callable
from pathlib import Path

import mujoco
import numpy as np

from adamorph.robots import assets, collada
from adamorph.robots.assets import AssetError, ModelEdits, compile_model

CACHE_DIR_ENV = "ADAMORPH_CACHE_DIR"
FORMAT = b"adamorph-model-cache/1"
_MESH_TAGS = {"mesh", "skin"}
_TEXTURE_TAGS = {"texture", "hfield"}


def cache_root() -> Path:
    """``$ADAMORPH_CACHE_DIR``, else ``$XDG_CACHE_HOME/adamorph``, else ``~/.cache/adamorph``."""
    env = os.environ.get(CACHE_DIR_ENV)
    if env:
        return Path(env)
    xdg = os.environ.get("XDG_CACHE_HOME")
    return (Path(xdg) if xdg else Path.home() / ".cache") / "adamorph"


def models_dir() -> Path | None:
    """The model cache folder, created if needed; None when it cannot be (caching off)."""
    folder = cache_root() / "models"
    try:
        folder.mkdir(parents=True, exist_ok=True)
    except (OSError, RuntimeError):  # RuntimeError: Path.home() without a home
        return None
    return folder if os.access(folder, os.R_OK | os.W_OK | os.X_OK) else None


@functools.cache
def _code_version() -> bytes:
    digest = hashlib.sha256()
    for module in (assets.__file__, collada.__file__, __file__):
        digest.update(Path(module).read_bytes())
    return digest.digest()


def _mjcf_files(path: Path) -> tuple[list[Path], list[Path]]:
    """(XML files: the model and its includes, asset files it names) of an MJCF model.

    Paths resolve as MuJoCo does: relative to the main file's folder, meshes through
    ``compiler meshdir`` (or ``assetdir``), textures and height fields through ``texturedir``.
    """
    base = path.parent
    xml_files: list[Path] = []
    named: list[tuple[str, str]] = []  # (tag, file attribute)
    dirs = {"meshdir": "", "texturedir": "", "assetdir": ""}
    pending = [path]
    while pending:
        current = pending.pop()
        if current in xml_files or len(xml_files) > 1000:
            continue
        xml_files.append(current)
        try:
            root = ET.parse(current).getroot()
        except (OSError, ET.ParseError):
            continue  # the compile reports it
        for element in root.iter():
            if element.tag == "compiler":
                dirs.update({k: v for k, v in element.attrib.items() if k in dirs})
            if element.tag == "include" and "file" in element.attrib:
                pending.append(base / element.attrib["file"])
                continue
            named += [(element.tag, v) for k, v in element.attrib.items() if k.startswith("file")]
    mesh_dir = base / (dirs["meshdir"] or dirs["assetdir"])
    texture_dir = base / (dirs["texturedir"] or dirs["assetdir"])
    files = []
    for tag, name in named:
        folder = mesh_dir if tag in _MESH_TAGS else texture_dir if tag in _TEXTURE_TAGS else base
        files.append(folder / name)
    return xml_files, files


def _urdf_files(path: Path, package_dirs: dict[str, Path]) -> list[Path]:
    try:
        root = ET.parse(path).getroot()
    except (OSError, ET.ParseError):
        return []
    files = []
    for mesh in root.iter("mesh"):
        if "filename" in mesh.attrib:
            with contextlib.suppress(AssetError):  # unresolvable: the compile reports it
                files.append(Path(assets._resolve_mesh_path(mesh.attrib["filename"], path.parent, package_dirs)))
    return files


def _stat_line(path: Path) -> bytes:
    try:
        st = path.stat()
        return f"{path}\0{st.st_size}\0{st.st_mtime_ns}\n".encode()
    except OSError:
        return f"{path}\0missing\n".encode()


def cache_key(path: Path, fmt: str, root_body: str, package_dirs: dict[str, Path], add_free_joint: bool,
              robot_file: Path | None = None, edits: ModelEdits = ModelEdits()) -> tuple[str, str]:
    """(slot, key): the slot names what is compiled (robot file and model file paths, compile
    arguments); the key hashes everything the compiled model depends on. Raises OSError when
    the model or robot file cannot be read."""
    path = Path(path).resolve()
    arguments = repr((fmt, root_body, sorted((k, str(v)) for k, v in package_dirs.items()), add_free_joint, edits))
    slot = hashlib.sha256(f"{robot_file and Path(robot_file).resolve()}\0{path}\0{arguments}".encode())
    digest = hashlib.sha256(FORMAT + b"\0" + _code_version())
    digest.update(f"{mujoco.__version__}\0{platform.machine()}\0{sys.byteorder}\0{arguments}\n".encode())
    if robot_file is not None:
        digest.update(b"robot\0" + Path(robot_file).read_bytes() + b"\0")
    if fmt == "urdf":
        xml_files, files = [path], _urdf_files(path, package_dirs)
    else:
        xml_files, files = _mjcf_files(path)
    for xml_file in xml_files:
        digest.update(f"xml\0{xml_file}\0".encode())
        if xml_file == path:
            digest.update(path.read_bytes())  # the model itself must be readable
        else:
            with contextlib.suppress(OSError):
                digest.update(xml_file.read_bytes())
    for file in sorted(set(files)):
        digest.update(_stat_line(file))
    return slot.hexdigest()[:12], digest.hexdigest()[:32]


def _entry_prefix(name: str, slot: str) -> str:
    return f"{re.sub(r'[^A-Za-z0-9_.]+', '_', name)[:60] or 'model'}-{slot}-"


def _crc32(path: str) -> int:
    with open(path, "rb") as handle, mmap.mmap(handle.fileno(), 0, access=mmap.ACCESS_READ) as data:
        return zlib.crc32(data)


def load_cached(folder: Path, prefix: str, key: str) -> mujoco.MjModel | None:
    """The cached model for ``key``, or None (missing, corrupt or unreadable: then removed)."""
    start = f"{prefix}{key}-"
    try:
        names = [e.name for e in os.scandir(folder) if e.name.startswith(start) and e.name.endswith(".mjb")]
    except OSError:
        return None
    for name in names:
        entry = folder / name
        try:
            if _crc32(str(entry)) != int(name[len(start) : -len(".mjb")], 16):
                raise ValueError("checksum mismatch")
            return mujoco.MjModel.from_binary_path(str(entry))
        except (OSError, ValueError):  # ValueError: empty file, bad name, MuJoCo's load error
            with contextlib.suppress(OSError):
                entry.unlink()
    return None


def store(folder: Path, prefix: str, key: str, model: mujoco.MjModel) -> Path | None:
    """Write ``model`` atomically as the slot's entry (replacing older entries of the slot);
    None when the folder cannot be written."""
    temp = folder / f".{prefix}{secrets.token_hex(6)}.tmp"
    try:
        # Created here first: an unwritable folder fails as OSError (MuJoCo only warns).
        os.close(os.open(temp, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o666))
        mujoco.mj_saveModel(model, str(temp), None)
        if temp.stat().st_size != mujoco.mj_sizeModel(model):
            raise OSError("incomplete write")
        target = folder / f"{prefix}{key}-{_crc32(str(temp)):08x}.mjb"
        os.replace(temp, target)
    except (OSError, ValueError):
        with contextlib.suppress(OSError):
            temp.unlink()
        return None
    with contextlib.suppress(OSError):
        for entry in os.scandir(folder):
            if entry.name.startswith(prefix) and entry.name.endswith(".mjb") and entry.name != target.name:
                with contextlib.suppress(OSError):
                    os.unlink(entry.path)
    return target


def cached_compile(path: Path, fmt: str, root_body: str, package_dirs: dict[str, Path] | None = None,
                   add_free_joint: bool = True, robot_file: Path | None = None,
                   edits: ModelEdits = ModelEdits()) -> mujoco.MjModel:
    """``assets.compile_model`` through the disk cache (same arguments, same model)."""
    package_dirs = package_dirs or {}
    folder = models_dir()
    if folder is None:
        return compile_model(path, fmt, root_body, package_dirs, add_free_joint, edits)
    try:
        slot, key = cache_key(path, fmt, root_body, package_dirs, add_free_joint, robot_file, edits)
    except OSError:  # unreadable model file: the compile gives the error
        return compile_model(path, fmt, root_body, package_dirs, add_free_joint, edits)
    prefix = _entry_prefix(Path(robot_file).stem if robot_file else Path(path).stem, slot)
    model = load_cached(folder, prefix, key)
    if model is None:
        model = compile_model(path, fmt, root_body, package_dirs, add_free_joint, edits)
        store(folder, prefix, key, model)
    return model


def cached_arrays(path: Path, fmt: str, root_body: str, package_dirs: dict[str, Path] | None,
                  add_free_joint: bool, robot_file: Path | None, edits: ModelEdits,
                  summarise: Callable[[mujoco.MjModel], dict[str, np.ndarray]]
                  ) -> tuple[dict[str, np.ndarray], mujoco.MjModel | None]:
    """``summarise(model)`` (plain arrays) through the cache, under the compiled model's key: a
    warm start reads a few kB instead of the whole binary model (meshes and their trees are
    most of it: hundreds of MB for Apollo). On a miss the model is compiled (or loaded) and returned
    too, else None."""
    package_dirs = package_dirs or {}

    def fresh() -> tuple[dict[str, np.ndarray], mujoco.MjModel]:
        model = cached_compile(path, fmt, root_body, package_dirs, add_free_joint, robot_file, edits)
        return summarise(model), model

    folder = models_dir()
    try:
        slot, key = cache_key(path, fmt, root_body, package_dirs, add_free_joint, robot_file, edits)
    except OSError:
        return fresh()
    if folder is None:
        return fresh()
    entry = folder / f"{_entry_prefix(Path(robot_file).stem if robot_file else Path(path).stem, slot)}{key}.npz"
    try:
        with np.load(entry, allow_pickle=False) as stored:
            return {name: stored[name] for name in stored.files}, None
    except (OSError, ValueError, zipfile.BadZipFile, EOFError):  # missing or damaged: rebuilt below
        pass
    arrays, model = fresh()
    temp = folder / f".{entry.name}.{secrets.token_hex(6)}.tmp"
    try:
        with open(temp, "wb") as handle:
            np.savez(handle, **arrays)
        os.replace(temp, entry)
    except OSError:
        with contextlib.suppress(OSError):
            temp.unlink()
        return arrays, model
    with contextlib.suppress(OSError):  # the slot's older summaries, as store() does for models
        prefix = entry.name[: -len(f"{key}.npz")]
        for old in os.scandir(folder):
            if old.name.startswith(prefix) and old.name.endswith(".npz") and old.name != entry.name:
                os.unlink(old.path)
    return arrays, model
