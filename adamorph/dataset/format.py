"""The training set on disk: the contract between the labelling (``dataset.build``) and its
readers (``model.training_set``, ``scoring``).

    DATASET/
      dataset.json     what the labels depend on: format + format_version, the robot registry
                       hash, the robots, the frame rate, the load options and the teacher
                       configuration, and their hash ("settings_hash"); written when the first
                       build starts, checked by every later build and by every reader
      clips/<id>.h5    one clip in the robot HDF5 layout (``adamorph.io.hdf5``): the human pose
                       and /robots/<name>/root_pos, root_quat_wxyz, dof_pos, keypoint_error_m;
                       root attributes source_file, source_sha256, settings_hash, metrics_json
      index.json       the finished clips (id, source, frames) and the failed sources with their
                       errors; rewritten at the end of every build

This module reads and checks those files; it imports no teacher, no MuJoCo.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
from dataclasses import dataclass
from pathlib import Path

from adamorph import __version__
from adamorph.errors import InputError

FORMAT = "adamorph-dataset"
FORMAT_VERSION = 1
SETTINGS_FILE = "dataset.json"
INDEX_FILE = "index.json"
CLIPS_DIR = "clips"


class DatasetError(InputError):
    """A dataset folder cannot be built into or read."""


@dataclass(frozen=True)
class DatasetSettings:
    """Everything the labels depend on; two builds with equal settings give equal files."""

    registry_hash: str
    robots: tuple[str, ...]
    fps: float
    load_options: dict
    teacher_config: dict
    format_version: int = FORMAT_VERSION

    @property
    def settings_hash(self) -> str:
        text = json.dumps(dataclasses.asdict(self), sort_keys=True, default=list)
        return hashlib.sha256(text.encode()).hexdigest()

    def to_json(self) -> dict:
        return {"format": FORMAT, **dataclasses.asdict(self), "robots": list(self.robots),
                "settings_hash": self.settings_hash, "tool": f"adamorph {__version__}"}


def _read_json(path: Path, what: str, when_missing: str):
    try:
        return json.loads(path.read_text())
    except FileNotFoundError:
        raise DatasetError(when_missing) from None
    except (OSError, UnicodeDecodeError, ValueError) as exc:
        raise DatasetError(f"{path}: unreadable dataset {what} ({exc})") from None


def read_settings(folder: Path) -> dict:
    """dataset.json of ``folder``, format-checked."""
    path = Path(folder) / SETTINGS_FILE
    stored = _read_json(path, "settings", f"{folder}: not an adamorph dataset (no {SETTINGS_FILE}; build one "
                                          f"with `adamorph dataset build`)")
    if not isinstance(stored, dict) or stored.get("format") != FORMAT:
        raise DatasetError(f"{path}: not an adamorph dataset settings file")
    version = stored.get("format_version")
    if version != FORMAT_VERSION:
        raise DatasetError(f"{path}: dataset format version {version}, this adamorph reads {FORMAT_VERSION} "
                           f"(rebuild the dataset with this version)")
    return stored


def _differences(stored: dict, wanted: DatasetSettings) -> list[str]:
    now = wanted.to_json()
    differ = [key for key in ("robots", "registry_hash", "fps", "load_options", "teacher_config")
              if json.dumps(stored.get(key), sort_keys=True) != json.dumps(now[key], sort_keys=True)]
    if "robots" in differ:  # the hash covers the robots' files, so it differs with them
        differ = [key for key in differ if key != "registry_hash"]
    return differ


def read_index(folder: Path) -> dict:
    """index.json of a built dataset, after checking dataset.json against this registry."""
    folder = Path(folder)
    read_settings(folder)
    path = folder / INDEX_FILE
    index = _read_json(path, "index", f"{folder}: no {INDEX_FILE}: the build has not finished yet (run it "
                                      f"again to resume)")
    if not isinstance(index, dict) or not isinstance(index.get("clips"), list):
        raise DatasetError(f"{path}: not an adamorph dataset index")
    return index


def check_registry(folder: Path) -> dict:
    """dataset.json, refusing a dataset whose robot files differ from the registry in use
    (its joint names, maps or scales may no longer match the labels)."""
    from adamorph.robots.registry import registry_hash  # noqa: PLC0415

    stored = read_settings(folder)
    current = registry_hash(stored.get("robots") or [])
    if stored.get("registry_hash") != current:
        raise DatasetError(f"{Path(folder) / SETTINGS_FILE}: labelled with another robot registry (its robots' files differ: "
                           f"hash {str(stored.get('registry_hash'))[:12]}, now {current[:12]}); "
                           f"rebuild the dataset, or set ADAMORPH_ROBOTS_DIR to the robot files it was built with")
    return stored
