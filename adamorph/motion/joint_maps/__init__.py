"""Joint-map tables: which capture joint drives which SMPL body joint, plus rig facts.

A map is a TOML file (see the shipped ``*.toml`` beside this module):

    name = "my_rig"
    units = "cm"            # "m", "cm", "mm", "in", or metres per file unit as a number
    up_axis = "y"           # "y" or "z"; omit to detect from the motion
    [joints]                # SMPL joint = capture joint
    pelvis = "Hips"
    ...
    [reference_pose]        # optional: a standing pose, rotation channels in file order (deg)
    Spine = [0.0, 1.5, 0.0]

Capture names match with any namespace prefix removed ("mixamorig:Hips" -> "Hips").
"""

from __future__ import annotations

from adamorph.errors import InputError

import tomllib
from dataclasses import dataclass, field
from functools import lru_cache
from importlib.resources import files
from pathlib import Path

from adamorph.motion.skeleton import SMPL_BODY_JOINTS

REQUIRED_SMPL_JOINTS = (
    "pelvis", "left_hip", "right_hip", "left_knee", "right_knee", "left_ankle", "right_ankle",
    "left_shoulder", "right_shoulder", "left_elbow", "right_elbow", "left_wrist", "right_wrist",
)  # fmt: skip
UNIT_SCALES = {"m": 1.0, "cm": 0.01, "mm": 0.001, "in": 0.0254}


class JointMapError(InputError):
    """A joint map is malformed or does not fit a skeleton."""


@dataclass
class JointMap:
    name: str
    joints: dict[str, str]  # SMPL joint -> capture joint
    metres_per_unit: float | None = None
    up_axis: str | None = None
    reference_pose: dict[str, list[float]] = field(default_factory=dict)
    source: str = ""


def strip_namespace(name: str) -> str:
    return name.rsplit(":", 1)[-1]


def parse_units(value: object, where: str) -> float:
    if isinstance(value, (int, float)) and not isinstance(value, bool) and value > 0:
        return float(value)
    if isinstance(value, str) and value.lower() in UNIT_SCALES:
        return UNIT_SCALES[value.lower()]
    raise JointMapError(f"{where}: units must be one of {sorted(UNIT_SCALES)} or a positive number, got {value!r}")


def load_joint_map(path: str | Path) -> JointMap:
    path = Path(path)
    try:
        data = tomllib.loads(path.read_text())
    except OSError as exc:
        raise JointMapError(f"{path}: cannot read joint map ({exc.strerror})") from None
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as exc:
        raise JointMapError(f"{path}: not valid TOML ({exc})") from None
    joints = data.get("joints")
    if not isinstance(joints, dict) or not joints:
        raise JointMapError(f"{path}: joint map needs a [joints] table (SMPL joint = capture joint)")
    unknown = sorted(set(joints) - set(SMPL_BODY_JOINTS))
    if unknown:
        raise JointMapError(f"{path}: unknown SMPL joints {unknown}; valid names: {', '.join(SMPL_BODY_JOINTS)}")
    missing = [j for j in REQUIRED_SMPL_JOINTS if j not in joints]
    if missing:
        raise JointMapError(f"{path}: joint map lacks required SMPL joints {missing}")
    if not all(isinstance(v, str) for v in joints.values()):
        raise JointMapError(f"{path}: every [joints] value must be a capture joint name")
    up_axis = data.get("up_axis")
    if up_axis is not None and up_axis not in ("y", "z"):
        raise JointMapError(f"{path}: up_axis must be 'y' or 'z', got {up_axis!r}")
    reference = data.get("reference_pose", {})
    for joint, angles in reference.items():
        if not (isinstance(angles, list) and all(isinstance(a, (int, float)) for a in angles)):
            raise JointMapError(f"{path}: reference_pose.{joint} must be a list of angles in degrees")
    return JointMap(
        name=str(data.get("name", path.stem)),
        joints=dict(joints),
        metres_per_unit=parse_units(data["units"], str(path)) if "units" in data else None,
        up_axis=up_axis,
        reference_pose={k: [float(a) for a in v] for k, v in reference.items()},
        source=str(path),
    )


@lru_cache(maxsize=1)
def _builtin_joint_maps() -> tuple[JointMap, ...]:
    folder = files("adamorph.motion.joint_maps")
    return tuple(load_joint_map(Path(str(entry))) for entry in sorted(folder.iterdir(), key=lambda e: e.name)
                 if entry.name.endswith(".toml"))


def builtin_joint_maps() -> list[JointMap]:
    """The shipped maps (parsed once per process)."""
    return list(_builtin_joint_maps())


def match_count(joint_map: JointMap, capture_names: list[str]) -> int:
    available = {strip_namespace(n) for n in capture_names}
    return sum(strip_namespace(c) in available for c in joint_map.joints.values())


def select_joint_map(capture_names: list[str], source: str, user_map: JointMap | None = None) -> JointMap:
    """The user's map if given (it must fit), else the best-fitting shipped map."""
    candidates = [user_map] if user_map is not None else builtin_joint_maps()
    available = {strip_namespace(n) for n in capture_names}
    best, best_missing = None, None
    for candidate in candidates:
        missing = [c for s, c in candidate.joints.items()
                   if s in REQUIRED_SMPL_JOINTS and strip_namespace(c) not in available]
        if not missing:
            if best is None or match_count(candidate, capture_names) > match_count(best, capture_names):
                best = candidate
        elif best_missing is None or len(missing) < len(best_missing[1]):
            best_missing = (candidate, missing)
    if best is not None:
        return best
    assert best_missing is not None
    candidate, missing = best_missing
    hint = "fix the map" if user_map is not None else "pass --joint-map FILE.toml"
    raise JointMapError(f"{source}: unknown skeleton: joint names do not fit joint map "
                        f"{candidate.name!r} (missing {', '.join(missing[:5])}) ({hint})")
