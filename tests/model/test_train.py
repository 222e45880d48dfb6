"""Training: a tiny overfit, exact resume after kill -9, and 2-process data parallel == 1 process."""

from __future__ import annotations

import os
import shutil
import signal
import subprocess
import sys
import time
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
import torch
from safetensors.torch import load_file

from adamorph.model.training_set import TrainingSet, split_clips, style_group
from adamorph.model.network import load_config
from adamorph.model.train import TrainConfig, Trainer, load_train_config, lr_factor

TINY = Path(__file__).with_name("tiny.toml")
CLI = [sys.executable, "-m", "adamorph_cli.main"]


def test_split_keeps_content_style_groups_together() -> None:
    ids = [f"dataset-{d}_{m}_{s}_{k:03d}" for d in (1, 2) for m in ("walk", "run", "bow")
           for s in ("normal", "proud", "tired") for k in range(1, 4)]
    train, val = split_clips(ids, validation_fraction=0.2, seed=3)
    assert sorted(train + val) == list(range(len(ids))) and val
    assert not {style_group(ids[k]) for k in train} & {style_group(ids[k]) for k in val}
    assert style_group("dataset-1_walk_proud_003") == "dataset-1_walk_proud"


def test_lr_schedule_warms_up_then_decays() -> None:
    assert lr_factor(0, 10, 100) == pytest.approx(0.1) and lr_factor(9, 10, 100) == pytest.approx(1.0)
    assert lr_factor(55, 10, 100) == pytest.approx(0.5) and lr_factor(100, 10, 100) == pytest.approx(0.0)


def test_tiny_overfit_lowers_the_instantaneous_loss_tenfold(tiny_dataset, tmp_path) -> None:
    data = TrainingSet.load(tiny_dataset, robots=["unitree_g1"])
    cfg = replace(load_config(str(TINY)), d_model=64)
    tcfg = replace(load_train_config(str(TINY)), steps=400, lr=3e-3, warmup=20, lambda_max=0.0, batch=16,
                   validate_every=10**6, checkpoint_every=10**6, weight_decay=0.0)
    torch.set_num_threads(2)
    trainer = Trainer(data, tmp_path / "run", cfg, tcfg)
    history = trainer.run()
    first = np.mean([h["inst"] for h in history[:5]])
    last = np.mean([h["inst"] for h in history[-20:]])
    assert last * 10 <= first, (first, last)


def _weights(run: Path) -> dict[str, torch.Tensor]:
    return load_file(run / "model.safetensors")


def _train(dataset: Path, run: Path, *extra: str, config: Path = TINY, wait: bool = True):
    cmd = [*CLI, "train", str(dataset), "-o", str(run), "--config", str(config), "--threads", "1",
           "--validation-clips", "0", *extra]
    if not wait:
        return subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    done = subprocess.run(cmd, capture_output=True, text=True, timeout=600)
    assert done.returncode == 0, done.stderr[-2000:]
    return done


def test_resume_after_kill_equals_an_uninterrupted_run(tiny_dataset, tmp_path) -> None:
    """kill -9 in the middle of a run (with dropout on, so the RNG states matter too), resume,
    and the final weights equal those of a run that was never interrupted."""
    config = tmp_path / "dropout.toml"
    config.write_text(TINY.read_text().replace("dropout = 0.0", "dropout = 0.1").replace("steps = 8", "steps = 12"))
    _train(tiny_dataset, tmp_path / "straight", config=config)
    killed = tmp_path / "killed"
    proc = _train(tiny_dataset, killed, "--checkpoint-every", "2", config=config, wait=False)
    deadline = time.time() + 300
    while time.time() < deadline and not (killed / "state.pt").exists() and proc.poll() is None:
        time.sleep(0.05)
    os.kill(proc.pid, signal.SIGKILL)
    proc.wait()
    assert (killed / "state.pt").exists() and not (killed / "model.safetensors").exists()
    step = torch.load(killed / "state.pt", weights_only=True)["step"]
    assert 0 < step < 12
    resumed = _train(tiny_dataset, killed, "--resume", config=config)
    assert f"resumed {killed} at step" in resumed.stdout
    straight, again = _weights(tmp_path / "straight"), _weights(killed)
    assert straight.keys() == again.keys()
    for key in straight:
        assert torch.equal(straight[key], again[key]), key


def test_a_finished_run_is_not_overwritten(tiny_dataset, tmp_path) -> None:
    _train(tiny_dataset, tmp_path / "run", "--steps", "2")
    done = subprocess.run([*CLI, "train", str(tiny_dataset), "-o", str(tmp_path / "run"), "--config", str(TINY)],
                          capture_output=True, text=True, timeout=300)
    assert done.returncode == 2 and "--resume" in done.stderr and "Traceback" not in done.stderr


@pytest.mark.skipif(shutil.which("torchrun", path=os.path.dirname(sys.executable)) is None,
                    reason="torchrun not installed")
def test_two_gloo_processes_equal_one_process(tiny_dataset, tmp_path) -> None:
    """torchrun --nproc-per-node 2 (gloo, each rank half of the global batch) ends with the
    weights of one process training on the whole batch, to float tolerance."""
    _train(tiny_dataset, tmp_path / "one")
    torchrun = os.path.join(os.path.dirname(sys.executable), "torchrun")
    cmd = [torchrun, "--nproc-per-node", "2", "--master-port", "29531", "-m", "adamorph_cli.main", "train",
           str(tiny_dataset), "-o", str(tmp_path / "two"), "--config", str(TINY), "--threads", "1",
           "--validation-clips", "0"]
    done = subprocess.run(cmd, capture_output=True, text=True, timeout=600)
    assert done.returncode == 0, done.stderr[-3000:]
    one, two = _weights(tmp_path / "one"), _weights(tmp_path / "two")
    for key in one:
        assert torch.allclose(one[key], two[key], atol=2e-5, rtol=1e-4), key


def test_trainer_refuses_an_uneven_batch(tiny_dataset, tmp_path, monkeypatch) -> None:
    import adamorph.model.train as train_module

    monkeypatch.setattr(train_module, "_rank_world", lambda: (0, 3))
    with pytest.raises(ValueError, match="split evenly"):
        Trainer(TrainingSet.load(tiny_dataset), tmp_path / "run", load_config(str(TINY)), TrainConfig(batch=8))
