"""Offscreen MuJoCo video of robots following their trajectories (one robot, or a grid of all).

The GL backend follows ``MUJOCO_GL`` when set to egl or osmesa, else EGL (GPU or Mesa's llvmpipe)
with OSMesa as the fallback. ``mujoco.Renderer`` fixes its backend when ``mujoco`` is first imported
(long before this module runs), so the context here is made explicitly from ``mujoco.egl`` /
``mujoco.osmesa`` and the frames are drawn with the plain ``mjr_*`` calls. Each robot gets its own copy of the static model (the registry's
copy is never changed) with only its visual geoms shown, a brighter headlight, an added floor and
a tracking camera on the root body. ``imageio-ffmpeg`` encodes H.264 MP4.
"""

from __future__ import annotations

import copy
import math
import os
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from adamorph.errors import InputError
from adamorph.io.atomic import atomic_path, refuse_overwriting_inputs
from adamorph.viz.scene import Scene, ViewInputError

HIDDEN_GROUP = 5  # non-visual geoms are moved here; the renderer shows groups 0-2 only
FLOOR_RGBA = (0.55, 0.55, 0.58, 1.0)


class RenderError(InputError):
    """Offscreen rendering is not available or the output cannot be written."""


def gl_backends() -> list[str]:
    """Backends to try, in order: MUJOCO_GL's when it names egl/osmesa, else egl then osmesa."""
    wanted = os.environ.get("MUJOCO_GL", "").lower().strip()
    if wanted in ("egl", "osmesa"):
        return [wanted]
    return ["egl", "osmesa"]


def _context_class(backend: str):  # noqa: ANN202
    if backend == "egl":
        from mujoco.egl import GLContext  # noqa: PLC0415
    else:
        from mujoco.osmesa import GLContext  # noqa: PLC0415
    return GLContext


class OffscreenRenderer:
    """One GL context + MuJoCo render context drawing one model into an RGB array."""

    def __init__(self, model, width: int, height: int, backend: str):  # noqa: ANN001
        import mujoco  # noqa: PLC0415

        self.width, self.height = width, height
        self.gl = _context_class(backend)(width, height)
        self.gl.make_current()
        self.model = model
        self.scene = mujoco.MjvScene(model, maxgeom=20000)
        self.option = mujoco.MjvOption()
        self.context = mujoco.MjrContext(model, mujoco.mjtFontScale.mjFONTSCALE_100.value)
        mujoco.mjr_setBuffer(mujoco.mjtFramebuffer.mjFB_OFFSCREEN.value, self.context)
        self.rect = mujoco.MjrRect(0, 0, width, height)
        self.pixels = np.zeros((height, width, 3), dtype=np.uint8)
        for flag in (mujoco.mjtRndFlag.mjRND_SHADOW, mujoco.mjtRndFlag.mjRND_REFLECTION):
            self.scene.flags[flag] = 0  # software GL: shadows cost 2-3x, reflections need a floor in the model

    def render(self, data, camera, floor_xy: np.ndarray, label: str = "") -> np.ndarray:  # noqa: ANN001
        """The scene seen by ``camera``, with ``label`` (e.g. the robot's name) in the top-left corner."""
        import mujoco  # noqa: PLC0415

        self.gl.make_current()
        mujoco.mjv_updateScene(self.model, data, self.option, None, camera, mujoco.mjtCatBit.mjCAT_ALL.value, self.scene)
        _add_floor(self.scene, floor_xy)
        mujoco.mjr_setBuffer(mujoco.mjtFramebuffer.mjFB_OFFSCREEN.value, self.context)
        mujoco.mjr_render(self.rect, self.scene, self.context)
        if label:
            mujoco.mjr_overlay(mujoco.mjtFont.mjFONT_BIG.value, mujoco.mjtGridPos.mjGRID_TOPLEFT.value, self.rect,
                               label, "", self.context)
        mujoco.mjr_readPixels(self.pixels, None, self.rect, self.context)
        return self.pixels[::-1]

    def close(self) -> None:
        self.context.free()
        self.gl.free()


@dataclass
class RobotCamera:
    renderer: OffscreenRenderer
    model: object
    data: object
    camera: object
    robot: object
    traj: object
    dof: np.ndarray


def _render_model(robot, width: int, height: int):  # noqa: ANN001, ANN202
    from adamorph.viz.meshes import visual_geoms  # noqa: PLC0415

    model = copy.deepcopy(robot.model)
    visual = visual_geoms(model)
    model.geom_group[~visual] = HIDDEN_GROUP
    model.vis.global_.offwidth = max(int(model.vis.global_.offwidth), width)
    model.vis.global_.offheight = max(int(model.vis.global_.offheight), height)
    model.vis.headlight.ambient[:] = 0.35
    model.vis.headlight.diffuse[:] = 0.65
    return model


def _camera(robot, traj, frame0_quat_wxyz: np.ndarray):  # noqa: ANN001, ANN202
    import mujoco  # noqa: PLC0415

    from adamorph import geometry as geo  # noqa: PLC0415

    camera = mujoco.MjvCamera()
    camera.type = mujoco.mjtCamera.mjCAMERA_TRACKING
    camera.trackbodyid = int(robot.tree.root_body)
    # MuJoCo's 45 deg vertical field of view: at 1.45 heights away a robot fills ~3/4 of its tile.
    camera.distance = 0.25 + 1.45 * float(robot.height)
    camera.elevation = -12.0
    forward = geo.quat_wxyz_to_matrix(frame0_quat_wxyz)[:, 0]  # root x axis ~ facing direction
    heading = math.degrees(math.atan2(forward[1], forward[0])) if np.hypot(forward[0], forward[1]) > 1e-6 else 0.0
    camera.azimuth = heading + 180.0 - 35.0  # in front of the robot, a little to its left
    return camera


def _add_floor(scene, center_xy: np.ndarray) -> None:  # noqa: ANN001
    import mujoco  # noqa: PLC0415

    if scene.ngeom >= scene.maxgeom:
        return
    mujoco.mjv_initGeom(scene.geoms[scene.ngeom], mujoco.mjtGeom.mjGEOM_PLANE, np.array([60.0, 60.0, 0.5]),
                        np.array([center_xy[0], center_xy[1], 0.0]), np.eye(3).ravel(), np.array(FLOOR_RGBA, np.float32))
    scene.ngeom += 1


def grid_shape(count: int) -> tuple[int, int]:
    cols = max(1, math.ceil(math.sqrt(count)))
    return math.ceil(count / cols), cols


def render_video(scene: Scene, robots: list[str], output: str | Path, width: int = 640, height: int = 480,
                 png_every: int = 0, progress: Callable[[int], None] | None = None) -> dict:
    """Render ``robots`` (a grid when several) to ``output`` (.mp4), atomically; returns a summary.

    ``width``/``height`` are per robot tile (rounded to even numbers for H.264). With ``png_every`` =
    N > 0, every N-th frame is also saved as ``<output stem>_<frame>.png`` next to the video.
    ``progress(n)`` is called after each finished frame.
    """
    output = Path(output)
    if output.suffix.lower() != ".mp4":
        raise ViewInputError(f"{output}: -o expects an .mp4 path")
    if not output.parent.is_dir():
        raise ViewInputError(f"{output}: output directory {output.parent} does not exist")
    if not robots:
        raise ViewInputError(f"{scene.source}: the file has no robot trajectories to render")
    refuse_overwriting_inputs(output, [scene.source])
    width, height = max(16, width // 2 * 2), max(16, height // 2 * 2)
    import imageio_ffmpeg  # noqa: PLC0415
    import mujoco  # noqa: PLC0415

    from adamorph.robots.registry import get_robot  # noqa: PLC0415
    from adamorph.viz.rerun_log import _dof_in_robot_order  # noqa: PLC0415

    cams: list[RobotCamera] = []
    errors: list[str] = []
    backend = ""
    for backend in gl_backends():
        try:
            for name in robots:
                robot = get_robot(name)
                traj = scene.trajectories[name]
                model = _render_model(robot, width, height)
                renderer = OffscreenRenderer(model, width, height, backend)
                cams.append(RobotCamera(renderer, model, mujoco.MjData(model),
                                        _camera(robot, traj, traj.root_quat_wxyz[0]), robot, traj,
                                        _dof_in_robot_order(robot, traj)))
            break
        except InputError:
            _close(cams)
            raise
        except Exception as exc:  # noqa: BLE001 - GL context creation fails in many library-specific ways
            _close(cams)
            cams = []
            errors.append(f"{backend}: {type(exc).__name__}: {exc}")
    if not cams:
        raise RenderError(f"{output}: no offscreen OpenGL ({'; '.join(errors)}); install libegl1 + libegl-mesa0 + "
                          "libgl1-mesa-dri (EGL) or libosmesa6 (OSMesa)")
    rows, cols = grid_shape(len(cams))
    frame = np.zeros((rows * height, cols * width, 3), dtype=np.uint8)
    num_frames = min(c.traj.num_frames for c in cams)
    fps = cams[0].traj.fps
    stills: list[Path] = []
    try:
        with atomic_path(output) as temp:
            writer = imageio_ffmpeg.write_frames(str(temp), (frame.shape[1], frame.shape[0]), fps=fps,
                                                 codec="libx264", pix_fmt_out="yuv420p", quality=7,
                                                 macro_block_size=2, ffmpeg_log_level="error")
            writer.send(None)
            try:
                for t in range(num_frames):
                    for k, cam in enumerate(cams):
                        cam.data.qpos[:] = cam.robot.qpos(cam.traj.root_pos[t], cam.traj.root_quat_wxyz[t], cam.dof[t])
                        mujoco.mj_kinematics(cam.model, cam.data)
                        mujoco.mj_comPos(cam.model, cam.data)
                        mujoco.mj_camlight(cam.model, cam.data)
                        r, c = divmod(k, cols)
                        frame[r * height:(r + 1) * height, c * width:(c + 1) * width] = cam.renderer.render(
                            cam.data, cam.camera, cam.traj.root_pos[t, :2], cam.robot.name if len(cams) > 1 else "")
                    writer.send(np.ascontiguousarray(frame))
                    if png_every > 0 and t % png_every == 0:
                        stills.append(_save_png(output.with_name(f"{output.stem}_{t:05d}.png"), frame))
                    if progress is not None:
                        progress(1)
            finally:
                writer.close()
    finally:
        _close(cams)
    return {"frames": num_frames, "fps": fps, "size": (frame.shape[1], frame.shape[0]), "grid": (rows, cols),
            "backend": backend, "stills": stills}


def _close(cams: list[RobotCamera]) -> None:
    for cam in cams:
        try:
            cam.renderer.close()
        except Exception:  # noqa: BLE001, S110 - best effort at teardown
            pass


def _save_png(path: Path, image: np.ndarray) -> Path:
    from PIL import Image  # noqa: PLC0415 - pillow comes with rerun-sdk / matplotlib

    with atomic_path(path) as temp:
        Image.fromarray(image).save(temp, format="PNG")
    return path
