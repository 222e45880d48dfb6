"""COLLADA meshes through STL copies, and the model edits a robot file can ask for."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from adamorph.robots import collada
from adamorph.robots.assets import AssetError, compile_model
from adamorph.robots.spec import AddedFrame, ModelEdits, RobotSpecError, parse_robot_file

# A tetrahedron with one vertex 1 m along +y: a Y_UP document means that vertex is "up".
_DAE = """<?xml version="1.0" encoding="utf-8"?>
<COLLADA xmlns="http://www.collada.org/2005/11/COLLADASchema" version="1.4.1">
  <asset><unit name="meter" meter="1"/><up_axis>{up}</up_axis></asset>
  <library_geometries>
    <geometry id="tri" name="tri"><mesh>
      <source id="tri-pos"><float_array id="tri-pos-array" count="12">0 0 0  0.5 0 0  0 1 0  0 0 0.2</float_array>
        <technique_common><accessor source="#tri-pos-array" count="4" stride="3">
          <param name="X" type="float"/><param name="Y" type="float"/><param name="Z" type="float"/>
        </accessor></technique_common></source>
      <vertices id="tri-vtx"><input semantic="POSITION" source="#tri-pos"/></vertices>
      <triangles count="4"><input semantic="VERTEX" source="#tri-vtx" offset="0"/><p>0 2 1  0 1 3  0 3 2  1 2 3</p></triangles>
    </mesh></geometry>
  </library_geometries>
  <library_visual_scenes><visual_scene id="scene"><node id="n"><instance_geometry url="#tri"/></node></visual_scene>
  </library_visual_scenes>
  <scene><instance_visual_scene url="#scene"/></scene>
</COLLADA>
"""

_URDF = """<robot name="two_links">
  <link name="base"><inertial><mass value="1"/><inertia ixx="0.01" ixy="0" ixz="0" iyy="0.01" iyz="0" izz="0.01"/></inertial>
    <visual><geometry><mesh filename="tri.dae"/></geometry></visual></link>
  <link name="tip"><inertial><mass value="{tip_mass}"/><inertia ixx="0" ixy="0" ixz="0" iyy="0" iyz="0" izz="0"/></inertial></link>
  <joint name="hinge" type="revolute"><parent link="base"/><child link="tip"/><origin xyz="0 0 0.3"/>
    <axis xyz="0 1 0"/><limit lower="-1" upper="1" effort="1" velocity="1"/></joint>
</robot>
"""


@pytest.fixture(autouse=True)
def _private_cache(tmp_path, monkeypatch):
    monkeypatch.setenv("ADAMORPH_CACHE_DIR", str(tmp_path / "cache"))


def _stl_vertices(path: Path) -> np.ndarray:
    import trimesh

    return np.asarray(trimesh.load(path, force="mesh").vertices)


@pytest.mark.parametrize(("up", "top"), [("Y_UP", [0, 0, 1]), ("Z_UP", [0, 1, 0])])
def test_collada_becomes_a_z_up_stl_copy_made_once(tmp_path, up, top):
    source = tmp_path / "tri.dae"
    source.write_text(_DAE.format(up=up))
    stl = collada.stl_copy(source)
    assert stl.suffix == ".stl" and stl.parent == tmp_path / "cache" / "meshes"
    vertices = _stl_vertices(stl)
    assert len(vertices) == 4
    assert np.allclose(vertices[np.argmax(np.linalg.norm(vertices, axis=1))], top, atol=1e-6)
    before = stl.stat().st_mtime_ns
    assert collada.stl_copy(source) == stl and stl.stat().st_mtime_ns == before  # read from the cache


def test_damaged_collada_is_a_one_line_error(tmp_path):
    source = tmp_path / "bad.dae"
    source.write_text("<COLLADA><library_geometries>")
    with pytest.raises(collada.ColladaError, match="bad.dae: not a readable COLLADA mesh") as info:
        collada.stl_copy(source)
    assert "\n" not in str(info.value)


def test_urdf_with_collada_mesh_and_massless_link_compiles_with_bounds(tmp_path):
    (tmp_path / "tri.dae").write_text(_DAE.format(up="Z_UP"))
    urdf = tmp_path / "robot.urdf"
    urdf.write_text(_URDF.format(tip_mass=0))
    with pytest.raises(AssetError, match="mass and inertia of moving bodies"):
        compile_model(urdf, "urdf", "base")
    edits = ModelEdits(min_mass_kg=0.001, min_inertia_kg_m2=1e-6,
                       frames=(AddedFrame("tip_flipped", "tip", (0.0, 0.0, 0.1), (0.0, 1.0, 0.0, 0.0)),))
    model = compile_model(urdf, "urdf", "base", edits=edits)
    assert model.nmesh == 1 and model.body("tip").mass[0] == pytest.approx(0.001)
    import mujoco

    data = mujoco.MjData(model)
    mujoco.mj_kinematics(model, data)
    frame = model.body("tip_flipped").id
    assert np.allclose(data.xpos[frame], data.xpos[model.body("tip").id] + [0, 0, 0.1])
    assert np.allclose(data.xmat[frame].reshape(3, 3), np.diag([1.0, -1.0, -1.0]))  # 180 deg about x
    with pytest.raises(AssetError, match="parent body 'nope' not in model"):
        compile_model(urdf, "urdf", "base", edits=ModelEdits(min_mass_kg=0.001, min_inertia_kg_m2=1e-6,
                                                             frames=(AddedFrame("x", "nope"),)))


def test_robot_file_declares_edits_and_rejects_bad_ones(tmp_path):
    registered = Path(__file__).resolve().parents[2] / "robots" / "icub.toml"
    spec = parse_robot_file(registered)
    assert spec.asset.edits.min_mass_kg == 0.001
    assert [f.name for f in spec.asset.edits.frames] == ["l_ankle_2_z_up", "r_ankle_2_z_up"]
    bad = tmp_path / "icub.toml"
    bad.write_text(registered.read_text().replace("min_mass_kg = 0.001", "min_mass_kg = -1"))
    with pytest.raises(RobotSpecError, match="asset.min_mass_kg"):
        parse_robot_file(bad)
    bad.write_text(registered.read_text().replace('quat_wxyz = [0.0, 1.0, 0.0, 0.0]', 'quat_wxyz = [0.0, 2.0, 0.0, 0.0]', 1))
    with pytest.raises(RobotSpecError, match=r"asset.frames\[0\].quat_wxyz"):
        parse_robot_file(bad)
