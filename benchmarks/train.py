"""Training and inference speed of the unified model on this machine.

    python benchmarks/train.py [--configs small,paper] [--steps 5] [--threads N]

Training: frames/s of full optimizer steps (forward, L_inst + L_rot + L_traj with the
integration loop, backward, AdamW) on windows of the config's size; the 12 registered robots'
output sizes. Inference: robot-frames/s of decoding a 60 s clip (causal, chunked, key/value
cache) for one robot, and for all robots in one pass. Inputs are random (speed does not
depend on values); the figures are measured in this run, nothing is assumed.
"""

from __future__ import annotations

import argparse
import time
from dataclasses import replace

import numpy as np
import torch

from adamorph.model.training_set import FeatureStatistics
from adamorph.model.network import AdaMorph, load_config
from adamorph.model.train import Standardizer, TrainConfig, load_train_config, window_losses

ROBOT_DOFS = {"unitree_g1": 29, "unitree_g1_with_hands": 43, "unitree_h1": 19, "booster_t1": 23,
              "berkeley_humanoid": 12, "apptronik_apollo": 32, "robotis_op3": 20, "fourier_gr1t2": 32,
              "fourier_gr2": 29, "fourier_gr3": 31, "pal_talos": 32, "atlas": 25}


def fake_batch(batch: int, window: int, dof: int, rng: np.random.Generator) -> dict[str, np.ndarray]:
    rot = np.broadcast_to(np.eye(3, dtype=np.float32), (batch, window, 3, 3)).copy()
    return {"x": rng.standard_normal((batch, window, 135), dtype=np.float32),
            "betas": rng.standard_normal((batch, 16), dtype=np.float32),
            "y": rng.standard_normal((batch, window, 9 + dof), dtype=np.float32),
            "root_pos": np.cumsum(rng.standard_normal((batch, window, 3), dtype=np.float32) * 0.01, axis=1),
            "root_rot": rot, "mask": np.ones((batch, window), dtype=bool)}


def identity_stats() -> Standardizer:
    return Standardizer(FeatureStatistics(np.zeros(135, np.float32), np.ones(135, np.float32),
                                          {r: np.zeros(9 + n, np.float32) for r, n in ROBOT_DOFS.items()},
                                          {r: np.ones(9 + n, np.float32) for r, n in ROBOT_DOFS.items()}))


def training_speed(name: str, steps: int, tcfg: TrainConfig) -> float:
    cfg = load_config(name)
    model = AdaMorph(cfg, ROBOT_DOFS).train()
    optimizer = torch.optim.AdamW(model.parameters(), lr=1e-4)
    standardizer = identity_stats()
    rng = np.random.default_rng(0)
    robots = list(ROBOT_DOFS)
    times = []
    for step in range(steps + 1):
        robot = robots[step % len(robots)]
        batch = fake_batch(tcfg.batch, tcfg.window, ROBOT_DOFS[robot], rng)
        tick = time.perf_counter()
        parts = window_losses(model, standardizer, batch, robot, 30.0, 1.0, np.zeros(tcfg.batch, dtype=bool))
        optimizer.zero_grad()
        parts["total"].backward()
        optimizer.step()
        times.append(time.perf_counter() - tick)
    per_step = float(np.median(times[1:]))  # the first step pays one-off allocations
    return tcfg.batch * tcfg.window / per_step, per_step


@torch.no_grad()
def inference_speed(name: str, robots: list[str], seconds: float = 60.0, chunk: int = 512) -> float:
    model = AdaMorph(load_config(name), ROBOT_DOFS).eval()
    frames = int(seconds * 30)
    x = torch.randn(1, frames, 135)
    betas = torch.randn(1, 16)
    best = float("inf")
    for _ in range(2):
        tick = time.perf_counter()
        state = model.new_state(betas, robots)
        for s in range(0, frames, chunk):
            model.step(x[:, s:s + chunk], state)
        best = min(best, time.perf_counter() - tick)
    return frames * len(robots) / best


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--configs", default="small,paper")
    parser.add_argument("--steps", type=int, default=5)
    parser.add_argument("--threads", type=int, default=None)
    parser.add_argument("--batch", type=int, default=None, help="training windows per step (default: the config's)")
    args = parser.parse_args()
    if args.threads:
        torch.set_num_threads(args.threads)
    print(f"torch {torch.__version__}, {torch.get_num_threads()} threads")
    for name in args.configs.split(","):
        tcfg = load_train_config(name)
        if args.batch:
            tcfg = replace(tcfg, batch=args.batch)
        cfg = load_config(name)
        params = sum(p.numel() for p in AdaMorph(cfg, ROBOT_DOFS).parameters())
        frames_per_s, per_step = training_speed(name, args.steps, tcfg)
        one = inference_speed(name, ["unitree_g1"], seconds=20 if name == "paper" else 60)
        every = inference_speed(name, list(ROBOT_DOFS), seconds=10 if name == "paper" else 60)
        print(f"{name}: {params / 1e6:.2f}M parameters (d_model {cfg.d_model}, {cfg.encoder_layers}+"
              f"{cfg.decoder_layers} layers); training {per_step:.2f} s/step of {tcfg.batch} x {tcfg.window} "
              f"frames = {frames_per_s:,.0f} frames/s; inference {one:,.0f} robot-frames/s for one robot, "
              f"{every:,.0f} robot-frames/s for all {len(ROBOT_DOFS)} robots in one pass")


if __name__ == "__main__":
    main()
