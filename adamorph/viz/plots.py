"""Static figures (matplotlib, written atomically): what `adamorph metrics --plot` draws.

For one clip: the paper's two consistency signals over time (root speed, whole-body activity;
human in black, each robot in colour, every curve standardised so that shape, which is what the
PCC measures, can be compared across robots of different sizes), and a bar chart of both PCCs
per robot against the targets of the robots issue. For a dataset: both PCCs per robot as box
plots over its clips (the paper's consistency figure).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from adamorph.io.atomic import atomic_path

ROOT_PCC_TARGET = 0.97
ACTIVITY_PCC_TARGET = 0.95


def _standardised(signal: np.ndarray) -> np.ndarray:
    spread = signal.std()
    return (signal - signal.mean()) / spread if spread > 1e-12 else signal * 0.0


def _pyplot():
    import matplotlib  # noqa: PLC0415 - only this command needs it

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt  # noqa: PLC0415

    return plt


def _save(fig, path: str | Path) -> Path:
    path = Path(path)
    with atomic_path(path) as temp:
        fig.savefig(temp, dpi=110, format=path.suffix.lstrip(".").lower() or "png")
    _pyplot().close(fig)
    return path


def dataset_consistency_figure(report, path: str | Path) -> Path:
    """Box plots of root-speed and activity PCC per robot over the clips of a
    ``quality.DatasetQualityReport``, with the targets as dashed lines."""
    plt = _pyplot()
    fig, axes = plt.subplots(1, 2, figsize=(13, 0.45 * max(len(report.robots), 4) + 1.8), sharey=True,
                             layout="constrained")
    for ax, key, title, target in ((axes[0], "root_speed_pcc", "root-speed PCC", ROOT_PCC_TARGET),
                                   (axes[1], "activity_pcc", "whole-body activity PCC", ACTIVITY_PCC_TARGET)):
        values = report.per_robot(key)
        names = list(values)
        ax.boxplot([values[n] for n in names], orientation="horizontal", widths=0.6, showfliers=True,
                   flierprops={"markersize": 3, "alpha": 0.5})
        ax.set_yticks(np.arange(1, len(names) + 1), names, fontsize=8)
        ax.axvline(target, color="tab:red", ls="--", lw=1, label=f"target {target:g}")
        if key == "activity_pcc":  # what the human's own motion, smoothed by 1 frame, scores
            reference = report.per_robot("activity_pcc_smoothed_human")
            medians = [np.nanmedian(reference[n]) if len(reference.get(n, ())) else np.nan for n in names]
            if np.isfinite(medians).any():
                ax.plot(medians, np.arange(1, len(names) + 1), "D", color="black", markersize=4,
                        label="median of the human's own motion, smoothed 1 frame")
        ax.set_title(f"{title} over {len(report.clips)} clips")
        ax.grid(axis="x", alpha=0.3)
        ax.legend(fontsize=8, loc="lower left")
    axes[0].invert_yaxis()
    fig.suptitle(f"{report.folder}: {report.frames:,} frames")
    return _save(fig, path)


def consistency_figure(report, path: str | Path) -> Path:
    """Write the consistency figure of a ``quality.QualityReport`` to ``path`` (.png/.pdf/.svg)."""
    plt = _pyplot()
    from adamorph.metrics import consistency_signals, envelope  # noqa: PLC0415
    from adamorph.robots.registry import get_robot  # noqa: PLC0415

    clip, names = report.clip, list(report.trajectories)
    fps = clip.fps
    time = np.arange(1, clip.num_frames) / fps
    fig = plt.figure(figsize=(12, 8.5), layout="constrained")
    grid = fig.add_gridspec(2, 2, width_ratios=(2.2, 1))
    axes = {"root_speed": fig.add_subplot(grid[0, 0]), "activity": fig.add_subplot(grid[1, 0])}
    colours = plt.get_cmap("tab20")(np.linspace(0, 1, max(len(names), 2)))
    human_drawn = set()
    for colour, name in zip(colours, names):
        signals = consistency_signals(clip, get_robot(name), report.trajectories[name])
        for key, (human, robot) in signals.items():
            ax = axes[key]
            if key not in human_drawn:  # (activity: over the joints that drive the first robot)
                label = "human" if key == "root_speed" else f"human (joints driving {name})"
                ax.plot(time, _standardised(envelope(human, fps)), color="black", lw=2.4, label=label, zorder=3)
                human_drawn.add(key)
            ax.plot(time, _standardised(envelope(robot, fps)), color=colour, lw=1.1, alpha=0.85, label=name)
    axes["root_speed"].set_title("root speed (standardised envelope)")
    axes["activity"].set_title("whole-body activity: human mean joint angular speed vs robot mean |dq/dt|")
    axes["activity"].set_xlabel("time (s)")
    for ax in axes.values():
        ax.set_ylabel("z-score")
        ax.grid(alpha=0.3)
    axes["root_speed"].legend(fontsize=7, ncol=2, loc="upper right")
    axes["activity"].legend(handles=axes["activity"].lines[:1], fontsize=7, loc="upper right")

    bars = fig.add_subplot(grid[:, 1])
    rows = np.arange(len(names))
    root = [report.metrics[n].get("root_speed_pcc", np.nan) for n in names]
    activity = [report.metrics[n].get("activity_pcc", np.nan) for n in names]
    bars.barh(rows - 0.2, root, height=0.4, label="root speed PCC", color="#4c72b0")
    bars.barh(rows + 0.2, activity, height=0.4, label="activity PCC", color="#dd8452")
    bars.axvline(ROOT_PCC_TARGET, color="#4c72b0", ls="--", lw=1)
    bars.axvline(ACTIVITY_PCC_TARGET, color="#dd8452", ls="--", lw=1)
    bars.set_yticks(rows, names, fontsize=8)
    bars.invert_yaxis()
    finite = [v for v in root + activity if np.isfinite(v)]
    bars.set_xlim(min(0.5, min(finite, default=0.5)) - 0.02, 1.0)
    bars.set_title("PCC per robot (dashed: targets)")
    bars.legend(fontsize=8, loc="lower left")
    fig.suptitle(f"{clip.name or report.source.stem}: {clip.num_frames} frames at {fps:g} fps")
    return _save(fig, path)


def training_curves(history: list[dict], path: str | Path) -> Path:
    """Training losses per step (smoothed over 50 steps), validation losses, and the validation
    PCCs / joint RMSE of clips decoded end to end, against the step."""
    plt = _pyplot()
    fig, axes = plt.subplots(1, 3, figsize=(15, 4.2))
    steps = np.array([h["step"] for h in history])
    for key, colour in (("inst", "C0"), ("rot", "C1"), ("traj", "C2")):
        values = np.array([h[key] for h in history])
        width = min(50, len(values))
        smooth = np.convolve(values, np.ones(width) / width, mode="valid") if width else values
        axes[0].plot(steps[width - 1:], smooth, color=colour, label=f"train L_{key}")
        val = [(h["step"], h[f"val_{key}"]) for h in history if f"val_{key}" in h]
        if val:
            axes[0].plot(*zip(*val), "o--", color=colour, label=f"validation L_{key}")
    axes[0].set_yscale("log")
    axes[0].set_xlabel("step")
    axes[0].set_title("losses")
    axes[0].legend(fontsize=7)
    for key, label in (("model/root_speed_pcc", "root-speed PCC"), ("model/activity_pcc", "activity PCC")):
        val = [(h["step"], h[key]) for h in history if key in h]
        if val:
            axes[1].plot(*zip(*val), "o-", label=f"model {label}")
    for key, label in (("teacher/root_speed_pcc", "root-speed PCC"), ("teacher/activity_pcc", "activity PCC")):
        last = next((h for h in reversed(history) if any(k.startswith(key + "/") for k in h)), None)
        if last:
            axes[1].axhline(float(np.nanmedian([v for k, v in last.items() if k.startswith(key + "/")])),
                            linestyle=":", color="grey")
            axes[1].text(steps[-1], float(np.nanmedian([v for k, v in last.items() if k.startswith(key + "/")])),
                         f"teacher {label}", fontsize=7, ha="right", va="bottom")
    axes[1].set_xlabel("step")
    axes[1].set_title("validation clips, median over robots")
    axes[1].legend(fontsize=7)
    val = [(h["step"], h["model/joint_rmse_rad"]) for h in history if "model/joint_rmse_rad" in h]
    if val:
        axes[2].plot(*zip(*val), "o-", color="C3")
    axes[2].set_xlabel("step")
    axes[2].set_title("joint RMSE vs teacher (rad), median over robots")
    fig.tight_layout()
    return _save(fig, path)
