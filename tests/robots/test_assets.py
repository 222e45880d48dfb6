"""scripts/install_assets.py unpacks the data files of asset wheels / sdists where locate_asset
looks, and skips Python code, extension modules and packaging metadata."""

from __future__ import annotations

import io
import subprocess
import sys
import tarfile
import zipfile
from pathlib import Path

import pytest

from adamorph.robots.assets import AssetError, locate_asset

SCRIPT = Path(__file__).resolve().parents[2] / "scripts" / "install_assets.py"
MJCF = b"<mujoco><worldbody><body name='pelvis'><freejoint/><geom size='0.1'/></body></worldbody></mujoco>"


def make_wheel(folder: Path, files: dict[str, bytes], name: str = "my_robot_assets", version: str = "1.0") -> Path:
    wheel = folder / f"{name}-{version}-py3-none-any.whl"
    with zipfile.ZipFile(wheel, "w") as archive:
        for member, data in files.items():
            archive.writestr(member, data)
        archive.writestr(f"{name}-{version}.dist-info/METADATA",
                         f"Metadata-Version: 2.1\nName: {name.replace('_', '-').title()}\nVersion: {version}\n")
        archive.writestr(f"{name}-{version}.dist-info/RECORD", "")
    return wheel


def make_sdist(folder: Path, files: dict[str, bytes], name: str = "loco-thing", version: str = "0.1") -> Path:
    sdist = folder / f"{name}-{version}.tar.gz"
    top = f"{name}-{version}"
    with tarfile.open(sdist, "w:gz") as archive:
        entries = {"PKG-INFO": f"Metadata-Version: 2.1\nName: {name}\nVersion: {version}\n".encode(),
                   "setup.py": b"from setuptools import setup\nsetup()\n", "README.md": b"readme\n",
                   "loco_thing.egg-info/PKG-INFO": b"Name: loco-thing\n", **files}
        for member, data in entries.items():
            info = tarfile.TarInfo(f"{top}/{member}")
            info.size = len(data)
            archive.addfile(info, io.BytesIO(data))
        link = tarfile.TarInfo(f"{top}/loco_thing/link.xml")
        link.type, link.linkname = tarfile.SYMTYPE, "/etc/passwd"
        archive.addfile(link)
    return sdist


def install(*args: Path | str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, str(SCRIPT), *map(str, args)], capture_output=True, text=True, timeout=60)


@pytest.fixture
def assets_dir(tmp_path, monkeypatch) -> Path:
    folder = tmp_path / "share" / "adamorph" / "assets"
    monkeypatch.setenv("ADAMORPH_ASSETS_DIR", str(folder))
    return folder


def test_wheel_and_sdist_data_files_land_where_locate_asset_finds_them(tmp_path, assets_dir):
    downloads = tmp_path / "downloads"
    downloads.mkdir()
    make_wheel(downloads, {
        "my_robot_assets/__init__.py": b"",
        "my_robot_assets/loader.py": b"import os\n",
        "my_robot_assets/_fast.cpython-311-x86_64-linux-gnu.so": b"\x7fELF",
        "my_robot_assets/__pycache__/loader.cpython-311.pyc": b"\0",
        "my_robot_assets/models/robot/robot.xml": MJCF,
        "my_robot_assets/models/robot/assets/foot.STL": b"solid foot\nendsolid foot\n",
        "cmeel.prefix/share/my-robot/robots/robot.urdf": b"<robot name='r'/>",
        "my_robot_assets-1.0.data/purelib/extra_data/table.csv": b"a,b\n",
        "my_robot_assets-1.0.data/scripts/tool": b"#!/bin/sh\n",
    })
    make_sdist(downloads, {"loco_thing/__init__.py": b"", "loco_thing/environments/data/atlas/atlas.xml": MJCF,
                           "loco_thing/environments/data/atlas/meshes/pelvis.stl": b"solid p\nendsolid p\n"})
    result = install(downloads)  # a folder: every archive in it
    assert result.returncode == 0, result.stderr
    assert result.stderr == ""
    assert "my-robot-assets: 4 data files" in result.stdout and "loco-thing: 2 data files" in result.stdout

    # Names normalised as pip does: the robot file may spell them with '-' or '_'.
    xml = locate_asset("my-robot-assets", "my_robot_assets/models/robot/robot.xml")
    assert xml == assets_dir / "my-robot-assets" / "my_robot_assets" / "models" / "robot" / "robot.xml"
    assert xml.read_bytes() == MJCF
    assert locate_asset("My_Robot_Assets", "my_robot_assets/models/robot/assets/foot.STL").is_file()
    assert locate_asset("my-robot-assets", "cmeel.prefix/share/my-robot/robots/robot.urdf").is_file()
    assert locate_asset("my-robot-assets", "extra_data/table.csv").read_bytes() == b"a,b\n"
    atlas = locate_asset("loco-thing", "loco_thing/environments/data/atlas/atlas.xml")
    assert atlas == assets_dir / "loco-thing" / "loco_thing" / "environments" / "data" / "atlas" / "atlas.xml"

    written = {p.relative_to(assets_dir).as_posix() for p in assets_dir.rglob("*") if p.is_file()}
    assert written == {
        "my-robot-assets/.adamorph-asset.json",
        "my-robot-assets/my_robot_assets/models/robot/robot.xml",
        "my-robot-assets/my_robot_assets/models/robot/assets/foot.STL",
        "my-robot-assets/cmeel.prefix/share/my-robot/robots/robot.urdf",
        "my-robot-assets/extra_data/table.csv",
        "loco-thing/.adamorph-asset.json",
        "loco-thing/loco_thing/environments/data/atlas/atlas.xml",
        "loco-thing/loco_thing/environments/data/atlas/meshes/pelvis.stl",
    }  # no .py/.pyc/.so, no dist-info/egg-info, no setup.py/PKG-INFO/README, no symlink


def test_a_compiled_robot_loads_from_the_unpacked_files(tmp_path, assets_dir):
    from adamorph.robots.assets import compile_model

    assert install(make_wheel(tmp_path, {"my_robot_assets/robot.xml": MJCF}), "--dest", assets_dir).returncode == 0
    model = compile_model(locate_asset("my-robot-assets", "my_robot_assets/robot.xml"), "mjcf", "pelvis")
    assert model.nbody == 2 and model.nq == 7


def test_reinstall_replaces_the_old_copy(tmp_path, assets_dir):
    old, new = tmp_path / "old", tmp_path / "new"
    old.mkdir(), new.mkdir()
    assert install(make_wheel(old, {"my_robot_assets/a.xml": MJCF, "my_robot_assets/gone.xml": MJCF})).returncode == 0
    assert install(make_wheel(new, {"my_robot_assets/a.xml": b"<mujoco/>"}, version="2.0")).returncode == 0
    assert locate_asset("my-robot-assets", "my_robot_assets/a.xml").read_bytes() == b"<mujoco/>"
    with pytest.raises(AssetError, match="'my_robot_assets/gone.xml' not found in asset package 'my-robot-assets'"):
        locate_asset("my-robot-assets", "my_robot_assets/gone.xml")
    assert '"version": "2.0"' in (assets_dir / "my-robot-assets" / ".adamorph-asset.json").read_text()
    assert [p.name for p in assets_dir.iterdir()] == ["my-robot-assets"]  # no temporary folders left


def test_unsafe_member_path_is_refused(tmp_path, assets_dir):
    result = install(make_wheel(tmp_path, {"../escape.xml": MJCF, "my_robot_assets/a.xml": MJCF}))
    assert result.returncode == 2
    assert "unsafe member path '../escape.xml'" in result.stderr and "Traceback" not in result.stderr
    assert not (tmp_path / "share" / "adamorph" / "escape.xml").exists()
    assert not (assets_dir / "my-robot-assets").exists()


def test_not_an_archive(tmp_path, assets_dir):
    bad = tmp_path / "broken-1.0-py3-none-any.whl"
    bad.write_bytes(b"not a zip")
    result = install(bad)
    assert result.returncode == 2 and result.stderr.count("\n") == 1
    assert "not a readable archive" in result.stderr


def test_missing_package_says_how_to_fix(assets_dir):
    with pytest.raises(AssetError) as info:
        locate_asset("no-such-asset-package", "x/robot.xml")
    message = str(info.value)
    assert "\n" not in message
    assert "'no-such-asset-package' is not installed" in message
    assert "install.sh" in message and "scripts/install_assets.py" in message


def test_falls_back_to_an_installed_distribution(assets_dir):
    """An old venv with the asset wheels pip-installed keeps working (here: any installed
    distribution, e.g. mujoco itself)."""
    path = locate_asset("mujoco", "mujoco/__init__.py")
    assert path.is_file() and "site-packages" in path.parts
