"""The robot file schema (``robots/<name>.toml``): parsing and field checks, no MuJoCo needed.

Checks that need the compiled model (do the named bodies/joints exist?) live in ``robot.py``.
Every problem is raised as one ``RobotSpecError`` line that names the file.
"""

from __future__ import annotations

from adamorph.errors import InputError

import math
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from adamorph.motion.skeleton import SMPL_BODY_JOINTS

SCALE_SEGMENTS = ("legs", "torso", "arms")
SIDES = ("left", "right")


class RobotSpecError(InputError):
    """A robot file is malformed or does not match its model; the message is one line."""


# Where a model file comes from. "wheel" and "file" work offline; the two network sources are
# optional packages that download a model on its first use (needs a network once, then cached).
ASSET_SOURCES = ("wheel", "file", "mujoco_menagerie", "robot_descriptions")
NETWORK_SOURCES = ("mujoco_menagerie", "robot_descriptions")


@dataclass(frozen=True)
class AddedFrame:
    """A massless body fixed to ``parent`` (e.g. a z-up foot frame for a model whose ankle link
    points its z axis down), so robot files can name a frame the model does not have."""

    name: str
    parent: str
    position_m: tuple[float, float, float] = (0.0, 0.0, 0.0)  # in the parent's frame
    quat_wxyz: tuple[float, float, float, float] = (1.0, 0.0, 0.0, 0.0)  # parent -> frame


@dataclass(frozen=True)
class ModelEdits:
    """In-memory edits a robot file asks for when its model does not compile or lacks a frame.

    ``min_mass_kg`` / ``min_inertia_kg_m2`` become MuJoCo's ``boundmass`` / ``boundinertia``: some
    URDFs give moving links zero mass or a non-positive-definite inertia (Romeo's fingers, iCub's
    ankles), which MuJoCo refuses; adamorph is kinematic, so the bound changes no joint or pose.
    """

    min_mass_kg: float = 0.0
    min_inertia_kg_m2: float = 0.0
    frames: tuple[AddedFrame, ...] = ()


@dataclass(frozen=True)
class AssetSpec:
    package: str  # pip distribution name that ships the file ("" for a plain file)
    path: str  # path inside the distribution's install root, or a file path (relative to the robot file)
    format: str  # "mjcf" or "urdf"
    package_dirs: dict[str, str] = field(default_factory=dict)  # URDF package:// name -> path in dist
    add_free_joint: bool = True
    source: str = ""  # one of ASSET_SOURCES; "" = "wheel" when ``package`` is set, else "file"
    # Network sources: the Menagerie model folder ("unitree_g1") or robot_descriptions module
    # ("h1_2_mj_description"), and the Menagerie entry point ("g1_with_hands") or module
    # attribute ("MJCF_PATH_WITH_HANDS"); an empty entry takes the default.
    remote_name: str = ""
    remote_entry: str = ""
    edits: ModelEdits = ModelEdits()

    @property
    def kind(self) -> str:
        return self.source or ("wheel" if self.package else "file")

    def describe(self) -> str:
        """Where the model comes from, in one short string (listings, MCAP metadata)."""
        if self.kind in NETWORK_SOURCES:
            return f"{self.kind}:{self.remote_name}" + (f"/{self.remote_entry}" if self.remote_entry else "")
        return f"{self.package}:{self.path}" if self.package else self.path


@dataclass(frozen=True)
class BodyTarget:
    """One SMPL joint driving one robot body."""

    smpl_joint: str
    body: str
    position_weight: float
    orientation_weight: float
    # Rotation of the robot body frame relative to the SMPL joint frame at the rest (T-)pose.
    rest_offset_wxyz: tuple[float, float, float, float]
    # The tracked point in the body frame (metres): where on the robot link the SMPL joint sits.
    # Link origins are often far from it (a torso origin at the waist vs SMPL's chest joint);
    # `adamorph robots calibrate` measures it. Default: the body origin.
    point_m: tuple[float, float, float] = (0.0, 0.0, 0.0)


@dataclass(frozen=True)
class FootSpec:
    side: str
    body: str
    toe: tuple[float, float, float]  # contact points in the foot body frame, metres
    heel: tuple[float, float, float]


@dataclass(frozen=True)
class RobotSpec:
    name: str
    source: Path
    maker: str
    licence: str
    description: str
    asset: AssetSpec
    root_body: str
    scale: dict[str, float]
    body_map: tuple[BodyTarget, ...]
    feet: tuple[FootSpec, ...]
    default_dof: dict[str, float] = field(default_factory=dict)
    joint_limits: dict[str, tuple[float, float]] = field(default_factory=dict)  # rad (m): narrows the model's ranges
    shoulder_half_width_m: float | None = None  # midline -> shoulder joint; None: arms keep the human's width

    def error(self, problem: str) -> RobotSpecError:
        return RobotSpecError(f"{self.source}: {problem}")


def _get(table: dict[str, Any], key: str, kind: type | tuple[type, ...], where: str, fail) -> Any:
    if key not in table:
        raise fail(f"missing '{where}{key}'")
    value = table[key]
    if not isinstance(value, kind) or isinstance(value, bool) and kind is not bool:
        raise fail(f"'{where}{key}' has the wrong type ({type(value).__name__})")
    return value


def _vector(value: Any, size: int, where: str, fail) -> tuple[float, ...]:
    if not isinstance(value, list) or len(value) != size or not all(isinstance(v, (int, float)) for v in value):
        raise fail(f"'{where}' must be a list of {size} numbers")
    return tuple(float(v) for v in value)


def _quat(value: Any, where: str, fail) -> tuple[float, float, float, float]:
    q = _vector(value, 4, where, fail)
    norm = math.sqrt(sum(v * v for v in q))
    if abs(norm - 1.0) > 1e-3:
        raise fail(f"'{where}' is not a unit quaternion (norm {norm:.4f})")
    return tuple(v / norm for v in q)  # type: ignore[return-value]


def _parse_asset(asset_t: dict, fail) -> AssetSpec:
    source = str(asset_t.get("source", ""))
    if source and source not in ASSET_SOURCES:
        raise fail(f"asset.source must be one of {', '.join(ASSET_SOURCES)}, not '{source}'")
    remote_name = remote_entry = ""
    if source in NETWORK_SOURCES:
        key, entry_key = ("robot", "entry") if source == "mujoco_menagerie" else ("description", "attribute")
        remote_name = _get(asset_t, key, str, "asset.", fail)
        remote_entry = str(asset_t.get(entry_key, ""))
        default_format = "urdf" if remote_entry.startswith("URDF") else "mjcf"
        fmt = str(asset_t.get("format", default_format))
        path = str(asset_t.get("path", ""))
    else:
        fmt = _get(asset_t, "format", str, "asset.", fail)
        path = _get(asset_t, "path", str, "asset.", fail)
    if fmt not in ("mjcf", "urdf"):
        raise fail(f"asset.format must be 'mjcf' or 'urdf', not '{fmt}'")
    if source == "mujoco_menagerie" and fmt != "mjcf":
        raise fail("asset.format: MuJoCo Menagerie models are MJCF")
    package = str(asset_t.get("package", ""))
    if source == "wheel" and not package:
        raise fail("asset.source 'wheel' needs asset.package (the pip distribution that ships the model)")
    bounds = {}
    for key in ("min_mass_kg", "min_inertia_kg_m2"):
        value = asset_t.get(key, 0.0)
        if not isinstance(value, (int, float)) or not 0.0 <= float(value) < 1.0:
            raise fail(f"asset.{key} = {value!r}: expected a small number >= 0 (a lower bound for link masses/inertias)")
        bounds[key] = float(value)
    return AssetSpec(package=package, path=path, format=fmt, package_dirs=dict(asset_t.get("package_dirs", {})),
                     add_free_joint=bool(asset_t.get("add_free_joint", True)), source=source,
                     remote_name=remote_name, remote_entry=remote_entry,
                     edits=ModelEdits(frames=_parse_frames(asset_t.get("frames", []), fail), **bounds))


def _parse_frames(frames_t: Any, fail) -> tuple[AddedFrame, ...]:
    if not isinstance(frames_t, list):
        raise fail("asset.frames must be an array of tables ([[asset.frames]])")
    frames = []
    for i, frame in enumerate(frames_t):
        where = f"asset.frames[{i}]."
        frames.append(AddedFrame(
            name=_get(frame, "name", str, where, fail),
            parent=_get(frame, "parent", str, where, fail),
            position_m=_vector(frame.get("position_m", [0.0, 0.0, 0.0]), 3, where + "position_m", fail),
            quat_wxyz=_quat(frame.get("quat_wxyz", [1.0, 0.0, 0.0, 0.0]), where + "quat_wxyz", fail),
        ))
    return tuple(frames)


def parse_robot_file(path: Path) -> RobotSpec:
    """Read and check one robot file (schema only)."""
    path = Path(path)

    def fail(problem: str) -> RobotSpecError:
        return RobotSpecError(f"{path}: {problem}")

    try:
        data = tomllib.loads(path.read_text())
    except (OSError, tomllib.TOMLDecodeError) as exc:
        raise fail(f"cannot read TOML ({exc})") from exc
    name = _get(data, "name", str, "", fail)
    if name != path.stem:
        raise fail(f"name '{name}' does not match the file name '{path.stem}'")
    asset = _parse_asset(_get(data, "asset", dict, "", fail), fail)
    scale_t = _get(data, "scale", dict, "", fail)
    scale = {}
    for seg in SCALE_SEGMENTS:
        value = float(_get(scale_t, seg, (int, float), "scale.", fail))
        if not 0.05 < value < 5.0:
            raise fail(f"scale.{seg} = {value} is implausible")
        scale[seg] = value
    shoulder_half_width = scale_t.get("shoulder_half_width_m")
    if shoulder_half_width is not None:
        if not isinstance(shoulder_half_width, (int, float)) or not 0.02 < float(shoulder_half_width) < 1.0:
            raise fail(f"scale.shoulder_half_width_m = {shoulder_half_width!r}: expected metres between 0.02 and 1")
        shoulder_half_width = float(shoulder_half_width)
    map_t = _get(data, "map", dict, "", fail)
    targets = []
    for joint, entry in map_t.items():
        if joint not in SMPL_BODY_JOINTS:
            raise fail(f"map.{joint}: not an SMPL body joint")
        where = f"map.{joint}."
        pw = float(_get(entry, "position_weight", (int, float), where, fail))
        ow = float(_get(entry, "orientation_weight", (int, float), where, fail))
        if pw < 0 or ow < 0:
            raise fail(f"{where}*_weight must be >= 0")
        targets.append(
            BodyTarget(
                smpl_joint=joint,
                body=_get(entry, "body", str, where, fail),
                position_weight=pw,
                orientation_weight=ow,
                rest_offset_wxyz=_quat(entry.get("rest_offset_wxyz", [1, 0, 0, 0]), where + "rest_offset_wxyz", fail),
                point_m=_vector(entry.get("point_m", [0.0, 0.0, 0.0]), 3, where + "point_m", fail),
            )
        )
    if "pelvis" not in map_t:
        raise fail("map.pelvis is required (it anchors the root)")
    targets.sort(key=lambda t: SMPL_BODY_JOINTS.index(t.smpl_joint))
    feet = []
    for i, foot in enumerate(data.get("feet", [])):
        where = f"feet[{i}]."
        side = _get(foot, "side", str, where, fail)
        if side not in SIDES:
            raise fail(f"{where}side must be 'left' or 'right'")
        feet.append(
            FootSpec(
                side=side,
                body=_get(foot, "body", str, where, fail),
                toe=_vector(foot.get("toe"), 3, where + "toe", fail),  # type: ignore[arg-type]
                heel=_vector(foot.get("heel"), 3, where + "heel", fail),  # type: ignore[arg-type]
            )
        )
    if sorted(f.side for f in feet) != ["left", "right"]:
        raise fail("need exactly one left and one right [[feet]] entry")
    default_dof = {str(k): float(v) for k, v in data.get("default_dof", {}).items()}
    joint_limits = {}
    limits_t = data.get("joint_limits", {})
    if not isinstance(limits_t, dict):
        raise fail("'joint_limits' must be a table (joint name = [lower, upper])")
    for joint, value in limits_t.items():
        lo, hi = _vector(value, 2, f"joint_limits.{joint}", fail)
        if not (math.isfinite(lo) and math.isfinite(hi) and lo < hi):
            raise fail(f"joint_limits.{joint} = [{lo}, {hi}]: need two finite numbers, lower < upper")
        joint_limits[str(joint)] = (lo, hi)
    return RobotSpec(
        name=name,
        source=path,
        maker=_get(data, "maker", str, "", fail),
        licence=_get(data, "licence", str, "", fail),
        description=str(data.get("description", "")),
        asset=asset,
        root_body=_get(data, "root_body", str, "", fail),
        scale=scale,
        body_map=tuple(targets),
        feet=tuple(sorted(feet, key=lambda f: f.side)),
        default_dof=default_dof,
        joint_limits=joint_limits,
        shoulder_half_width_m=shoulder_half_width,
    )
