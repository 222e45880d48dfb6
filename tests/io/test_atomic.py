"""atomic_output: a file appears complete or not at all; outputs never overwrite inputs."""

from __future__ import annotations

import os
from pathlib import Path

import pytest
from tests.io.conftest import make_random_clip

from adamorph.io import OutputPathError, atomic_output, encoders, mcap_human, refuse_overwriting_inputs


def test_success_replaces_target(tmp_path: Path) -> None:
    target = tmp_path / "out.bin"
    target.write_bytes(b"old")
    with atomic_output(target) as handle:
        handle.write(b"new")
        assert target.read_bytes() == b"old"  # not visible until the block ends
    assert target.read_bytes() == b"new"
    assert os.listdir(tmp_path) == ["out.bin"]
    umask = os.umask(0)
    os.umask(umask)
    assert target.stat().st_mode & 0o777 == 0o666 & ~umask  # like a plain open(), not 0o600


@pytest.mark.parametrize("error", [RuntimeError("boom"), KeyboardInterrupt()])
def test_exception_leaves_nothing(tmp_path: Path, error: BaseException) -> None:
    target = tmp_path / "out.bin"
    with pytest.raises(type(error)), atomic_output(target) as handle:
        handle.write(b"partial")
        raise error
    assert os.listdir(tmp_path) == []


def test_interrupted_mcap_write_leaves_no_file(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    clip, features, joints = make_random_clip(mcap_human.BATCH_FRAMES + 10, seed=2)
    calls = []
    original = encoders.frame_transforms_table

    def interrupt_second_batch(*args, **kwargs):  # noqa: ANN002, ANN003, ANN202
        calls.append(1)
        if len(calls) == 2:
            raise KeyboardInterrupt
        return original(*args, **kwargs)

    monkeypatch.setattr(encoders, "frame_transforms_table", interrupt_second_batch)
    target = tmp_path / "clip.mcap"
    with pytest.raises(KeyboardInterrupt):
        mcap_human.write_human_mcap(target, clip, features, joints, {})
    assert os.listdir(tmp_path) == []


def test_refuse_overwriting_inputs(tmp_path: Path) -> None:
    source = tmp_path / "in.npz"
    source.write_bytes(b"x")
    refuse_overwriting_inputs(tmp_path / "out.mcap", [source])
    with pytest.raises(OutputPathError, match="also an input"):
        refuse_overwriting_inputs(source, [tmp_path / "other.npz", source])
    with pytest.raises(OutputPathError):
        refuse_overwriting_inputs(tmp_path / "sub" / ".." / "in.npz", [source])  # same file, other spelling
    link = tmp_path / "link.npz"
    os.link(source, link)
    with pytest.raises(OutputPathError):
        refuse_overwriting_inputs(link, [source])  # hard link to an input
