"""The compiled-model cache (adamorph/robots/model_cache.py): a cached load is the same model as a
fresh compile; a corrupt entry is rebuilt; an input change or an unwritable folder is handled."""

from __future__ import annotations

import os
import struct
from pathlib import Path

import mujoco
import numpy as np
import pytest

from adamorph.robots import model_cache
from adamorph.robots.assets import compile_model
from adamorph.robots.registry import load_registry
from adamorph.robots.robot import asset_path, build_robot


@pytest.fixture
def cache(tmp_path, monkeypatch) -> Path:
    monkeypatch.setenv("ADAMORPH_CACHE_DIR", str(tmp_path / "cache"))
    return tmp_path / "cache" / "models"


@pytest.fixture
def compiles(monkeypatch) -> list[Path]:
    """Records every real compile that goes through the cache."""
    calls: list[Path] = []

    def counting(path, *args):
        calls.append(Path(path))
        return compile_model(path, *args)

    monkeypatch.setattr(model_cache, "compile_model", counting)
    return calls


def entries(cache: Path) -> list[Path]:
    return sorted(cache.glob("*.mjb"))


def fresh_model(spec) -> mujoco.MjModel:
    path, base = asset_path(spec)
    package_dirs = {k: base / v for k, v in spec.asset.package_dirs.items()}
    return compile_model(path, spec.asset.format, spec.root_body, package_dirs, spec.asset.add_free_joint)


def assert_same_model(a: mujoco.MjModel, b: mujoco.MjModel) -> None:
    assert (a.nq, a.nv, a.nbody, a.njnt, a.ngeom, a.nmesh) == (b.nq, b.nv, b.nbody, b.njnt, b.ngeom, b.nmesh)
    assert [a.body(i).name for i in range(a.nbody)] == [b.body(i).name for i in range(b.nbody)]
    assert [a.joint(i).name for i in range(a.njnt)] == [b.joint(i).name for i in range(b.njnt)]
    np.testing.assert_array_equal(a.body_mass, b.body_mass)
    np.testing.assert_array_equal(a.jnt_range, b.jnt_range)
    rng = np.random.default_rng(0)
    data_a, data_b = mujoco.MjData(a), mujoco.MjData(b)
    for _ in range(3):
        qpos = a.qpos0 + rng.uniform(-0.5, 0.5, a.nq)
        qpos[3:7] /= np.linalg.norm(qpos[3:7])
        data_a.qpos[:], data_b.qpos[:] = qpos, qpos
        mujoco.mj_forward(a, data_a)
        mujoco.mj_forward(b, data_b)
        np.testing.assert_array_equal(data_a.xpos, data_b.xpos)
        np.testing.assert_array_equal(data_a.xquat, data_b.xquat)
        np.testing.assert_array_equal(data_a.geom_xpos, data_b.geom_xpos)


@pytest.mark.parametrize("name", ["atlas", "pal_talos"])  # an MJCF and a URDF (package:// meshes)
def test_cached_load_matches_a_fresh_compile(name, cache, compiles):
    spec = load_registry()[name]
    first = build_robot(spec)
    assert len(compiles) == 1 and len(entries(cache)) == 1
    assert entries(cache)[0].name.startswith(f"{name}-")
    second = build_robot(spec)
    assert len(compiles) == 1  # loaded from the cache, not compiled again
    assert_same_model(second.model, fresh_model(spec))
    assert_same_model(second.model, first.model)
    assert second.dof == first.dof and second.height == first.height and second.mass == first.mass
    assert second.joint_names == first.joint_names
    np.testing.assert_array_equal(second.joint_ranges, first.joint_ranges)


@pytest.mark.parametrize("damage", ["flip", "truncate", "empty", "garbage"])
def test_corrupt_entry_is_rebuilt(damage, cache, compiles):
    spec = load_registry()["atlas"]
    build_robot(spec)
    [entry] = entries(cache)
    data = bytearray(entry.read_bytes())
    if damage == "flip":
        data[len(data) // 2] ^= 0xFF  # the MJB still loads: only the checksum tells
    elif damage == "truncate":
        data = data[: len(data) // 3]
    elif damage == "empty":
        data = bytearray()
    else:
        data = bytearray(os.urandom(len(data)))
    entry.write_bytes(bytes(data))
    robot = build_robot(spec)
    model = robot.model  # the MuJoCo model loads on first use
    assert len(compiles) == 2  # rebuilt
    assert_same_model(model, fresh_model(spec))
    [rebuilt] = entries(cache)
    assert rebuilt.read_bytes() != bytes(data)
    assert build_robot(spec).model is not None
    assert len(compiles) == 2  # and the rebuilt entry is used again


def test_warm_start_reads_the_summary_not_the_model(cache, compiles, monkeypatch):
    spec = load_registry()["pal_talos"]
    first = build_robot(spec)
    qpos0 = first.model.qpos0
    loads: list[str] = []
    real_load = model_cache.load_cached
    monkeypatch.setattr(model_cache, "load_cached", lambda *a: loads.append(a[1]) or real_load(*a))
    second = build_robot(spec)
    assert loads == [] and len(compiles) == 1  # kinematics, ranges and size from the summary alone
    assert second.height == first.height and second.mass == first.mass
    np.testing.assert_array_equal(second.qpos0, qpos0)
    np.testing.assert_array_equal(second.tree.ancestor, first.tree.ancestor)
    q = second.qpos(np.ones(3), np.array([1.0, 0, 0, 0]), np.full(second.dof, 0.1))
    assert q.shape == (second.model.nq,) and len(loads) == 1  # the model itself loads on first use
    [summary] = cache.glob("*.npz")
    summary.write_bytes(b"not a zip")
    assert build_robot(spec).height == first.height  # a damaged summary is rebuilt
    assert len(compiles) == 1


def test_unreadable_cache_folder_disables_caching(tmp_path, monkeypatch, compiles):
    blocker = tmp_path / "not_a_folder"
    blocker.write_text("")
    monkeypatch.setenv("ADAMORPH_CACHE_DIR", str(blocker / "cache"))  # mkdir fails: a file is in the way
    spec = load_registry()["atlas"]
    assert_same_model(build_robot(spec).model, fresh_model(spec))
    build_robot(spec)
    assert len(compiles) == 2


def test_default_cache_folder(monkeypatch, tmp_path):
    monkeypatch.delenv("ADAMORPH_CACHE_DIR", raising=False)
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "xdg"))
    assert model_cache.cache_root() == tmp_path / "xdg" / "adamorph"
    monkeypatch.delenv("XDG_CACHE_HOME")
    monkeypatch.setenv("HOME", str(tmp_path / "home"))
    assert model_cache.cache_root() == tmp_path / "home" / ".cache" / "adamorph"


def write_stl(path: Path, scale: float) -> None:
    """A binary STL tetrahedron."""
    v = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1]], dtype=np.float32) * scale
    faces = [(0, 2, 1), (0, 1, 3), (0, 3, 2), (1, 2, 3)]
    body = b"".join(struct.pack("<12fH", 0, 0, 0, *v[a], *v[b], *v[c], 0) for a, b, c in faces)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_bytes(b"\0" * 80 + struct.pack("<I", len(faces)) + body)


URDF = """<robot name="tiny">
  <link name="base"><inertial><mass value="1"/><inertia ixx="0.1" iyy="0.1" izz="0.1" ixy="0" ixz="0" iyz="0"/></inertial>
    <visual><geometry><mesh filename="meshes/tet.stl"/></geometry></visual></link>
  <link name="leg"><inertial><mass value="{mass}"/><inertia ixx="0.1" iyy="0.1" izz="0.1" ixy="0" ixz="0" iyz="0"/></inertial>
    <visual><geometry><mesh filename="meshes/tet.stl"/></geometry></visual></link>
  <joint name="hip" type="revolute"><parent link="base"/><child link="leg"/><origin xyz="0 0 -0.5"/>
    <axis xyz="0 1 0"/><limit lower="-1" upper="1" effort="1" velocity="1"/></joint>
</robot>
"""


def test_a_changed_input_rebuilds_and_replaces_the_entry(tmp_path, cache, compiles):
    urdf = tmp_path / "robot" / "tiny.urdf"
    write_stl(tmp_path / "robot" / "meshes" / "tet.stl", 0.1)
    urdf.write_text(URDF.format(mass=1))
    robot_file = tmp_path / "tiny.toml"
    robot_file.write_text("# v1\n")

    def load() -> mujoco.MjModel:
        return model_cache.cached_compile(urdf, "urdf", "base", {}, True, robot_file=robot_file)

    model = load()
    assert model.nmesh == 1 and model.nq == 8
    load()
    assert len(compiles) == 1
    write_stl(tmp_path / "robot" / "meshes" / "tet.stl", 0.2)  # a mesh changed: size/mtime differ
    os.utime(tmp_path / "robot" / "meshes" / "tet.stl", ns=(1, 1))
    assert np.ptp(load().mesh_vert) == pytest.approx(2 * np.ptp(model.mesh_vert))
    urdf.write_text(URDF.format(mass=2))  # the model file changed
    assert load().body_mass[-1] == pytest.approx(2)
    robot_file.write_text("# v2\n")  # the robot file changed
    load()
    assert len(compiles) == 4
    assert len(entries(cache)) == 1  # each rebuild replaced the slot's older entry
    load()
    assert len(compiles) == 4
