"""Log a scene (human + robots + curves + metrics) to a Rerun recording, column by column.

Entity layout (all geometry static; per frame only transforms, skeleton points and scalars):

    /world                           view coordinates (Z up)
    /world/human                     static offset (grid cell 0)
    /world/human/joints              Points3D, 22 per frame
    /world/human/bones               LineStrips3D, one segment per bone per frame
    /world/human/body/<joint>        static Mesh3D (mannequin link) + Transform3D per frame
    /world/robots/<robot>            static offset (its grid cell; zero when overlaid)
    /world/robots/<robot>/<body>     static Mesh3D (visual geoms) + Transform3D per frame
    /plots/root_speed/{human,<robot>}     m/s
    /plots/activity/{human,<robot>}       rad/s (human: mean joint angular speed; robot: mean |dq/dt|)
    /plots/limit_margin/<robot>           rad (or m): per frame, the smallest distance of any limited
                                           joint to its nearest limit; negative = outside the range
    /metrics                         TextDocument (markdown table), when the file has metrics
    /info                            TextLog at frame 0: subject and clip

Timelines: ``frame`` (sequence) and ``time`` (duration, seconds).
"""

from __future__ import annotations

import math
import re
import time
from dataclasses import dataclass, field

import numpy as np
import rerun as rr
import rerun.blueprint as rrb

from adamorph import geometry as geo
from adamorph import metrics as mt
from adamorph.robots.registry import get_robot
from adamorph.robots.robot import Robot
from adamorph.robots.trajectory import RobotTrajectory
from adamorph.viz import meshes
from adamorph.viz.scene import Scene, ViewInputError

LAYOUTS = ("grid", "overlay")
GRID_SPACING_M = 1.4
PALETTE = [  # distinguishable series colours, none of them the human's orange
    (31, 119, 180), (44, 160, 44), (214, 39, 40), (148, 103, 189), (140, 86, 75), (227, 119, 194),
    (127, 127, 127), (188, 189, 34), (23, 190, 207), (174, 199, 232), (152, 223, 138), (197, 176, 213),
]  # fmt: skip
HUMAN_COLOR = (255, 128, 0)  # skeleton: orange, unlike any robot
APP_ID = "adamorph"
FOCUS_ENTITY = "/world/focus"  # an invisible box around everyone shown, tracked by the 3-D view's eye
FOCUS_HEIGHT_M = 0.8  # the eye looks at this height above the ground (about a standing human's hips)
FOCUS_MARGIN_M = 0.3  # the focus box reaches this far around each root: about half a body's width


@dataclass
class LogStats:
    frames: int = 0
    robots: list[str] = field(default_factory=list)
    entities: list[str] = field(default_factory=list)  # every entity given per-frame data
    static_vertices: int = 0
    seconds: dict[str, float] = field(default_factory=dict)


def entity_part(name: str) -> str:
    """A body/robot name as one entity-path part (Rerun reserves '/', spaces and some punctuation)."""
    return re.sub(r"[^A-Za-z0-9_\-]", "_", name) or "_"


def grid_offsets(count: int, spacing: float = GRID_SPACING_M, forward: np.ndarray = np.array([1.0, 0.0, 0.0])
                 ) -> np.ndarray:
    """(count, 3) cell centres of a near-square grid in the ground plane: rows run to the subject's
    right, later rows stand behind (``forward`` is the subject's facing direction)."""
    forward = np.array([forward[0], forward[1], 0.0])
    forward = forward / np.linalg.norm(forward) if np.linalg.norm(forward) > 1e-9 else np.array([1.0, 0.0, 0.0])
    right = np.cross(forward, [0.0, 0.0, 1.0])
    cols = max(1, math.ceil(math.sqrt(count)))
    index = np.arange(count)
    return (index % cols)[:, None] * spacing * right - (index // cols)[:, None] * spacing * forward


def facing(scene: Scene) -> np.ndarray:
    """The subject's facing direction at frame 0 (world): SMPL's body axes are x = left, y = up,
    z = forward, so forward = (left hip - right hip) x up. Without a human: the first robot's root x."""
    if scene.joint_positions is not None and scene.num_frames:
        names = list(scene.joint_names)
        left = scene.joint_positions[0, names.index("left_hip")] - scene.joint_positions[0, names.index("right_hip")]
        return np.cross(left, [0.0, 0.0, 1.0])
    for traj in scene.trajectories.values():
        return geo.quat_wxyz_to_matrix(traj.root_quat_wxyz[0])[:, 0]
    return np.array([1.0, 0.0, 0.0])


def _focus_path(scene: Scene) -> np.ndarray | None:
    """(T, 3) horizontal path the camera follows: the human root, else the first robot's."""
    if scene.joint_positions is not None:
        return scene.joint_positions[:, 0]
    for traj in scene.trajectories.values():
        return traj.root_pos
    return None


def _times(frames: np.ndarray, fps: float) -> list[rr.TimeColumn]:
    return [rr.TimeColumn("frame", sequence=frames), rr.TimeColumn("time", duration=frames / fps)]


def _log_mesh(rec: rr.RecordingStream, path: str, mesh: meshes.TriMesh) -> None:
    colors = mesh.colors
    kwargs = {}
    if (colors == colors[0]).all():  # one colour: send it once, not per vertex
        kwargs["albedo_factor"] = colors[0]
    else:
        kwargs["vertex_colors"] = colors
    rec.log(path, rr.Mesh3D(vertex_positions=mesh.vertices, triangle_indices=mesh.triangles,
                            vertex_normals=mesh.normals, **kwargs), static=True)


def _send_transforms(rec: rr.RecordingStream, path: str, times: list[rr.TimeColumn], translation: np.ndarray,
                     quat_xyzw: np.ndarray) -> None:
    rec.send_columns(path, indexes=times,
                     columns=rr.Transform3D.columns(translation=translation.astype(np.float32),
                                                    quaternion=quat_xyzw.astype(np.float32)))


def limit_margin(traj: RobotTrajectory) -> np.ndarray | None:
    """(T,) smallest distance of any limited joint to its nearest limit (negative: violated); None if none limited."""
    lo, hi = traj.joint_range[:, 0], traj.joint_range[:, 1]
    limited = np.isfinite(lo) & np.isfinite(hi) & (hi > lo)
    if not limited.any():
        return None
    q = traj.dof_pos[:, limited]
    return np.minimum(q - lo[limited], hi[limited] - q).min(axis=1)


def _dof_in_robot_order(robot: Robot, traj: RobotTrajectory) -> np.ndarray:
    if tuple(traj.joint_names) == tuple(robot.joint_names):
        return traj.dof_pos
    missing = [j for j in robot.joint_names if j not in traj.joint_names]
    if missing:
        raise ViewInputError(f"trajectory of {robot.name} lacks joints {', '.join(missing[:5])} of the robot file")
    index = [traj.joint_names.index(j) for j in robot.joint_names]
    return traj.dof_pos[:, index]


def metrics_markdown(metrics: dict[str, dict], robots: list[str]) -> str:
    keys: list[str] = []
    for name in robots:
        for key in metrics.get(name, {}):
            if key not in keys:
                keys.append(key)
    if not keys:
        return ""

    def fmt(value: object) -> str:
        if isinstance(value, float):
            return "nan" if math.isnan(value) else f"{value:.3g}"
        return str(value)

    lines = ["| robot | " + " | ".join(keys) + " |", "|---" * (len(keys) + 1) + "|"]
    for name in robots:
        row = metrics.get(name, {})
        lines.append(f"| {name} | " + " | ".join(fmt(row.get(k, "")) for k in keys) + " |")
    return "\n".join(lines)


def camera_setup(scene: Scene, robots: list[str], layout: str) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(grid cell offsets, eye position, look target) at frame 0 for this scene and layout."""
    forward = facing(scene)
    forward = np.array([forward[0], forward[1], 0.0])
    norm = np.linalg.norm(forward)
    forward = forward / norm if norm > 1e-9 else np.array([1.0, 0.0, 0.0])
    count = int(scene.joint_positions is not None) + len(robots)
    cells = grid_offsets(count, forward=forward) if layout == "grid" else np.zeros((max(count, 1), 3))
    path = _focus_path(scene)
    start = np.zeros(3) if path is None or not len(path) else np.array([path[0, 0], path[0, 1], 0.0])
    center = start + cells.mean(axis=0) + [0.0, 0.0, FOCUS_HEIGHT_M]
    extent = float(np.ptp(cells, axis=0).max()) if len(cells) > 1 else 0.0
    distance = 3.0 + 1.3 * extent
    right = np.cross(forward, [0.0, 0.0, 1.0])
    eye = center + distance * (0.85 * forward + 0.35 * right) + [0.0, 0.0, 0.35 * distance]
    return cells, eye, center


def focus_boxes(scene: Scene, robots: list[str], cells: np.ndarray) -> np.ndarray:
    """(T, 2, 3) per frame, opposite corners of a box around every subject shown, in view coordinates.

    Rerun's eye fits the tracked entity's bounding box into the view, so the focus entity is this
    box: a single point made the viewer zoom in onto the group's centre with the human out of view.
    The box follows each subject's own root because the robots drift from the human's path (the
    teacher scales the root's translation to the robot's size), 0.9 m in a 2 s run for G1.
    """
    roots = []
    if scene.joint_positions is not None:
        roots.append(scene.joint_positions[:, 0])
    roots += [scene.trajectories[name].root_pos for name in robots]
    num_frames = max(len(r) for r in roots)
    held = [np.concatenate([r, np.repeat(r[-1:], num_frames - len(r), axis=0)]) for r in roots]  # hold the last
    placed = np.stack(held, axis=1) + cells[None, : len(held)]
    low, high = placed.min(axis=1), placed.max(axis=1)
    low = np.c_[low[:, :2] - FOCUS_MARGIN_M, np.minimum(low[:, 2] - FOCUS_HEIGHT_M, 0.0)]
    high = np.c_[high[:, :2] + FOCUS_MARGIN_M, high[:, 2] + FOCUS_HEIGHT_M]
    return np.stack([low, high], axis=1)


def blueprint(scene: Scene, robots: list[str], has_metrics: bool, layout: str = "grid") -> rrb.Blueprint:
    title = " / ".join(x for x in (scene.subject, scene.name) if x) or scene.source.name
    _, eye, target = camera_setup(scene, robots, layout)
    side = [
        rrb.TimeSeriesView(name="root speed (m/s)", origin="/plots/root_speed"),
        rrb.TimeSeriesView(name="activity (rad/s)", origin="/plots/activity"),
    ]
    if robots:
        side.append(rrb.TimeSeriesView(name="joint-limit margin", origin="/plots/limit_margin"))
    if has_metrics:
        side.append(rrb.TextDocumentView(name="metrics", origin="/metrics"))
    return rrb.Blueprint(
        rrb.Horizontal(
            rrb.Spatial3DView(name=title, origin="/world", line_grid=rrb.LineGrid3D(visible=True),
                              eye_controls=rrb.EyeControls3D(position=eye, look_target=target, eye_up=[0, 0, 1],
                                                             tracking_entity=FOCUS_ENTITY)),
            rrb.Vertical(*side),
            column_shares=[3, 2],
        ),
        rrb.BlueprintPanel(state="collapsed"),
        rrb.SelectionPanel(state="collapsed"),
        rrb.TimePanel(state="collapsed"),
        auto_views=False,
    )


def log_scene(rec: rr.RecordingStream, scene: Scene, robots: list[str], layout: str = "grid",
              human_surface: bool = True) -> LogStats:
    """Log everything; returns what was logged and where the time went."""
    if layout not in LAYOUTS:
        raise ViewInputError(f"--layout: expected one of {', '.join(LAYOUTS)}, got {layout!r}")
    stats = LogStats(frames=scene.num_frames, robots=list(robots))
    clock = time.perf_counter()
    frames = np.arange(scene.num_frames)
    times = _times(frames, scene.fps)
    has_human = scene.joint_positions is not None
    cells, _, _ = camera_setup(scene, robots, layout)
    if has_human or robots:
        boxes = focus_boxes(scene, robots, cells)
        rec.log(FOCUS_ENTITY, rr.Points3D.from_fields(radii=0.001, colors=[(0, 0, 0, 0)]), static=True)
        rec.send_columns(FOCUS_ENTITY, indexes=_times(np.arange(len(boxes)), scene.fps),
                         columns=rr.Points3D.columns(positions=boxes.reshape(-1, 3).astype(np.float32))
                         .partition([2] * len(boxes)))
    rec.send_recording_name(" / ".join(x for x in (scene.subject, scene.name) if x) or scene.source.stem)
    rec.log("/world", rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)
    label = ", ".join(x for x in (f"subject: {scene.subject}" if scene.subject else "", f"clip: {scene.name}") if x)
    rec.set_time("frame", sequence=0)
    rec.set_time("time", duration=0.0)
    rec.log("/info", rr.TextLog(f"{label} ({scene.num_frames} frames at {scene.fps:g} fps, {scene.source.name})"))
    rec.reset_time()

    # -- human ------------------------------------------------------------------------------------
    if has_human:
        joints = scene.joint_positions
        rec.log("/world/human", rr.Transform3D(translation=cells[0]), static=True)
        num_joints = joints.shape[1]
        rec.log("/world/human/joints", rr.Points3D.from_fields(radii=0.025, colors=HUMAN_COLOR), static=True)
        rec.send_columns("/world/human/joints", indexes=times,
                         columns=rr.Points3D.columns(positions=joints.reshape(-1, 3).astype(np.float32))
                         .partition([num_joints] * scene.num_frames))
        bones = [(j, p) for j, p in enumerate(scene.parents) if p >= 0]
        child, parent = np.array([b[0] for b in bones]), np.array([b[1] for b in bones])
        segments = np.stack([joints[:, parent], joints[:, child]], axis=2).reshape(-1, 2, 3).astype(np.float32)
        rec.log("/world/human/bones", rr.LineStrips3D.from_fields(radii=0.012, colors=HUMAN_COLOR), static=True)
        rec.send_columns("/world/human/bones", indexes=times,
                         columns=rr.LineStrips3D.columns(strips=segments).partition([len(bones)] * scene.num_frames))
        stats.entities += ["/world/human/joints", "/world/human/bones"]
        if human_surface and scene.joint_rotations is not None:
            betas = scene.clip.betas if scene.clip is not None else np.zeros(10)
            links = meshes.human_link_meshes(betas, num_joints)
            if links:
                quat_xyzw = geo.matrix_to_quat_xyzw(scene.joint_rotations)
                for joint, mesh in links.items():
                    path = f"/world/human/body/{entity_part(scene.joint_names[joint])}"
                    _log_mesh(rec, path, mesh)
                    _send_transforms(rec, path, times, joints[:, joint], quat_xyzw[:, joint])
                    stats.entities.append(path)
                    stats.static_vertices += mesh.num_vertices
        human_speed = mt.speed(joints[:, 0], scene.fps)
        _log_series(rec, "/plots/root_speed/human", frames[1:], scene.fps, human_speed, "human", HUMAN_COLOR)
        if scene.clip is not None:
            activity = mt.human_activity(scene.clip.local_rotations, scene.fps)
            _log_series(rec, "/plots/activity/human", frames[1:], scene.fps, activity, "human", HUMAN_COLOR)
    stats.seconds["human"] = time.perf_counter() - clock

    # -- robots -----------------------------------------------------------------------------------
    for k, name in enumerate(robots):
        start = time.perf_counter()
        traj = scene.trajectories[name]
        robot = get_robot(name)
        color = PALETTE[k % len(PALETTE)]
        base = f"/world/robots/{entity_part(name)}"
        rec.log(base, rr.Transform3D(translation=cells[int(has_human) + k]), static=True)
        body_meshes = meshes.robot_body_meshes(robot.model)
        dof = _dof_in_robot_order(robot, traj)
        pos, rot = robot.fk(traj.root_pos, traj.root_quat_wxyz, dof, all_bodies=True)
        bodies = sorted(body_meshes)
        quat_xyzw = geo.matrix_to_quat_xyzw(rot[:, bodies])
        robot_frames = np.arange(traj.num_frames)
        robot_times = _times(robot_frames, traj.fps)
        for i, body in enumerate(bodies):
            path = f"{base}/{entity_part(robot.tree.body_names[body])}"
            _log_mesh(rec, path, body_meshes[body])
            _send_transforms(rec, path, robot_times, pos[:, body], quat_xyzw[:, i])
            stats.entities.append(path)
            stats.static_vertices += body_meshes[body].num_vertices
        pelvis = robot.mapped_smpl_joints.index("pelvis")  # the point metrics.robot_pelvis_positions uses
        pelvis_body = robot.map_body_ids[pelvis]
        pelvis_pos = pos[:, pelvis_body] + rot[:, pelvis_body] @ robot.tracked_points[pelvis]
        _log_series(rec, f"/plots/root_speed/{entity_part(name)}", robot_frames[1:], traj.fps,
                    mt.speed(pelvis_pos, traj.fps), name, color)
        _log_series(rec, f"/plots/activity/{entity_part(name)}", robot_frames[1:], traj.fps,
                    mt.robot_activity(traj.dof_pos, traj.fps), name, color)
        margin = limit_margin(traj)
        if margin is not None:
            _log_series(rec, f"/plots/limit_margin/{entity_part(name)}", robot_frames, traj.fps, margin, name, color)
        stats.seconds[name] = time.perf_counter() - start

    table = metrics_markdown(scene.metrics, robots)
    if table:
        rec.log("/metrics", rr.TextDocument(table, media_type=rr.MediaType.MARKDOWN), static=True)
    stats.seconds["total"] = time.perf_counter() - clock
    return stats


def _log_series(rec: rr.RecordingStream, path: str, frames: np.ndarray, fps: float, values: np.ndarray,
                name: str, color: tuple[int, int, int]) -> None:
    rec.log(path, rr.SeriesLines(names=name, colors=color, widths=1.5), static=True)
    rec.send_columns(path, indexes=_times(frames, fps), columns=rr.Scalars.columns(scalars=np.asarray(values, float)))
