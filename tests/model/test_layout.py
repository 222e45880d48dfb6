"""The model package stands on the dataset format, features, torch FK and rotations only."""

from __future__ import annotations

import subprocess
import sys


def test_model_imports_no_teacher_no_mujoco_no_numba() -> None:
    code = ("import sys\n"
            "import adamorph.model.network, adamorph.model.losses, adamorph.model.training_set, adamorph.model.train\n"
            "import adamorph.model.checkpoint, adamorph.model.infer\n"
            "bad = [m for m in sys.modules if m.split('.')[0] in ('mujoco', 'numba', 'mink')\n"
            "       or m.startswith(('adamorph.teacher', 'adamorph.dataset.build', 'adamorph.metrics'))]\n"
            "print(','.join(bad))\n")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120, check=True)
    assert out.stdout.strip() == "", out.stdout
