"""Where the logged scene goes: an .rrd file, the desktop viewer, or the web viewer on localhost."""

from __future__ import annotations

import os
import sys
import uuid
from pathlib import Path
from urllib.parse import quote

import rerun as rr

from adamorph.io.atomic import atomic_path, refuse_overwriting_inputs
from adamorph.viz.rerun_log import APP_ID, LogStats, blueprint, log_scene
from adamorph.viz.scene import Scene, ViewInputError

DEFAULT_WEB_PORT = 9090
DEFAULT_GRPC_PORT = 9876


def new_recording(scene: Scene) -> rr.RecordingStream:
    return rr.RecordingStream(APP_ID, recording_id=str(uuid.uuid4()))


def has_display() -> bool:
    if sys.platform in ("darwin", "win32"):
        return True
    return bool(os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY"))


def save_rrd(scene: Scene, output: str | Path, robots: list[str], layout: str = "grid",
             human_surface: bool = True) -> LogStats:
    """Write the recording to ``output`` atomically (temp file renamed once complete)."""
    output = Path(output)
    if output.suffix.lower() != ".rrd":
        raise ViewInputError(f"{output}: --save expects an .rrd path")
    if not output.parent.is_dir():
        raise ViewInputError(f"{output}: output directory {output.parent} does not exist")
    refuse_overwriting_inputs(output, [scene.source])
    with atomic_path(output) as temp:
        rec = new_recording(scene)
        bp = blueprint(scene, robots, bool(scene.metrics), layout)
        rec.save(temp, default_blueprint=bp)
        stats = log_scene(rec, scene, robots, layout, human_surface)
        rec.flush(timeout_sec=600.0)
        rec.disconnect()
    return stats


def web_url(web_port: int, grpc_uri: str) -> str:
    return f"http://127.0.0.1:{web_port}/?url={quote(grpc_uri, safe='')}"


def serve_web(scene: Scene, robots: list[str], layout: str = "grid", web_port: int = DEFAULT_WEB_PORT,
              grpc_port: int = DEFAULT_GRPC_PORT, human_surface: bool = True,
              memory_limit: str = "50%") -> tuple[rr.RecordingStream, str, LogStats]:
    """Serve the data over gRPC and the web viewer (shipped in rerun-sdk) over HTTP, both on localhost.

    Returns the stream (keep it alive: dropping it stops the gRPC server), the viewer URL, and stats.
    """
    rec = new_recording(scene)
    bp = blueprint(scene, robots, bool(scene.metrics), layout)
    grpc_uri = rec.serve_grpc(grpc_port=grpc_port, default_blueprint=bp, server_memory_limit=memory_limit)
    rr.serve_web_viewer(web_port=web_port, open_browser=False, connect_to=grpc_uri)
    stats = log_scene(rec, scene, robots, layout, human_surface)
    rec.flush(timeout_sec=600.0)
    return rec, web_url(web_port, grpc_uri), stats


def spawn_viewer(scene: Scene, robots: list[str], layout: str = "grid", human_surface: bool = True) -> LogStats:
    """Start (or reuse) the desktop viewer and stream the scene to it."""
    rec = new_recording(scene)
    rec.spawn(default_blueprint=blueprint(scene, robots, bool(scene.metrics), layout))
    stats = log_scene(rec, scene, robots, layout, human_surface)
    rec.flush(timeout_sec=600.0)
    return stats
