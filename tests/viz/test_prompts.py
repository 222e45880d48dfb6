"""``adamorph prompts``: the cosine matrix (PNG + CSV) and the t-SNE of the prompt tokens."""

from __future__ import annotations

import csv
import subprocess
import sys

import numpy as np

from tests.conftest import MODEL_ROBOTS


def test_prompt_analysis_files(tiny_checkpoint, tmp_path) -> None:
    done = subprocess.run([sys.executable, "-m", "adamorph_cli.main", "prompts", "--checkpoint", str(tiny_checkpoint),
                           "-o", str(tmp_path / "p")], capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr
    for name in ("prompt_cosine.png", "prompt_tsne.png"):
        assert (tmp_path / "p" / name).read_bytes()[:4] == b"\x89PNG"
    rows = list(csv.reader((tmp_path / "p" / "prompt_cosine.csv").open()))
    assert rows[0] == ["robot", *MODEL_ROBOTS] and [r[0] for r in rows[1:]] == MODEL_ROBOTS
    matrix = np.array([[float(v) for v in r[1:]] for r in rows[1:]])
    assert np.allclose(np.diag(matrix), 1.0, atol=1e-5) and np.allclose(matrix, matrix.T, atol=1e-6)
