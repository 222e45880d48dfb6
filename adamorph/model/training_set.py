"""Fast windowed access to a built dataset (``adamorph.dataset``) for training.

``TrainingSet.load(folder)`` reads every clip once and keeps, per field, one array with all
clips end to end (float32):

    x          (F, 9 + 6*21)  human input x_t = [v_t, w_t, g_t, J_t] (paper eq. 2, base frame)
    betas      (clips, B)     SMPL shape of each clip's subject (the human prompt's input)
    y[robot]   (F, 9 + N)     robot target y_t = [v_t, w_t, g_t, q_t] of the robot root (eq. 3)
    root_pos[robot] (F, 3), root_rot[robot] (F, 3, 3)   ground truth of the integration losses

A window is (clip, start); ``batch`` gathers many windows with one fancy index per field, so
a batch costs one copy of its own size (no per-window Python work). Windows never cross clips.
``statistics`` gives the per-dimension mean and std for the standardised feature space of
L_inst. Robots whose files disagree with the registry in use are refused (``check_registry``).
"""

from __future__ import annotations

from collections.abc import Callable
import re
from dataclasses import dataclass
from pathlib import Path

import h5py
import numpy as np

from adamorph import geometry as geo
from adamorph.dataset.format import DatasetError, check_registry, read_index
from adamorph.motion.features import compute_features, projected_gravity, root_velocities


def robot_targets(root_pos: np.ndarray, root_rot: np.ndarray, dof_pos: np.ndarray, fps: float) -> np.ndarray:
    """(T, 9 + N) y_t = [v_t, w_t, g_t, q_t] of a robot trajectory, with the same base-frame
    definitions as the human features (``motion.features``; frame 0 copies frame 1)."""
    lin, ang = root_velocities(root_pos, root_rot, fps)
    return np.concatenate([lin, ang, projected_gravity(root_rot), dof_pos], axis=1)


@dataclass
class TrainingSet:
    folder: Path
    fps: float
    clip_ids: list[str]
    offsets: np.ndarray  # (clips + 1,) first frame of each clip in the concatenated arrays
    x: np.ndarray
    betas: np.ndarray
    y: dict[str, np.ndarray]
    root_pos: dict[str, np.ndarray]
    root_rot: dict[str, np.ndarray]
    joint_names: dict[str, tuple[str, ...]]
    joint_ranges: dict[str, np.ndarray] | None = None  # (N, 2) per robot, as labelled
    human_root_pos: np.ndarray | None = None  # (F, 3) pelvis, world
    human_root_rot: np.ndarray | None = None  # (F, 3, 3)

    @property
    def robots(self) -> list[str]:
        return list(self.y)

    @property
    def num_frames(self) -> int:
        return int(self.offsets[-1])

    @classmethod
    def load(cls, folder: str | Path, robots: list[str] | None = None,
             progress: Callable[[int, int], None] | None = None) -> TrainingSet:
        folder = Path(folder)
        settings = check_registry(folder)
        index = read_index(folder)
        available = list(settings["robots"])
        robots = available if robots is None else list(robots)
        missing = [r for r in robots if r not in available]
        if missing:
            raise DatasetError(f"{folder}: no labels for robot(s) {', '.join(missing)} "
                               f"(labelled: {', '.join(available)})")
        if not index["clips"]:
            raise DatasetError(f"{folder}: the dataset has no clips")
        fps = float(settings["fps"])
        xs, betas, ids, lengths, human_pos, human_rot = [], [], [], [], [], []
        parts: dict[str, dict[str, list]] = {r: {"y": [], "pos": [], "rot": []} for r in robots}
        joint_names: dict[str, tuple[str, ...]] = {}
        joint_ranges: dict[str, np.ndarray] = {}
        for k, entry in enumerate(index["clips"]):
            path = folder / entry["file"]
            try:
                with h5py.File(path, "r") as h5:
                    if h5.attrs.get("settings_hash") != settings["settings_hash"]:
                        raise DatasetError(f"{path}: labelled with other settings than {folder}/dataset.json")
                    human = h5["human"]
                    root_rot = geo.quat_wxyz_to_matrix(human["root_quat_wxyz"][()])
                    local = geo.quat_wxyz_to_matrix(human["local_quat_wxyz"][()])
                    feats = compute_features(human["root_pos"][()], root_rot, local, fps).as_array()
                    xs.append(feats.astype(np.float32))
                    human_pos.append(human["root_pos"][()].astype(np.float32))
                    human_rot.append(root_rot.astype(np.float32))
                    betas.append(human["betas"][()].astype(np.float32))
                    for robot in robots:
                        group = h5["robots"][robot]
                        pos = group["root_pos"][()]
                        rot = geo.quat_wxyz_to_matrix(group["root_quat_wxyz"][()])
                        parts[robot]["y"].append(robot_targets(pos, rot, group["dof_pos"][()], fps).astype(np.float32))
                        parts[robot]["pos"].append(pos.astype(np.float32))
                        parts[robot]["rot"].append(rot.astype(np.float32))
                        joint_names.setdefault(robot, tuple(str(n) for n in group.attrs["joint_names"]))
                        joint_ranges.setdefault(robot, np.asarray(group.attrs["joint_range"], dtype=np.float64))
            except DatasetError:
                raise
            except (OSError, KeyError, ValueError) as exc:
                raise DatasetError(f"{path}: unreadable dataset clip ({exc}); run `adamorph dataset build` "
                                   f"again to relabel it") from None
            ids.append(entry["id"])
            lengths.append(len(xs[-1]))
            if progress is not None:
                progress(k + 1, len(index["clips"]))
        if len({b.shape for b in betas}) != 1:
            raise DatasetError(f"{folder}: clips have different numbers of betas")
        offsets = np.concatenate([[0], np.cumsum(lengths)]).astype(np.int64)
        return cls(folder=folder, fps=fps, clip_ids=ids, offsets=offsets, x=np.concatenate(xs),
                   betas=np.stack(betas), y={r: np.concatenate(p["y"]) for r, p in parts.items()},
                   root_pos={r: np.concatenate(p["pos"]) for r, p in parts.items()},
                   root_rot={r: np.concatenate(p["rot"]) for r, p in parts.items()}, joint_names=joint_names,
                   joint_ranges=joint_ranges, human_root_pos=np.concatenate(human_pos), human_root_rot=np.concatenate(human_rot))

    def windows(self, length: int, stride: int | None = None) -> np.ndarray:
        """(M, 2) int64 (clip, start) of every window of ``length`` frames, ``stride`` apart
        (default: length // 2); clips shorter than ``length`` give none."""
        if length < 2:
            raise ValueError("a window needs at least 2 frames")
        stride = stride or max(1, length // 2)
        starts = [np.stack([np.full(len(s), c), s], axis=1)
                  for c, n in enumerate(np.diff(self.offsets)) if n >= length
                  for s in [np.arange(0, n - length + 1, stride)]]
        return np.concatenate(starts).astype(np.int64) if starts else np.zeros((0, 2), dtype=np.int64)

    def batch(self, windows: np.ndarray, length: int, robot: str) -> dict[str, np.ndarray]:
        """Stacked windows: x (B, L, D), betas (B, nb), y (B, L, 9 + N), root_pos (B, L, 3),
        root_rot (B, L, 3, 3); ``windows`` rows are (clip, start) from ``windows``."""
        windows = np.asarray(windows, dtype=np.int64).reshape(-1, 2)
        frames = self.offsets[windows[:, 0]] + windows[:, 1]
        if np.any(windows[:, 1] < 0) or np.any(frames + length > self.offsets[windows[:, 0] + 1]):
            raise ValueError("a window runs past the end of its clip")
        rows = frames[:, None] + np.arange(length)  # (B, L) rows of the concatenated arrays
        return {"x": self.x[rows], "betas": self.betas[windows[:, 0]], "y": self.y[robot][rows],
                "root_pos": self.root_pos[robot][rows], "root_rot": self.root_rot[robot][rows]}

    def padded_batch(self, windows: np.ndarray, length: int, robot: str) -> dict[str, np.ndarray]:
        """Like ``batch``, but a window may run past its clip's end: those frames repeat the
        clip's last frame and ``mask`` (B, L) is False there (short clips fill one window)."""
        windows = np.asarray(windows, dtype=np.int64).reshape(-1, 2)
        first = self.offsets[windows[:, 0]] + windows[:, 1]
        last = self.offsets[windows[:, 0] + 1] - 1
        rows = first[:, None] + np.arange(length)
        mask = rows <= last[:, None]
        rows = np.minimum(rows, last[:, None])
        return {"x": self.x[rows], "betas": self.betas[windows[:, 0]], "y": self.y[robot][rows],
                "root_pos": self.root_pos[robot][rows], "root_rot": self.root_rot[robot][rows], "mask": mask}

    def clip_lengths(self) -> np.ndarray:
        return np.diff(self.offsets)

    def statistics(self) -> dict[str, tuple[np.ndarray, np.ndarray]]:
        """Per-dimension (mean, std) of x and of every robot's y over all frames (float64; a
        constant dimension, e.g. a locked joint, gets std 1 so standardising leaves it at 0)."""
        def mean_std(values: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
            mean, std = values.mean(axis=0, dtype=np.float64), values.std(axis=0, dtype=np.float64)
            return mean, np.where(std > 1e-8, std, 1.0)

        return {"x": mean_std(self.x), **{f"y/{r}": mean_std(v) for r, v in self.y.items()}}


def style_group(clip_id: str) -> str:
    """The content + style a take belongs to (``dataset-1_walk_proud_003`` -> ``dataset-1_walk_proud``):
    takes of one group are near repeats, so a split keeps each group on one side."""
    return re.sub(r"[_-]\d+$", "", clip_id)


def split_clips(clip_ids: list[str], validation_fraction: float = 0.05, seed: int = 0) -> tuple[list[int], list[int]]:
    """(train, validation) clip indices: whole content+style groups go to one side, never
    single windows or single takes, so no validation clip has a near-copy in training."""
    groups = sorted({style_group(c) for c in clip_ids})
    rng = np.random.default_rng(seed)
    count = max(1, round(len(groups) * validation_fraction)) if len(groups) > 1 else 0
    held = set(rng.choice(groups, size=count, replace=False).tolist()) if count else set()
    validation = [k for k, c in enumerate(clip_ids) if style_group(c) in held]
    train = [k for k, c in enumerate(clip_ids) if style_group(c) not in held]
    return train, validation


@dataclass
class FeatureStatistics:
    """Mean and std of the input x and of every robot's y over the training clips; gravity
    stays raw (mean 0, std 1), as the paper keeps it."""

    x_mean: np.ndarray
    x_std: np.ndarray
    y_mean: dict[str, np.ndarray]
    y_std: dict[str, np.ndarray]

    GRAVITY = slice(6, 9)

    @classmethod
    def of(cls, data: TrainingSet, clips: list[int]) -> FeatureStatistics:
        rows = np.concatenate([np.arange(data.offsets[c], data.offsets[c + 1]) for c in clips])

        def mean_std(values: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
            chosen = values[rows]
            mean, std = chosen.mean(axis=0, dtype=np.float64), chosen.std(axis=0, dtype=np.float64)
            std = np.where(std > 1e-6, std, 1.0)
            mean[cls.GRAVITY], std[cls.GRAVITY] = 0.0, 1.0
            return mean.astype(np.float32), std.astype(np.float32)

        x_mean, x_std = mean_std(data.x)
        ys = {r: mean_std(v) for r, v in data.y.items()}
        return cls(x_mean, x_std, {r: m for r, (m, _) in ys.items()}, {r: s for r, (_, s) in ys.items()})

    def to_json(self) -> dict:
        return {"x_mean": self.x_mean.tolist(), "x_std": self.x_std.tolist(),
                "y_mean": {r: v.tolist() for r, v in self.y_mean.items()},
                "y_std": {r: v.tolist() for r, v in self.y_std.items()}}

    @classmethod
    def from_json(cls, values: dict) -> FeatureStatistics:
        f = lambda v: np.asarray(v, dtype=np.float32)  # noqa: E731
        return cls(f(values["x_mean"]), f(values["x_std"]), {r: f(v) for r, v in values["y_mean"].items()},
                   {r: f(v) for r, v in values["y_std"].items()})


class WindowSampler:
    """Random training windows (clip, start) of ``length`` frames: a frame is drawn uniformly
    over the training clips and a window placed around it, so every frame is seen about equally
    often and clips shorter than a window still train (padded, see ``padded_batch``).
    ``state``/``set_state`` make a resumed run draw exactly the windows it would have drawn."""

    def __init__(self, data: TrainingSet, clips: list[int], length: int, seed: int = 0) -> None:
        self.length = length
        lengths = data.clip_lengths()
        self.clips = np.asarray(clips, dtype=np.int64)
        self.clip_lengths = lengths[self.clips]
        self.cumulative = np.cumsum(self.clip_lengths)
        self.rng = np.random.default_rng(seed)

    def draw(self, count: int) -> np.ndarray:
        frame = self.rng.integers(0, self.cumulative[-1], size=count)
        which = np.searchsorted(self.cumulative, frame, side="right")
        offset = frame - (self.cumulative[which] - self.clip_lengths[which])
        start = offset - self.rng.integers(0, self.length, size=count)
        start = np.clip(start, 0, np.maximum(self.clip_lengths[which] - self.length, 0))
        return np.stack([self.clips[which], start], axis=1)

    def state(self) -> dict:
        return self.rng.bit_generator.state

    def set_state(self, state: dict) -> None:
        self.rng.bit_generator.state = state


def start_priors(data: TrainingSet, clips: list[int], every: int = 5) -> dict[str, dict]:
    """Per robot, what a clip's start pose is when no label exists (``infer.prior_start_pose``):
    the mean rotation from the human pelvis frame to the robot root frame, the median root
    height, and the median ratio of robot to human horizontal path length."""
    rows = np.concatenate([np.arange(data.offsets[c], data.offsets[c + 1], every) for c in clips])
    human_rot = data.human_root_rot[rows].astype(np.float64)
    out = {}
    for robot in data.robots:
        relative = np.swapaxes(human_rot, -1, -2) @ data.root_rot[robot][rows].astype(np.float64)
        ratios = []
        for c in clips:
            first, last = data.offsets[c], data.offsets[c + 1] - 1
            human = np.linalg.norm(data.human_root_pos[last, :2] - data.human_root_pos[first, :2])
            if human > 0.5:
                ratios.append(np.linalg.norm(data.root_pos[robot][last, :2] - data.root_pos[robot][first, :2]) / human)
        out[robot] = {"root_offset": geo.chordal_mean(relative).tolist(),
                      "root_height_m": float(np.median(data.root_pos[robot][rows, 2])),
                      "path_scale": float(np.median(ratios)) if ratios else 1.0}
    return out
