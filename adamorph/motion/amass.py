"""AMASS npz reader: SMPL-H, SMPL-X (stage-ii) and plain SMPL layouts, detected by their keys.

Layouts (as the AMASS release documents them):

* SMPL-H:  ``poses`` (T, 156) axis-angle [root 3 | body 63 | hands 90], ``trans`` (T, 3),
  ``betas`` (16), ``gender``, ``mocap_framerate``.
* SMPL-X stage-ii: ``root_orient`` (T, 3), ``pose_body`` (T, 63), ``trans`` (T, 3), ``betas``
  (16), ``gender``, ``mocap_frame_rate``, ``surface_model_type``; hand/jaw/eye poses are ignored.
* SMPL:    ``poses`` (T, 72) [root 3 | 23 joints x 3; joints 22-23 are the hands, ignored].

World: AMASS is Z-up and we keep it. The pelvis joint in the world is ``trans + J_0(betas)``
(SMPL rotates the root about the pelvis joint), which is what the body model gives.
Files are opened with ``allow_pickle=False``: object arrays are refused, never unpickled.
"""

from __future__ import annotations

from adamorph.errors import InputError

from pathlib import Path

import numpy as np

from adamorph import geometry as geo
from adamorph.motion.clip import HumanClip
from adamorph.motion.skeleton import BodyModel

RATE_KEYS = ("mocap_framerate", "mocap_frame_rate", "frame_rate", "fps")
MAX_FPS = 10_000.0  # motion capture runs at 30-1000 Hz; a larger rate is a corrupt field
MIN_FPS = 0.1  # as BVH's longest Frame Time (10 s); slower "rates" would resample to absurd lengths


class AMASSError(InputError):
    """An npz file is not a readable AMASS motion; the message names the file and the problem."""


def detect_layout(keys: set[str]) -> str | None:
    if {"root_orient", "pose_body", "trans"} <= keys:
        return "amass-smplx"
    if {"poses", "trans"} <= keys:
        return "amass-smplh-or-smpl"
    return None


def is_amass_npz(path: Path) -> bool:
    try:
        with np.load(path, allow_pickle=False) as data:
            return detect_layout(set(data.files)) is not None
    except Exception:  # noqa: BLE001 - any unreadable file is simply "not AMASS"
        return False


def _array(data: np.lib.npyio.NpzFile, key: str, path: Path) -> np.ndarray:
    try:
        value = data[key]
    except ValueError as exc:
        if "pickle" in str(exc):
            raise AMASSError(f"{path}: key {key!r} holds Python objects "
                             f"(refused: npz is read with allow_pickle=False)") from None
        raise AMASSError(f"{path}: key {key!r} is unreadable ({exc})") from None
    except Exception as exc:  # noqa: BLE001 - numpy's header parser and zipfile raise many types
        raise AMASSError(f"{path}: key {key!r} is unreadable ({type(exc).__name__}: {exc})") from None
    if not isinstance(value, np.ndarray):  # NpzFile hands back raw bytes for a non-.npy member
        raise AMASSError(f"{path}: key {key!r} is not a numpy array (corrupt or hand-made npz)")
    if value.dtype.kind in "OV":
        raise AMASSError(f"{path}: key {key!r} has unsupported dtype {value.dtype}")
    return value


def _float(data, key: str, path: Path, shape_tail: tuple[int, ...] | None, min_cols: int | None = None) -> np.ndarray:
    value = _array(data, key, path)
    if value.dtype.kind not in "fiu":
        raise AMASSError(f"{path}: {key!r} must be numeric, got {value.dtype}")
    value = value.astype(np.float64)
    if shape_tail is not None and (value.ndim != 1 + len(shape_tail) or value.shape[1:] != shape_tail):
        raise AMASSError(f"{path}: {key!r} has shape {value.shape}, expected (T, {', '.join(map(str, shape_tail))})")
    if min_cols is not None and (value.ndim != 2 or value.shape[1] < min_cols):
        raise AMASSError(f"{path}: {key!r} has shape {value.shape}, expected (T, >= {min_cols})")
    if not np.isfinite(value).all():
        raise AMASSError(f"{path}: {key!r} contains NaN or infinite values")
    return value


def _text(data, key: str, path: Path, default: str) -> str:
    if key not in data.files:
        return default
    value = _array(data, key, path)
    if value.size != 1:
        raise AMASSError(f"{path}: {key!r} must be one string, got shape {value.shape}")
    if value.dtype.kind == "S":
        return value.item().decode("utf-8", "replace").strip()
    if value.dtype.kind == "U":
        return str(value.item()).strip()
    raise AMASSError(f"{path}: {key!r} must be a string, got {value.dtype}")


def read_amass(path: str | Path, body: BodyModel, source_fps: float | None = None) -> HumanClip:
    """Read an AMASS npz into a HumanClip at its own frame rate (resampling happens later)."""
    path = Path(path)
    try:
        data = np.load(path, allow_pickle=False)
    except Exception as exc:  # noqa: BLE001 - any failure to open untrusted bytes is "not an npz"
        reason = "empty file" if path.exists() and path.stat().st_size == 0 else f"not a readable npz ({exc})"
        raise AMASSError(f"{path}: {reason}") from None
    if not isinstance(data, np.lib.npyio.NpzFile):
        raise AMASSError(f"{path}: a single .npy array, not an AMASS npz archive")
    with data:
        keys = set(data.files)
        layout = detect_layout(keys)
        if layout is None:
            missing = sorted({"poses", "trans"} - keys) or sorted({"root_orient", "pose_body"} - keys)
            raise AMASSError(f"{path}: not an AMASS motion: missing keys {missing} "
                             f"(need poses+trans, or root_orient+pose_body+trans)")
        if layout == "amass-smplx":
            root = _float(data, "root_orient", path, (3,))
            body_pose = _float(data, "pose_body", path, (63,))
            fmt = "amass-smplx"
        else:
            poses = _float(data, "poses", path, None, min_cols=66)
            if poses.shape[1] not in (72, 156, 165):
                raise AMASSError(f"{path}: 'poses' has {poses.shape[1]} columns; expected 156 (SMPL-H), "
                                 f"72 (SMPL) or 165 (SMPL-X)")
            fmt = {72: "amass-smpl", 156: "amass-smplh", 165: "amass-smplx"}[poses.shape[1]]
            root, body_pose = poses[:, :3], poses[:, 3:66]
        trans = _float(data, "trans", path, (3,))
        if body_pose.shape[0] != root.shape[0]:
            raise AMASSError(f"{path}: 'pose_body' has {body_pose.shape[0]} frames but 'root_orient' has {root.shape[0]}")
        if trans.shape[0] != root.shape[0]:
            raise AMASSError(f"{path}: 'trans' has {trans.shape[0]} frames but the poses have {root.shape[0]}")
        if root.shape[0] == 0:
            raise AMASSError(f"{path}: no frames")
        betas = _float(data, "betas", path, None).ravel() if "betas" in keys else np.zeros(10)
        gender = _text(data, "gender", path, "neutral")
        rate_key = next((k for k in RATE_KEYS if k in keys), None)
        if rate_key is not None:
            rate = _float(data, rate_key, path, None)
            if rate.size != 1:
                raise AMASSError(f"{path}: {rate_key!r} must be one number, got shape {rate.shape}")
            fps = float(rate.item())
        elif source_fps is not None:
            fps = float(source_fps)
        else:
            raise AMASSError(f"{path}: no frame rate key ({', '.join(RATE_KEYS)}); pass --source-fps")
        if not np.isfinite(fps) or fps < MIN_FPS or fps > MAX_FPS:
            raise AMASSError(f"{path}: frame rate {fps:g} is not a positive capture rate ({MIN_FPS:g} to {MAX_FPS:g} Hz)")
    num_frames = root.shape[0]
    rest_offsets = body.rest_offsets(betas)
    return HumanClip(
        name=path.stem,
        fps=fps,
        root_position=trans + rest_offsets[0],
        root_rotation=geo.axis_angle_to_matrix(root),
        local_rotations=geo.axis_angle_to_matrix(body_pose.reshape(num_frames, 21, 3)),
        betas=betas,
        rest_offsets=rest_offsets,
        body_model=body.description,
        gender=gender,
        source_file=str(path),
        source_format=fmt,
        source_fps=fps,
        stature_m=body.stature(betas),
    )


def clip_to_amass_arrays(clip: HumanClip, layout: str) -> dict[str, np.ndarray]:
    """The AMASS npz arrays of ``clip`` in ``layout`` ('smplh', 'smplx' or 'smpl').

    Used by tests to build AMASS-layout files from real capture, and by users exporting BVH
    capture for AMASS-based tools. ``trans`` subtracts the pelvis rest joint again.
    """
    num_frames = clip.num_frames
    root = geo.matrix_to_axis_angle(clip.root_rotation)
    body_pose = geo.matrix_to_axis_angle(clip.local_rotations).reshape(num_frames, 63)
    trans = clip.root_position - clip.rest_offsets[0]
    gender = np.array(clip.gender)
    if layout == "smplx":
        return {"root_orient": root, "pose_body": body_pose, "pose_hand": np.zeros((num_frames, 90)),
                "trans": trans, "betas": clip.betas, "gender": gender,
                "mocap_frame_rate": np.array(clip.fps), "surface_model_type": np.array("smplx")}
    hands = {"smplh": 90, "smpl": 6}[layout]
    poses = np.concatenate([root, body_pose, np.zeros((num_frames, hands))], axis=1)
    return {"poses": poses, "trans": trans, "betas": clip.betas, "gender": gender,
            "mocap_framerate": np.array(clip.fps)}
