import numpy as np
import pytest

from adamorph.motion.bvh import BVHError, parse_bvh, read_bvh
from tests.conftest import WALK

TINY = """HIERARCHY
ROOT Hips
{
  OFFSET 0 0 0
  CHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation
  JOINT Knee
  {
    OFFSET 0 -40 0
    CHANNELS 3 Xrotation Yrotation Zrotation
    End Site
    {
      OFFSET 0 -40 0
    }
  }
}
MOTION
Frames: 2
Frame Time: 0.0333333
0 90 0 0 0 0 0 0 0
1 90 0 90 0 0 45 0 0
"""


def test_parse_tiny_file_and_fk():
    motion = parse_bvh(TINY, "tiny.bvh")
    assert motion.skeleton.names == ["Hips", "Knee"]
    assert motion.skeleton.parents == [-1, 0]
    assert motion.num_frames == 2 and abs(motion.fps - 30.0) < 1e-3
    rot, pos = motion.forward_kinematics()
    np.testing.assert_allclose(pos[0, 1], [0, 50, 0])
    # Frame 1: root yawed 90 deg about Z (first channel), knee 45 deg about X.
    np.testing.assert_allclose(pos[1, 0], [1, 90, 0])
    np.testing.assert_allclose(pos[1, 1], [1 + 40, 90, 0], atol=1e-9)  # Rz(90) maps -y to +x
    np.testing.assert_allclose(np.linalg.det(rot), 1.0)


def test_real_bandai_file():
    motion = read_bvh(WALK)
    assert len(motion.skeleton.names) == 22 and motion.skeleton.num_channels == 132
    assert motion.num_frames == 304
    _, pos = motion.forward_kinematics()
    head = motion.skeleton.index("Head")
    assert 130 < pos[:, head, 1].mean() < 150  # cm, Y-up: actor's head joint ~1.4 m


@pytest.mark.parametrize("text, message", [
    ("", "no MOTION"),
    (TINY.replace("Frames: 2", "Frames: 1000000"), "holds 2 complete frames"),
    (TINY[: TINY.rindex("1 90")], "truncated"),
    (TINY.replace("1 90 0 90", "1 nan 0 90"), "NaN"),
    (TINY.replace("1 90 0 90", "1 inf 0 90"), "NaN or infinite"),
    (TINY.replace("Frame Time: 0.0333333", "Frame Time: 0"), "Frame Time"),
    (TINY.replace("Frame Time: 0.0333333", "Frame Time: 5000"), "Frame Time"),
    (TINY.replace("JOINT Knee", "JOINT Hips"), "duplicate joint"),
    (TINY.replace("CHANNELS 3 Xrotation", "CHANNELS 4 Xrotation"), "channels"),
    (TINY.replace("0 0 0 0 0 0 0 0\n1", "0 0 0 0 0 0 0 0 0 0\n1"), "wrong channel count"),
    (TINY.replace("1 90 0 90", "1 90 0 abc"), "non-numeric"),
    (TINY.replace("  }\n}\nMOTION", "  }\nMOTION"), "missing '}'"),
])
def test_bad_bvh_gives_one_clear_error(text, message):
    with pytest.raises(BVHError, match=message) as err:
        parse_bvh(text, "bad.bvh")
    assert str(err.value).startswith("bad.bvh: ") and "\n" not in str(err.value)


def test_binary_and_empty_files(tmp_path):
    empty = tmp_path / "empty.bvh"
    empty.write_bytes(b"")
    with pytest.raises(BVHError, match="empty"):
        read_bvh(empty)
    garbage = tmp_path / "garbage.bvh"
    garbage.write_bytes(bytes(range(256)) * 10)
    with pytest.raises(BVHError, match="binary"):
        read_bvh(garbage)
