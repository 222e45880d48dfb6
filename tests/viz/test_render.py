"""`adamorph render`: an MP4 with one frame per trajectory frame, robots visible in every tile."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner

from tests.viz.conftest import VizFiles
from tests.viz.test_view_rrd import cli

imageio_ffmpeg = pytest.importorskip("imageio_ffmpeg")


def read_frames(path: Path) -> np.ndarray:
    reader = imageio_ffmpeg.read_frames(str(path))
    meta = next(reader)
    width, height = meta["size"]
    return np.stack([np.frombuffer(f, np.uint8).reshape(height, width, 3) for f in reader])


def test_render_all_grid(viz_files: VizFiles, tmp_path: Path) -> None:
    out = tmp_path / "all.mp4"
    result = CliRunner().invoke(cli(), ["render", str(viz_files.robots_h5), "--robot", "all", "-o", str(out),
                                        "--width", "128", "--height", "128", "--png-every", "30"])
    if result.exit_code != 0 and "no offscreen OpenGL" in result.output:
        pytest.fail(f"offscreen GL missing (see .ci/apt-packages.txt): {result.output}")
    assert result.exit_code == 0, result.output
    frames = read_frames(out)
    assert frames.shape == (viz_files.num_frames, 128, 256, 3)  # two robots side by side
    for tile in (frames[:, :, :128], frames[:, :, 128:]):
        # The robot is lit mid-grey/white over a black sky and a flat floor: each frame has many
        # distinct colours; a blank tile would have two or three.
        top = tile[:, :64].reshape(len(tile), -1, 3).astype(int)
        bright = (top.max(axis=2) > 60).mean(axis=1)  # sky is black, the robot's upper body is not
        assert (bright > 0.01).all(), bright.min()
        assert (tile.reshape(len(tile), -1, 3).std(axis=1).mean(axis=1) > 10).all()
    stills = sorted(tmp_path.glob("all_*.png"))
    assert [p.name for p in stills] == ["all_00000.png", "all_00030.png", "all_00060.png"]
    assert not list(tmp_path.glob(".*.tmp*"))


def test_render_errors(viz_files: VizFiles, tmp_path: Path) -> None:
    runner = CliRunner()
    result = runner.invoke(cli(), ["render", str(viz_files.human_mcap), "--robot", "all", "-o", str(tmp_path / "a.mp4")])
    assert result.exit_code == 2 and "no robot trajectories" in result.output and str(viz_files.human_mcap) in result.output
    result = runner.invoke(cli(), ["render", str(viz_files.robots_h5), "--robot", "atlas", "-o", str(tmp_path / "a.mp4")])
    assert result.exit_code == 2 and "atlas" in result.output
    result = runner.invoke(cli(), ["render", str(viz_files.robots_h5), "--robot", "all", "-o", str(tmp_path / "a.avi")])
    assert result.exit_code == 2 and ".mp4" in result.output
