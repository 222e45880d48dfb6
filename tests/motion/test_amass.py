"""AMASS layouts built from real capture must give the same features as the capture itself."""

import numpy as np
import pytest

from adamorph.motion.amass import AMASSError, clip_to_amass_arrays
from adamorph.motion.features import compute_features
from adamorph.motion.load import LoadOptions, load_motion
from tests.conftest import WALK


def feature_array(clip):
    return compute_features(clip.root_position, clip.root_rotation, clip.local_rotations, clip.fps).as_array()


@pytest.mark.parametrize("layout, fmt", [("smplh", "amass-smplh"), ("smplx", "amass-smplx"), ("smpl", "amass-smpl")])
def test_all_layouts_match_the_source(tmp_path, walk_clip, layout, fmt):
    path = tmp_path / f"walk_{layout}.npz"
    np.savez(path, **clip_to_amass_arrays(walk_clip, layout))
    clip = load_motion(path)
    assert clip.source_format == fmt and clip.num_frames == walk_clip.num_frames
    np.testing.assert_allclose(feature_array(clip), feature_array(walk_clip), atol=1e-9)
    np.testing.assert_allclose(clip.global_joints()[1], walk_clip.global_joints()[1], atol=1e-9)


def test_120hz_amass_is_resampled_to_30(tmp_path, walk_clip):
    from adamorph.motion.resample import resample_clip

    fast = resample_clip(walk_clip, 120.0)  # a real motion, 120 Hz like most AMASS sets
    path = tmp_path / "walk120.npz"
    np.savez(path, **clip_to_amass_arrays(fast, "smplh"))
    clip = load_motion(path)
    assert clip.fps == 30.0 and clip.source_fps == 120.0
    assert clip.num_frames == walk_clip.num_frames
    np.testing.assert_allclose(clip.root_position, walk_clip.root_position, atol=2e-3)


def test_non_integral_ratio_interpolates(tmp_path, walk_clip):
    clip = load_motion(WALK, LoadOptions(fps=50.0))
    assert clip.fps == 50.0
    assert abs(clip.num_frames - walk_clip.num_frames * 50 / 30) <= 2
    # every 5th 50 Hz frame coincides with every 3rd 30 Hz frame
    np.testing.assert_allclose(clip.root_position[::5], walk_clip.root_position[::3][: len(clip.root_position[::5])],
                               atol=1e-4)  # the file says 30.00003 Hz (Frame Time 0.0333333)


def _save(tmp_path, name, **arrays):
    path = tmp_path / name
    np.savez(path, **arrays)
    return path


def test_bad_npz_files(tmp_path, walk_clip):
    good = clip_to_amass_arrays(walk_clip, "smplh")
    cases = {
        "missing_trans.npz": ({k: v for k, v in good.items() if k != "trans"}, "missing keys"),
        "wrong_shape.npz": ({**good, "trans": good["trans"][:, :2]}, "shape"),
        "nan.npz": ({**good, "poses": np.where(np.arange(156) == 5, np.nan, good["poses"])}, "NaN"),
        "zero_rate.npz": ({**good, "mocap_framerate": np.array(0.0)}, "not a positive"),
        "negative_rate.npz": ({**good, "mocap_framerate": np.array(-30.0)}, "not a positive"),
        "objects.npz": ({**good, "betas": np.array([object()], dtype=object)}, "allow_pickle"),
        "frames.npz": ({**good, "trans": good["trans"][:10]}, "frames"),
    }
    for name, (arrays, message) in cases.items():
        path = _save(tmp_path, name, **arrays)
        with pytest.raises(AMASSError, match=message) as err:
            load_motion(path)
        assert str(err.value).startswith(str(path)), name
    empty = tmp_path / "empty.npz"
    empty.write_bytes(b"")
    with pytest.raises(AMASSError, match="empty file"):
        load_motion(empty)
    no_rate = _save(tmp_path, "norate.npz", **{k: v for k, v in good.items() if k != "mocap_framerate"})
    with pytest.raises(AMASSError, match="--source-fps"):
        load_motion(no_rate)
    assert load_motion(no_rate, LoadOptions(source_fps=30.0)).num_frames == walk_clip.num_frames
