"""`adamorph view --save`: the .rrd holds the expected entities, one row per frame, static geometry once."""

from __future__ import annotations

from collections import defaultdict
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner

from adamorph.errors import InputError

rr = pytest.importorskip("rerun")
pa = pytest.importorskip("pyarrow")

from tests.viz.conftest import VIEW_ROBOTS, VizFiles  # noqa: E402


def read_rrd(path: Path) -> dict[str, dict]:
    """entity -> {"static": set of component names, "frames": sorted frame values, "batches": [record batches]}."""
    out: dict[str, dict] = defaultdict(lambda: {"static": set(), "frames": [], "batches": []})
    for chunk in rr.chunk.RrdReader(path).stream().to_chunks():
        entry = out[chunk.entity_path]
        batch = chunk.to_record_batch()
        if chunk.is_static:
            entry["static"].update(name for name in batch.schema.names if ":" in name)
        else:
            entry["frames"].extend(batch.column("frame").cast(pa.int64()).to_pylist())
            entry["batches"].append(batch)
    return out


def cli():  # noqa: ANN201 - our group with view/render registered (main.py registers them for users)
    from adamorph_cli.main import cli as group
    from adamorph_cli.render_cmd import render
    from adamorph_cli.view_cmd import view

    for command in (view, render):
        if command.name not in group.commands:
            group.add_command(command)
    return group


def _per_frame(data: dict, entity: str, column: str) -> np.ndarray:
    rows = []
    for batch in data[entity]["batches"]:
        rows += zip(batch.column("frame").cast(pa.int64()).to_pylist(), batch.column(column).to_pylist())
    return np.array([value for _, value in sorted(rows)], dtype=float)


def test_h5_grid_has_every_robot_link_and_curves(viz_files: VizFiles, tmp_path: Path) -> None:
    out = tmp_path / "run.rrd"
    result = CliRunner().invoke(cli(), ["view", str(viz_files.robots_h5), "--save", str(out)])
    assert result.exit_code == 0, result.output
    assert out.is_file() and not list(tmp_path.glob(".*.tmp*"))  # atomic: no temp file left
    data = read_rrd(out)
    frames = list(range(viz_files.num_frames))
    assert sorted(data["/world/human/joints"]["frames"]) == frames
    assert sorted(data["/world/human/bones"]["frames"]) == frames
    from adamorph.robots.registry import get_robot
    from adamorph.viz.meshes import robot_body_meshes

    for name in VIEW_ROBOTS:
        robot = get_robot(name)
        bodies = sorted(robot_body_meshes(robot.model))
        links = [e for e in data if e.startswith(f"/world/robots/{name}/")]
        assert len(links) == len(bodies) > 5
        for link in links:
            assert any(c.startswith("Mesh3D:") for c in data[link]["static"]), link  # geometry: static, once
            assert sorted(data[link]["frames"]) == frames, link  # transforms: one per frame
        assert any(c.startswith("Transform3D:") for c in data[f"/world/robots/{name}"]["static"])  # grid cell
        for plot in ("root_speed", "activity"):
            assert sorted(data[f"/plots/{plot}/{name}"]["frames"]) == frames[1:]
        assert sorted(data[f"/plots/limit_margin/{name}"]["frames"]) == frames
    assert sorted(data["/plots/root_speed/human"]["frames"]) == frames[1:]
    assert sorted(data["/plots/activity/human"]["frames"]) == frames[1:]  # ik's HDF5 stores the full pose
    assert any(c.startswith("TextDocument:") for c in data["/metrics"]["static"])


def test_link_transforms_are_the_fk(viz_files: VizFiles, tmp_path: Path) -> None:
    from adamorph.io.hdf5 import read_robot_h5
    from adamorph.robots.registry import get_robot
    from adamorph.viz.scene import load_scene
    from adamorph.viz.viewer import save_rrd

    out = tmp_path / "g1.rrd"
    scene = load_scene(viz_files.robots_h5)
    save_rrd(scene, out, ["unitree_g1"], layout="overlay", human_surface=False)
    data = read_rrd(out)
    trajs, _, _ = read_robot_h5(viz_files.robots_h5)
    robot, traj = get_robot("unitree_g1"), trajs["unitree_g1"]
    pos, _ = robot.fk(traj.root_pos, traj.root_quat_wxyz, traj.dof_pos, all_bodies=True)
    body = robot.tree.body_id("pelvis")
    translations = _per_frame(data, "/world/robots/unitree_g1/pelvis", "Transform3D:translation")
    np.testing.assert_allclose(translations[:, 0], pos[:, body], atol=1e-5)
    assert not [e for e in data if e.startswith("/world/robots/fourier_gr2")]  # only the chosen robot


def test_tracked_box_holds_every_subject_in_every_frame(viz_files: VizFiles, tmp_path: Path) -> None:
    """The 3-D eye tracks /world/focus and frames its bounding box: it must hold the human and every
    robot all clip long (the robots drift from the human's path, so a box fixed to the human would not)."""
    from adamorph.robots.registry import get_robot
    from adamorph.viz.rerun_log import FOCUS_ENTITY, camera_setup
    from adamorph.viz.scene import load_scene
    from adamorph.viz.viewer import save_rrd

    out = tmp_path / "grid.rrd"
    scene = load_scene(viz_files.robots_h5)
    save_rrd(scene, out, list(VIEW_ROBOTS), layout="grid", human_surface=False)
    data = read_rrd(out)
    cells, _, _ = camera_setup(scene, list(VIEW_ROBOTS), "grid")
    boxes = _per_frame(data, FOCUS_ENTITY, "Points3D:positions")  # (T, 2 corners, 3)
    assert boxes.shape == (viz_files.num_frames, 2, 3)
    roots = [_per_frame(data, "/world/human/joints", "Points3D:positions")[:, 0] + cells[0]]
    for k, name in enumerate(VIEW_ROBOTS):
        link = f"/world/robots/{name}/{get_robot(name).spec.root_body}"
        roots.append(_per_frame(data, link, "Transform3D:translation")[:, 0] + cells[1 + k])
    for root in roots:
        assert (root >= boxes[:, 0] - 1e-5).all() and (root <= boxes[:, 1] + 1e-5).all()
    size = boxes[:, 1] - boxes[:, 0]
    assert (size[:, :2] < np.ptp(cells[:, :2], axis=0) + 0.6 + 2.5).all()  # the group, not the whole path
    assert (size[:, 2] > 1.5).all() and (boxes[:, 0, 2] <= 0.0).all()  # ground to above the heads


def test_human_mcap_has_surface_and_activity(viz_files: VizFiles, tmp_path: Path) -> None:
    out = tmp_path / "human.rrd"
    result = CliRunner().invoke(cli(), ["view", str(viz_files.human_mcap), "--save", str(out)])
    assert result.exit_code == 0, result.output
    data = read_rrd(out)
    links = [e for e in data if e.startswith("/world/human/body/")]
    assert len(links) == 22  # one mannequin link per SMPL body joint
    for link in links:
        assert any(c.startswith("Mesh3D:") for c in data[link]["static"])
        assert len(data[link]["frames"]) == viz_files.num_frames
    assert len(data["/plots/activity/human"]["frames"]) == viz_files.num_frames - 1
    assert not [e for e in data if e.startswith("/world/robots")]


def test_robot_mcap_reads_robots(viz_files: VizFiles, tmp_path: Path) -> None:
    if viz_files.robots_mcap is None:
        pytest.skip("adamorph.io.mcap_robots.write_retarget_mcap not available")
    out = tmp_path / "robots.rrd"
    result = CliRunner().invoke(cli(), ["view", str(viz_files.robots_mcap), "--save", str(out),
                                        "--robots", "fourier_gr2", "--layout", "overlay"])
    assert result.exit_code == 0, result.output
    data = read_rrd(out)
    assert [e for e in data if e.startswith("/world/robots/fourier_gr2/")]
    assert not [e for e in data if e.startswith("/world/robots/unitree_g1")]
    assert [e for e in data if e.startswith("/world/human/body/")]


@pytest.mark.parametrize("content, suffix, needle", [
    (b"not an mcap at all", ".mcap", "MCAP"),
    (b"\x89HDF garbage", ".h5", "HDF5"),
    (b"hello", ".txt", "unsupported file type"),
])
def test_bad_files_are_one_line_errors(tmp_path: Path, content: bytes, suffix: str, needle: str) -> None:
    bad = tmp_path / f"bad{suffix}"
    bad.write_bytes(content)
    result = CliRunner().invoke(cli(), ["view", str(bad), "--save", str(tmp_path / "x.rrd")])
    assert result.exit_code == 2
    line = result.output.strip()
    assert line.startswith("adamorph: error: ") and str(bad) in line and "\n" not in line and needle in line
    assert not (tmp_path / "x.rrd").exists()


def test_unknown_robot_and_bad_output(viz_files: VizFiles, tmp_path: Path) -> None:
    from adamorph.viz.scene import load_scene, select_robots
    from adamorph.viz.viewer import save_rrd

    scene = load_scene(viz_files.robots_h5)
    with pytest.raises(InputError, match="no trajectory for robot"):
        select_robots(scene, ["atlas"])
    with pytest.raises(InputError, match="does not exist"):
        save_rrd(scene, tmp_path / "missing" / "x.rrd", [])
    with pytest.raises(InputError, match=r"\.rrd"):
        save_rrd(scene, tmp_path / "x.mp4", [])
    with pytest.raises(InputError, match="no such file"):
        load_scene(tmp_path / "nope.mcap")
