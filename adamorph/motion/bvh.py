"""A fast BVH reader: hierarchy, channels in the order the file writes them, and batched FK.

Why our own: pybvh (the maintained PyPI reader) refuses position channels on non-root joints,
which every Bandai Namco file has (6 channels per joint), and the older ``bvh`` package parses
frame by frame in Python. Here the MOTION block is parsed in one compiled pass
(``decimals.read_decimals``; ``np.loadtxt`` or ``np.fromstring`` for unusual text) and all Euler
conversions and FK are vectorised over frames.
"""

from __future__ import annotations

from adamorph.errors import InputError

import functools
import re
import warnings
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from adamorph import geometry as geo
from adamorph.motion.decimals import read_decimals

_POSITION_AXES = {"xposition": 0, "yposition": 1, "zposition": 2}
_ROTATION_AXES = {"xrotation": "X", "yrotation": "Y", "zrotation": "Z"}
MAX_FRAMES = 10_000_000  # beyond this a header is corrupt, not a long capture
MAX_JOINTS = 1_000
MIN_FRAME_TIME = 1e-4  # 10 kHz: faster than any capture system, so a smaller value is corrupt


class BVHError(InputError):
    """A BVH file cannot be read; the message names the file and the problem."""


@dataclass
class BVHSkeleton:
    names: list[str]
    parents: list[int]
    offsets: np.ndarray  # (J, 3) in file units, parent frame
    channels: list[list[str]]  # per joint, lower-case channel names in file order
    end_sites: dict[int, np.ndarray] = field(default_factory=dict)  # joint -> End Site offset

    @property
    def num_channels(self) -> int:
        return sum(len(c) for c in self.channels)

    def index(self, name: str) -> int:
        return self.names.index(name)

    def children(self, joint: int) -> list[int]:
        return [j for j, p in enumerate(self.parents) if p == joint]

    def copy(self) -> BVHSkeleton:
        """An independent copy."""
        return BVHSkeleton(list(self.names), list(self.parents), self.offsets.copy(),
                           [list(c) for c in self.channels], {j: o.copy() for j, o in self.end_sites.items()})

    def channel_layout(self) -> _ChannelLayout:
        """Where each joint's channels sit in a frame's values (computed once per channel list)."""
        return _channel_layout(tuple(map(tuple, self.channels)))


@functools.lru_cache(maxsize=64)
def _channel_layout(channels: tuple[tuple[str, ...], ...]) -> _ChannelLayout:
    return _ChannelLayout(channels)


class _ChannelLayout:
    """Per-skeleton index arrays: position channels (joint, axis, column) and, per Euler order,
    the joints and their rotation columns (padded to three axes for 1- and 2-axis joints)."""

    def __init__(self, channels: tuple[tuple[str, ...], ...]) -> None:
        position: list[tuple[int, int, int]] = []
        by_order: dict[str, tuple[list[int], list[list[int]]]] = {}
        column = 0
        for joint, chans in enumerate(channels):
            rot_cols, order = [], ""
            for offset, name in enumerate(chans):
                if name in _POSITION_AXES:
                    position.append((joint, _POSITION_AXES[name], column + offset))
                else:
                    order += _ROTATION_AXES[name]
                    rot_cols.append(column + offset)
            column += len(chans)
            if order:
                joints, cols = by_order.setdefault(order, ([], []))
                joints.append(joint)
                cols.append(rot_cols)
        self.position_joints, self.position_axes, self.position_columns = (
            np.array([p[k] for p in position], dtype=np.intp) for k in range(3))
        # Every joint has all three position channels (6-channel rigs such as Bandai Namco's).
        self.all_positions = {(j, a) for j, a, _ in position} == {(j, a) for j in range(len(channels)) for a in range(3)}
        self.rotations = [(order, np.array(joints, dtype=np.intp), np.array(cols, dtype=np.intp))
                          for order, (joints, cols) in by_order.items()]


@dataclass
class BVHMotion:
    path: str
    skeleton: BVHSkeleton
    frame_time: float
    values: np.ndarray  # (T, C) raw channel values, file units / degrees

    @property
    def fps(self) -> float:
        return 1.0 / self.frame_time

    @property
    def num_frames(self) -> int:
        return self.values.shape[0]

    def _local_transforms_by_joint(self) -> tuple[np.ndarray, np.ndarray]:
        """Local rotations (J, T, 3, 3) and translations (J, T, 3): joint-major, so that FK's
        per-joint operands are contiguous and can be written in place."""
        skel = self.skeleton
        layout = skel.channel_layout()
        num_frames, num_joints = self.num_frames, len(skel.names)
        translations = np.empty((num_joints, num_frames, 3))
        if not layout.all_positions:  # offsets where no position channel overrides them
            translations[:] = skel.offsets[:, None, :]
        # All position channels in one fancy assignment (a loop over them was ~40% of FK's time).
        translations[layout.position_joints, :, layout.position_axes] = self.values[:, layout.position_columns].T
        rotations = np.empty((num_joints, num_frames, 3, 3))
        covered = sum(len(joints) for _, joints, _ in layout.rotations)
        if covered < num_joints:
            rotations[:] = np.eye(3)
        for order, joints, cols in layout.rotations:
            angles = self.values[:, cols].transpose(1, 0, 2)  # (j, T, len(order))
            if len(order) < 3:  # pad 1- or 2-axis joints with zero angles about unused axes
                missing = [a for a in "XYZ" if a not in order]
                angles = np.concatenate([angles, np.zeros(angles.shape[:2] + (3 - len(order),))], axis=2)
                order = order + "".join(missing[: 3 - len(order)])
            rotations[joints] = geo.euler_to_matrix(angles, order)
        return rotations, translations

    def local_transforms(self) -> tuple[np.ndarray, np.ndarray]:
        """Local rotations (T, J, 3, 3) and translations (T, J, 3), file units.

        Position channels, where present, replace the OFFSET (the BVH convention for a root, and
        what 6-channel rigs such as Bandai Namco's mean: their values repeat the offset).
        """
        rotations, translations = self._local_transforms_by_joint()
        return rotations.transpose(1, 0, 2, 3), translations.transpose(1, 0, 2)

    def forward_kinematics(self, position_joints: list[int] | None = None) -> tuple[np.ndarray, np.ndarray]:
        """Global rotations (T, J, 3, 3) and positions (T, J, 3) in the file's world and units.

        ``position_joints``: compute positions only for these joints (and their ancestors); the
        other rows of the positions are NaN. Rotations are always complete.
        """
        global_rot, global_pos = self.forward_kinematics_by_joint(position_joints)
        return global_rot.transpose(1, 0, 2, 3), global_pos.transpose(1, 0, 2)

    def forward_kinematics_by_joint(self, position_joints: list[int] | None = None) -> tuple[np.ndarray, np.ndarray]:
        """``forward_kinematics`` joint-major: rotations (J, T, 3, 3) and positions (J, T, 3)."""
        local_rot, local_trans = self._local_transforms_by_joint()
        parents = tuple(self.skeleton.parents)
        wanted = _with_ancestors(parents, position_joints)
        roots, rotation_runs, position_runs = _fk_plan(parents, None if wanted is None else frozenset(wanted))
        global_rot = np.empty_like(local_rot)
        global_pos = np.empty_like(local_trans) if wanted is None else np.full_like(local_trans, np.nan)
        for root in roots:
            global_rot[root] = local_rot[root]
            global_pos[root] = local_trans[root]
        # Each run is one numpy call over several joints (strided views), each frame and joint the
        # same 3x3 product as a loop over joints (checked against one in the tests).
        for joints, parent_rows in rotation_runs:
            np.matmul(global_rot[parent_rows], local_rot[joints], out=global_rot[joints])
        for joints, parent_rows in position_runs:
            moved = np.matmul(global_rot[parent_rows], local_trans[joints][..., None])
            np.add(global_pos[parent_rows], moved[..., 0], out=global_pos[joints])
        return global_rot, global_pos


def _with_ancestors(parents: list[int] | tuple[int, ...], joints: list[int] | None) -> set[int] | None:
    if joints is None:
        return None
    wanted: set[int] = set()
    for joint in joints:
        while joint >= 0 and joint not in wanted:
            wanted.add(joint)
            joint = parents[joint]
    return wanted


_Run = tuple[slice, slice]  # (joints, their parents): strided rows of the joint-major arrays


@functools.lru_cache(maxsize=64)
def _fk_plan(parents: tuple[int, ...],
             wanted: frozenset[int] | None) -> tuple[tuple[int, ...], tuple[_Run, ...], tuple[_Run, ...]]:
    """The roots, then FK's rotation and position products (the latter for ``wanted`` only) as
    runs of joints, one numpy call each, computed once per rig: a BVH lists joints depth first,
    so a joint's parent is usually the joint before it and no two neighbours can share a call;
    joints of the same depth can, where both they and their parents are evenly spaced (left and
    right limbs) or they share a parent. The Bandai Namco rig's 21 rotation products take 12
    calls, its 9 position products 5 (a numpy call costs more than the products of short clips)."""
    depth: list[int] = []
    for parent in parents:  # parents come first in a BVH file
        depth.append(0 if parent < 0 else depth[parent] + 1)
    roots = [j for j, parent in enumerate(parents) if parent < 0]
    levels: dict[int, list[int]] = {}
    for joint, level in enumerate(depth):
        if level > 0:
            levels.setdefault(level, []).append(joint)
    rotation_runs: list[_Run] = []
    position_runs: list[_Run] = []
    for level in sorted(levels):
        rotation_runs += _strided_runs(levels[level], parents)
        placed = [j for j in levels[level] if wanted is None or j in wanted]
        position_runs += _strided_runs(placed, parents)
    return tuple(roots), tuple(rotation_runs), tuple(position_runs)  # (cached: read-only)


def _strided_runs(joints: list[int], parents: tuple[int, ...]) -> list[_Run]:
    """``joints`` (one depth, ascending) as few runs as a greedy search finds: each run's joints
    j0 + k s and parents p0 + k ps (ps = 0: one shared parent) are arithmetic sequences."""
    remaining = list(joints)
    runs: list[_Run] = []
    while remaining:
        first, parent = remaining[0], parents[remaining[0]]
        left = set(remaining)
        best = (1, 1, 0)  # (count, joint step, parent step)
        for other in remaining[1:]:
            step, parent_step = other - first, parents[other] - parent
            if parent_step < 0:
                continue
            count = 2
            while first + count * step in left and parents[first + count * step] == parent + count * parent_step:
                count += 1
            if count > best[0]:
                best = (count, step, parent_step)
        count, step, parent_step = best
        members = [first + k * step for k in range(count)]
        runs.append((slice(first, members[-1] + 1, step),
                     slice(parent, parent + parent_step * (count - 1) + 1, parent_step or 1)))
        remaining = [j for j in remaining if j not in members]
    return runs


_TOKEN = re.compile(r"\S+")


def _parse_hierarchy(path: str, text: str) -> BVHSkeleton:
    tokens = _TOKEN.findall(text)
    names: list[str] = []
    parents: list[int] = []
    offsets: list[list[float]] = []
    channels: list[list[str]] = []
    end_sites: dict[int, np.ndarray] = {}
    stack: list[int] = []  # open joints; -2 marks an End Site block
    pending: int | None = None  # joint (or -2) declared but whose '{' has not been seen
    i = 0

    def number(k: int) -> float:
        try:
            value = float(tokens[k])
        except (IndexError, ValueError):
            raise BVHError(f"{path}: bad number {tokens[k] if k < len(tokens) else 'EOF'!r} in HIERARCHY") from None
        if not np.isfinite(value):
            raise BVHError(f"{path}: non-finite OFFSET value in HIERARCHY")
        return value

    while i < len(tokens):
        tok = tokens[i]
        upper = tok.upper()
        if upper in ("ROOT", "JOINT"):
            if i + 1 >= len(tokens):
                raise BVHError(f"{path}: {tok} without a name")
            if upper == "JOINT" and not stack:
                raise BVHError(f"{path}: JOINT {tokens[i + 1]} outside any ROOT")
            name = tokens[i + 1]
            if name in names:
                raise BVHError(f"{path}: duplicate joint name {name!r}")
            parent = stack[-1] if stack else -1
            if parent == -2:
                raise BVHError(f"{path}: joint {name!r} inside an End Site")
            names.append(name)
            parents.append(parent)
            offsets.append([0.0, 0.0, 0.0])
            channels.append([])
            pending = len(names) - 1
            if len(names) > MAX_JOINTS:
                raise BVHError(f"{path}: more than {MAX_JOINTS} joints")
            i += 2
        elif upper == "END":
            if not stack or stack[-1] == -2:
                raise BVHError(f"{path}: End Site outside a joint")
            pending = -2
            i += 2
        elif tok == "{":
            if pending is None:
                raise BVHError(f"{path}: unexpected '{{' in HIERARCHY")
            stack.append(pending)
            pending = None
            i += 1
        elif tok == "}":
            if not stack:
                raise BVHError(f"{path}: unbalanced '}}' in HIERARCHY")
            stack.pop()
            i += 1
        elif upper == "OFFSET":
            vec = [number(i + 1), number(i + 2), number(i + 3)]
            if not stack:
                raise BVHError(f"{path}: OFFSET outside a joint")
            if stack[-1] == -2:
                end_sites[stack[-2]] = np.array(vec)
            else:
                offsets[stack[-1]] = vec
            i += 4
        elif upper == "CHANNELS":
            if not stack or stack[-1] == -2:
                raise BVHError(f"{path}: CHANNELS outside a joint")
            try:
                count = int(tokens[i + 1])
            except (IndexError, ValueError):
                raise BVHError(f"{path}: bad CHANNELS count for joint {names[stack[-1]]!r}") from None
            chans = [c.lower() for c in tokens[i + 2 : i + 2 + count]]
            if count < 0 or count > 6 or len(chans) != count:
                raise BVHError(f"{path}: joint {names[stack[-1]]!r} declares {count} channels")
            unknown = [c for c in chans if c not in _POSITION_AXES and c not in _ROTATION_AXES]
            if unknown or len(set(chans)) != len(chans):
                raise BVHError(f"{path}: joint {names[stack[-1]]!r} has bad channels {chans}")
            channels[stack[-1]] = chans
            i += 2 + count
        elif upper == "HIERARCHY":
            i += 1
        else:
            raise BVHError(f"{path}: unexpected token {tok!r} in HIERARCHY")
    if stack:
        raise BVHError(f"{path}: HIERARCHY ends inside joint {names[stack[-1]]!r} (missing '}}')")
    if not names:
        raise BVHError(f"{path}: no ROOT joint in HIERARCHY")
    return BVHSkeleton(names, parents, np.asarray(offsets, dtype=np.float64), channels, end_sites)


_SKELETONS: dict[str, BVHSkeleton] = {}  # HIERARCHY text -> its skeleton
_SKELETON_CACHE_SIZE = 64


def _skeleton(path: str, head: str) -> BVHSkeleton:
    """The skeleton of a HIERARCHY block, parsed once per distinct text: a capture corpus repeats
    a few rigs (the 3,037 Bandai Namco files have 7 distinct headers), and the token loop was
    ~0.3 ms per file. Bad headers raise as before (nothing is cached for them)."""
    cached = _SKELETONS.get(head)
    if cached is None:
        cached = _parse_hierarchy(path, head)
        if len(_SKELETONS) >= _SKELETON_CACHE_SIZE:
            _SKELETONS.pop(next(iter(_SKELETONS)))
        _SKELETONS[head] = cached
    return cached.copy()


def _plain_text(data: bytes) -> bool:
    """ASCII, with no control character but tab, CR and LF: text ``np.loadtxt`` splits into the
    same numbers as ``np.fromstring`` (they disagree on other controls, e.g. 0x1c is whitespace to
    Python but not to C)."""
    if not data.isascii():
        return False
    chars = np.frombuffer(data, dtype=np.uint8)
    controls = np.count_nonzero(chars < 32)
    return controls == np.count_nonzero(chars == 10) or controls == (
        np.count_nonzero(chars == 10) + np.count_nonzero(chars == 13) + np.count_nonzero(chars == 9))


def _motion_values(body: str, plain: bool | None = None) -> np.ndarray | None:
    """The MOTION block's numbers read by numpy's C text reader: the same correctly rounded
    values as ``np.fromstring(body, sep=" ")`` in ~0.6x the time (both end in CPython's
    ``PyOS_string_to_double``). None where it might read the text differently (see
    ``_plain_text``; ``plain``: already known for the whole file) or refuses it: the caller then
    uses ``np.fromstring``, whose results and errors stay exactly as they were."""
    if not (body.isascii() and _plain_text(body.encode("ascii")) if plain is None else plain):
        return None
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # (an empty block: the caller reports it)
            return np.loadtxt(body.split("\n"), dtype=np.float64, comments=None, ndmin=1).ravel()
    except ValueError:  # unparsable token, ragged lines: np.fromstring decides
        return None


_FRAMES = re.compile(r"\s*Frames:\s*(\S+)\s*\n\s*Frame\s+Time:\s*(\S+)\s*\n?", re.IGNORECASE)


def parse_bvh(text: str, path: str = "<string>") -> BVHMotion:
    return _parse_bvh(text, path)


def _parse_bvh(text: str, path: str, raw: bytes | None = None) -> BVHMotion:
    """``parse_bvh``; ``raw``: the bytes ``text`` was decoded from, if read from a file."""
    motion_at = text.find("MOTION")
    if motion_at < 0:
        raise BVHError(f"{path}: no MOTION section (not a BVH file, or truncated)")
    head = text[:motion_at]
    if "HIERARCHY" not in head:
        raise BVHError(f"{path}: no HIERARCHY section (not a BVH file)")
    skeleton = _skeleton(path, head)
    match = _FRAMES.match(text, motion_at + len("MOTION"))
    if not match:
        raise BVHError(f"{path}: missing 'Frames:' / 'Frame Time:' lines after MOTION")
    try:
        declared = int(match.group(1))
        frame_time = float(match.group(2))
    except ValueError:
        raise BVHError(f"{path}: bad Frames/Frame Time values {match.group(1)!r} / {match.group(2)!r}") from None
    if not np.isfinite(frame_time) or frame_time < MIN_FRAME_TIME or frame_time > 10:
        raise BVHError(f"{path}: Frame Time {match.group(2)} is not a frame period in seconds "
                       f"({MIN_FRAME_TIME:g} to 10)")
    if declared <= 0 or declared > MAX_FRAMES:
        raise BVHError(f"{path}: declares {declared} frames")
    width = skeleton.num_channels
    if width == 0:
        raise BVHError(f"{path}: skeleton has no channels")
    values = None
    if raw is not None and len(raw) == len(text):
        # One byte per character (ASCII, or a latin-1 decode), so the text's offsets are the
        # bytes'. The compiled reader takes nothing but plain decimals and whitespace, so where it
        # succeeds the block is plain text whatever the header holds: no ``_plain_text`` pass
        # over the whole file first (~0.5 us per frame).
        values = read_decimals(raw, match.end(), declared * width)
    if values is None:
        body = text[match.end():]
        values = _motion_values(body, None if raw is None else _plain_text(raw))
    if values is None:
        with warnings.catch_warnings():
            warnings.simplefilter("error")  # numpy warns (not raises) when it meets unparsable text
            try:
                values = np.fromstring(body, dtype=np.float64, sep=" ")
            except (DeprecationWarning, ValueError):
                raise BVHError(f"{path}: non-numeric data in MOTION section") from None
    if values.size != declared * width:
        complete = values.size // width
        if values.size < declared * width:
            raise BVHError(f"{path}: declares {declared} frames of {width} channels but holds "
                           f"{complete} complete frames ({values.size} values); file truncated?")
        raise BVHError(f"{path}: {values.size} values in MOTION, expected {declared} x {width}; "
                       f"wrong channel count?")
    values = values.reshape(declared, width)
    if not np.isfinite(values).all():
        bad_frame = int(np.argwhere(~np.isfinite(values))[0, 0])
        raise BVHError(f"{path}: NaN or infinite channel value (first at frame {bad_frame})")
    return BVHMotion(path=path, skeleton=skeleton, frame_time=frame_time, values=values)


def read_bvh(path: str | Path) -> BVHMotion:
    path = Path(path)
    try:
        raw = path.read_bytes()
    except OSError as exc:
        raise BVHError(f"{path}: cannot read ({exc.strerror})") from None
    if not raw or raw.isspace():  # (raw.strip() would copy the whole file to find out)
        raise BVHError(f"{path}: empty file")
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError:
        try:
            text = raw.decode("latin-1")
        except UnicodeDecodeError:  # pragma: no cover - latin-1 decodes any byte
            raise BVHError(f"{path}: not a text file") from None
    if "\x00" in text:
        raise BVHError(f"{path}: binary data, not a BVH text file")
    return _parse_bvh(text, str(path), raw=raw)
