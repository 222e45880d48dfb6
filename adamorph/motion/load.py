"""One entry point for human motion files: BVH capture logs and AMASS npz -> HumanClip at a rate."""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path

import numpy as np

from adamorph.errors import InputError
from adamorph.motion.amass import read_amass
from adamorph.motion.bvh import read_bvh
from adamorph.motion.capture import bvh_to_clip
from adamorph.motion.clip import HumanClip
from adamorph.motion.joint_maps import JointMap, load_joint_map, parse_units, select_joint_map
from adamorph.motion.resample import resample_clip
from adamorph.motion.skeleton import BodyModel, load_embedded_body_model, load_smplx_body_model

MOTION_SUFFIXES = (".bvh", ".npz")
DEFAULT_FPS = 30.0  # the paper's control rate
MAX_OUTPUT_FPS = 1000.0  # resampling a clip far above any capture rate only exhausts memory
MAX_ROOT_DISTANCE_M = 1e4  # a capture volume is metres wide; beyond 10 km the units or file are wrong
MAX_STATURE_M = 10.0  # the fitted body: beyond this the shape parameters are corrupt


@dataclass(frozen=True)
class LoadOptions:
    fps: float = DEFAULT_FPS
    joint_map: str | None = None  # user map file for BVH
    units: str | None = None  # override of the map's file units
    up_axis: str | None = None  # "y" / "z" override for BVH
    body_model_dir: str | None = None  # user's SMPL/SMPL-H/SMPL-X files (exact body)
    bvh_model_type: str = "smplx"  # which family of the user's files to fit BVH captures to
    source_fps: float | None = None  # for AMASS files without a frame-rate key


@lru_cache(maxsize=16)
def get_body_model(model_dir: str | None, model_type: str, gender: str, num_betas: int) -> BodyModel:
    if model_dir is None:
        return load_embedded_body_model()
    return load_smplx_body_model(Path(model_dir), model_type, gender, num_betas)


@lru_cache(maxsize=8)
def _user_joint_map(path: str) -> JointMap:
    return load_joint_map(path)


_SELECTED_MAPS: dict[tuple[str, ...], JointMap] = {}


def _select_joint_map(names: list[str], source: str, user_map: JointMap | None) -> JointMap:
    """``select_joint_map``, remembered per rig for the shipped maps (a corpus repeats a few rigs;
    matching every map's names was ~50 us per file). A rig no map fits raises every time."""
    if user_map is not None:
        return select_joint_map(names, source, user_map)
    key = tuple(names)
    chosen = _SELECTED_MAPS.get(key)
    if chosen is None:
        chosen = select_joint_map(names, source)
        if len(_SELECTED_MAPS) >= 256:
            _SELECTED_MAPS.clear()
        _SELECTED_MAPS[key] = chosen
    return chosen


def _amass_model_type(path: Path) -> tuple[str, str, int]:
    try:
        return _amass_model_type_unchecked(path)
    except Exception as exc:  # noqa: BLE001 - read_amass gives the precise reason for a good file
        raise InputError(f"{path}: not a readable AMASS npz ({type(exc).__name__}: {exc})") from None


def _amass_model_type_unchecked(path: Path) -> tuple[str, str, int]:
    with np.load(path, allow_pickle=False) as data:
        keys = set(data.files)
        gender = str(data["gender"]) if "gender" in keys and data["gender"].dtype.kind in "US" else "neutral"
        num_betas = int(data["betas"].size) if "betas" in keys else 10
        if "root_orient" in keys:
            return "smplx", gender, num_betas
        return ("smpl" if data["poses"].shape[-1] == 72 else "smplh"), gender, num_betas


def load_motion(path: str | Path, options: LoadOptions = LoadOptions()) -> HumanClip:
    """Read ``path`` (BVH or AMASS npz), map it onto the SMPL body, resample to ``options.fps``."""
    path = Path(path)
    if not path.is_file():
        raise InputError(f"{path}: no such file")
    if not (np.isfinite(options.fps) and 0 < options.fps <= MAX_OUTPUT_FPS):
        raise InputError(f"{path}: output frame rate {options.fps:g} is not between 0 and "
                         f"{MAX_OUTPUT_FPS:g} Hz (--fps)")
    suffix = path.suffix.lower()
    if suffix == ".bvh":
        motion = read_bvh(path)
        user_map = _user_joint_map(options.joint_map) if options.joint_map else None
        joint_map = _select_joint_map(motion.skeleton.names, str(path), user_map)
        body = get_body_model(options.body_model_dir, options.bvh_model_type, "neutral", 10)
        scale = parse_units(_number_or_text(options.units), "--units") if options.units else None
        clip = bvh_to_clip(motion, joint_map, body, metres_per_unit=scale, up_axis=options.up_axis)
    elif suffix == ".npz":
        model_type, gender, num_betas = ("smplx", "neutral", 10) if options.body_model_dir is None \
            else _amass_model_type(path)
        body = get_body_model(options.body_model_dir, model_type, gender, num_betas)
        clip = read_amass(path, body, source_fps=options.source_fps)
    else:
        raise InputError(f"{path}: unsupported file type {suffix or '(none)'} (expected .bvh or .npz)")
    check_plausible(clip, path)
    clip.name = path.stem  # our own new clip: no copy (dataclasses.replace is ~5 us a file)
    return resample_clip(clip, options.fps)


def check_plausible(clip: HumanClip, path: Path) -> None:
    """Refuse finite-but-absurd values (1e300 positions, giant bodies) before they overflow downstream."""
    root = np.abs(clip.root_position)
    if not np.isfinite(root).all() or (root.size and root.max() > MAX_ROOT_DISTANCE_M):
        raise InputError(f"{path}: root position reaches {root.max():.3g} m, not a plausible capture "
                         f"(corrupt file, or wrong --units?)")
    if not np.isfinite(clip.stature_m) or clip.stature_m > MAX_STATURE_M \
            or not np.isfinite(clip.rest_offsets).all():
        raise InputError(f"{path}: the body is {clip.stature_m:.3g} m tall, not a plausible subject "
                         f"(corrupt shape parameters 'betas'?)")


def _number_or_text(value: str) -> float | str:
    try:
        return float(value)
    except ValueError:
        return value


def find_motion_files(inputs: list[Path], suffixes: tuple[str, ...] = MOTION_SUFFIXES) -> list[Path]:
    """Expand directories (recursively) into their files with these suffixes (default: BVH and
    npz), sorted; keep files as given."""
    found: list[Path] = []
    for item in inputs:
        if item.is_dir():
            found.extend(sorted(p for p in item.rglob("*") if p.suffix.lower() in suffixes and p.is_file()))
        else:
            found.append(item)
    return found


def load_human(path: Path, options: LoadOptions = LoadOptions()) -> HumanClip:
    """A HumanClip from an MCAP written by ``convert`` or straight from a BVH / npz file."""
    if path.suffix.lower() == ".mcap":
        from adamorph.io.mcap_human import read_human_mcap  # noqa: PLC0415

        return read_human_mcap(path)[0]
    return load_motion(path, options)
