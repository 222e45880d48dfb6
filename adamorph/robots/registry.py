"""The robot registry: every ``robots/*.toml`` file, loaded through this one module.

``load_registry()`` parses all files (cheap, no MuJoCo); ``get_robot(name)`` compiles and checks
one robot (cached per process). ``registry_hash()`` versions checkpoints/datasets against the
exact robot files they were made with.
"""

from __future__ import annotations

import hashlib
import os
from functools import lru_cache
from collections.abc import Iterable
from pathlib import Path
from typing import TYPE_CHECKING

from adamorph.robots.spec import RobotSpec, RobotSpecError, parse_robot_file

if TYPE_CHECKING:
    from adamorph.robots.robot import Robot

ROBOTS_DIR_ENV = "ADAMORPH_ROBOTS_DIR"


def default_robots_dir() -> Path:
    """``$ADAMORPH_ROBOTS_DIR`` or the repository's top-level ``robots/`` folder."""
    env = os.environ.get(ROBOTS_DIR_ENV)
    return Path(env) if env else Path(__file__).resolve().parents[2] / "robots"


def robot_files(robots_dir: Path | None = None) -> list[Path]:
    return sorted(Path(robots_dir or default_robots_dir()).glob("*.toml"))


def load_registry(robots_dir: Path | None = None) -> dict[str, RobotSpec]:
    """All robot specs by name (schema-checked; models are not compiled here)."""
    return {path.stem: parse_robot_file(path) for path in robot_files(robots_dir)}


@lru_cache(maxsize=None)
def _cached_robot(path: Path, mtime_ns: int) -> Robot:
    from adamorph.robots.robot import build_robot  # noqa: PLC0415 - MuJoCo only when a model is compiled

    return build_robot(parse_robot_file(path))


def get_robot(name: str, robots_dir: Path | None = None) -> Robot:
    """Load and check one registered robot; raises ``RobotSpecError`` naming the file."""
    path = Path(robots_dir or default_robots_dir()) / f"{name}.toml"
    if not path.is_file():
        known = ", ".join(p.stem for p in robot_files(robots_dir)) or "none"
        raise RobotSpecError(f"{path}: no such robot file (registered: {known})")
    return _cached_robot(path.resolve(), path.stat().st_mtime_ns)


def load_robot_file(path: Path) -> Robot:
    """Load and check a robot file outside the registry (e.g. a freshly written starter)."""
    from adamorph.robots.robot import build_robot  # noqa: PLC0415

    return build_robot(parse_robot_file(Path(path)))


def registry_hash(robots: Iterable[str] | None = None, robots_dir: Path | None = None) -> str:
    """Stable sha256 over the robot files (names and bytes) of ``robots`` (default: all),
    independent of the folder path. Hashing only the robots a dataset or output was made for
    keeps it valid when a robot is added to the registry."""
    wanted = None if robots is None else set(robots)
    digest = hashlib.sha256()
    for path in robot_files(robots_dir):
        if wanted is None or path.stem in wanted:
            digest.update(path.name.encode() + b"\0" + path.read_bytes() + b"\0")
    return digest.hexdigest()
