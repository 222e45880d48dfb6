"""The exact-body path: the user's own SMPL-X files through ``smplx`` (``--body-model-dir``).

The real model files are licence-gated, so a small synthetic SMPL-X model is written in the
layout ``smplx.SMPLX`` (0.1.28) reads from ``SMPLX_{GENDER}.npz``: v_template (V, 3), f (F, 3),
shapedirs (V, 3, 300 shape + 100 expression), posedirs (V, 3, 54 * 9), J_regressor (55, V),
weights (V, 55), kintree_table (2, 55), hands_componentsl/r and hands_meanl/r (45), and the
landmark arrays lmk_faces_idx / lmk_bary_coords. Its vertices sit in small clusters around the
embedded body's rest joints (hands, jaw and eyes near the wrists and head), so the regressor
gives a body-shaped skeleton. Only the SMPL-X npz layout is tested here: SMPL and SMPL-H ship
as pickles (which smplx loads from .pkl only), a format these tests do not build.
"""

from __future__ import annotations

import numpy as np
import pytest

from adamorph.errors import InputError
from adamorph.motion.amass import clip_to_amass_arrays
from adamorph.motion.load import LoadOptions, load_motion
from adamorph.motion.skeleton import (
    NUM_BODY_JOINTS, SMPL_BODY_PARENTS, BodyModelError, load_embedded_body_model, load_smplx_body_model,
)

NUM_SMPLX_JOINTS = 55  # pelvis + 21 body + jaw + 2 eyes + 2 x 15 finger joints
PER_JOINT = 6  # vertices per joint cluster


def _smplx_parents() -> np.ndarray:
    """SMPL-X kinematic tree: body 0-21, jaw 22, eyes 23-24 (head 15), fingers 25-39 / 40-54."""
    parents = list(SMPL_BODY_PARENTS) + [15, 15, 15]
    for wrist in (20, 21):
        for finger in range(5):
            base = len(parents)
            parents += [wrist, base, base + 1]
    return np.asarray(parents)


def write_synthetic_smplx(folder, gender: str = "NEUTRAL", seed: int = 0) -> dict[str, np.ndarray]:
    """Write ``SMPLX_{gender}.npz`` in ``folder``; returns the arrays written."""
    rng = np.random.default_rng(seed)
    parents = _smplx_parents()
    body = load_embedded_body_model().rest_joints(np.zeros(10))
    centres = np.zeros((NUM_SMPLX_JOINTS, 3))
    centres[:NUM_BODY_JOINTS] = body
    for j in range(NUM_BODY_JOINTS, NUM_SMPLX_JOINTS):  # small steps away from the parent
        centres[j] = centres[parents[j]] + rng.normal(0, 0.02, 3)
    num_verts = NUM_SMPLX_JOINTS * PER_JOINT
    v_template = np.repeat(centres, PER_JOINT, axis=0) + rng.normal(0, 0.03, (num_verts, 3))
    regressor = np.zeros((NUM_SMPLX_JOINTS, num_verts))
    for j in range(NUM_SMPLX_JOINTS):
        w = rng.uniform(0.5, 1.5, PER_JOINT)
        regressor[j, j * PER_JOINT:(j + 1) * PER_JOINT] = w / w.sum()
    weights = np.zeros((num_verts, NUM_SMPLX_JOINTS))
    weights[np.arange(num_verts), np.arange(num_verts) // PER_JOINT] = 1.0
    faces = np.stack([np.arange(num_verts - 2), np.arange(1, num_verts - 1), np.arange(2, num_verts)], axis=1)
    arrays = {
        "v_template": v_template,
        "f": faces.astype(np.int64),
        "shapedirs": rng.normal(0, 0.01, (num_verts, 3, 400)),  # 300 shape + 100 expression
        "posedirs": rng.normal(0, 1e-3, (num_verts, 3, (NUM_SMPLX_JOINTS - 1) * 9)),
        "J_regressor": regressor,
        "weights": weights,
        "kintree_table": np.stack([parents, np.arange(NUM_SMPLX_JOINTS)]).astype(np.int64),
        "hands_componentsl": np.eye(45), "hands_componentsr": np.eye(45),
        "hands_meanl": np.zeros(45), "hands_meanr": np.zeros(45),
        "lmk_faces_idx": np.arange(51, dtype=np.int64),
        "lmk_bary_coords": np.full((51, 3), 1 / 3),
    }
    arrays["kintree_table"][0, 0] = -1  # the root's parent, as in the released files (uint max there)
    np.savez(folder / f"SMPLX_{gender}.npz", **arrays)
    return arrays


@pytest.fixture(scope="module")
def model_dir(tmp_path_factory):
    """smplx's documented layout: MODELS/smplx/SMPLX_NEUTRAL.npz; the tests pass MODELS."""
    folder = tmp_path_factory.mktemp("models")
    (folder / "smplx").mkdir()
    return folder, write_synthetic_smplx(folder / "smplx")


def regressed_joints(arrays: dict[str, np.ndarray], betas: np.ndarray) -> np.ndarray:
    """The model's rest joints for ``betas``, straight from the arrays: J_reg (T + S beta)."""
    shaped = arrays["v_template"] + arrays["shapedirs"][:, :, : len(betas)] @ betas
    return (arrays["J_regressor"] @ shaped)[:NUM_BODY_JOINTS]


def offsets_of(joints: np.ndarray) -> np.ndarray:
    """Offsets from the parent joint (row 0: the pelvis itself), as BodyModel.rest_offsets."""
    offsets = joints.copy()
    offsets[1:] -= joints[list(SMPL_BODY_PARENTS[1:])]
    return offsets


def test_rest_joints_are_the_models_regressed_joints(model_dir):
    folder, arrays = model_dir
    body = load_smplx_body_model(folder, "smplx", "neutral", 10)
    assert body.num_betas == 10 and body.description.startswith("smplx:") and str(folder) in body.description
    rng = np.random.default_rng(1)
    for betas in [np.zeros(10), *rng.normal(0, 1.5, (4, 10))]:
        np.testing.assert_allclose(body.rest_joints(betas), regressed_joints(arrays, betas), atol=1e-5)
        expected = regressed_joints(arrays, betas)
        np.testing.assert_allclose(body.rest_offsets(betas), offsets_of(expected), atol=1e-5)
    # Betas beyond the model's 10 are ignored, not an error.
    long_betas = np.arange(16) * 0.1
    expected = regressed_joints(arrays, long_betas[:10])
    np.testing.assert_allclose(body.rest_joints(long_betas), expected, atol=1e-5)
    # The model-type folder itself (README: --body-model-dir ~/models/smplx) loads the same model.
    same = load_smplx_body_model(folder / "smplx", "smplx", "neutral", 10)
    np.testing.assert_allclose(same.joint_dirs, body.joint_dirs, atol=1e-7)
    # Stature at beta = 0: the model's vertical extent.
    height = np.ptp(arrays["v_template"][:, 1])
    assert abs(body.stature(np.zeros(10)) - height) < 1e-5


def test_amass_smplx_file_uses_the_users_model(tmp_path, model_dir, walk_clip):
    folder, arrays = model_dir
    npz = tmp_path / "walk_smplx.npz"
    np.savez(npz, **clip_to_amass_arrays(walk_clip, "smplx"))
    clip = load_motion(npz, LoadOptions(body_model_dir=str(folder)))
    assert clip.body_model.startswith("smplx:") and clip.source_format == "amass-smplx"
    assert clip.num_frames == walk_clip.num_frames
    joints = regressed_joints(arrays, walk_clip.betas[:10])
    np.testing.assert_allclose(clip.rest_offsets, offsets_of(joints), atol=1e-5)
    # Same motion: rotations untouched; the pelvis moves with trans + J_0 of the user's model.
    np.testing.assert_allclose(clip.local_rotations, walk_clip.local_rotations, atol=1e-9)
    trans = walk_clip.root_position - walk_clip.rest_offsets[0]
    np.testing.assert_allclose(clip.root_position, trans + joints[0], atol=1e-5)
    # Without the directory the embedded model is used.
    assert not load_motion(npz).body_model.startswith("smplx:")


def test_bvh_capture_fits_betas_to_the_users_model(model_dir):
    from tests.conftest import WALK

    folder, arrays = model_dir
    clip = load_motion(WALK, LoadOptions(body_model_dir=str(folder)))
    assert clip.body_model.startswith("smplx:")
    np.testing.assert_allclose(clip.rest_offsets, offsets_of(regressed_joints(arrays, clip.betas)), atol=1e-5)


def test_missing_or_invalid_model_dir_is_a_clean_error(tmp_path, walk_clip):
    missing = tmp_path / "no_such_dir"
    with pytest.raises(BodyModelError, match="does not exist") as err:
        load_smplx_body_model(missing, "smplx", "neutral", 10)
    assert str(err.value).startswith(str(missing))
    empty = tmp_path / "empty_dir"
    empty.mkdir()
    with pytest.raises(BodyModelError, match="cannot load smplx") as err:
        load_smplx_body_model(empty, "smplx", "neutral", 10)
    assert str(err.value).startswith(str(empty))
    broken = tmp_path / "broken_dir"
    broken.mkdir()
    (broken / "SMPLX_NEUTRAL.npz").write_bytes(b"not a zip file")
    with pytest.raises(BodyModelError) as err:
        load_smplx_body_model(broken, "smplx", "neutral", 10)
    assert str(err.value).startswith(str(broken)) and "\n" not in str(err.value)
    incomplete = tmp_path / "incomplete_dir"
    incomplete.mkdir()
    np.savez(incomplete / "SMPLX_NEUTRAL.npz", v_template=np.zeros((10, 3)))
    with pytest.raises(BodyModelError) as err:
        load_smplx_body_model(incomplete, "smplx", "neutral", 10)
    assert str(err.value).startswith(str(incomplete))

    # Through load_motion: an InputError (the CLI's one-line error), naming the directory.
    npz = tmp_path / "walk.npz"
    np.savez(npz, **clip_to_amass_arrays(walk_clip, "smplx"))
    assert issubclass(BodyModelError, InputError)
    with pytest.raises(BodyModelError) as err:
        load_motion(npz, LoadOptions(body_model_dir=str(missing)))
    assert str(missing) in str(err.value)
