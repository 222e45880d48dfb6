"""COLLADA (.dae) meshes for MuJoCo, which reads only STL, OBJ and MSH.

Many URDFs (ROS packages such as Romeo's and iCub's) ship their meshes as COLLADA. The loader
replaces each ``.dae`` mesh with a binary STL copy made by trimesh (node transforms applied,
materials dropped, COLLADA's ``<up_axis>`` honoured as ROS viewers do) and kept in the user cache
folder, keyed by the source file's bytes, so a mesh is converted once per machine.
"""

from __future__ import annotations

import hashlib
import os
import re
import secrets
import tempfile
from pathlib import Path

import numpy as np

from adamorph.errors import InputError

CONVERTER_VERSION = b"adamorph-collada/1"
# COLLADA's up axis -> rotation into the z-up frame URDF links use.
_UP_AXIS_TO_Z_UP = {
    "Z_UP": np.eye(4),
    "Y_UP": np.array([[1.0, 0, 0, 0], [0, 0, -1, 0], [0, 1, 0, 0], [0, 0, 0, 1]]),  # +90 deg about x
    "X_UP": np.array([[0.0, 0, -1, 0], [0, 1, 0, 0], [1, 0, 0, 0], [0, 0, 0, 1]]),  # -90 deg about y
}


class ColladaError(InputError):
    """A COLLADA mesh cannot be read or converted."""


def is_collada(path: str | Path) -> bool:
    return str(path).lower().endswith(".dae")


def up_axis(source: bytes) -> str:
    """The document's ``<up_axis>`` (COLLADA's default is Y_UP)."""
    found = re.search(rb"<up_axis>\s*([XYZ]_UP)\s*</up_axis>", source[:20000])
    return found.group(1).decode() if found else "Y_UP"


def _mesh_cache_dir() -> Path:
    from adamorph.robots.model_cache import cache_root  # noqa: PLC0415 (one cache root for the project)

    folder = cache_root() / "meshes"
    try:
        folder.mkdir(parents=True, exist_ok=True)
        if os.access(folder, os.W_OK):
            return folder
    except (OSError, RuntimeError):
        pass
    folder = Path(tempfile.gettempdir()) / f"adamorph-meshes-{os.getuid() if hasattr(os, 'getuid') else 0}"
    folder.mkdir(parents=True, exist_ok=True)
    return folder


def stl_copy(path: Path) -> Path:
    """A binary STL copy of the COLLADA mesh ``path`` (made once, then read from the cache)."""
    path = Path(path)
    try:
        source = path.read_bytes()
    except OSError as exc:
        raise ColladaError(f"{path}: cannot read the COLLADA mesh ({exc.strerror or exc})") from None
    key = hashlib.sha256(CONVERTER_VERSION + b"\0" + source).hexdigest()[:32]
    target = _mesh_cache_dir() / f"{re.sub(r'[^A-Za-z0-9_.-]+', '_', path.stem)[:60]}-{key}.stl"
    if target.is_file():
        return target
    try:
        import trimesh  # noqa: PLC0415 (only robots with COLLADA meshes need it)

        mesh = trimesh.load(path, force="mesh")
    except ImportError:
        raise ColladaError(f"{path}: COLLADA meshes need trimesh and pycollada (pip install trimesh pycollada)") from None
    except Exception as exc:  # noqa: BLE001 - pycollada raises many kinds on a damaged file
        raise ColladaError(f"{path}: not a readable COLLADA mesh ({' '.join(str(exc).split())[:200]})") from None
    if len(mesh.faces) == 0:
        raise ColladaError(f"{path}: the COLLADA file has no triangles")
    mesh.apply_transform(_UP_AXIS_TO_Z_UP[up_axis(source)])
    temp = target.with_name(f".{target.name}.{secrets.token_hex(4)}.tmp")
    try:
        temp.write_bytes(mesh.export(file_type="stl"))
        os.replace(temp, target)
    finally:
        temp.unlink(missing_ok=True)
    return target
