"""Fast windowed access to a built dataset (``adamorph.model.dataset``) for training.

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
from dataclasses import dataclass
from pathlib import Path

import h5py
import numpy as np

from adamorph import geometry as geo
from adamorph.model.dataset import DatasetError, check_registry, read_index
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
        xs, betas, ids, lengths = [], [], [], []
        parts: dict[str, dict[str, list]] = {r: {"y": [], "pos": [], "rot": []} for r in robots}
        joint_names: dict[str, tuple[str, ...]] = {}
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
                    betas.append(human["betas"][()].astype(np.float32))
                    for robot in robots:
                        group = h5["robots"][robot]
                        pos = group["root_pos"][()]
                        rot = geo.quat_wxyz_to_matrix(group["root_quat_wxyz"][()])
                        parts[robot]["y"].append(robot_targets(pos, rot, group["dof_pos"][()], fps).astype(np.float32))
                        parts[robot]["pos"].append(pos.astype(np.float32))
                        parts[robot]["rot"].append(rot.astype(np.float32))
                        joint_names.setdefault(robot, tuple(str(n) for n in group.attrs["joint_names"]))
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
                   root_rot={r: np.concatenate(p["rot"]) for r, p in parts.items()}, joint_names=joint_names)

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

    def statistics(self) -> dict[str, tuple[np.ndarray, np.ndarray]]:
        """Per-dimension (mean, std) of x and of every robot's y over all frames (float64; a
        constant dimension, e.g. a locked joint, gets std 1 so standardising leaves it at 0)."""
        def mean_std(values: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
            mean, std = values.mean(axis=0, dtype=np.float64), values.std(axis=0, dtype=np.float64)
            return mean, np.where(std > 1e-8, std, 1.0)

        return {"x": mean_std(self.x), **{f"y/{r}": mean_std(v) for r, v in self.y.items()}}
