"""``--ray``: the per-clip jobs of ``dataset build`` and ``retarget FOLDER`` as Ray tasks give the
process pool's files, resume its builds (and it theirs), and list bad clips the same way.

One local Ray session (2 CPUs) for the module; the tests that need it are skipped only when Ray
is not installed (``pip install 'adamorph[ray]'``)."""

from __future__ import annotations

import logging
import shutil
import subprocess
import sys
from pathlib import Path

import pytest
from click.testing import CliRunner

from adamorph.dataset.build import build_dataset
from tests.conftest import BYE, DATA, MODEL_ROBOTS, RUN, WALK_NORMAL, WAVE, short_copy

CLI = [sys.executable, "-m", "adamorph_cli.main"]
STALE_TEMP = ".bandai_run_normal.h5.0123456789ab.tmp"  # what a build killed mid-write leaves


@pytest.fixture(scope="module")
def ray_session():
    ray = pytest.importorskip("ray", reason="Ray is not installed (pip install 'adamorph[ray]')")
    ray.init(num_cpus=2, include_dashboard=False, logging_level=logging.WARNING)
    yield ray.get_runtime_context().gcs_address
    ray.shutdown()


@pytest.fixture(scope="module")
def sources(tmp_path_factory) -> list[Path]:
    folder = tmp_path_factory.mktemp("ray_sources")
    clips = [short_copy(RUN, folder, 30), short_copy(WAVE, folder, 40), short_copy(BYE, folder, 25)]
    broken = folder / "broken.bvh"
    broken.write_text(clips[0].read_text()[:-200])  # truncated mid-frame
    return [*clips, broken]


@pytest.fixture(scope="module")
def pool_build(sources, tmp_path_factory) -> Path:
    folder = tmp_path_factory.mktemp("pool") / "dataset"
    report = build_dataset(sources, folder, MODEL_ROBOTS, workers=2)
    assert len(report.built) == 3 and [s for s, _ in report.failed] == [sources[3]]
    return folder


def files(folder: Path) -> dict[str, bytes]:
    return {str(p.relative_to(folder)): p.read_bytes() for p in sorted(folder.rglob("*")) if p.is_file()}


def test_ray_build_equals_the_process_pool_build(ray_session, pool_build, sources, tmp_path) -> None:
    report = build_dataset(sources, tmp_path / "dataset", MODEL_ROBOTS, ray_address="")
    assert sorted(c[0] for c in report.built) == sorted(s.stem for s in sources[:3])
    assert len(report.failed) == 1 and str(sources[3]) in report.failed[0][1]
    assert files(tmp_path / "dataset") == files(pool_build)


@pytest.mark.parametrize("resume_with_ray", [True, False])
def test_a_killed_build_resumes_with_or_without_ray(resume_with_ray, ray_session, pool_build, sources,
                                                    tmp_path) -> None:
    folder = tmp_path / "dataset"
    (folder / "clips").mkdir(parents=True)  # killed after the first clip, mid-write of the next
    shutil.copy(pool_build / "dataset.json", folder)
    shutil.copy(pool_build / "clips" / f"{BYE.stem}.h5", folder / "clips")
    (folder / "clips" / STALE_TEMP).write_bytes(b"half an HDF5 file")
    report = build_dataset(sources, folder, MODEL_ROBOTS, workers=2, ray_address="" if resume_with_ray else None)
    assert [c[0] for c in report.kept] == [BYE.stem] and len(report.built) == 2
    assert files(folder) == files(pool_build)


def test_ray_retarget_folder_equals_the_process_pool(ray_session, tiny_checkpoint, tmp_path) -> None:
    inputs = tmp_path / "in"
    inputs.mkdir()
    short_copy(WALK_NORMAL, inputs, 60)
    short_copy(WAVE, inputs, 45)
    (inputs / "broken.bvh").write_text("HIERARCHY\nROOT Hips\n{\n")
    outputs = {}
    for name, extra in (("pool", ["--workers", "2"]), ("ray", ["--ray", ray_session])):
        done = subprocess.run([*CLI, "retarget", str(inputs), "--checkpoint", str(tiny_checkpoint),
                               "-o", str(tmp_path / name), *extra], capture_output=True, text=True, timeout=300)
        assert done.returncode == 2 and "broken.bvh" in done.stderr and "Traceback" not in done.stderr, done.stderr
        outputs[name] = files(tmp_path / name)
    assert sorted(outputs["ray"]) == ["bandai_walk_normal.h5", "bandai_walk_normal.mcap",
                                      "bandai_wave_right_hand.h5", "bandai_wave_right_hand.mcap"]
    assert outputs["ray"] == outputs["pool"]


def test_missing_ray_is_a_one_line_error(tmp_path) -> None:
    hide_ray = "import sys; sys.modules['ray'] = None; from adamorph_cli.main import cli; cli()"
    done = subprocess.run([sys.executable, "-c", hide_ray, "dataset", "build", str(DATA), "-o", str(tmp_path / "d"),
                           "--robots", "robotis_op3", "--ray"], capture_output=True, text=True, timeout=120)
    assert done.returncode == 2 and done.stderr.strip().splitlines() == [
        "adamorph: error: --ray: Ray is not installed (pip install 'adamorph[ray]')"]
    assert not (tmp_path / "d").exists()


def test_an_input_folder_taken_as_the_address_is_refused(tmp_path) -> None:
    from adamorph_cli.main import cli

    result = CliRunner().invoke(cli, ["dataset", "build", "--ray", str(DATA), "-o", str(tmp_path / "d")])
    assert result.exit_code == 2 and "is a file or folder, not a Ray address; put --ray after the inputs" in result.stderr


def test_an_address_nobody_answers_on_is_a_one_line_error(tmp_path) -> None:
    pytest.importorskip("ray", reason="Ray is not installed (pip install 'adamorph[ray]')")
    from adamorph_cli.main import cli

    result = CliRunner().invoke(cli, ["dataset", "build", str(DATA), "-o", str(tmp_path / "d"), "--ray", "127.0.0.1:1"])
    assert result.exit_code == 2 and result.stderr.startswith("adamorph: error: --ray 127.0.0.1:1: no Ray answers there")
    assert not (tmp_path / "d").exists()
